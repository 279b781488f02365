"""Evaluation figures: disparity (EPE, RMSE, bad-k, D1, density), depth, and 3D localisation.

Disparity figures come twice (docs/formats.md): over ``all`` ground-truth pixels, where a missing estimate
counts as an error (bad-k and D1 count it as bad; EPE and RMSE take its error as the ground
truth disparity itself, i.e. as if "no match" meant disparity 0), and over the ``estimated``
ground-truth pixels only. ``density`` is the share of ground-truth pixels with an estimate.
D1 is KITTI's outlier rate: error > 3 px and > 5 % of the true disparity. Fractions are 0..1.

Depth figures follow the depth-estimation literature (``depth_map_metrics``): AbsRel, SqRel,
RMSE, RMSE log, log10 and delta_k = share of pixels with max(Z/Z*, Z*/Z) < 1.25^k, plus MAE
and iRMSE / iMAE of inverse depth, over pixels where both depths are known; for several images
each figure is averaged over the images (``mean_depth_metrics``).

Localisation matches detections to ground-truth objects by mask IoU >= 0.5 (greedy, highest
score first, pycocotools' IoU) and reports depth and 3D errors overall and by distance bins.
An object's distance is the Euclidean norm of its true ``location_3d`` (metres from the left
camera centre, as results.json's ``distance_m``); its depth Z when the ground truth has no
``location_3d``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pycocotools import mask as mask_utils

from synthloc import coco
from synthloc.masks import segmentation_to_rles
from synthloc.stereo_geometry import StereoGeometry

DISTANCE_BINS_M = (("0-5", 0.0, 5.0), ("5-10", 5.0, 10.0), ("10-20", 10.0, 20.0), (">20", 20.0, np.inf))
BAD_THRESHOLDS_PX = (1, 2, 3, 4)


def _disparity_figures(error: np.ndarray, gt: np.ndarray) -> dict[str, float | None]:
    """Figures of per-pixel absolute errors (inf = missing estimate) against GT disparities."""
    if error.size == 0:
        return {key: None for key in ("epe", "rmse", *(f"bad{t}" for t in BAD_THRESHOLDS_PX), "d1")}
    finite_error = np.where(np.isfinite(error), error, np.abs(gt))
    figures: dict[str, float | None] = {
        "epe": float(np.mean(finite_error)),
        "rmse": float(np.sqrt(np.mean(finite_error ** 2))),
    }
    for t in BAD_THRESHOLDS_PX:
        figures[f"bad{t}"] = float(np.mean(~(error <= t)))
    figures["d1"] = float(np.mean(~((error <= 3.0) | (error <= 0.05 * np.abs(gt)))))
    return figures


def disparity_metrics(pred_px: np.ndarray, gt_px: np.ndarray, mask: np.ndarray | None = None) -> dict:
    """Disparity errors of a prediction against ground truth.

    Args:
        pred_px: (H, W) float predicted disparity in pixels, NaN/inf = no estimate.
        gt_px: (H, W) float ground truth, NaN/inf = unknown.
        mask: optional (H, W) bool, the pixels to evaluate.

    Returns:
        ``{"all": {...}, "estimated": {...}, "density": float, "pixels": int}`` with ``epe``,
        ``rmse``, ``bad1``..``bad4``, ``d1`` in each section.

    Raises:
        ValueError: shapes differ, or no pixel has a known ground truth.
    """
    pred, gt = np.asarray(pred_px, np.float64), np.asarray(gt_px, np.float64)
    if pred.shape != gt.shape:
        raise ValueError(f"prediction of shape {pred.shape} and ground truth of shape {gt.shape}: expected one size")
    known = np.isfinite(gt)
    if mask is not None:
        if mask.shape != gt.shape:
            raise ValueError(f"mask of shape {mask.shape}: expected the ground truth's shape {gt.shape}")
        known &= mask
    if not known.any():
        raise ValueError("the ground truth has no known pixel (inside the mask): nothing to evaluate")
    estimated = known & np.isfinite(pred)
    error_all = np.where(estimated, np.abs(pred - gt), np.inf)[known]
    return {
        "all": _disparity_figures(error_all, gt[known]),
        "estimated": _disparity_figures(np.abs(pred - gt)[estimated], gt[estimated]),
        "density": float(estimated.sum() / known.sum()),
        "pixels": int(known.sum()),
    }


DEPTH_KEYS = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "log10", "delta1", "delta2", "delta3", "mae_m",
              "irmse_per_km", "imae_per_km")


def depth_map_metrics(pred_m: np.ndarray, gt_m: np.ndarray, mask: np.ndarray | None = None, *,
                      min_depth_m: float = 0.0, max_depth_m: float = np.inf) -> dict[str, float | None]:
    """The monocular-depth figures of a depth map against ground truth (Eigen et al. 2014).

    Over the pixels where both depths are finite and positive, the ground truth lies in
    ``[min_depth_m, max_depth_m]`` and ``mask`` (if given) is set; with Z the prediction and Z*
    the truth: AbsRel = mean |Z - Z*| / Z*, SqRel = mean (Z - Z*)^2 / Z*, RMSE (m), RMSE log =
    sqrt(mean (ln Z - ln Z*)^2), log10 = mean |log10 Z - log10 Z*|, delta_k = share of pixels with
    max(Z / Z*, Z* / Z) < 1.25^k, plus MAE (m) and iRMSE / iMAE of inverse depth (1/km). A pixel
    without a prediction is not counted: ``pixels`` says how many were, ``coverage`` which share
    of the evaluated ground truth that is.

    Args:
        pred_m, gt_m: (H, W) float depths in metres (NaN, inf or <= 0 = none).
        mask: optional (H, W) bool region.
        min_depth_m, max_depth_m: the ground-truth depths evaluated.

    Returns:
        ``DEPTH_KEYS`` (None when no pixel counts), ``pixels`` and ``coverage``.

    Raises:
        ValueError: shapes differ.
    """
    zp, zg = np.asarray(pred_m, np.float64), np.asarray(gt_m, np.float64)
    if zp.shape != zg.shape:
        raise ValueError(f"prediction of shape {zp.shape} and ground truth of shape {zg.shape}: expected one size")
    with np.errstate(invalid="ignore"):
        known = np.isfinite(zg) & (zg > 0) & (zg >= min_depth_m) & (zg <= max_depth_m)
        if mask is not None:
            if mask.shape != zg.shape:
                raise ValueError(f"mask of shape {mask.shape}: expected the ground truth's shape {zg.shape}")
            known &= mask
        both = known & np.isfinite(zp) & (zp > 0)
    coverage = float(both.sum() / known.sum()) if known.any() else None
    if not both.any():
        return {**{k: None for k in DEPTH_KEYS}, "pixels": 0, "coverage": coverage}
    zp, zg = zp[both], zg[both]
    error = zp - zg
    log_error = np.log(zp) - np.log(zg)
    inverse_error_per_km = 1000.0 * (1.0 / zp - 1.0 / zg)
    ratio = np.maximum(zp / zg, zg / zp)
    return {
        "abs_rel": float(np.mean(np.abs(error) / zg)),
        "sq_rel": float(np.mean(error ** 2 / zg)),
        "rmse_m": float(np.sqrt(np.mean(error ** 2))),
        "rmse_log": float(np.sqrt(np.mean(log_error ** 2))),
        "log10": float(np.mean(np.abs(log_error)) / np.log(10.0)),
        **{f"delta{k}": float(np.mean(ratio < 1.25 ** k)) for k in (1, 2, 3)},
        "mae_m": float(np.mean(np.abs(error))),
        "irmse_per_km": float(np.sqrt(np.mean(inverse_error_per_km ** 2))),
        "imae_per_km": float(np.mean(np.abs(inverse_error_per_km))),
        "pixels": int(both.sum()),
        "coverage": coverage,
    }


def mean_depth_metrics(per_image: Sequence[dict]) -> dict[str, float | None]:
    """Figures of several images: each figure's mean over the images that have it (the
    convention of the monocular-depth literature), ``pixels`` summed, ``images`` counted."""
    out: dict[str, float | None] = {}
    for key in DEPTH_KEYS:
        values = [m[key] for m in per_image if m.get(key) is not None]
        out[key] = float(np.mean(values)) if values else None
    out["pixels"] = int(sum(m["pixels"] for m in per_image))
    coverages = [m["coverage"] for m in per_image if m.get("coverage") is not None]
    out["coverage"] = float(np.mean(coverages)) if coverages else None
    out["images"] = len(per_image)
    return out


def depth_metrics(pred_px: np.ndarray, gt_px: np.ndarray, geometry: StereoGeometry,
                  mask: np.ndarray | None = None) -> dict[str, float | None]:
    """Depth errors of a predicted disparity map against a ground-truth one.

    Both are turned into depth (Z = f * B / (d + doffs)) and scored by ``depth_map_metrics``.

    Args:
        pred_px, gt_px: (H, W) float disparities in pixels (NaN/inf = none).
        geometry: the rectified camera.
        mask: optional (H, W) bool region.

    Returns:
        ``depth_map_metrics``' figures (None when no pixel has both depths).
    """
    z_pred = geometry.depth_from_disparity(np.where(np.isfinite(pred_px), pred_px, np.nan))
    z_gt = geometry.depth_from_disparity(np.where(np.isfinite(gt_px), gt_px, np.nan))
    return depth_map_metrics(z_pred, z_gt, mask)


# ------------------------------------------------------------------------------ localisation
def match_by_iou(detections: Sequence[dict], scores: Sequence[float], ground_truth: Sequence[dict],
                 iou_threshold: float = 0.5) -> list[tuple[int, int, float]]:
    """Greedy one-to-one matching, highest score first, by mask IoU.

    Args:
        detections, ground_truth: pycocotools RLEs (one image).
        scores: a score per detection.
        iou_threshold: smallest IoU of a match.

    Returns:
        (detection index, ground-truth index, IoU) per match.
    """
    if not detections or not ground_truth:
        return []
    iou = np.asarray(mask_utils.iou(list(detections), list(ground_truth), [0] * len(ground_truth)))
    iou = iou.reshape(len(detections), len(ground_truth))
    taken = np.zeros(len(ground_truth), bool)
    matches = []
    for d in np.argsort(-np.asarray(scores, np.float64), kind="stable"):
        candidates = np.where(taken, -1.0, iou[d])
        g = int(np.argmax(candidates))
        if candidates[g] >= iou_threshold:
            taken[g] = True
            matches.append((int(d), g, float(iou[d, g])))
    return matches


DEPTH_SOURCES = ("stereo", "mono", "ground")
ESTIMATES = ("depth_mono_m", "depth_ground_m")  # per-detection depths results.json may carry


@dataclass(frozen=True)
class ObjectOutcome:
    """One ground-truth object after matching (3D values None where absent).

    Attributes:
        gt_depth_m: true depth Z. gt_location_3d, gt_base_3d: true points (metres).
        gt_width_m: true width (diameter) or None. matched: an IoU match exists.
        location_3d, base_3d, diameter_m: the matched detection's measurements, or None.
        depth_source: which estimate gave ``location_3d`` (``DEPTH_SOURCES``; results without
            the field are stereo's).
        stereo_status: the stereo measurement's status ("ok", "no_valid_depth", ...), or None.
        depth_mono_m, depth_ground_m: the detection's monocular and ground-plane depths.
    """

    gt_depth_m: float
    gt_location_3d: tuple[float, float, float] | None
    gt_base_3d: tuple[float, float, float] | None
    gt_width_m: float | None
    matched: bool
    location_3d: tuple[float, float, float] | None = None
    base_3d: tuple[float, float, float] | None = None
    diameter_m: float | None = None
    depth_source: str | None = None
    stereo_status: str | None = None
    depth_mono_m: float | None = None
    depth_ground_m: float | None = None

    @property
    def gt_distance_m(self) -> float:
        """True distance from the left camera centre: |gt_location_3d|, else the depth."""
        if self.gt_location_3d is None:
            return self.gt_depth_m
        return float(np.linalg.norm(self.gt_location_3d))

    @property
    def depth_m(self) -> float | None:
        """The depth of ``location_3d`` (None without one)."""
        return None if self.location_3d is None else float(self.location_3d[2])


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _depth_figures(outcomes: Sequence[ObjectOutcome], depth_of=lambda o: o.depth_m) -> dict:
    """Depth errors of ``depth_of(outcome)`` (None = no estimate) over the matched objects."""
    pairs = [(depth_of(o), o.gt_depth_m) for o in outcomes if o.matched]
    pairs = [(z, g) for z, g in pairs if z is not None]
    abs_err = [abs(z - g) for z, g in pairs]
    rel_err = [abs(z - g) / g for z, g in pairs]
    return {
        "objects": len(outcomes),
        "matched": len(pairs),
        "missed": len(outcomes) - len(pairs),
        "median_abs_depth_error_m": _median(abs_err),
        "mean_abs_depth_error_m": _mean(abs_err),
        "median_rel_depth_error": _median(rel_err),
    }


def _binned(outcomes: Sequence[ObjectOutcome], depth_of=lambda o: o.depth_m) -> dict:
    """``_depth_figures`` overall and ``by_distance`` (bins of true distance)."""
    return {**_depth_figures(outcomes, depth_of),
            "by_distance": {name: _depth_figures([o for o in outcomes if lo <= o.gt_distance_m < hi], depth_of)
                            for name, lo, hi in DISTANCE_BINS_M}}


def _rmse(pairs: list[tuple[Sequence[float], Sequence[float]]]) -> float | None:
    if not pairs:
        return None
    diff = np.asarray([np.subtract(a, b) for a, b in pairs], np.float64)
    return float(np.sqrt(np.mean(np.sum(diff ** 2, axis=1))))


def localization_metrics(outcomes: Sequence[ObjectOutcome], false_positives: int = 0) -> dict:
    """Figures over all ground-truth objects (docs/formats.md's eval-localization JSON).

    Args:
        outcomes: every ground-truth object of the evaluated images.
        false_positives: detections that matched no object.

    Returns:
        ``matched``, ``missed``, ``without_depth`` (matched by IoU, no 3D), ``false_positives``,
        the depth errors, ``rmse_location_3d_m``, ``rmse_base_3d_m``, the diameter errors,
        ``by_distance`` (the depth figures per bin of true distance, ``gt_distance_m``),
        ``by_source`` (the depth figures, overall and by distance, of the objects whose
        ``location_3d`` came from each source of ``DEPTH_SOURCES``; ``objects`` counts the matched
        objects of that source), ``by_estimate`` (the same figures of the detections' own
        ``depth_mono_m`` and ``depth_ground_m``, whichever source was chosen) and ``fallback``:
        of the matched objects whose stereo measurement failed, how many got a depth from another
        source (``recovered``, ``recovered_fraction``) and its median relative error.
    """
    figures = _depth_figures(outcomes)
    measured = [o for o in outcomes if o.matched and o.location_3d is not None]
    diam = [(o.diameter_m, o.gt_width_m) for o in measured if o.diameter_m is not None and o.gt_width_m]
    stereo_failed = [o for o in outcomes if o.matched and o.stereo_status not in (None, "ok")]
    recovered = [o for o in stereo_failed if o.location_3d is not None and o.depth_source not in (None, "stereo")]
    figures.update({
        "without_depth": sum(1 for o in outcomes if o.matched and o.location_3d is None),
        "false_positives": int(false_positives),
        "rmse_location_3d_m": _rmse([(o.location_3d, o.gt_location_3d) for o in measured
                                     if o.gt_location_3d is not None]),
        "rmse_base_3d_m": _rmse([(o.base_3d, o.gt_base_3d) for o in measured
                                 if o.base_3d is not None and o.gt_base_3d is not None]),
        "median_abs_diameter_error_m": _median([abs(p - g) for p, g in diam]),
        "median_rel_diameter_error": _median([abs(p - g) / g for p, g in diam]),
        "by_distance": _binned(outcomes)["by_distance"],
        "by_source": {source: _binned([o for o in measured if (o.depth_source or "stereo") == source])
                      for source in DEPTH_SOURCES},
        "by_estimate": {key: _binned([o for o in outcomes if o.matched], lambda o, k=key: getattr(o, k))
                        for key in ESTIMATES},
        "fallback": {"stereo_failed": len(stereo_failed), "recovered": len(recovered),
                     "recovered_fraction": len(recovered) / len(stereo_failed) if stereo_failed else None,
                     "median_rel_depth_error": _depth_figures(recovered)["median_rel_depth_error"]},
    })
    return figures


def _rle(segmentation, bbox, height: int, width: int) -> dict:
    """One pycocotools RLE of a segmentation, or of the box when there is none.

    Raises:
        ValueError: a segmentation that does not decode on this image.
    """
    if segmentation in (None, [], {}):
        x, y, w, h = (float(v) for v in bbox)
        segmentation = [[x, y, x + w, y, x + w, y + h, x, y + h]]  # as a polygon: far corners get clipped
    try:
        rles = segmentation_to_rles(segmentation, height, width)
    except (TypeError, KeyError) as e:
        raise ValueError(f"malformed segmentation ({e})") from None
    return mask_utils.merge(rles) if len(rles) > 1 else rles[0]


def _rles(items: Sequence[dict], height: int, width: int, label) -> list[dict]:
    """The RLE of every detection or annotation of an image; ``label(k, item)`` names one in errors."""
    out = []
    for k, item in enumerate(items):
        try:
            out.append(_rle(item.get("segmentation"), item["bbox"], height, width))
        except ValueError as e:
            raise ValueError(f"{label(k, item)}: {e}") from None
    return out


def localization_outcomes(result_images: Sequence[dict], dataset: dict, iou_threshold: float = 0.5,
                          where: str = "results", gt_where: str = "ground truth") -> tuple[list[ObjectOutcome], int]:
    """Match a results.json's detections to a ground-truth COCO file's objects, per image.

    Images are matched by file-name basename; only ground-truth images present in the results
    are evaluated (a pair not processed is not a miss).

    Args:
        result_images: results.json ``images``.
        dataset: COCO dataset whose annotations carry ``depth_m`` (and ``location_3d``,
            ``base_3d``, ``width_m``).
        iou_threshold: smallest mask IoU of a match.
        where, gt_where: name the results and the ground truth in error messages.

    Returns:
        One outcome per evaluated ground-truth object, and the number of unmatched detections.

    Raises:
        ValueError: no results image, one listed twice, one that the ground truth does not have
            or of another size, or a segmentation (of either) that does not decode on its image.
    """
    if not result_images:
        raise ValueError(f"{where} holds no images: nothing to score (expected the results.json of stereo "
                         "localize on pairs of the ground truth)")
    gt_images = {Path(image["file_name"]).name: image for image in dataset["images"]}
    by_image = coco.annotations_by_image(dataset)
    outcomes: list[ObjectOutcome] = []
    false_positives = 0
    seen: dict[str, int] = {}
    for k, record in enumerate(result_images):
        name = Path(record["file_name"]).name
        if name in seen:  # its objects would be counted twice
            raise ValueError(f"{where}: image {name!r} is listed twice (images {seen[name]} and {k}): expected one "
                             "record per image")
        seen[name] = k
        image = gt_images.get(name)
        if image is None:
            raise ValueError(f"{where}: image {name!r} is not in the ground truth")
        h, w = image["height"], image["width"]
        if (record["width"], record["height"]) != (w, h):
            raise ValueError(f"{where}: image {name!r} is {record['width']}x{record['height']} but the ground truth "
                             f"says {w}x{h}")
        annotations = by_image[image["id"]]
        detections = record["detections"]
        det_rles = _rles(detections, h, w, lambda k, d: f"{where}: image {name!r}, detection {k}")
        gt_rles = _rles(annotations, h, w, lambda k, a: f"{gt_where}: image {name!r}, annotation {a.get('id')}")
        matches = match_by_iou(det_rles, [d.get("score", 1.0) for d in detections], gt_rles, iou_threshold)
        matched = {g: d for d, g, _ in matches}
        false_positives += len(detections) - len(matches)
        for g, ann in enumerate(annotations):
            det = detections[matched[g]] if g in matched else {}
            outcomes.append(ObjectOutcome(
                gt_depth_m=float(ann["depth_m"]), gt_location_3d=ann.get("location_3d"),
                gt_base_3d=ann.get("base_3d"), gt_width_m=ann.get("width_m"), matched=g in matched,
                location_3d=det.get("location_3d"), base_3d=det.get("base_3d"), diameter_m=det.get("diameter_m"),
                depth_source=det.get("depth_source"), stereo_status=det.get("stereo_status", det.get("status")),
                depth_mono_m=det.get("depth_mono_m"), depth_ground_m=det.get("depth_ground_m")))
    return outcomes, false_positives
