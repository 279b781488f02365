"""COCO data for torchvision detectors: a training dataset, an image-file dataset, collate.

``CocoDetection`` reads any COCO file through ``synthloc.coco`` (structure checks, docs/formats.md's image
path resolution) and ``synthloc.masks`` (polygon and RLE decoding by pycocotools). Everything that does not need pixels
is converted once, when the dataset is made: image paths resolved (a missing image is reported
before training starts), boxes converted to ``x0, y0, x1, y1``, category ids mapped onto labels.
Masks are decoded lazily, per item, in the loader's workers, and only for mask models.

Images without annotations (negatives) stay in the dataset with empty targets; torchvision's
detectors train on them (every anchor and proposal is background there).

Labels: category i of ``categories`` (sorted by id) gets label i + 1; label 0 is background.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import cv2
import numpy as np
import torch
from torchvision import tv_tensors

from synthloc.boxes import boxes_xywh_to_xyxy, mask_bbox_xywh
from synthloc.coco import annotations_by_image, load_dataset, resolve_image_path
from synthloc.fileio import images_from, read_image, read_image_size
from synthloc.masks import decode_segmentation

from .depth_head import depth_label_files, load_depth_label

log = logging.getLogger(__name__)
T = TypeVar("T")


@dataclass(frozen=True)
class ImageRecord:
    """One image of a dataset with its targets in array form (no pixels)."""

    image_id: int
    path: Path
    width: int
    height: int
    boxes_xyxy: np.ndarray  # (N, 4) float32 pixels
    labels: np.ndarray  # (N,) int64, 1..K
    segmentations: tuple  # N COCO segmentations, decoded on demand


def load_categories(dataset: dict, path: str | os.PathLike) -> list[dict]:
    """The dataset's categories sorted by id, as ``[{"id", "name"}]``.

    Raises:
        ValueError: there are none, or two share a name (name matching needs unique names).
    """
    categories = sorted(({"id": c["id"], "name": c["name"]} for c in dataset["categories"]),
                        key=lambda c: c["id"])
    if not categories:
        raise ValueError(f"{path} has no categories: a detector needs at least one "
                         "(COCO 'categories': [{\"id\": 1, \"name\": \"trunk\"}])")
    names = [c["name"] for c in categories]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: category names {names} are not unique")
    return categories


@dataclass(frozen=True)
class CocoImages:
    """A COCO file with its images located (docs/formats.md order: ``--images``, ``images/``, its folder).

    Attributes:
        annotations_path: the COCO JSON.
        dataset: its checked content (``synthloc.coco.load_dataset``).
        categories: ``[{"id", "name"}]`` sorted by id (at least one).
        image_ids: ids of its images, sorted.
        image_paths: the file of each of those images.
    """

    annotations_path: Path
    dataset: dict
    categories: list[dict]
    image_ids: list[int]
    image_paths: list[Path]


def load_coco_images(annotations_path: str | os.PathLike,
                     images_dir: str | os.PathLike | None = None) -> CocoImages:
    """Read a COCO file and locate every image it references.

    Raises:
        FileNotFoundError: the file or one of its images is missing.
        ValueError: malformed COCO file, no images, no categories.
    """
    annotations_path = Path(annotations_path)
    dataset = load_dataset(annotations_path)
    categories = load_categories(dataset, annotations_path)
    images = sorted(dataset["images"], key=lambda im: im["id"])
    if not images:
        raise ValueError(f"{annotations_path} has no images")
    paths = [resolve_image_path(annotations_path, im["file_name"], images_dir) for im in images]
    return CocoImages(annotations_path, dataset, categories, [im["id"] for im in images], paths)


class CocoDetection(torch.utils.data.Dataset):
    """A COCO file as (image, target) pairs for torchvision detectors.

    Args:
        annotations_path: COCO JSON.
        images_dir: where images live (default: ``images/`` beside the JSON, else its folder).
        with_masks: decode masks into ``target["masks"]`` (mask models only).
        transforms: v2 transform called as ``transforms(image, target)``; None returns the
            uint8 image.
        depth_dir: a folder of depth labels (metres, as ``stereo depth-labels`` writes them),
            named by the image's ``file_name`` with the suffix ``.pfm`` (``sub/a.png`` ->
            ``sub/a.pfm``): images that have one get ``target["depth"]``.

    Items are ``(image, target)``: ``tv_tensors.Image`` (3, H, W) RGB (uint8, or what the
    transforms make of it) and a dict with ``boxes`` (N, 4) XYXY ``BoundingBoxes`` in pixels,
    ``labels`` (N,) int64, ``masks`` (N, H, W) uint8 ``Mask`` when ``with_masks``,
    ``image_id``, and ``depth`` (a (1, H, W) ``depth_head.DepthMap``) where labelled.

    Raises:
        FileNotFoundError: the COCO file or one of its images is missing.
        ValueError: malformed COCO file, no categories, an annotation without a usable box, or
            (with masks) without a segmentation; a depth folder without a label of these images,
            with one of another size, or with one that two images would share.
    """

    def __init__(self, annotations_path: str | os.PathLike, images_dir: str | os.PathLike | None = None,
                 *, with_masks: bool = True, transforms=None, depth_dir: str | os.PathLike | None = None) -> None:
        self.source = load_coco_images(annotations_path, images_dir)
        self.annotations_path = self.source.annotations_path
        self.categories = self.source.categories
        self.with_masks = with_masks
        self.transforms = transforms
        label_of = LabelMap.of(self.categories).label_of
        grouped = annotations_by_image(self.source.dataset)
        images = {im["id"]: im for im in self.source.dataset["images"]}
        self.records: list[ImageRecord] = []
        tiny: list[dict] = []
        for image_id, path in zip(self.source.image_ids, self.source.image_paths):
            image = images[image_id]
            boxes, labels, segmentations = [], [], []
            for ann in grouped[image_id]:
                if ann.get("iscrowd", 0):
                    continue  # crowd regions are ignored in evaluation and not trained on
                box = self._box_xywh(ann, image)
                x, y, w, h = box
                if x < -1 or y < -1 or x + w > image["width"] + 1 or y + h > image["height"] + 1:
                    # Clipped by the transforms, the object would be trained on as background.
                    raise ValueError(f"{self.annotations_path}: annotation {ann.get('id')} (image {image_id}, "
                                     f"{image['file_name']}): bbox {[round(v, 2) for v in box]} reaches outside the "
                                     f"{image['width']}x{image['height']} image: expected boxes on the image "
                                     "(synthgen validate --tolerance 1 lists every problem of the file)")
                if w < 1 or h < 1:
                    tiny.append(ann)
                    continue  # degenerate: nothing to learn a box from
                if with_masks and not ann.get("segmentation"):
                    raise ValueError(f"{self.annotations_path}: annotation {ann.get('id')} has no segmentation; "
                                     "a mask model needs masks (train --model retinanet for boxes only)")
                boxes.append(box)
                labels.append(label_of[ann["category_id"]])
                segmentations.append(ann.get("segmentation"))
            self.records.append(ImageRecord(
                image_id=image_id, path=path, width=image["width"], height=image["height"],
                boxes_xyxy=boxes_xywh_to_xyxy(np.asarray(boxes, dtype=np.float64)).astype(np.float32),
                labels=np.asarray(labels, dtype=np.int64), segmentations=tuple(segmentations)))
        if tiny:
            log.warning("%s: %d annotation(s) with a box under 1 px wide or high are left out of training (first: "
                        "annotation %s, bbox %s)", self.annotations_path, len(tiny), tiny[0].get("id"),
                        tiny[0].get("bbox"))
        self.depth_files = None if depth_dir is None else depth_label_files(
            depth_dir, self.records, [images[i]["file_name"] for i in self.source.image_ids],
            f"--train {self.annotations_path}")

    def _box_xywh(self, ann: dict, image: dict) -> list[float]:
        box = ann.get("bbox")
        if box is None and ann.get("segmentation"):
            return mask_bbox_xywh(decode_segmentation(ann["segmentation"], image["height"], image["width"]))
        if not isinstance(box, (list, tuple)) or len(box) != 4 or \
                not all(isinstance(v, (int, float)) and np.isfinite(v) for v in box):
            raise ValueError(f"{self.annotations_path}: annotation {ann.get('id')} has bbox {box!r}: "
                             "expected [x, y, w, h] in pixels")
        return [float(v) for v in box]

    @property
    def category_names(self) -> list[str]:
        return [c["name"] for c in self.categories]

    @property
    def num_negatives(self) -> int:
        return sum(1 for r in self.records if len(r.labels) == 0)

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, index: int):
        record = self.records[index]
        image = load_rgb(record.path, (record.width, record.height))
        h, w = record.height, record.width
        target = {
            "boxes": tv_tensors.BoundingBoxes(torch.from_numpy(record.boxes_xyxy), format="XYXY",
                                              canvas_size=(h, w)),
            "labels": torch.from_numpy(record.labels),
            "image_id": record.image_id,
        }
        if self.with_masks:
            masks = np.zeros((len(record.segmentations), h, w), dtype=np.uint8)
            for i, segmentation in enumerate(record.segmentations):
                masks[i] = decode_segmentation(segmentation, h, w)
            target["masks"] = tv_tensors.Mask(torch.from_numpy(masks))
        if self.depth_files is not None and self.depth_files[index] is not None:
            target["depth"] = load_depth_label(self.depth_files[index], h, w)
        if self.transforms is not None:
            image, target = self.transforms(image, target)
        return image, target


class CocoDetectionSets(torch.utils.data.ConcatDataset):
    """Several COCO files trained on as one set, e.g. synthetic images and real photos.

    Each file is a ``CocoDetection`` (its images resolve against its own folder); the items are
    those of the first file, then the second's, and so on. Labels follow the category order, so
    every file must have the same category names in the same order.

    Args:
        annotations_paths: the COCO files (at least one).
        depth_dirs: each file's depth label folder (None: none), or None.
        **kwargs: passed to every ``CocoDetection`` (``with_masks``, ``transforms``, ...).

    Raises:
        ValueError: files whose categories differ (both named), and what ``CocoDetection`` raises.
    """

    def __init__(self, annotations_paths: Sequence[str | os.PathLike],
                 depth_dirs: Sequence[str | os.PathLike | None] | None = None, **kwargs) -> None:
        paths = list(annotations_paths)
        if not paths:
            raise ValueError("--train: expected at least one COCO file")
        dirs = list(depth_dirs) if depth_dirs is not None else [None] * len(paths)
        self.sets = [CocoDetection(path, depth_dir=folder, **kwargs) for path, folder in zip(paths, dirs)]
        first = self.sets[0]
        for other in self.sets[1:]:
            if other.category_names != first.category_names:
                raise ValueError(f"{other.annotations_path} has categories {other.category_names} but "
                                 f"{first.annotations_path} has {first.category_names}: training files must "
                                 "have the same category names in the same order")
        super().__init__(self.sets)
        self.categories = first.categories

    @property
    def category_names(self) -> list[str]:
        return self.sets[0].category_names

    @property
    def num_negatives(self) -> int:
        return sum(s.num_negatives for s in self.sets)

    @property
    def annotations_paths(self) -> list[Path]:
        return [s.annotations_path for s in self.sets]


def load_rgb(path: Path, expected_size: tuple[int, int] | None = None) -> tv_tensors.Image:
    """Read an image file as a (3, H, W) uint8 RGB ``tv_tensors.Image``.

    Raises:
        FileNotFoundError, ValueError: missing or undecodable file, or a size other than
            ``expected_size`` (width, height).
    """
    bgr = read_image(path)
    if expected_size is not None and (bgr.shape[1], bgr.shape[0]) != tuple(expected_size):
        raise ValueError(f"image {path} is {bgr.shape[1]}x{bgr.shape[0]} but its COCO record says "
                         f"{expected_size[0]}x{expected_size[1]}")
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    return tv_tensors.Image(torch.from_numpy(rgb).permute(2, 0, 1).contiguous())


class ImageFiles(torch.utils.data.Dataset):
    """Image files as ``(index, (3, H, W) uint8 RGB tensor)`` items, for batched inference."""

    def __init__(self, paths: Sequence[str | os.PathLike]) -> None:
        self.paths = [Path(p) for p in paths]

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, index: int):
        return index, load_rgb(self.paths[index]).as_subclass(torch.Tensor)


def worker_errors(batches: Iterable[T]) -> Iterator[T]:
    """A DataLoader's batches, with an error of a worker process re-raised with its own message.

    PyTorch re-raises a worker's exception in the main process as the same type, but with the
    worker's whole traceback as its message ("Caught ValueError in DataLoader worker process 0.
    Original Traceback ..."): the one-line message a bad image gets with ``--workers 0`` would
    become 1.5 KB of traceback. The original message is the traceback's last entry.
    """
    try:
        yield from batches
    except Exception as e:  # noqa: BLE001 - re-raised, as itself or with the worker's message
        text = str(e)
        found = None
        if text.startswith("Caught ") and "DataLoader worker process" in text and "Original Traceback" in text:
            found = list(re.finditer(rf"^(?:[\w.]+\.)?{re.escape(type(e).__name__)}: (.*)$", text, re.M | re.S))
        if not found:
            raise
        try:
            error = type(e)(found[-1].group(1).strip())
        except Exception:  # noqa: BLE001 - a type that wants other arguments: keep PyTorch's
            raise e from None
        raise error from None


def collate(batch):
    """Keep images and targets as tuples (detectors take lists of differently sized images)."""
    return tuple(zip(*batch))


@dataclass(frozen=True)
class LabelMap:
    """The one map between a detector's labels and a dataset's category ids.

    Category i of ``categories`` (the training set's, sorted by id) is label i + 1; label 0 is
    the background.

    Attributes:
        ids: category id of each label, in label order (label 1 first).
        names: category name of each label, in label order.
    """

    ids: tuple[int, ...]
    names: tuple[str, ...]

    @classmethod
    def of(cls, categories: Sequence[dict]) -> LabelMap:
        """The labels of ``[{"id", "name"}, ...]`` in the order given (a COCO file's, sorted by id)."""
        return cls(tuple(int(c["id"]) for c in categories), tuple(str(c["name"]) for c in categories))

    @property
    def label_of(self) -> dict[int, int]:
        """Category id -> label."""
        return {cat_id: i + 1 for i, cat_id in enumerate(self.ids)}

    def category_ids(self, labels: np.ndarray) -> np.ndarray:
        """(N,) int64 category ids of (N,) labels 1..K."""
        return np.array((0,) + self.ids, dtype=np.int64)[labels]

    def category_names(self, labels: np.ndarray) -> tuple[str, ...]:
        """The category names of (N,) labels 1..K."""
        return tuple(np.array(("",) + self.names, dtype=object)[labels])

    def to_dataset(self, categories: Sequence[dict], where: str) -> dict[int, int]:
        """These category ids -> the ids of another dataset's ``categories``, matched by name.

        Raises:
            ValueError: no category name in common.
        """
        by_label = category_ids_by_name(self.names, categories, where)
        return {self.ids[label - 1]: cat_id for label, cat_id in by_label.items()}


def category_ids_by_name(model_names: Sequence[str], categories: Sequence[dict],
                         where: str) -> dict[int, int]:
    """Map a model's labels onto a dataset's category ids by category name.

    Args:
        model_names: the model's category names; label i is ``model_names[i - 1]``.
        categories: the dataset's ``[{"id", "name"}]``.
        where: the dataset's name for messages.

    Returns:
        ``{label: category_id}`` for the names both share.

    Raises:
        ValueError: they share no name.
    """
    id_of = {c["name"]: c["id"] for c in categories}
    mapping = {i: id_of[name] for i, name in enumerate(model_names, start=1) if name in id_of}
    if not mapping:
        raise ValueError(f"{where} has categories {sorted(id_of)} but the model knows {list(model_names)}: "
                         "categories are matched by name, and none match")
    unmatched = [n for n in model_names if n not in id_of]
    if unmatched:
        log.warning("model categories %s are not in %s; their detections are dropped", unmatched, where)
    extra = sorted(set(id_of) - set(model_names))
    if extra:
        log.warning("categories %s of %s are unknown to the model and are not scored", extra, where)
    return mapping


class DepthOnlyImages(torch.utils.data.Dataset):
    """Images with depth labels and no annotations (e.g. the user's own stereo pairs' left views
    with ``stereo depth-labels`` pseudo-labels), as (image, target) pairs with empty targets.

    Args:
        images_dir: a folder of images.
        depth_dir: their labels, ``<image name>`` with the suffix ``.pfm``; images without one are
            left out.
        transforms: the training transforms (as ``CocoDetection``'s).
        with_masks: give targets an empty ``masks`` (mask models' transforms expect one).

    Raises:
        FileNotFoundError, ValueError: no images, no labels for them, labels of another size.
    """

    def __init__(self, images_dir: str | os.PathLike, depth_dir: str | os.PathLike, transforms=None,
                 with_masks: bool = False) -> None:
        paths = images_from(images_dir, what="--depth-images")
        records = []
        for path in paths:
            width, height = read_image_size(path)
            records.append(_Image(path, width, height))
        files = depth_label_files(depth_dir, records, [p.name for p in paths], f"--depth-images {images_dir}")
        self.items = [(r, f) for r, f in zip(records, files) if f is not None]
        self.transforms, self.with_masks = transforms, with_masks

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int):
        record, file = self.items[index]
        h, w = record.height, record.width
        image = load_rgb(record.path, (w, h))
        target = {"boxes": tv_tensors.BoundingBoxes(torch.zeros((0, 4)), format="XYXY", canvas_size=(h, w)),
                  "labels": torch.zeros(0, dtype=torch.int64), "image_id": -1 - index,
                  "depth": load_depth_label(file, h, w)}
        if self.with_masks:
            target["masks"] = tv_tensors.Mask(torch.zeros((0, h, w), dtype=torch.uint8))
        if self.transforms is not None:
            image, target = self.transforms(image, target)
        return image, target


@dataclass(frozen=True)
class _Image:
    path: Path
    width: int
    height: int
