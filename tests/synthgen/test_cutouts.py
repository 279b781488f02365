"""synthgen cutouts: RGBA cutouts from photos with binary, colour or instance masks or a COCO file."""

import json
import re

import cv2
import numpy as np
import pytest

from synthgen.cli import main
from synthgen.cutouts import CutoutOptions, make_cutout, object_masks, parse_color
from synthloc import fileio


def _two_blobs(value=255, dtype=np.uint8):
    mask = np.zeros((60, 80), dtype)
    mask[10:50, 5:25] = value      # 800 px
    mask[20:40, 50:70] = value     # 400 px
    mask[0:3, 77:80] = value       # a 9 px speck
    return mask


@pytest.mark.parametrize("value", [255, 1])
def test_binary_masks_split_into_pieces_largest_first_specks_dropped(value):
    masks = object_masks(_two_blobs(value), CutoutOptions(min_area_px=50))
    assert [int(m.sum()) for m in masks] == [800, 400]
    together = object_masks(_two_blobs(value), CutoutOptions(min_area_px=50, keep_together=True))
    assert [int(m.sum()) for m in together] == [1200]


def test_colour_masks_need_a_colour_when_there_are_several():
    mask = np.zeros((60, 80, 3), np.uint8)
    mask[10:50, 5:25] = (0, 0, 128)    # BGR of RGB 128,0,0: the cherry data's trunk
    mask[20:40, 50:70] = (0, 128, 0)
    with pytest.raises(ValueError, match=r"m.png: colour-coded mask with colours \(RGB\) 128,0,0 \(800 px\), "
                                         r"0,128,0 \(400 px\): pass --mask-color R,G,B"):
        object_masks(mask, CutoutOptions(min_area_px=50), what="m.png")
    trunk = object_masks(mask, CutoutOptions(min_area_px=50, mask_color_rgb=(128, 0, 0)))
    assert len(trunk) == 1 and trunk[0][30, 10] and not trunk[0][30, 60]
    single = mask.copy()
    single[20:40, 50:70] = (0, 0, 128)
    assert [int(m.sum()) for m in object_masks(single, CutoutOptions(min_area_px=50))] == [800, 400]
    # A colour file holding a gray 0/255 mask is binary; BGRA masks drop their alpha.
    gray3 = np.dstack([_two_blobs()] * 3)
    assert len(object_masks(gray3, CutoutOptions(min_area_px=50))) == 2
    assert len(object_masks(np.dstack([gray3, gray3[..., 0]]), CutoutOptions(min_area_px=50))) == 2


def test_instance_ids_give_one_cutout_per_id_even_when_split():
    ids = np.zeros((60, 80), np.uint16)
    ids[10:50, 5:25] = 1000
    ids[10:20, 50:70] = 7
    ids[40:50, 50:70] = 7          # id 7 in two pieces, one object
    masks = object_masks(ids, CutoutOptions(min_area_px=50))
    assert [int(m.sum()) for m in masks] == [800, 400]
    only_7 = object_masks(ids, CutoutOptions(min_area_px=50, mask_value=7))
    assert [int(m.sum()) for m in only_7] == [200, 200]  # a class value: split into pieces


def test_mask_mode_errors():
    colour = np.zeros((4, 4, 3), np.uint8)
    colour[0, 0] = (1, 2, 3)
    with pytest.raises(ValueError, match="--mask-mode instance needs a one-channel"):
        object_masks(colour, CutoutOptions(mode="instance"))
    with pytest.raises(ValueError, match="--mask-mode color needs a colour mask"):
        object_masks(np.zeros((4, 4), np.uint8), CutoutOptions(mode="color"))
    with pytest.raises(ValueError, match=r"mask of shape \(4, 4, 2\)"):
        object_masks(np.zeros((4, 4, 2), np.uint8))
    with pytest.raises(ValueError, match="^--mask-mode: got 'fancy', expected one of auto, binary, color, instance$"):
        CutoutOptions(mode="fancy")
    with pytest.raises(ValueError, match=r"^--mask-color: got \[1, 2, 3\], expected no --mask-value with it \(at most one of them\)$"):
        CutoutOptions(mask_color_rgb=(1, 2, 3), mask_value=3)
    with pytest.raises(ValueError, match="^--mask-color: got .*, expected --mask-mode auto or color with it .*, "
                                         "not binary$"):
        CutoutOptions(mode="binary", mask_color_rgb=(1, 2, 3))
    with pytest.raises(ValueError, match=r"^--mask-value: got 3, expected a value >= 0 of a gray.*not with --mask-mode color$"):
        CutoutOptions(mode="color", mask_value=3)
    for bad, message in (({"min_area_px": 0}, "^--min-area: got 0, expected"), ({"margin_px": -1}, "^--margin: got -1, expected"),
                         ({"feather_px": float("nan")}, "^--feather: got NaN, expected a number of pixels >= 0$")):
        with pytest.raises(ValueError, match=message):
            CutoutOptions(**bad)


def test_a_colour_is_never_silently_ignored_nor_a_value():
    gray = _two_blobs()
    with pytest.raises(ValueError, match=r"g.png: --mask-color needs a colour mask, this one has one channel "
                                         r"\(gray or instance ids\): use --mask-value N"):
        object_masks(gray, CutoutOptions(mask_color_rgb=(255, 255, 255)), what="g.png")
    colour = np.zeros((60, 80, 3), np.uint8)
    colour[10:50, 5:25] = (0, 0, 128)
    with pytest.raises(ValueError, match=r"c.png: --mask-value needs a one-channel .* use --mask-color R,G,B"):
        object_masks(colour, CutoutOptions(mask_value=128), what="c.png")
    # A gray mask saved with three channels: its colour picks it, and its value too.
    gray3 = np.dstack([gray] * 3)
    assert len(object_masks(gray3, CutoutOptions(min_area_px=50, mask_color_rgb=(255, 255, 255)))) == 2
    assert object_masks(gray3, CutoutOptions(min_area_px=50, mask_color_rgb=(9, 9, 9))) == []
    assert len(object_masks(gray3, CutoutOptions(min_area_px=50, mask_value=255))) == 2


def test_parse_color():
    assert parse_color("128,0,0") == (128, 0, 0)
    assert parse_color("#800000") == (128, 0, 0)
    for bad in ("128,0", "300,0,0", "red", "#80000"):
        with pytest.raises(ValueError, match=r"--mask-color .*: expected R,G,B with values 0..255"):
            parse_color(bad)


def test_make_cutout_crops_feathers_inside_and_keeps_photo_edges_hard():
    photo = np.random.default_rng(0).integers(0, 256, (60, 80, 3), dtype=np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[10:60, 20:40] = True       # touches the photo's bottom edge
    cut = make_cutout(photo, mask, margin_px=4, feather_px=1.0)
    assert cut.shape == (54, 28, 4)  # rows 6..60 (clipped at the photo), cols 16..44
    alpha = cut[..., 3]
    assert (alpha[:, :4] == 0).all() and (alpha[:4] == 0).all()
    assert alpha[4, 10] == 128 and alpha[5, 10] == 255           # the top edge ramps inside the mask
    assert alpha[-1, 10] == 255 and alpha[-1, 4] == 128          # the photo's edge is a cut: opaque
    np.testing.assert_array_equal(cut[10, 10, :3], photo[16, 26])  # colour kept, no resampling
    assert not cut[alpha == 0, :3].any()
    hard = make_cutout(photo, mask, margin_px=0, feather_px=0)
    assert hard.shape == (50, 20, 4) and (hard[..., 3] == 255).all()


def _photos_and_masks(root, n=2, size=(60, 80)):
    (root / "photos").mkdir(parents=True)
    (root / "masks").mkdir()
    for k in range(n):
        photo = np.full(size + (3,), 40 * (k + 1), np.uint8)
        cv2.imwrite(str(root / "photos" / f"p{k}.jpg"), photo)
        cv2.imwrite(str(root / "masks" / f"p{k}.png"), _two_blobs())
    return root / "photos", root / "masks"


def _cutouts_in(folder):
    """The visible files of a cutouts folder (its hidden record of what it wrote left out)."""
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


def test_cli_masks_folder(tmp_path, capsys):
    photos, masks = _photos_and_masks(tmp_path)
    out = tmp_path / "fg" / "trunk"
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out),
                 "--min-area", "50", "--quiet"]) == 0
    assert _cutouts_in(out) == ["p0_0.png", "p0_1.png", "p1_0.png", "p1_1.png"]
    cut = fileio.read_image(out / "p0_0.png", cv2.IMREAD_UNCHANGED)
    assert cut.shape == (48, 28, 4)  # 40x20 blob + 4 px margin each side
    assert "wrote 4 cutouts" in capsys.readouterr().out


def test_cli_skips_photos_without_masks_and_refuses_a_full_out(tmp_path, capsys):
    photos, masks = _photos_and_masks(tmp_path)
    (masks / "p1.png").unlink()
    out = tmp_path / "out"
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out),
                 "--min-area", "50"]) == 0
    assert _cutouts_in(out) == ["p0_0.png", "p0_1.png"]
    assert "1 photos have no mask" in capsys.readouterr().err  # a warning, not an error
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out)]) == 2
    assert "already holds files: pass --overwrite" in capsys.readouterr().err
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out),
                 "--min-area", "500", "--overwrite"]) == 0
    assert _cutouts_in(out) == ["p0_0.png"]  # what the first run wrote is replaced
    (out / "notes.txt").write_text("mine")  # --overwrite removes only what cutouts wrote
    cv2.imwrite(str(masks / "p1.png"), np.zeros((60, 80), np.uint8))  # a mask without any object
    capsys.readouterr()
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out),
                 "--min-area", "500", "--overwrite"]) == 0
    assert "1 masks hold no object of at least 500 px with these options: p1.png" in capsys.readouterr().err
    assert _cutouts_in(out) == ["notes.txt", "p0_0.png"] and (out / "notes.txt").read_text() == "mine"


def test_overwrite_never_deletes_the_inputs_or_files_cutouts_did_not_write(tmp_path, capsys):
    photos, masks = _photos_and_masks(tmp_path)  # tmp_path/photos, tmp_path/masks
    (tmp_path / "notes.txt").write_text("mine")
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    args = ["cutouts", "--images", str(photos), "--masks", str(masks), "--min-area", "50", "--overwrite"]
    for out, words in [(tmp_path, f"--out {tmp_path} holds the input --images {photos}"),
                       (photos, f"--out {photos} holds the input --images {photos}")]:
        assert main(args + ["--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
    # A folder of PNGs that no cutouts run wrote (no record) is refused too, not emptied.
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    cv2.imwrite(str(theirs / "p0_0.png"), np.zeros((4, 4), np.uint8))
    assert main(args + ["--out", str(theirs)]) == 2
    assert "holds p0_0.png but is no synthgen cutouts output" in capsys.readouterr().err
    assert _cutouts_in(theirs) == ["p0_0.png"]


@pytest.mark.parametrize("breakage, message", [
    ("size", r"mask .*p0.png is 40x30 but photo .*p0.jpg is 80x60: expected the same size"),
    ("corrupt photo", r"image .*p0.jpg cannot be decoded"),
    ("no masks match", r"no photo of .* has a mask of the same name in .* \(e.g. p0.png for p0.jpg\)"),
    ("empty photos", r"--images folder .* holds no images"),
    ("missing masks", r"--masks folder .* does not exist"),
    ("nothing big enough", r"no object of at least --min-area 5000 px found"),
    ("category with masks", r"--category applies to --coco only"),
    ("colour of a gray mask", r"p0.png: --mask-color needs a colour mask, this one has one channel"),
    ("same folder", r"--images and --masks are the same folder"),
    ("bad feather", r"--feather: got inf, expected a number of pixels >= 0"),
])
def test_cli_bad_input(tmp_path, capsys, breakage, message):
    photos, masks = _photos_and_masks(tmp_path)
    extra = []
    if breakage == "size":
        cv2.imwrite(str(masks / "p0.png"), np.zeros((30, 40), np.uint8))
    elif breakage == "corrupt photo":
        (photos / "p0.jpg").write_bytes(b"\xff\xd8 truncated")
    elif breakage == "no masks match":
        for p in masks.iterdir():
            p.rename(p.with_name("x" + p.name))
    elif breakage == "empty photos":
        for p in photos.iterdir():
            p.unlink()
    elif breakage == "missing masks":
        masks = tmp_path / "nowhere"
    elif breakage == "nothing big enough":
        extra = ["--min-area", "5000"]
    elif breakage == "category with masks":
        extra = ["--category", "trunk"]
    elif breakage == "colour of a gray mask":
        extra = ["--mask-color", "128,0,0"]
    elif breakage == "same folder":
        masks = photos
    elif breakage == "bad feather":
        extra = ["--feather", "inf"]
    out = tmp_path / "out"
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err
    assert not out.exists()  # nothing half-written


def test_cli_coco_file(tiny_coco, tmp_path, capsys):
    images = tiny_coco.parent / "images"
    out = tmp_path / "out"
    assert main(["cutouts", "--images", str(images), "--coco", str(tiny_coco), "--out", str(out)]) == 2
    assert "has categories post, trunk: pass --category NAME" in capsys.readouterr().err
    assert main(["cutouts", "--images", str(images), "--coco", str(tiny_coco), "--out", str(out),
                 "--category", "tree"]) == 2
    assert "--category tree: " in capsys.readouterr().err
    assert main(["cutouts", "--images", str(images), "--coco", str(tiny_coco), "--out", str(out),
                 "--category", "trunk", "--mask-value", "1", "--keep-together"]) == 2
    assert ("--mask-value, --keep-together applies to --masks only: with --coco, each annotation is one object"
            in capsys.readouterr().err)
    corrupt = tmp_path / "corrupt.json"
    data = json.loads(tiny_coco.read_text())
    data["annotations"][1]["segmentation"]["counts"] = "~~~"  # the post: pycocotools decodes it into garbage
    corrupt.write_text(json.dumps(data))
    assert main(["cutouts", "--images", str(images), "--coco", str(corrupt), "--out", str(out),
                 "--category", "post"]) == 2
    assert "corrupt.json: annotation 2 (image 1): unusable segmentation: RLE counts are corrupt" in capsys.readouterr().err
    assert main(["cutouts", "--images", str(images), "--coco", str(tiny_coco), "--out", str(out),
                 "--category", "trunk", "--min-area", "10", "--feather", "0"]) == 0
    assert _cutouts_in(out) == ["img_001_0.png", "img_002_0.png"]
    cut = fileio.read_image(out / "img_001_0.png", cv2.IMREAD_UNCHANGED)
    assert cut.shape == (43, 16, 4) and int((cut[..., 3] == 255).sum()) == 8 * 35
    np.testing.assert_array_equal(cut[20, 8, :3], (30, 60, 120))  # the trunk's colour in the photo


def test_cherry_photos_give_one_trunk_cutout_each(shared_data, tmp_path):
    cherry = shared_data / "trunks" / "cherry"
    out = tmp_path / "cherry"
    assert main(["cutouts", "--images", str(cherry / "images"), "--masks", str(cherry / "masks"),
                 "--out", str(out), "--mask-color", "128,0,0", "--keep-together", "--quiet"]) == 0
    cutouts = sorted(p for p in out.iterdir() if not p.name.startswith("."))
    # A branch crossing the trunk splits some masks in two pieces: --keep-together keeps one trunk.
    photos = sorted((cherry / "images").iterdir())
    assert len(cutouts) == len(photos) and all(p.name.endswith("_0.png") for p in cutouts)
    for path in cutouts[:5]:
        cut = fileio.read_image(path, cv2.IMREAD_UNCHANGED)
        mask = fileio.read_image(cherry / "masks" / path.name.replace("_0.png", ".png"))
        trunk_px = int(np.all(mask == (0, 0, 128), axis=-1).sum())
        alpha = cut[..., 3]
        assert cut.shape[2] == 4 and cut.shape[0] > 3 * cut.shape[1]  # an upright trunk
        assert (alpha == 0).any() and (alpha == 255).any()
        assert abs(int((alpha > 0).sum()) - trunk_px) <= 20  # the whole trunk, specks aside


def test_exif_rotated_photos_are_cut_upright_and_a_stored_size_mask_is_explained(tmp_path, rotated_jpeg, capsys):
    photos, masks = tmp_path / "photos", tmp_path / "masks"
    photos.mkdir()
    masks.mkdir()
    stored = np.zeros((60, 80, 3), np.uint8)
    stored[:, :40] = (0, 0, 250)  # the left half of the stored pixels is red: the top half once upright
    rotated_jpeg(photos / "phone.jpg", stored)
    upright = np.zeros((80, 60), np.uint8)  # the mask drawn on the upright photo (60x80)
    upright[5:30, 20:40] = 255
    cv2.imwrite(str(masks / "phone.png"), upright)
    out = tmp_path / "out"
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out), "--min-area", "50",
                 "--feather", "0", "--margin", "0"]) == 0
    cut = fileio.read_image(out / "phone_0.png", cv2.IMREAD_UNCHANGED)
    assert cut.shape == (25, 20, 4) and (cut[..., 3] == 255).all()
    assert np.abs(cut[..., :3].astype(int) - (0, 0, 250)).max() < 40  # taken from the upright (red) top
    # A mask of the stored size, made by a tool that ignored the orientation: the message says why.
    cv2.imwrite(str(masks / "phone.png"), np.zeros((60, 80), np.uint8))
    capsys.readouterr()
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(r"mask .*phone.png is 80x60 but photo .*phone.jpg is 60x80 \(its EXIF "
                                       r"orientation turns the stored 80x60 pixels upright to 60x80", err[0]), err


def test_many_pieces_of_one_colour_per_photo_are_questioned(tmp_path, capsys):
    # A colour mask whose "trunk" colour (given as a BGR triple by mistake) is ten small branches.
    photos, masks = tmp_path / "photos", tmp_path / "masks"
    photos.mkdir()
    masks.mkdir()
    fileio.write_image_atomic(photos / "p.png", np.full((60, 200, 3), 90, np.uint8))
    mask = np.zeros((60, 200, 3), np.uint8)
    mask[5:55, 90:110] = (0, 0, 128)                  # BGR of RGB 128,0,0: the trunk
    for k in range(10):
        mask[2:8, 5 + 8 * k : 10 + 8 * k] = (128, 0, 0)   # BGR of RGB 0,0,128: ten branch bits
    fileio.write_image_atomic(masks / "p.png", mask)
    args = ["cutouts", "--images", str(photos), "--masks", str(masks), "--min-area", "10", "--quiet"]
    assert main(args + ["--mask-color", "0,0,128", "--out", str(tmp_path / "wrong")]) == 0
    err = capsys.readouterr().err
    assert "--mask-color 0,0,128 gave 10 cutouts from 1 photos" in err and "R,G,B order" in err
    assert main(args + ["--mask-color", "128,0,0", "--out", str(tmp_path / "right")]) == 0
    assert capsys.readouterr().err == "" and len(_cutouts_in(tmp_path / "right")) == 1


def test_coco_out_turns_the_same_masks_into_a_test_set(tmp_path, capsys):
    from pycocotools.coco import COCO

    photos, masks = _photos_and_masks(tmp_path)
    out, real = tmp_path / "fg" / "trunk", tmp_path / "real.json"
    args = ["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out), "--min-area", "50",
            "--quiet", "--coco-out", str(real)]
    assert main(args) == 0
    assert f"wrote {real}: 2 photos, 4 objects of category 'trunk'" in capsys.readouterr().out
    dataset = COCO(str(real))
    assert [c["name"] for c in dataset.loadCats(dataset.getCatIds())] == ["trunk"]
    assert [im["file_name"] for im in dataset.loadImgs(dataset.getImgIds())] == ["p0.jpg", "p1.jpg"]
    blobs = _two_blobs() > 0
    for ann in dataset.loadAnns(dataset.getAnnIds(imgIds=[1])):  # each piece exactly, speck dropped
        piece = dataset.annToMask(ann).astype(bool)
        assert piece.sum() in (800, 400) and not (piece & ~blobs).any()
    assert main(["validate", str(real), "--images", str(photos), "--quiet"]) == 0

    assert main(args + ["--overwrite"]) == 0  # replaces both
    base = args[:-2]  # without --coco-out
    for extra, message in [(["--overwrite", "--coco-out", str(out / "x.json")], "lies inside --out"),
                           (["--out", str(tmp_path / "other"), "--coco-out", str(real)], "exists: pass --overwrite")]:
        assert main(base + extra) == 2
        assert message in capsys.readouterr().err
    assert main(["cutouts", "--images", str(photos), "--coco", str(real), "--out", str(tmp_path / "c"),
                 "--coco-out", str(tmp_path / "again.json")]) == 2
    assert "--coco-out goes with --masks" in capsys.readouterr().err


def _photos_with_a_red_trunk(root, n=2):
    """Green photos 200x160 with a red trunk, a speck of trunk below --min-area, and masks of both."""
    (root / "photos").mkdir(parents=True)
    (root / "masks").mkdir()
    for k in range(n):
        photo = np.zeros((160, 200, 3), np.uint8)
        photo[:] = (0, 160, 0)
        mask = np.zeros((160, 200), np.uint8)
        mask[10:150, 90 + 10 * k:110 + 10 * k] = 255
        mask[150:154, 20:24] = 255  # 16 px: no cutout, but no background either
        photo[mask > 0] = (0, 0, 255)
        cv2.imwrite(str(root / "photos" / f"p{k}.png"), photo)
        cv2.imwrite(str(root / "masks" / f"p{k}.png"), mask)
    return root / "photos", root / "masks"


def test_backgrounds_out_crops_the_photos_away_from_every_object_pixel(tmp_path, capsys):
    photos, masks = _photos_with_a_red_trunk(tmp_path)
    out, backgrounds = tmp_path / "fg" / "trunk", tmp_path / "bg"
    args = ["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out),
            "--backgrounds-out", str(backgrounds), "--background-min-size", "48", "--quiet"]
    assert main(args) == 0
    assert _cutouts_in(out) == ["p0_0.png", "p1_0.png"]
    crops = _cutouts_in(backgrounds)
    assert crops == ["p0_bg0.png", "p0_bg1.png", "p1_bg0.png", "p1_bg1.png"]
    for name in crops:
        crop = fileio.read_image(backgrounds / name)
        assert min(crop.shape[:2]) >= 48
        assert (crop == (0, 160, 0)).all()  # the photo's own pixels, none of a trunk or the speck
    assert "wrote 4 backgrounds to" in capsys.readouterr().out
    # A rerun needs --overwrite and removes only what it wrote; a photo the user added among the
    # crops (generate would take it as a background) is refused and kept, never removed.
    assert main(args) == 2
    assert f"--out {out} already holds files" in capsys.readouterr().err
    (backgrounds / "mine.jpg").write_bytes(b"x")
    assert main(args + ["--backgrounds-per-photo", "1", "--overwrite"]) == 2
    assert f"--backgrounds-out {backgrounds} holds mine.jpg, which no earlier synthgen cutouts run wrote there" \
        in capsys.readouterr().err
    assert _cutouts_in(backgrounds) == ["mine.jpg"] + crops and _cutouts_in(out) == ["p0_0.png", "p1_0.png"]
    (backgrounds / "mine.jpg").unlink()
    assert main(args + ["--backgrounds-per-photo", "1", "--overwrite"]) == 0
    assert _cutouts_in(backgrounds) == ["p0_bg0.png", "p1_bg0.png"]


@pytest.mark.parametrize("extra, message", [
    (["--backgrounds-out", "{out}/bg"], r"--backgrounds-out .*/bg and --out .* overlap"),
    (["--backgrounds-out", "{photos}"], r"--backgrounds-out .*photos holds the input --images"),
    (["--backgrounds-out", "{tmp}/bg", "--background-min-size", "0"], r"--background-min-size 0: expected a whole"),
    (["--backgrounds-out", "{tmp}/bg", "--background-min-size", "500"],
     r"no object-free part of at least --background-min-size 500 px"),
])
def test_backgrounds_out_bad_input(tmp_path, capsys, extra, message):
    photos, masks = _photos_with_a_red_trunk(tmp_path)
    out = tmp_path / "fg"
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    extra = [e.format(out=out, photos=photos, tmp=tmp_path) for e in extra]
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err) and len(err.splitlines()) == 1, err
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
    assert not out.exists() and not (tmp_path / "bg").exists()


def test_run_cutouts_is_the_command_from_python(tmp_path, capsys):
    import dataclasses

    from synthgen.cli import build_parser
    from synthgen.cutouts_run import CutoutsRequest, run_cutouts

    # The request's fields are the command's flags, with the command's defaults.
    parsed = vars(build_parser().parse_args(["cutouts", "--images", "i", "--masks", "m", "--out", "o"]))
    assert set(parsed) - {f.name for f in dataclasses.fields(CutoutsRequest)} == {"command", "debug"}
    for f in dataclasses.fields(CutoutsRequest):
        if f.name in ("images", "masks", "out"):
            assert parsed[f.name] == f.name[0], f.name
        elif f.default is not dataclasses.MISSING:
            assert parsed[f.name] == f.default, f.name
        elif f.default_factory is not dataclasses.MISSING:
            assert parsed[f.name] == f.default_factory(), f.name
    photos, masks = _photos_and_masks(tmp_path)
    result = run_cutouts(CutoutsRequest(images=str(photos), masks=str(masks), out=str(tmp_path / "py" / "trunk"),
                                        min_area=50, coco_out=str(tmp_path / "py.json"), quiet=True))
    assert result.folders == [("--out", tmp_path / "py" / "trunk")]
    assert result.written == {"--out": {"p0_0.png", "p0_1.png", "p1_0.png", "p1_1.png"}}
    assert len(result.dataset["annotations"]) == 4
    assert capsys.readouterr().out == ""  # printing is the command line's
    assert main(["cutouts", "--images", str(photos), "--masks", str(masks), "--out", str(tmp_path / "cli" / "trunk"),
                 "--min-area", "50", "--coco-out", str(tmp_path / "cli.json"), "--quiet"]) == 0
    for name in result.written["--out"]:
        assert (tmp_path / "py" / "trunk" / name).read_bytes() == (tmp_path / "cli" / "trunk" / name).read_bytes()
    assert (tmp_path / "py.json").read_bytes() == (tmp_path / "cli.json").read_bytes()
    with pytest.raises(ValueError, match="--category applies to --coco only"):
        run_cutouts(CutoutsRequest(images=str(photos), masks=str(masks), out=str(tmp_path / "x"), category=["trunk"]))
