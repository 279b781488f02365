"""How bench_sim2real scores a detector on real photos where only the main trunk is labelled.

AP counts a detection of an unlabelled tree as a false positive; the figures here say what the
detections are instead (all on a photo's detections, as ``detect predict`` writes them):

* main trunk found: the share of photos whose top-scoring detection's mask has IoU >= 0.5 with
  a labelled trunk (a photo without detections is a miss);
* top IoU: that IoU's median over the photos (0 where there is no detection);
* detections per labelled trunk (fragmentation): detections of score >= ``CONFIDENT`` whose mask
  lies on the trunk for at least ``ON_TRUNK`` of its own area, per labelled trunk (1 is one
  detection per trunk; a model that cuts a trunk into pieces where branches cross scores more);
* detections elsewhere: the other confident detections (other trees, posts, background), per photo.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pycocotools import mask as mask_utils

CONFIDENT = 0.5  # the score from which a detection counts in the diagnostics
ON_TRUNK = 0.5  # the share of a detection's mask on a labelled trunk from which it is "on" it


def truth_rles(truth: dict) -> dict[int, list[dict]]:
    """Every image id -> the RLEs of its labelled objects (polygons and uncompressed RLE converted)."""
    sizes = {im["id"]: (im["height"], im["width"]) for im in truth["images"]}
    out: dict[int, list[dict]] = {im["id"]: [] for im in truth["images"]}
    for ann in truth["annotations"]:
        h, w = sizes[ann["image_id"]]
        seg = ann["segmentation"]
        if isinstance(seg, list):  # polygons
            seg = mask_utils.merge(mask_utils.frPyObjects(seg, h, w))
        elif isinstance(seg["counts"], list):  # uncompressed RLE
            seg = mask_utils.frPyObjects(seg, h, w)
        out[ann["image_id"]].append(seg)
    return out


def _overlap(a: dict, b: dict) -> float:
    """Pixels two RLE masks share."""
    return float(mask_utils.area(mask_utils.merge([a, b], intersect=True)))


def diagnostics(predictions: list[dict], truth: dict) -> dict:
    """``rate``, ``top_iou`` (median), ``per_trunk`` and ``elsewhere`` (see the module's docstring)
    of ``predictions`` (matched to ``truth``'s images by file name) on the photos with labels."""
    by_name: dict[str, list[dict]] = {}
    for p in predictions:
        by_name.setdefault(Path(p["file_name"]).name, []).append(p)
    gts = truth_rles(truth)
    found, top_ious, on_trunk, elsewhere, trunks, photos = 0, [], 0, 0, 0, 0
    for image in truth["images"]:
        gt = gts[image["id"]]
        if not gt:
            continue
        photos += 1
        trunks += len(gt)
        dets = sorted(by_name.get(Path(image["file_name"]).name, []), key=lambda d: -d["score"])
        top_iou = float(np.max(mask_utils.iou([dets[0]["segmentation"]], gt, [0] * len(gt)))) if dets else 0.0
        top_ious.append(top_iou)
        found += top_iou >= 0.5
        for det in dets:
            if det["score"] < CONFIDENT:
                break
            area = float(mask_utils.area(det["segmentation"]))
            shares = [_overlap(det["segmentation"], g) / area if area else 0.0 for g in gt]
            hits = sum(share >= ON_TRUNK for share in shares)
            on_trunk += hits
            elsewhere += hits == 0
    return {"rate": found / photos if photos else 0.0, "top_iou": float(np.median(top_ious)) if top_ious else 0.0,
            "per_trunk": on_trunk / trunks if trunks else 0.0, "elsewhere": elsewhere / photos if photos else 0.0}


def main_trunk_rate(predictions: list[dict], truth: dict) -> float:
    """Share of photos whose top-scoring detection's mask has IoU >= 0.5 with a labelled trunk."""
    return diagnostics(predictions, truth)["rate"]


def spread(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for one value) of a row's seeds."""
    array = np.asarray(values, dtype=np.float64)
    return float(array.mean()), float(array.std(ddof=1)) if len(array) > 1 else 0.0
