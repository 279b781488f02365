"""synthgen.inpaint: whole photos with every labelled pixel removed, the rest unchanged."""

import re

import cv2
import numpy as np
import pytest

from synthgen.cli import main
from synthgen.inpaint import InpaintOptions, labelled_pixels, remove_objects, removal_mask
from synthloc import fileio

VIVID_BGR = (255, 0, 255)  # magenta: nowhere in the plain photo


def _photo_and_mask(h=120, w=90):
    """A plain noisy green photo with a magenta trunk and branch; its cherry-style colour mask."""
    rng = np.random.default_rng(0)
    photo = np.clip(rng.normal((40, 150, 60), 6, (h, w, 3)), 0, 255).astype(np.uint8)
    mask = np.zeros((h, w, 3), np.uint8)
    mask[10:h - 5, 40:55] = (0, 0, 128)      # trunk
    cv2.line(mask, (5, 30), (80, 50), (0, 128, 0), 3)  # a branch across it
    photo[mask.any(axis=-1)] = VIVID_BGR
    return photo, mask


def _has_object_colour(pixels):
    return (np.abs(pixels.astype(int) - VIVID_BGR).max(axis=-1) < 60).any()


@pytest.mark.parametrize("downscale, texture", [(1, False), (4, False), (4, True)])
def test_no_object_colour_survives_inside_the_grown_mask_and_the_rest_is_the_photo(downscale, texture):
    photo, mask = _photo_and_mask()
    options = InpaintOptions(dilate_px=3, downscale=downscale, texture=texture)
    removed = removal_mask(labelled_pixels(mask), options.dilate_px)
    assert removed.sum() > labelled_pixels(mask).sum()
    out = remove_objects(photo, removed, options)
    assert out.shape == photo.shape and out.dtype == np.uint8
    assert not _has_object_colour(out)  # nowhere, inside the grown mask included
    assert np.array_equal(out[~removed], photo[~removed])
    # The fill comes from the green around it, with its grain when asked (std 6 per channel).
    assert np.abs(out[removed].mean(axis=0) - (40, 150, 60)).max() < 20
    grain = out[removed].astype(float).std(axis=0).mean()
    assert (2 < grain < 12) if texture else grain < 4
    assert np.array_equal(remove_objects(photo, removed, options), out)  # deterministic


def test_labelled_pixels_take_every_class_of_colour_and_gray_masks():
    _, mask = _photo_and_mask()
    assert np.array_equal(labelled_pixels(mask), mask.any(axis=-1))
    gray = np.zeros((4, 4), np.uint16)
    gray[1, 2] = 300
    assert labelled_pixels(gray).sum() == 1
    with pytest.raises(ValueError, match=r"^downscale: got 0, expected a value >= 1$"):
        InpaintOptions(downscale=0)


def _folders(tmp_path):
    photo, mask = _photo_and_mask()
    for kind, image in (("photos", photo), ("masks", mask)):
        (tmp_path / kind).mkdir()
        cv2.imwrite(str(tmp_path / kind / "p0.png"), image)
    return tmp_path / "photos", tmp_path / "masks"


def test_cli_writes_each_whole_photo_without_its_tree(tmp_path, capsys):
    photos, masks = _folders(tmp_path)
    scenes = tmp_path / "scenes"
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--mask-color", "128,0,0",
                 "--out", str(tmp_path / "fg" / "trunk"), "--backgrounds-out", str(scenes),
                 "--backgrounds-mode", "inpaint", "--quiet"]) == 0
    assert "wrote 1 backgrounds to" in capsys.readouterr().out
    out = fileio.read_image(scenes / "p0_bg.png")
    assert out.shape == (120, 90, 3) and not _has_object_colour(out)


@pytest.mark.parametrize("extra, message", [
    (["--backgrounds-mode", "inpaint"], r"--backgrounds-mode inpaint goes with --backgrounds-out DIR"),
    (["--backgrounds-mode", "blur"], r"argument --backgrounds-mode: invalid choice: 'blur'"),
    (["--backgrounds-out", "{tmp}/bg", "--backgrounds-mode", "inpaint", "--inpaint-dilate", "-1"],
     r"--inpaint-dilate -1: expected a number of pixels >= 0"),
])
def test_bad_options_exit_2_in_one_line(tmp_path, capsys, extra, message):
    photos, masks = _folders(tmp_path)
    extra = [e.format(tmp=tmp_path) for e in extra]
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--mask-color", "128,0,0",
                 "--out", str(tmp_path / "fg"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err) and len(err.splitlines()) == 1, err
    assert not (tmp_path / "fg").exists() and not (tmp_path / "bg").exists()
