"""COCO evaluation with pycocotools' COCOeval: summary table, per-category AP, results files.

``coco_evaluate(dataset, results, iou_types)`` scores a COCO results list (``image_id``,
``category_id``, ``bbox`` ``[x, y, w, h]``, ``score`` and for ``segm`` an RLE ``segmentation``)
against a ground-truth dataset dict and returns

    {"bbox": {"AP", "AP50", "AP75", "APs", "APm", "APl", "AR100"}, "segm": {...},
     "per_category": {"bbox": {name: AP}, "segm": {name: AP}}}

Values are COCOeval's, in 0..1; where COCOeval has nothing to average (no ground truth of that
size, say) it reports -1, which is written here as null. Negatives (images without
annotations) take part: a detection there is a false positive.
"""

from __future__ import annotations

import contextlib
import copy
import io
import logging
import os
from collections.abc import Sequence
from pathlib import Path, PurePosixPath

import numpy as np
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from synthloc.boxes import mask_bbox_xywh
from synthloc.coco_schema import result_problem
from synthloc.fileio import read_json
from synthloc.masks import decode_segmentation, segmentation_to_rles

from .data import CocoImages
from .distributed import World, broadcast, gather_lists
from .predict import Predictor, coco_results, predict_files

log = logging.getLogger(__name__)

# COCOeval.stats, in order.
STAT_NAMES = ("AP", "AP50", "AP75", "APs", "APm", "APl", "AR1", "AR10", "AR100", "ARs", "ARm", "ARl")
REPORTED = ("AP", "AP50", "AP75", "APs", "APm", "APl", "AR100")
IOU_TYPES = ("bbox", "segm")


def _quiet_coco(dataset: dict) -> COCO:
    coco = COCO()
    coco.dataset = dataset
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress to stdout
        coco.createIndex()
    return coco


def ground_truth(dataset: dict) -> dict:
    """A copy of a COCO dataset with what COCOeval needs filled in (``area``, ``bbox``, ``iscrowd``).

    Files from other tools sometimes lack ``area`` or ``bbox``; they are computed from the
    segmentation (or the box) rather than failing deep inside COCOeval.
    """
    gt = copy.copy(dataset)
    shapes = {im["id"]: (im["height"], im["width"]) for im in dataset["images"]}  # (h, w), as numpy's
    annotations = []
    for ann in dataset["annotations"]:
        ann = dict(ann)
        ann.setdefault("iscrowd", 0)
        seg = ann.get("segmentation")
        if "bbox" not in ann and seg:
            ann["bbox"] = mask_bbox_xywh(decode_segmentation(seg, *shapes[ann["image_id"]]))
        if "area" not in ann:
            if seg:
                rles = segmentation_to_rles(seg, *shapes[ann["image_id"]])
                ann["area"] = float(mask_utils.area(mask_utils.merge(rles))) if rles else 0.0
            else:
                ann["area"] = float(ann["bbox"][2] * ann["bbox"][3])
        annotations.append(ann)
    gt["annotations"] = annotations
    gt.setdefault("info", {})
    gt.setdefault("licenses", [])
    return gt


def has_masks(dataset: dict) -> bool:
    """Whether every annotation has a segmentation (segm evaluation is possible)."""
    return all(ann.get("segmentation") for ann in dataset["annotations"])


def coco_evaluate(dataset: dict, results: Sequence[dict], iou_types: Sequence[str],
                  category_ids: Sequence[int] | None = None) -> dict:
    """Score results against ground truth with COCOeval.

    Args:
        dataset: ground-truth COCO dict (e.g. from ``synthloc.coco.load_dataset``).
        results: COCO results entries; ``bbox`` in ``[x, y, w, h]`` pixels, ``segmentation``
            as RLE (needed for ``segm``).
        iou_types: any of ``"bbox"``, ``"segm"``.
        category_ids: categories to score (default: all of the dataset).

    Returns:
        The metrics dict described in the module docstring.
    """
    gt_coco = _quiet_coco(ground_truth(dataset))
    names = {c["id"]: c["name"] for c in dataset["categories"]}
    cat_ids = sorted(category_ids if category_ids is not None else names)
    metrics: dict = {"per_category": {}}
    for iou_type in iou_types:
        if iou_type not in IOU_TYPES:
            raise ValueError(f"IoU type {iou_type!r}: expected one of {', '.join(IOU_TYPES)}")
        dt_coco = _results_coco(gt_coco, results, iou_type)
        evaluator = COCOeval(gt_coco, dt_coco, iou_type)
        evaluator.params.imgIds = sorted(gt_coco.getImgIds())
        evaluator.params.catIds = cat_ids
        with contextlib.redirect_stdout(io.StringIO()):
            evaluator.evaluate()
            evaluator.accumulate()
            evaluator.summarize()
        stats = dict(zip(STAT_NAMES, (float(s) for s in evaluator.stats)))
        metrics[iou_type] = {k: _value(stats[k]) for k in REPORTED}
        precision = evaluator.eval["precision"]  # [IoU, recall, category, area, maxDets]
        per_category = {}
        for k, cat_id in enumerate(evaluator.params.catIds):
            p = precision[:, :, k, 0, -1]
            per_category[names[cat_id]] = _value(float(np.mean(p[p > -1])) if (p > -1).any() else -1.0)
        metrics["per_category"][iou_type] = per_category
    return metrics


def _value(x: float) -> float | None:
    return None if x < 0 else round(x, 6)


def _results_coco(gt_coco: COCO, results: Sequence[dict], iou_type: str) -> COCO:
    """COCO results object for one IoU type (pycocotools' loadRes, which refuses empty lists)."""
    drop = "segmentation" if iou_type == "bbox" else "bbox"
    entries = [{k: v for k, v in r.items() if k != drop} for r in results]
    if iou_type == "segm" and any("segmentation" not in e for e in entries):
        raise ValueError("segm evaluation needs a 'segmentation' in every result")
    if not entries:
        return _quiet_coco({"images": gt_coco.dataset["images"], "categories": gt_coco.dataset["categories"],
                            "annotations": []})
    with contextlib.redirect_stdout(io.StringIO()):
        return gt_coco.loadRes(entries)


def format_table(metrics: dict) -> str:
    """The COCO summary as a small text table, then AP per category."""
    types = [t for t in IOU_TYPES if t in metrics]
    cell = lambda v: "   -  " if v is None else f"{v:6.3f}"  # noqa: E731
    lines = ["      " + " ".join(f"{k:>6}" for k in REPORTED)]
    lines += [f"{t:<5} " + " ".join(cell(metrics[t][k]) for k in REPORTED) for t in types]
    per = metrics.get("per_category", {})
    names = list(per.get(types[0], {})) if types else []
    if names:
        width = max(8, max(len(n) for n in names))
        lines.append("")
        lines.append(f"{'category':<{width}} " + " ".join(f"{t + ' AP':>8}" for t in types))
        lines += [f"{n:<{width}} " + " ".join(f"{cell(per[t][n]):>8}" for t in types) for n in names]
    return "\n".join(lines)


def read_results(path: str | os.PathLike, dataset: dict, dataset_path: str | os.PathLike) -> list[dict]:
    """Read a COCO results file for scoring against ``dataset``.

    Entries (``synthloc.coco_schema.result_problem``) need ``category_id``, ``bbox``, a finite
    ``score`` and either ``image_id`` or a ``file_name`` of one of the dataset's images (matched
    by path, else by base name). A ``segmentation`` may be RLE or polygons, as COCO tools write
    both: polygons are rasterised to RLE on their image here (COCOeval reads RLE only), and
    either must cover exactly the image's pixels.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a list of results, an unknown image or category, a malformed entry.
    """
    path = Path(path)
    entries = read_json(path, what="predictions file")
    if not isinstance(entries, list):
        raise ValueError(f"predictions file {path}: expected a JSON list of COCO results")
    sizes = {im["id"]: (im["height"], im["width"]) for im in dataset["images"]}
    by_name = image_ids_by_file_name(dataset)
    category_ids = {c["id"] for c in dataset["categories"]}
    results = []
    for i, entry in enumerate(entries):
        problem = result_problem(entry)
        if problem:
            raise ValueError(f"predictions file {path}: entry {i}: {problem}")
        entry = dict(entry)
        if "image_id" not in entry:
            image_id = lookup_image_id(by_name, entry.get("file_name"))
            if image_id is None:
                raise ValueError(f"predictions file {path}: entry {i} has no image_id, and its file_name "
                                 f"{entry.get('file_name')!r} is not an image of {dataset_path}")
            entry["image_id"] = image_id
        if entry["image_id"] not in sizes:
            raise ValueError(f"predictions file {path}: entry {i} refers to image {entry['image_id']!r}, "
                             f"which is not in {dataset_path}")
        if entry["category_id"] not in category_ids:
            raise ValueError(f"predictions file {path}: entry {i} has category_id {entry['category_id']!r}; "
                             f"{dataset_path} has {sorted(category_ids)}")
        if entry.get("segmentation") is not None:
            try:
                rles = segmentation_to_rles(entry["segmentation"], *sizes[entry["image_id"]])
            except ValueError as e:
                raise ValueError(f"predictions file {path}: entry {i} (image {entry['image_id']}): segmentation: "
                                 f"{e}") from None
            if not isinstance(entry["segmentation"], dict):  # polygons (or a list of RLEs) -> one RLE
                merged = mask_utils.merge(rles) if rles else mask_utils.encode(
                    np.zeros(sizes[entry["image_id"]], np.uint8, order="F"))
                entry["segmentation"] = {"size": [int(v) for v in merged["size"]],
                                         "counts": merged["counts"].decode("ascii")}
        results.append(entry)
    return results


def image_ids_by_file_name(dataset: dict) -> dict[str, int | None]:
    """``file_name`` and base name -> image id (None for a base name two images share)."""
    index: dict[str, int | None] = {}
    for image in dataset["images"]:
        index[image["file_name"]] = image["id"]
    for image in dataset["images"]:
        base = PurePosixPath(image["file_name"].replace("\\", "/")).name
        if base != image["file_name"]:
            index[base] = image["id"] if base not in index else None
    return index


def lookup_image_id(index: dict[str, int | None], file_name: str | None) -> int | None:
    """The image id of ``file_name`` (by full name, else by base name), or None."""
    if not isinstance(file_name, str):
        return None
    if file_name in index:
        return index[file_name]
    return index.get(PurePosixPath(file_name.replace("\\", "/")).name)


def evaluate_predictor(predictor: Predictor, source: CocoImages, *, world: World = World(), workers: int = 0,
                       wrap=None) -> dict:
    """Run a detector over a COCO dataset's images and score it with ``coco_evaluate``.

    The model's categories are matched to the dataset's by name, so a model trained on one
    dataset's "trunk" scores on another file whose "trunk" has another id; only the shared
    categories are scored. Under torchrun each process predicts on its share of the images and
    rank 0 evaluates; every process gets the metrics.

    Args:
        predictor: the detector; keep its score threshold low (e.g. the spec's 0.05) so that
            COCOeval sees the whole precision/recall curve.
        source: the dataset with its image files.
        world: the torchrun world (one process by default).
        workers: DataLoader workers reading images.
        wrap: optional ``wrap(iterable, total)`` (a progress bar).

    Returns:
        The metrics dict (``segm`` too for a mask model on a dataset with masks).
    """
    category_map = predictor.category_map(source.categories, str(source.annotations_path))
    mine = list(range(world.rank, len(source.image_paths), world.size))
    results: list[dict] = []
    for i, _, dets in predict_files(predictor, [source.image_paths[j] for j in mine], workers=workers, wrap=wrap):
        results += coco_results(dets, image_id=source.image_ids[mine[i]], category_map=category_map)
    results = gather_lists(world, results)
    metrics = None
    if world.is_main:
        iou_types = ["bbox"]
        if predictor.has_masks:
            if has_masks(source.dataset):
                iou_types.append("segm")
            else:
                log.warning("%s has annotations without segmentation: scoring boxes only", source.annotations_path)
        metrics = coco_evaluate(source.dataset, results, iou_types, category_ids=sorted(set(category_map.values())))
    return broadcast(world, metrics)
