"""Folders of pairs from Python: disparity maps, rectified pairs, depth labels and the ground plane.

Each function is one ``stereo`` command without its argument parsing: it takes the calibration
(``stereo_io.read_calibration``), the config (``config.load_stereo_config``) and the pairs
(``stereo_io.stereo_pairs``), names and checks every output before it writes one (``plan``),
writes atomically into output folders it locks and records (``synthloc.outputs.files_into``,
refused when they hold other files unless ``overwrite``), and returns what it wrote. ``inputs``
are further ``(option, path)`` files a run must never overwrite (the calibration, a config).
For one pair in memory use ``pipeline.process_pair``; for detections ``localizer.Localizer``.
"""

from __future__ import annotations

import glob
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synthloc.config import to_dict
from synthloc.fileio import images_from, write_image_atomic, write_yaml_atomic
from synthloc.outputs import check_unique_names, files_into
from synthloc.progress import progress

from . import io as stereo_io
from .calib import StereoCalibration
from .calibrate import StereoCalibrationResult
from .config import StereoConfig
from .ground import GroundPlane
from .pipeline import PairResult, process_pair
from .plan import PathLike, Pair, check_apart, map_files, named_outputs, output_paths, pair_sizes

Inputs = Sequence[tuple[str, PathLike | None]]
log = logging.getLogger(__name__)


def chessboard_pairs(left: str, right: str) -> list[Pair]:
    """Chessboard pairs from two globs (quoted: ``'chess/left_*.png'``) or folders, paired by name."""
    lefts, rights = _glob_images(left, "--left"), _glob_images(right, "--right")
    if {p.resolve() for p in lefts} & {p.resolve() for p in rights}:
        raise ValueError(f"--left {left!r} and --right {right!r} match the same files: expected the left "
                         "and the right views apart")
    return stereo_io.pair_by_name(lefts, rights, f"--left {left!r}", f"--right {right!r}")


def _glob_images(pattern: str, what: str) -> list[Path]:
    if Path(pattern).is_dir():
        return images_from(pattern, what=what)
    files = sorted(Path(p) for p in glob.glob(pattern) if Path(p).is_file())
    if not files:
        raise FileNotFoundError(f"{what} {pattern!r} matches no file: expected a glob such as 'chess/left_*.png' "
                                "or a folder")
    return files


def calibrate_pairs(pairs: Sequence[Pair], board: tuple[int, int], square_m: float, out: PathLike | None = None,
                    quiet: bool = True, board_name: str | None = None) -> tuple[StereoCalibrationResult, list[str]]:
    """``stereo calibrate``: the rig from chessboard pairs (``board`` inner corners, COLSxROWS, of
    ``square_m`` squares), written to ``out`` (calib.yaml with the RMS error, pairs used, board
    and square) when given; returns the result and the names of the pairs skipped (board not
    found in both views, logged as a warning).

    Raises:
        ValueError: pairs of different sizes, or fewer than 3 usable pairs.
    """
    from .calibrate import board_points, calibrate_stereo, find_corners

    board_name = board_name or f"{board[0]}x{board[1]}"
    size = None
    corners_left, corners_right, unusable = [], [], []
    for left_path, right_path in progress(pairs, quiet=quiet, desc="chessboards"):
        left, right = stereo_io.read_pair(left_path, right_path)
        if size is None:
            size = (left.shape[1], left.shape[0])
        elif (left.shape[1], left.shape[0]) != size:
            raise ValueError(f"{left_path} is {left.shape[1]}x{left.shape[0]} but the first pair is "
                             f"{size[0]}x{size[1]}: expected one image size")
        found_left, found_right = find_corners(left, board), find_corners(right, board)
        if found_left is None or found_right is None:
            missing = [str(p) for p, c in ((left_path, found_left), (right_path, found_right)) if c is None]
            log.warning("chessboard %s not found in %s: pair skipped", board_name, " and ".join(missing))
            unusable.append(left_path.name)
            continue
        corners_left.append(found_left)
        corners_right.append(found_right)
    if len(corners_left) < 3:
        raise ValueError(f"only {len(corners_left)} of {len(pairs)} pairs show the {board_name} chessboard in both "
                         f"views (unusable: {', '.join(unusable[:8])}): expected at least 3, better 10-20")
    result = calibrate_stereo(board_points(board, square_m), corners_left, corners_right, size,
                              source="stereo calibrate" if out is None else str(out))
    if out is not None:
        stereo_io.write_calibration(out, result.calibration, {
            "rms_reprojection_error_px": round(result.rms_px, 4), "pairs_used": result.pairs_used,
            "board": list(board), "square_m": square_m})
    return result, unusable


def disparity_outputs(result: PairResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A pair's disparity (float32, NaN unknown), its colour picture with a legend, and its
    per-pixel confidence (1 where a disparity is known when the matcher gives none)."""
    from .visualize import colorize_disparity

    disparity = result.disparity.disparity_px
    values = result.disparity.confidence
    return (disparity, colorize_disparity(disparity, result.disparity.max_disparity_px),
            np.isfinite(disparity).astype(np.float32) if values is None else values)


def disparity_maps(calibration: StereoCalibration, config: StereoConfig, pairs: Sequence[Pair], out: PathLike,
                   colormap: PathLike | None = None, confidence: PathLike | None = None, folder_mode: bool = False,
                   overwrite: bool = False, quiet: bool = True, inputs: Inputs = ()) -> Path:
    """``stereo disparity``: a PFM disparity map per pair (and colour PNG, confidence PFM).

    ``out``, ``colormap`` and ``confidence`` are files for one pair, folders (``<image stem>``
    per pair) with ``folder_mode``; a folder run also writes the resolved ``config.yaml`` beside
    the maps. Returns the map file, or the maps' folder.
    """
    pairs = list(pairs)
    options = ("--out", "--colormap", "--confidence")
    targets = list(zip(output_paths(out, pairs, folder_mode, ".pfm", "--out"),
                       output_paths(colormap, pairs, folder_mode, ".png", "--colormap"),
                       output_paths(confidence, pairs, folder_mode, ".pfm", "--confidence")))
    lefts = [left for left, _ in pairs]
    named = [entry for k, (option, value) in enumerate(zip(options, (out, colormap, confidence)))
             for entry in named_outputs(option, value, [t[k] for t in targets], lefts)]
    if folder_mode:  # the resolved config goes beside the maps
        named[0] = ("--out", named[0][1], named[0][2] + ["config.yaml"])
    check_apart([(option, p) for paths in targets for option, p in zip(options, paths) if p]
                + ([("--out", targets[0][0].parent / "config.yaml")] if folder_mode else []), pairs, inputs)
    pair_sizes(pairs, calibration, quiet)
    folder = targets[0][0].parent
    with files_into("stereo disparity", named, overwrite):
        for (left_path, right_path), (pfm, color, conf) in progress(list(zip(pairs, targets)), quiet=quiet,
                                                                     desc="disparity", unit="pair"):
            disparity, picture, values = disparity_outputs(
                process_pair(*stereo_io.read_pair(left_path, right_path), calibration, config))
            stereo_io.write_disparity(pfm, disparity)
            if color is not None:
                write_image_atomic(color, picture)
            if conf is not None:
                stereo_io.write_disparity(conf, values)
        if folder_mode:
            write_yaml_atomic(folder / "config.yaml", to_dict(config))
    return folder if folder_mode else targets[0][0]


def rectify_pairs(calibration: StereoCalibration, pairs: Sequence[Pair], out: PathLike, alpha: float = 0.0,
                  overwrite: bool = False, quiet: bool = True, inputs: Inputs = ()) -> Path:
    """``stereo rectify``: ``out/left``, ``out/right`` (lossless PNG whatever the input format:
    re-encoding a JPEG would add a second loss) and the rectified ``out/calib.yaml``."""
    from .rectify import rectification, rectified_calibration, rectify_pair

    pairs, out = list(pairs), Path(out)
    targets = [(out / "left" / f"{left.stem}.png", out / "right" / f"{right.stem}.png") for left, right in pairs]
    written = [(pair[side], target) for pair, both in zip(pairs, targets) for side, target in enumerate(both)]
    check_unique_names([(source, target.relative_to(out).as_posix()) for source, target in written], "--out")
    check_apart([("--out", p) for pair in targets for p in pair] + [("--out", out / "calib.yaml")], pairs, inputs,
                folders=[("--out", out)])
    sizes = pair_sizes(pairs, calibration, quiet)
    for (left_path, _), size in zip(pairs, sizes):
        if size != sizes[0]:
            raise ValueError(f"left image {left_path} is {size[0]}x{size[1]} but {pairs[0][0]} is {sizes[0][0]}x"
                             f"{sizes[0][1]}: expected one image size (one rectified calib.yaml is written)")
    rect = rectification(calibration.for_image_size(sizes[0]), alpha)
    names = [target.relative_to(out).as_posix() for _, target in written] + ["calib.yaml"]
    with files_into("stereo rectify", [("--out", out, names)], overwrite):
        for (left_path, right_path), (left_out, right_out) in progress(list(zip(pairs, targets)), quiet=quiet,
                                                                       desc="rectify", unit="pair"):
            left_r, right_r = rectify_pair(rect, *stereo_io.read_pair(left_path, right_path))
            write_image_atomic(left_out, left_r)
            write_image_atomic(right_out, right_r)
        stereo_io.write_calibration(out / "calib.yaml", rectified_calibration(rect))
    return out


def depth_labels_from_disparity(calibration: StereoCalibration, disparity: PathLike, out: PathLike,
                                max_depth_m: float = 80.0, overwrite: bool = False, quiet: bool = True,
                                inputs: Inputs = ()) -> list[Path]:
    """``stereo depth-labels --disparity``: ground-truth disparity maps (a file or folder) made
    depth maps in metres, ``out/<stem>.pfm``, NaN unknown; returns the maps read."""
    from .depth_labels import depth_from_disparity_labels
    from .rectify import rectification

    out = Path(out)
    maps = map_files(disparity, "--disparity")
    names = [f"{m.stem}.pfm" for m in maps]
    check_unique_names(zip(maps, names), "--out")
    check_apart([("--out", out / n) for n in names], inputs=[*inputs, *(("--disparity", m) for m in maps)],
                folders=[("--out", out)])
    with files_into("stereo depth-labels", [("--out", out, names)], overwrite):
        for path in progress(maps, quiet=quiet, desc="depth labels", unit="map"):
            values = stereo_io.read_disparity(path, what="--disparity")
            calib = calibration.for_image_size((values.shape[1], values.shape[0]), what=f"--disparity {path}")
            stereo_io.write_disparity(out / f"{path.stem}.pfm", depth_from_disparity_labels(
                values, rectification(calib).geometry, max_depth_m))
    return maps


@dataclass(frozen=True)
class PseudoLabelSettings:
    """Which matches become pseudo-labels: confidence at least ``min_confidence`` (0..1), depth
    at most ``max_depth_m``, disparity at least ``min_disparity_px`` (stereo's depth error grows
    as Z^2)."""

    min_confidence: float = 1.0
    max_depth_m: float = 80.0
    min_disparity_px: float = 2.0

    def __post_init__(self):
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError(f"--min-confidence {self.min_confidence}: expected a value in 0..1")
        if not self.max_depth_m > 0:
            raise ValueError(f"--max-depth {self.max_depth_m}: expected a positive depth in metres")
        if not self.min_disparity_px >= 0:
            raise ValueError(f"--min-disparity {self.min_disparity_px}: expected pixels >= 0")


def pseudo_labels(result: PairResult, settings: PseudoLabelSettings) -> np.ndarray:
    """One pair's pseudo-label depth map (metres, NaN unknown) on its rectified left grid."""
    from .depth_labels import pseudo_depth_labels

    geometry = result.rectification.geometry
    max_depth = min(settings.max_depth_m, float(geometry.depth_from_disparity(settings.min_disparity_px)) if
                    settings.min_disparity_px + geometry.doffs_px > 0 else np.inf)
    return pseudo_depth_labels(result.disparity, geometry, settings.min_confidence, max_depth)


def depth_labels_from_pairs(calibration: StereoCalibration, config: StereoConfig, pairs: Sequence[Pair],
                            out: PathLike, settings: PseudoLabelSettings = PseudoLabelSettings(),
                            overwrite: bool = False, quiet: bool = True, inputs: Inputs = ()) -> list[float]:
    """``stereo depth-labels --left/--right``: ``out/<stem>.pfm`` per pair, and ``out/images/`` with
    the rectified left views (the labels' grid) when the pairs are not rectified; returns each
    map's labelled share of pixels."""
    pairs, out = list(pairs), Path(out)
    lefts = [left for left, _ in pairs]
    check_unique_names([(left, f"{left.stem}.pfm") for left in lefts], "--out")
    check_apart([("--out", out / f"{left.stem}.pfm") for left in lefts]
                + [("--out", out / "images" / f"{left.stem}.png") for left in lefts], pairs, inputs,
                folders=[("--out", out)])
    pair_sizes(pairs, calibration, quiet)
    names = [f"{left.stem}.pfm" for left in lefts] + ([f"images/{left.stem}.png" for left in lefts]
                                                      if not calibration.rectified else [])
    coverage = []
    with files_into("stereo depth-labels", [("--out", out, names)], overwrite):
        for left_path, right_path in progress(pairs, quiet=quiet, desc="depth labels", unit="pair"):
            result = process_pair(*stereo_io.read_pair(left_path, right_path), calibration, config)
            depth = pseudo_labels(result, settings)
            stereo_io.write_disparity(out / f"{left_path.stem}.pfm", depth)
            if not result.rectification.identity:
                write_image_atomic(out / "images" / f"{left_path.stem}.png", result.left)
            coverage.append(float(np.mean(np.isfinite(depth))))
    return coverage


def fit_ground(calibration: StereoCalibration, config: StereoConfig, pairs: Sequence[Pair],
               out: PathLike | None = None, quiet: bool = True, where: str = "") -> GroundPlane:
    """``stereo ground``: one ground plane fitted to the pairs' lower halves (``config.ground``),
    in the raw left camera frame, written to ``out`` (ground.yaml, ``GroundPlane.to_dict()``)
    when given.

    Raises:
        ValueError: no level plane found (``where`` names the pairs in the message).
    """
    from .ground import fit_ground_plane, ground_candidates

    pairs = list(pairs)
    pair_sizes(pairs, calibration, quiet)
    fit = config.ground
    points, rotation = [], None
    for left_path, right_path in progress(pairs, quiet=quiet, desc="ground", unit="pair"):
        result = process_pair(*stereo_io.read_pair(left_path, right_path), calibration, config)
        rect = result.rectification
        rotation = rect.R1
        points.append(ground_candidates(result.disparity.measured_px, rect.geometry, fit, result.disparity.confidence,
                                        config.localize.min_confidence))
    plane = fit_ground_plane(np.concatenate(points), fit)
    if plane is None:
        raise ValueError(f"no level ground plane found in the lower half of {len(pairs)} pair"
                         f"{'s' if len(pairs) != 1 else ''}{where}: expected pairs that show flat "
                         f"ground in front of the camera (within {fit.max_tilt_deg:g} degrees of level)")
    raw = plane.rotated(np.asarray(rotation).T)  # rectified -> raw left camera frame
    if out is not None:
        write_yaml_atomic(out, raw.to_dict())
    return raw
