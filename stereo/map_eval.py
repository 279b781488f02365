"""The evaluations from files (``stereo eval-disparity``, ``eval-depth``, ``eval-localization``
from Python); the figures themselves are ``evaluate``'s.

``evaluate_disparity_file``: one predicted disparity map against its ground truth (and depth
figures with a calibration). ``evaluate_depth_maps``, over files or folders:

predictions and ground truth are depth in metres, or disparity made depth with a calibration
(``Z = f * B / (d + doffs)``). Folders are paired by file stem; a ground-truth map without a
prediction counts as a map without a predicted pixel (coverage 0) and is named in
``missing_predictions``. Figures per map are ``evaluate.depth_map_metrics``, their means
``evaluate.mean_depth_metrics``. ``evaluate_localization_files``: a results.json against
synthgen --stereo ground truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synthloc.progress import progress

from . import io as stereo_io
from .calib import StereoCalibration
from .plan import PathLike, map_files


@dataclass(frozen=True)
class MapInput:
    """One side of the comparison: its map files, the option (or name) that gave them, whether
    they hold disparity (``option`` ending in ``disparity``), and a PNG scale."""

    files: Sequence[Path]
    option: str
    path: PathLike
    scale: float | None = None

    @property
    def is_disparity(self) -> bool:
        return self.option.endswith("disparity")

    def inputs(self) -> list[tuple[str, Path]]:
        """``(option, file)`` of every map: files no output may overwrite."""
        return [(self.option, path) for path in self.files]


def evaluate_disparity_file(pred: PathLike, gt: PathLike, pred_scale: float | None = None,
                            gt_scale: float | None = None, mask: PathLike | None = None,
                            calib: PathLike | None = None) -> dict:
    """``evaluate.disparity_metrics`` of two map files (PNG with a scale), and with a calibration
    file the depth figures under ``depth``; every input is read before any figure is computed."""
    from .evaluate import depth_metrics, disparity_metrics
    from .rectify import rectification

    predicted = stereo_io.read_disparity(pred, pred_scale, what="--pred")
    truth = stereo_io.read_disparity(gt, gt_scale, what="--gt")
    if predicted.shape != truth.shape:
        raise ValueError(f"--pred {pred} is {predicted.shape[1]}x{predicted.shape[0]} but --gt {gt} is "
                         f"{truth.shape[1]}x{truth.shape[0]}: expected one size")
    where = stereo_io.read_eval_mask(mask, truth.shape) if mask else None
    calibration = None
    if calib:
        calibration = stereo_io.read_calibration(calib).for_image_size((truth.shape[1], truth.shape[0]),
                                                                       what=f"--gt {gt}")
    figures = disparity_metrics(predicted, truth, where)
    if calibration is not None:
        figures["depth"] = depth_metrics(predicted, truth, rectification(calibration).geometry, where)
    return figures


def depth_of(path: Path, side: MapInput, calibration: StereoCalibration | None) -> np.ndarray:
    """A map of ``side`` in metres (disparity turned into depth with the calibration)."""
    values = stereo_io.read_disparity(path, side.scale, what=side.option)
    if not side.is_disparity:
        return values
    from .rectify import rectification

    calib = calibration.for_image_size((values.shape[1], values.shape[0]), what=f"{side.option} {path}")
    return rectification(calib).geometry.depth_from_disparity(values)


def map_pairs(pred: MapInput, gt: MapInput, mask: PathLike | None = None) -> tuple[list[tuple[Path, Path]], list[Path]]:
    """(prediction, ground truth) pairs, and the ground-truth maps without a prediction."""
    if len(pred.files) == 1 and len(gt.files) == 1 and not Path(pred.path).is_dir():
        return [(pred.files[0], gt.files[0])], []
    gt_by_stem, pred_by_stem = by_stem(gt.files, gt.option), by_stem(pred.files, pred.option)
    missing = [p.name for p in pred.files if p.stem not in gt_by_stem]
    if missing:
        raise ValueError(f"{pred.option} {pred.path}: {', '.join(missing[:3])} {'has' if len(missing) == 1 else 'have'}"
                         f" no ground truth of the same name in {gt.option} {gt.path}: expected maps named like "
                         "the ground truth's")
    if mask:
        raise ValueError(f"--mask {mask} applies to one pair of maps, not to folders")
    return [(p, gt_by_stem[p.stem]) for p in pred.files], [g for g in gt.files if g.stem not in pred_by_stem]


def depth_inputs(pred: PathLike | None = None, pred_disparity: PathLike | None = None, gt: PathLike | None = None,
                 gt_disparity: PathLike | None = None, calib: PathLike | None = None, pred_scale: float | None = None,
                 gt_scale: float | None = None, min_depth_m: float = 1e-3, max_depth_m: float = 80.0
                 ) -> tuple[MapInput, MapInput]:
    """The two sides of ``evaluate_depth_maps``: a depth (``pred``, ``gt``) or a disparity map or
    folder for each, checked (disparity needs ``calib``; bounds in order)."""
    _check_bounds(min_depth_m, max_depth_m)
    pred_option, pred_path = ("--pred", pred) if pred else ("--pred-disparity", pred_disparity)
    gt_option, gt_path = ("--gt", gt) if gt else ("--gt-disparity", gt_disparity)
    disparity_inputs = [o for o in (pred_option, gt_option) if o.endswith("disparity")]
    if disparity_inputs and not calib:
        raise ValueError(f"{disparity_inputs[0]} needs --calib (the rig that turns disparity into depth)")
    return (MapInput(map_files(pred_path, pred_option), pred_option, pred_path, pred_scale),
            MapInput(map_files(gt_path, gt_option), gt_option, gt_path, gt_scale))


def _check_bounds(min_depth_m: float, max_depth_m: float) -> None:
    if not 0 <= min_depth_m < max_depth_m:
        raise ValueError(f"--min-depth {min_depth_m} and --max-depth {max_depth_m}: expected 0 <= min < max")


def evaluate_depth_maps(pred: MapInput, gt: MapInput, calibration: StereoCalibration | None = None,
                        mask: PathLike | None = None, min_depth_m: float = 1e-3, max_depth_m: float = 80.0,
                        quiet: bool = True) -> dict:
    """Mean depth figures over the map pairs, with ``per_image`` figures and ``missing_predictions``.

    Raises:
        ValueError: bounds out of order, disparity without a calibration, unpaired or
            differently sized maps (the message names the files).
    """
    from .evaluate import depth_map_metrics, mean_depth_metrics

    _check_bounds(min_depth_m, max_depth_m)
    pairs, unpredicted = map_pairs(pred, gt, mask)
    per_image = {}
    for pred_file, gt_file in progress(pairs, quiet=quiet, desc="eval-depth", unit="map"):
        predicted, truth = depth_of(pred_file, pred, calibration), depth_of(gt_file, gt, calibration)
        if predicted.shape != truth.shape:
            raise ValueError(f"{pred.option} {pred_file} is {predicted.shape[1]}x{predicted.shape[0]} but {gt.option} "
                             f"{gt_file} is {truth.shape[1]}x{truth.shape[0]}: expected one size")
        where = stereo_io.read_eval_mask(mask, truth.shape) if mask else None
        per_image[pred_file.stem] = depth_map_metrics(predicted, truth, where, min_depth_m=min_depth_m,
                                                      max_depth_m=max_depth_m)
    for gt_file in unpredicted:
        truth = depth_of(gt_file, gt, calibration)
        per_image[gt_file.stem] = depth_map_metrics(np.full_like(truth, np.nan), truth, min_depth_m=min_depth_m,
                                                    max_depth_m=max_depth_m)
    return {**mean_depth_metrics(list(per_image.values())), "min_depth_m": min_depth_m,
            "max_depth_m": max_depth_m, "missing_predictions": sorted(g.name for g in unpredicted),
            "per_image": per_image}


def by_stem(files: Sequence[Path], option: str) -> dict[str, Path]:
    """Maps of a folder by file stem; two maps of one stem (``a.pfm`` and ``a.npy``) are refused."""
    found: dict[str, Path] = {}
    for path in files:
        if path.stem in found:
            raise ValueError(f"{option}: {found[path.stem]} and {path} have one name: maps are paired by file stem, "
                             "expected one map per name")
        found[path.stem] = path
    return found


def evaluate_localization_files(results: PathLike, gt: PathLike, iou: float = 0.5) -> dict:
    """``evaluate.localization_metrics`` of a results.json against synthgen --stereo ground truth
    (annotations.json), detections matched to objects at mask IoU ``iou``."""
    from .evaluate import localization_metrics, localization_outcomes

    outcomes, false_positives = localization_outcomes(
        stereo_io.read_results(results), stereo_io.read_localization_gt(gt), iou, where=f"results file {results}",
        gt_where=f"--gt {gt}")
    return localization_metrics(outcomes, false_positives)
