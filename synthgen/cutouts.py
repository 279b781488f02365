"""RGBA cutouts from real photos and their masks: how a few hand-labelled photos become foregrounds.

Masks come as images named like the photos (any image extension) or as a COCO file. Mask
images are read as:

- ``binary``: every non-zero pixel (0/255 or 0/1, gray or colour) is object;
- ``color``: colour-coded classes; ``mask_color`` picks the object's colour (RGB, e.g. the
  cherry data's trunk ``128,0,0``, which OpenCV reads as BGR (0, 0, 128));
- ``instance``: a one-channel uint8/uint16 image whose non-zero values are instance ids (or
  class ids, with ``mask_value`` picking one).

``auto`` chooses: one channel with values 0/1 or 0/255 -> binary, other one-channel images ->
instance ids, colour images -> colour classes (binary when there is one colour besides black;
several colours need ``mask_color``). Binary and colour masks are split into connected pieces,
one cutout each; instance ids give one cutout per id. Pieces under ``min_area_px`` are dropped.

Each cutout is cropped to the object's box plus a margin, with alpha 0 outside the mask and a
ramp of ``feather_px`` pixels inside its edge (no background colour bleeds in), and written as
``<photo>_<k>.png``, k = 0 for the largest object of the photo.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import cv2
import numpy as np

from synthgen.validate import read_dataset_image
from synthloc import coco, fileio
from synthloc.boxes import mask_bbox_xywh
from synthloc.config import Config, NonNegative, OneOf, Range, Satisfies, require, setting
from synthloc.masks import decode_segmentation

log = logging.getLogger(__name__)

MASK_MODES = ("auto", "binary", "color", "instance")
# Masks keep their depth (uint16 ids) and channels, and turn with their EXIF orientation as the
# photos do (IMREAD_UNCHANGED would ignore it); an alpha channel is dropped, as masks never need it.
MASK_READ_FLAGS = cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR


MANY_PIECES_PER_PHOTO = 8  # more cutouts of one colour per photo than this gets a warning


@dataclass(frozen=True)
class CutoutOptions(Config):
    """How masks are read and cutouts made (pixels; colours RGB); messages name the flags."""

    key_names: ClassVar[dict[str, str]] = {
        "mode": "--mask-mode", "mask_color_rgb": "--mask-color", "mask_value": "--mask-value",
        "keep_together": "--keep-together", "min_area_px": "--min-area", "margin_px": "--margin",
        "feather_px": "--feather"}

    mode: str = setting("auto", OneOf(*MASK_MODES))
    mask_color_rgb: tuple[int, int, int] | None = None
    mask_value: int | None = None
    keep_together: bool = False   # one cutout per colour/value instead of per connected piece
    min_area_px: int = setting(400, Range(1, unit="pixels"))
    margin_px: int = setting(4, NonNegative("pixels"))
    feather_px: float = setting(1.0, Satisfies(lambda v: math.isfinite(v) and v >= 0, "a number of pixels >= 0"))

    def rules(self) -> None:
        require(self.mask_color_rgb is None or self.mask_value is None, "--mask-color", self.mask_color_rgb,
                "no --mask-value with it (at most one of them)")
        require(self.mask_color_rgb is None or self.mode not in ("binary", "instance"), "--mask-color",
                self.mask_color_rgb, f"--mask-mode auto or color with it (it picks a colour of a colour-coded mask), "
                f"not {self.mode}")
        require(self.mask_value is None or (self.mode != "color" and self.mask_value >= 0), "--mask-value",
                self.mask_value, f"a value >= 0 of a gray or instance-id mask (--mask-mode auto, binary or "
                f"instance), not with --mask-mode {self.mode}")


def parse_color(text: str, option: str = "--mask-color") -> tuple[int, int, int]:
    """``R,G,B`` (0..255 each) or ``#RRGGBB`` into an RGB tuple (``option`` names it in errors).

    Raises:
        ValueError: any other form.
    """
    value = text.strip()
    try:
        if value.startswith("#") and len(value) == 7:
            rgb = tuple(int(value[i:i + 2], 16) for i in (1, 3, 5))
        else:
            rgb = tuple(int(v) for v in value.split(","))
    except ValueError:
        rgb = ()
    if len(rgb) != 3 or not all(0 <= v <= 255 for v in rgb):
        raise ValueError(f"{option} {text!r}: expected R,G,B with values 0..255 (e.g. 128,0,0) or #RRGGBB")
    return rgb  # type: ignore[return-value]


# ------------------------------------------------------------------------------- masks (pure)
def _colours(mask_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    flat = mask_bgr.reshape(-1, 3)
    colours, counts = np.unique(flat, axis=0, return_counts=True)
    keep = colours.any(axis=1)
    return colours[keep], counts[keep]


def object_masks(mask_image: np.ndarray, options: CutoutOptions = CutoutOptions(),
                 what: str = "mask") -> list[np.ndarray]:
    """The objects of one mask image, largest first.

    Args:
        mask_image: (H, W) uint8/uint16 or (H, W, 3|4) uint8 BGR(A) mask as read with
            ``MASK_READ_FLAGS`` (alpha is ignored).
        options: the mask mode and selection.
        what: the mask's name for error messages (its path).

    Returns:
        (H, W) bool masks, one per object, each at least ``min_area_px`` pixels.

    Raises:
        ValueError: the mask cannot be read in the requested mode, ``mask_color`` is given for
            a one-channel mask or ``mask_value`` for a colour one, or a colour mask holds
            several colours and no ``mask_color`` says which is the object.
    """
    image = np.asarray(mask_image)
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[..., :3]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f"{what}: mask of shape {image.shape}: expected a gray, instance-id or colour image")
    if options.mask_color_rgb is not None and image.ndim != 3:
        raise ValueError(f"{what}: --mask-color needs a colour mask, this one has one channel (gray or instance "
                         "ids): use --mask-value N to take the pixels of one value")
    mode = options.mode
    if image.ndim == 3 and mode != "color" and options.mask_color_rgb is None and (image == image[..., :1]).all():
        image = image[..., 0]  # a colour file holding a gray mask
    if options.mask_value is not None and image.ndim == 3:
        raise ValueError(f"{what}: --mask-value needs a one-channel (gray or instance-id) mask, this one is "
                         "colour-coded: use --mask-color R,G,B to take the pixels of one colour")
    if mode == "auto":
        if image.ndim == 3:
            mode = "color"
        else:
            values = np.unique(image)
            mode = "binary" if set(values.tolist()) <= {0, 1} or set(values.tolist()) <= {0, 255} else "instance"

    if mode == "color":
        if image.ndim != 3:
            raise ValueError(f"{what}: --mask-mode color needs a colour mask, this one has one channel")
        if options.mask_color_rgb is not None:
            bgr = np.array(options.mask_color_rgb[::-1], image.dtype)
            layers = [np.all(image == bgr, axis=-1)]
        else:
            colours, counts = _colours(image)
            if len(colours) > 1:
                listed = ", ".join(f"{','.join(str(int(v)) for v in c[::-1])} ({n} px)"
                                   for c, n in sorted(zip(colours, counts), key=lambda t: -t[1])[:6])
                raise ValueError(f"{what}: colour-coded mask with colours (RGB) {listed}: pass --mask-color R,G,B "
                                 "to choose the object's colour")
            layers = [image.any(axis=-1)]
    elif image.ndim == 3:
        if mode == "instance":
            raise ValueError(f"{what}: --mask-mode instance needs a one-channel (uint8/uint16) mask")
        layers = [image.any(axis=-1)]
    elif options.mask_value is not None:
        layers = [image == options.mask_value]
    elif mode == "binary":
        layers = [image > 0]
    else:  # instance ids: each value its own object
        layers = [image == v for v in np.unique(image) if v != 0]
        return _largest_first([m for m in (_drop_small(m, options.min_area_px) for m in layers) if m.any()])

    objects = []
    for layer in layers:
        if options.keep_together:
            kept = _drop_small(layer, options.min_area_px)
            if kept.any():
                objects.append(kept)
        else:
            objects.extend(_pieces(layer, options.min_area_px))
    return _largest_first(objects)


def _pieces(mask: np.ndarray, min_area_px: int) -> list[np.ndarray]:
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    return [labels == k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= min_area_px]


def _drop_small(mask: np.ndarray, min_area_px: int) -> np.ndarray:
    pieces = _pieces(mask, min_area_px)
    return np.logical_or.reduce(pieces) if pieces else np.zeros_like(mask, bool)


def _largest_first(masks: list[np.ndarray]) -> list[np.ndarray]:
    return sorted(masks, key=lambda m: -int(np.count_nonzero(m)))


def make_cutout(photo_bgr: np.ndarray, mask: np.ndarray, margin_px: int = 4, feather_px: float = 1.0,
                box: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Cut one object out of a photo.

    Args:
        photo_bgr: (H, W, 3) uint8 BGR photo.
        mask: (H, W) bool object mask on the photo's grid; not empty.
        margin_px: transparent border kept around the object's box (clipped at the photo's edge).
        feather_px: width of the alpha ramp inside the mask edge (0 = hard edge). Where the
            object touches the photo's edge it stays opaque: that is a cut, not an outline.
        box: ``(x0, y0, x1, y1)`` canvas in the photo holding the mask's box (default: the
            mask's box grown by ``margin_px``); an object and its context share one
            (``synthgen.context_cutouts``).

    Returns:
        (h, w, 4) uint8 BGRA cutout; colour is 0 where alpha is 0.
    """
    x, y, w, h = mask_bbox_xywh(mask)
    assert w > 0, "make_cutout needs a non-empty mask"
    H, W = mask.shape
    x0, y0 = max(0, x - margin_px), max(0, y - margin_px)
    x1, y1 = min(W, x + w + margin_px), min(H, y + h + margin_px)
    if box is not None:
        x0, y0, x1, y1 = box
    crop = mask[y0:y1, x0:x1].astype(np.uint8)
    if feather_px > 0:
        # Distance to the nearest background pixel; the photo's edge does not count as one
        # (the object continues beyond it), hence the replicated border.
        pad = int(min(np.ceil(feather_px), sum(crop.shape))) + 1  # deeper than any distance in the crop
        padded = cv2.copyMakeBorder(crop, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
        inside = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[pad:-pad, pad:-pad]
        alpha = np.clip(inside / (feather_px + 1.0), 0.0, 1.0)
    else:
        alpha = crop.astype(np.float32)
    alpha8 = np.round(alpha * 255).astype(np.uint8)
    out = np.dstack([photo_bgr[y0:y1, x0:x1], alpha8])
    out[alpha8 == 0, :3] = 0
    return out


# ------------------------------------------------------------------------------------- files
def _mask_for(photo: Path, masks_dir: Path, masks: dict[str, list[Path]]) -> Path | None:
    found = masks.get(photo.stem, [])
    if len(found) > 1:
        raise ValueError(f"several masks for photo {photo.name} in {masks_dir}: {', '.join(p.name for p in found)}")
    return found[0] if found else None


def photo_mask_pairs(images_dir: str | os.PathLike, masks_dir: str | os.PathLike,
                     warn: bool = True) -> list[tuple[Path, Path]]:
    """(photo, mask) of every photo that has a mask, matched by file stem (``cherry_1.jpg`` <->
    ``cherry_1.png``); photos without one are skipped (with a warning when ``warn``).

    Raises:
        FileNotFoundError: a folder is missing.
        ValueError: an empty folder, no photo with a mask, or several masks for one photo.
    """
    photos = fileio.list_images(images_dir, "--images folder")
    masks: dict[str, list[Path]] = {}
    for path in fileio.list_images(masks_dir, "--masks folder"):
        masks.setdefault(path.stem, []).append(path)
    pairs = [(photo, _mask_for(photo, Path(masks_dir), masks)) for photo in photos]
    missing = [photo.name for photo, mask in pairs if mask is None]
    if len(missing) == len(pairs):
        raise ValueError(f"no photo of {images_dir} has a mask of the same name in {masks_dir} "
                         f"(e.g. {photos[0].stem}.png for {photos[0].name})")
    if missing and warn:
        log.warning("%d photos have no mask in %s and are skipped: %s", len(missing), masks_dir,
                    ", ".join(missing[:5]) + (" ..." if len(missing) > 5 else ""))
    return [(photo, mask) for photo, mask in pairs if mask is not None]


def read_photo_and_mask(photo_path: Path, mask_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A photo (BGR) and its mask image (``MASK_READ_FLAGS``), which must have the same size."""
    photo = fileio.read_image(photo_path)
    mask_image = fileio.read_image(mask_path, MASK_READ_FLAGS)
    if mask_image.shape[:2] != photo.shape[:2]:
        raise ValueError(f"mask {mask_path} is {mask_image.shape[1]}x{mask_image.shape[0]}"
                         f"{fileio.orientation_note(mask_path)} but photo {photo_path} is "
                         f"{photo.shape[1]}x{photo.shape[0]}{fileio.orientation_note(photo_path)}: expected "
                         "the same size")
    return photo, mask_image


def cutouts_from_masks(images_dir: str | os.PathLike, masks_dir: str | os.PathLike,
                       options: CutoutOptions = CutoutOptions(),
                       dataset: dict | None = None) -> Iterator[tuple[str, np.ndarray]]:
    """(file name, BGRA cutout) for every object of every photo that has a mask.

    Masks are matched to photos by file stem (``cherry_1.jpg`` <-> ``cherry_1.png``); photos
    without a mask are skipped with a warning.

    Args:
        images_dir, masks_dir: the photos and their masks.
        options: how masks are read and cutouts made.
        dataset: a COCO dict (``coco.new_dataset`` with one category) that, when given, receives
            every photo with a mask as an image (upright size, ``file_name`` relative to
            ``images_dir``) and each object the cutouts come from as an annotation: a real test
            set for ``detect eval`` from the same masks.

    Raises:
        FileNotFoundError: a folder is missing.
        ValueError: an empty folder, no photo with a mask, an unreadable image, a mask whose
            size differs from its photo's, or a mask the options cannot read.
    """
    pairs = photo_mask_pairs(images_dir, masks_dir)
    empty, made = [], 0
    for photo_path, mask_path in pairs:
        photo, mask_image = read_photo_and_mask(photo_path, mask_path)
        objects = object_masks(mask_image, options, what=str(mask_path))
        if not objects:
            empty.append(mask_path.name)
        if dataset is not None:
            _add_to_dataset(dataset, photo_path.relative_to(images_dir).as_posix(), photo.shape, objects)
        for k, mask in enumerate(objects):
            made += 1
            yield f"{photo_path.stem}_{k}.png", make_cutout(photo, mask, options.margin_px, options.feather_px)
    if empty and made:  # with no cutout at all, the caller's error says it once
        log.warning("%d masks hold no object of at least %d px with these options: %s", len(empty),
                    options.min_area_px, ", ".join(empty[:5]) + (" ..." if len(empty) > 5 else ""))
    used = len(pairs)
    if options.mask_color_rgb is not None and made > MANY_PIECES_PER_PHOTO * used:
        # Many pieces of one colour per photo usually means another class was picked (a BGR
        # triple given as RGB: branches instead of trunks); it may also be a crowded scene.
        log.warning("--mask-color %s gave %d cutouts from %d photos (%.0f per photo): if that is not your "
                    "object, check the colour (R,G,B order; OpenCV tools show B,G,R)",
                    ",".join(map(str, options.mask_color_rgb)), made, used, made / used)


def _add_to_dataset(dataset: dict, file_name: str, shape: tuple[int, ...], objects: list[np.ndarray]) -> None:
    image_id = len(dataset["images"]) + 1
    dataset["images"].append({"id": image_id, "file_name": file_name, "width": int(shape[1]),
                              "height": int(shape[0])})
    category_id = dataset["categories"][0]["id"]
    for mask in objects:
        dataset["annotations"].append(coco.annotation_from_mask(
            mask, annotation_id=len(dataset["annotations"]) + 1, image_id=image_id, category_id=category_id))


def cutouts_from_coco(coco_path: str | os.PathLike, images_dir: str | os.PathLike | None = None,
                      categories: Sequence[str] = (), options: CutoutOptions = CutoutOptions()
                      ) -> Iterator[tuple[str, np.ndarray]]:
    """(file name, BGRA cutout) for every annotation of a COCO file (crowd regions skipped).

    Args:
        coco_path: the COCO file; photos resolve as docs/formats.md says, ``images_dir`` first when given.
        images_dir: folder of the photos.
        categories: names of the categories to cut out; needed when the file has several.
        options: ``min_area_px``, ``margin_px``, ``feather_px`` apply; the mask mode does not.

    Raises:
        ValueError: an unknown category name, or several categories and none chosen.
    """
    dataset = coco.load_dataset(coco_path)
    names = {c["id"]: c["name"] for c in dataset["categories"]}
    unknown = sorted(set(categories) - set(names.values()))
    if unknown:
        raise ValueError(f"--category {', '.join(unknown)}: {coco_path} has categories {', '.join(sorted(names.values()))}")
    if not categories and len(names) > 1:
        raise ValueError(f"{coco_path} has categories {', '.join(sorted(names.values()))}: pass --category NAME "
                         "to choose the objects to cut out")
    wanted = {cid for cid, name in names.items() if not categories or name in categories}
    by_image = coco.annotations_by_image(dataset)
    for image in sorted(dataset["images"], key=lambda i: i["id"]):
        anns = [a for a in by_image.get(image["id"], []) if a["category_id"] in wanted and not a.get("iscrowd")]
        if not anns:
            continue
        photo = read_dataset_image(coco_path, image, images_dir)
        masks = []
        for ann in anns:
            try:
                mask = decode_segmentation(ann["segmentation"], image["height"], image["width"])
            except (ValueError, KeyError, TypeError) as e:
                raise ValueError(f"{coco_path}: annotation {ann.get('id')}: unusable segmentation ({e})") from None
            if np.count_nonzero(mask) >= options.min_area_px:
                masks.append(mask)
        stem = Path(image["file_name"]).with_suffix("").as_posix().replace("/", "_")
        for k, mask in enumerate(_largest_first(masks)):
            yield f"{stem}_{k}.png", make_cutout(photo, mask, options.margin_px,
                                                                          options.feather_px)

