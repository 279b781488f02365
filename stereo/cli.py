"""``stereo`` command line: thin argparse layer over the stereo modules.

Commands (SPEC): calibrate, rectify, disparity, localize, eval-disparity, eval-localization; and
ground (fit the ground plane), depth-labels (depth maps to train a depth head on), eval-depth
(depth-map figures).
Nothing here imports torch or ``detect``: ``--checkpoint`` is the one path that may, lazily,
inside ``_checkpoint_source``.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import logging
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from synthloc import cli
from synthloc.config import add_set_option, to_dict
from synthloc.detections import Detections
from synthloc.fileio import (check_outputs_apart, images_from, write_image_atomic, write_json_atomic,
                             write_yaml_atomic)
from synthloc.outputs import check_unique_names, files_into

from . import io as stereo_io

log = logging.getLogger(__name__)

EXAMPLES = {
    "calibrate": "stereo calibrate --left 'chess/left_*.png' --right 'chess/right_*.png' --board 9x6 "
                 "--square 0.025 --out calib.yaml",
    "rectify": "stereo rectify --calib calib.yaml --left raw/left --right raw/right --out rectified",
    "disparity": "stereo disparity --calib calib.yaml --left left.png --right right.png --out disp.pfm "
                 "--preset accurate --min-depth 1.5 --colormap disp.png",
    "localize": "stereo localize --calib calib.yaml --left data/test/images --right data/test/right "
                "--checkpoint runs/trunks/best.pt --out results.json --overlay overlays/ --ply clouds/",
    "depth-labels": "stereo depth-labels --calib rig/calib.yaml --left rig/left --right rig/right --out rig/depth",
    "ground": "stereo ground --calib calib.yaml --left rig/left --right rig/right --out ground.yaml",
    "eval-disparity": "stereo eval-disparity --pred disp.pfm --gt teddy/groundtruth.png --gt-scale 4 "
                      "--mask teddy/nonocc.png --json figures.json",
    "eval-depth": "stereo eval-depth --pred depth_maps/ --gt-disparity data/test/disparity --calib "
                  "data/test/calib.yaml --max-depth 20 --json depth.json",
    "eval-localization": "stereo eval-localization --results results.json --gt data/test/annotations.json "
                         "--json localization.json",
}


def build_parser() -> argparse.ArgumentParser:
    parser = cli.new_parser(
        "stereo",
        "Calibrated stereo: rectification, SGBM disparity and a robust 3D position per detection.",
        epilog="example:\n  " + EXAMPLES["localize"])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = cli.add_command(sub, "calibrate", "calibrate a stereo rig from chessboard image pairs", EXAMPLES["calibrate"])
    p.add_argument("--left", required=True, help="glob (quote it) or folder of left chessboard images")
    p.add_argument("--right", required=True, help="glob or folder of right images (paired by name like --left)")
    p.add_argument("--board", required=True, help="inner corners per row and column, COLSxROWS, e.g. 9x6")
    p.add_argument("--square", required=True, type=float, help="side of one chessboard square in metres")
    p.add_argument("--out", required=True, help="calib.yaml to write")

    p = cli.add_command(sub, "rectify", "rectify pairs (writes left/, right/ as lossless PNG and a rectified "
                        "calib.yaml)", EXAMPLES["rectify"])
    _pair_options(p)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--alpha", type=float, help="stereoRectify free scaling 0 (crop, default) .. 1 (keep all)")
    _overwrite_option(p, "--out")

    p = cli.add_command(sub, "disparity", "compute disparity maps (PFM), optionally colour-mapped",
                        EXAMPLES["disparity"])
    _pair_options(p)
    p.add_argument("--out", required=True, help="disp.pfm; a folder (one <image>.pfm per pair) when --left is a "
                   "folder")
    _matching_options(p)
    p.add_argument("--colormap", help="colour PNG with a legend; a folder when --left is a folder")
    p.add_argument("--confidence", help="per-pixel confidence 0..1 (PFM: 1 a match its surface confirms, 0.75 another "
                   "match, 0.5 filled from its own surface, 0.25 from a neighbouring one); a folder when --left is a "
                   "folder")
    _overwrite_option(p, "--out, --colormap and --confidence folders")

    p = cli.add_command(sub, "localize", "attach a 3D position and diameter to every detection", EXAMPLES["localize"])
    _pair_options(p)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--detections", help="detect predict results list (COCO results JSON)")
    source.add_argument("--checkpoint", help="detect train checkpoint (best.pt) to run on the raw left images; "
                        "imports torch")
    p.add_argument("--categories", help="COCO file whose categories name the category ids (e.g. the training set); "
                   "without it a detection's own 'category', else its id as text (with --detections)")
    p.add_argument("--score-threshold", type=float, default=0.5,
                   help="with --checkpoint: keep detections scoring at least this (default 0.5)")
    p.add_argument("--device", default="auto", help="with --checkpoint: auto, cpu or cuda (default auto)")
    p.add_argument("--out", required=True, help="results.json to write")
    p.add_argument("--depth", choices=["stereo", "mono", "ground", "auto"],
                   help="which depth places a detection: stereo (default), mono (the detections' depth_mono_m, "
                   "from a depth-head model), ground (where the base meets the ground plane) or auto (stereo, and "
                   "per detection where stereo finds no depth, the ground plane, else mono)")
    p.add_argument("--ground", help="the ground plane (ground.yaml from stereo ground, {height_m, pitch_deg}, or "
                   "synthgen's OUT/config.yaml); without it --depth ground/auto fit one to each pair")
    _matching_options(p)
    p.add_argument("--overlay", help="overlay PNG; a folder (one <image>.png per pair) when --left is a folder")
    p.add_argument("--ply", help="coloured point cloud of the scene (PLY); a folder when --left is a folder")
    p.add_argument("--ply-objects", action="store_true",
                   help="with --ply: also one cloud per detection, <cloud>_objects/object<k>.ply (a folder per image, "
                        "so that no image's name can collide with another's objects)")
    _overwrite_option(p, "--overlay and --ply folders")

    p = cli.add_command(sub, "depth-labels", "depth maps (metres, PFM) to train a depth head on (detect train "
                        "--depth-labels): from synthgen --stereo disparity, or from your own stereo pairs' confident "
                        "matches", EXAMPLES["depth-labels"] + "\n  stereo depth-labels --calib data/calib.yaml "
                        "--disparity data/disparity --out data/depth")
    p.add_argument("--calib", required=True, help="calibration of the pairs (synthgen: OUT/calib.yaml)")
    labels = p.add_mutually_exclusive_group(required=True)
    labels.add_argument("--disparity", help="ground-truth disparity maps (synthgen OUT/disparity, a folder or a file)")
    labels.add_argument("--left", help="left image or folder of your own stereo pairs (pseudo-labels)")
    p.add_argument("--right", help="with --left: right image or folder (pairs matched by name)")
    p.add_argument("--out", required=True, help="folder: <image stem>.pfm per image, NaN = unknown (and images/ with "
                   "the rectified left views, the labels' grid, when the pairs are not rectified)")
    _overwrite_option(p, "--out folder")
    p.add_argument("--min-confidence", type=float, default=1.0,
                   help="pseudo-labels: smallest disparity confidence of a kept pixel, 0..1 (default 1: matches "
                   "their surface's plane confirms; 0.75: every match the left-right check kept)")
    p.add_argument("--max-depth", type=float, default=80.0, help="farther pixels are left unknown (default 80 m)")
    p.add_argument("--min-disparity", type=float, default=2.0,
                   help="pseudo-labels: matches of a smaller disparity are left unknown: stereo's depth error grows "
                   "as Z^2, and at 2 px a 0.1 px error is 5 %% of the depth (default 2)")
    _matching_options(p)

    p = cli.add_command(sub, "ground", "fit the ground plane (camera height, pitch, roll) to stereo pairs",
                        EXAMPLES["ground"])
    _pair_options(p)
    p.add_argument("--out", required=True, help="ground.yaml to write (for stereo localize --ground)")
    _matching_options(p)

    p = cli.add_command(sub, "eval-disparity", "score a disparity map against ground truth", EXAMPLES["eval-disparity"])
    p.add_argument("--pred", required=True, help="predicted disparity (PFM, NPY/NPZ, or PNG with --pred-scale)")
    p.add_argument("--gt", required=True, help="ground truth (PFM, PNG with --gt-scale, NPY/NPZ)")
    p.add_argument("--gt-scale", type=float, help="PNG ground truth: value / scale = pixels (Middlebury 4/8/16, KITTI 256)")
    p.add_argument("--pred-scale", type=float, help="PNG prediction: value / scale = pixels")
    p.add_argument("--mask", help="evaluate only where this mask is 255 (e.g. Middlebury nonocc.png)")
    p.add_argument("--calib", help="calibration: adds depth figures (RMSE, MAE, iRMSE, iMAE, AbsRel, delta)")
    p.add_argument("--json", help="also write the figures as JSON")

    p = cli.add_command(sub, "eval-depth", "score depth maps (a depth head's or stereo's) against ground truth: "
                        "AbsRel, SqRel, RMSE, RMSE log, log10, delta1-3", EXAMPLES["eval-depth"])
    pred = p.add_mutually_exclusive_group(required=True)
    pred.add_argument("--pred", help="predicted depth in metres (PFM, NPY/NPZ, PNG with --pred-scale), or a folder "
                      "of them paired with the ground truth by file stem (e.g. detect predict --depth-maps); a "
                      "ground-truth map without a prediction counts as one without a predicted pixel (coverage 0) "
                      "and is named")
    pred.add_argument("--pred-disparity", help="predicted disparity (stereo disparity's PFM, or a folder), made "
                      "depth with --calib")
    truth = p.add_mutually_exclusive_group(required=True)
    truth.add_argument("--gt", help="ground-truth depth in metres (PFM, NPY/NPZ, PNG with --gt-scale, e.g. KITTI "
                       "256), or a folder")
    truth.add_argument("--gt-disparity", help="ground-truth disparity (synthgen --stereo OUT/disparity, a file or "
                       "the folder), made depth with --calib")
    p.add_argument("--calib", help="calibration of the disparity inputs (Z = f * B / (d + doffs))")
    p.add_argument("--pred-scale", type=float, help="PNG prediction: value / scale = metres (or pixels)")
    p.add_argument("--gt-scale", type=float, help="PNG ground truth: value / scale = metres (or pixels)")
    p.add_argument("--mask", help="evaluate only where this mask is 255 (a single pair of maps)")
    p.add_argument("--min-depth", type=float, default=1e-3, help="smallest true depth evaluated, metres "
                   "(default 0.001)")
    p.add_argument("--max-depth", type=float, default=80.0, help="largest true depth evaluated, metres (default 80, "
                   "as on KITTI)")
    p.add_argument("--json", help="also write the figures as JSON")

    p = cli.add_command(sub, "eval-localization", "score results.json against synthgen --stereo ground truth",
                        EXAMPLES["eval-localization"])
    p.add_argument("--results", required=True, help="results.json of stereo localize")
    p.add_argument("--gt", required=True, help="synthgen --stereo annotations.json (distance bins: |location_3d| "
                   "of the ground truth, metres from the left camera)")
    p.add_argument("--iou", type=float, default=0.5, help="mask IoU of a match (default 0.5)")
    p.add_argument("--json", help="also write the figures as JSON")
    return parser


def _pair_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--calib", required=True, help="calibration (calib.yaml, OpenCV, MATLAB, KITTI, Middlebury)")
    p.add_argument("--left", required=True, help="left image or folder")
    p.add_argument("--right", required=True, help="right image or folder (pairs matched by name: equal names, or "
                   "names that differ in one same part such as left_001/right_001)")


def _matching_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", choices=["fast", "accurate"], help="disparity preset (default accurate)")
    search = p.add_mutually_exclusive_group()
    search.add_argument("--max-disparity", type=float, help="largest disparity searched, pixels")
    search.add_argument("--min-depth", type=float, help="nearest depth to resolve, metres (default 1)")
    p.add_argument("--config", help="YAML config (see configs/stereo/default.yaml); flags override it")
    add_set_option(p, "disparity.completion.segment_px=16")


# ------------------------------------------------------------------------------------ helpers
def _overwrite_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--overwrite", action="store_true",
                   help=f"replace what an earlier run of this command wrote in the {what} (a folder that holds files "
                        "is refused without it; files this command did not write are refused, never removed)")


def _folder_of(path: str | Path | None) -> Path | None:
    """The folder a per-pair option writes into (``_output_path``'s rule), or None for a file name."""
    if path is None:
        return None
    path = Path(path)
    return path if path.is_dir() or not path.suffix else None


def _named_outputs(option: str, value, targets: Sequence[Path | None], sources: Sequence[Path]):
    """``(option, folder, names)`` for ``outputs.files_into`` (nothing for a file name), after
    refusing two inputs that would give one output name."""
    folder = _folder_of(value)
    if folder is None:
        return []
    named = [(source, target.relative_to(folder).as_posix()) for source, target in zip(sources, targets)
             if target is not None]
    check_unique_names(named, option)
    return [(option, folder, [name for _, name in named])]


def _output_path(path: str | Path, stem: str, folder_mode: bool, suffix: str, option: str) -> Path:
    """Where a per-pair output goes; one rule for ``--out`` (disparity), ``--colormap``,
    ``--overlay`` and ``--ply``: an existing folder or a path without a suffix is a folder and
    gets ``<stem><suffix>`` per pair; a file name is only for a single pair.

    Raises:
        ValueError: a file name with folders of pairs (it would become a folder of that name).
        NotADirectoryError: a path without a suffix that is an existing file.
    """
    path = Path(path)
    if not path.suffix and path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{option} {path} is a file: expected a folder (one <image>{suffix} per pair) or "
                                 f"a file name ending in {suffix}")
    if path.is_dir() or not path.suffix:
        return path / f"{stem}{suffix}"
    if folder_mode:
        raise ValueError(f"{option} {path}: with folders of pairs {option} is a folder (one <image>{suffix} per "
                         f"pair), not a file name: give a folder such as {path.with_suffix('')}")
    return path


def _check_apart(args: argparse.Namespace, outputs: Sequence[tuple[str, Path | None]],
                 pairs: Sequence[tuple[Path, Path]] = (), inputs: Sequence[tuple[str, str | None]] = (),
                 folders: Sequence[tuple[str, Path | None]] = ()) -> None:
    """Refuse outputs that would overwrite one of the command's inputs or each other (``fileio``'s
    one guard): the pairs' images and every file option it reads; ``folders`` are output folders."""
    read = [(option, getattr(args, name, None)) for option, name in (
        ("--calib", "calib"), ("--config", "config"), ("--detections", "detections"),
        ("--checkpoint", "checkpoint"), ("--categories", "categories"), ("--ground", "ground"))]
    images = [(option, path) for pair in pairs for option, path in zip(("--left", "--right"), pair)]
    check_outputs_apart(read + images + list(inputs), outputs=outputs, folders=folders)


def _pair_sizes(pairs: Sequence[tuple[Path, Path]], calibration, quiet: bool) -> list[tuple[int, int]]:
    """(width, height) of every pair, both views decoded, of one size and of the calibration's size
    (or a uniform resize of it): all checked before anything is written."""
    sizes = []
    for left_path, right_path in cli.progress(pairs, quiet=quiet, desc="checking", unit="pair"):
        size = stereo_io.pair_size(left_path, right_path)
        calibration.for_image_size(size, what=f"left image {left_path}")
        sizes.append(size)
    return sizes


def _config(args: argparse.Namespace):
    from .config import load_stereo_config

    return load_stereo_config(getattr(args, "config", None), preset_name=getattr(args, "preset", None),
                              max_disparity_px=getattr(args, "max_disparity", None),
                              min_depth_m=getattr(args, "min_depth", None), depth=getattr(args, "depth", None),
                              sets=getattr(args, "set", ()))


def _glob_images(pattern: str, what: str) -> list[Path]:
    if Path(pattern).is_dir():
        return images_from(pattern, what=what)
    files = sorted(Path(p) for p in glob.glob(pattern) if Path(p).is_file())
    if not files:
        raise FileNotFoundError(f"{what} {pattern!r} matches no file: expected a glob such as 'chess/left_*.png' "
                                "or a folder")
    return files


# ----------------------------------------------------------------------------------- commands
def cmd_calibrate(args: argparse.Namespace) -> int:
    from .calibrate import board_points, calibrate_stereo, find_corners

    board = cli.parse_size(args.board, what="--board")
    if not (args.square > 0):
        raise ValueError(f"--square {args.square}: expected the square size in metres (> 0), e.g. 0.025")
    if min(board) < 2:
        raise ValueError(f"--board {args.board}: expected at least 2x2 inner corners, e.g. 9x6")
    lefts, rights = _glob_images(args.left, "--left"), _glob_images(args.right, "--right")
    if {p.resolve() for p in lefts} & {p.resolve() for p in rights}:
        raise ValueError(f"--left {args.left!r} and --right {args.right!r} match the same files: expected the left "
                         "and the right views apart")
    pairs = stereo_io.pair_by_name(lefts, rights, f"--left {args.left!r}", f"--right {args.right!r}")
    _check_apart(args, [("--out", Path(args.out))], pairs)
    size = None
    corners_left, corners_right, unusable = [], [], []
    for left_path, right_path in cli.progress(pairs, quiet=args.quiet, desc="chessboards"):
        left, right = stereo_io.read_pair(left_path, right_path)
        if size is None:
            size = (left.shape[1], left.shape[0])
        elif (left.shape[1], left.shape[0]) != size:
            raise ValueError(f"{left_path} is {left.shape[1]}x{left.shape[0]} but the first pair is "
                             f"{size[0]}x{size[1]}: expected one image size")
        found_left, found_right = find_corners(left, board), find_corners(right, board)
        if found_left is None or found_right is None:
            missing = [str(p) for p, c in ((left_path, found_left), (right_path, found_right)) if c is None]
            log.warning("chessboard %s not found in %s: pair skipped", args.board, " and ".join(missing))
            unusable.append(left_path.name)
            continue
        corners_left.append(found_left)
        corners_right.append(found_right)
    if len(corners_left) < 3:
        raise ValueError(f"only {len(corners_left)} of {len(pairs)} pairs show the {args.board} chessboard in both "
                         f"views (unusable: {', '.join(unusable[:8])}): expected at least 3, better 10-20")
    result = calibrate_stereo(board_points(board, args.square), corners_left, corners_right, size, source=args.out)
    extra = {"rms_reprojection_error_px": round(result.rms_px, 4), "pairs_used": result.pairs_used,
             "board": list(board), "square_m": args.square}
    stereo_io.write_calibration(args.out, result.calibration, extra)
    print(f"RMS reprojection error {result.rms_px:.3f} px (left {result.rms_left_px:.3f}, right "
          f"{result.rms_right_px:.3f}) over {result.pairs_used} pairs; baseline "
          f"{result.calibration.baseline_m:.4f} m; {len(unusable)} pairs unusable")
    print(f"wrote {args.out}")
    return 0


def cmd_rectify(args: argparse.Namespace) -> int:
    from .config import RectifyConfig
    from .rectify import rectification, rectified_calibration, rectify_pair

    alpha = RectifyConfig(**({} if args.alpha is None else {"alpha": args.alpha})).alpha
    calibration = stereo_io.read_calibration(args.calib)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    out = Path(args.out)
    # Lossless PNG whatever the input format: re-encoding a JPEG would add a second loss.
    targets = [(out / "left" / f"{left.stem}.png", out / "right" / f"{right.stem}.png") for left, right in pairs]
    written = [(pair[side], target) for pair, both in zip(pairs, targets) for side, target in enumerate(both)]
    check_unique_names([(source, target.relative_to(out).as_posix()) for source, target in written], "--out")
    _check_apart(args, [("--out", p) for pair in targets for p in pair] + [("--out", out / "calib.yaml")], pairs,
                 folders=[("--out", out)])
    sizes = _pair_sizes(pairs, calibration, args.quiet)
    for (left_path, _), size in zip(pairs, sizes):
        if size != sizes[0]:
            raise ValueError(f"left image {left_path} is {size[0]}x{size[1]} but {pairs[0][0]} is {sizes[0][0]}x"
                             f"{sizes[0][1]}: expected one image size (one rectified calib.yaml is written)")
    rect = rectification(calibration.for_image_size(sizes[0]), alpha)
    names = [target.relative_to(out).as_posix() for _, target in written] + ["calib.yaml"]
    with files_into("stereo rectify", [("--out", out, names)], args.overwrite):
        for (left_path, right_path), (left_out, right_out) in cli.progress(
                list(zip(pairs, targets)), quiet=args.quiet, desc="rectify", unit="pair"):
            left_r, right_r = rectify_pair(rect, *stereo_io.read_pair(left_path, right_path))
            write_image_atomic(left_out, left_r)
            write_image_atomic(right_out, right_r)
        stereo_io.write_calibration(out / "calib.yaml", rectified_calibration(rect))
    print(f"wrote {len(pairs)} rectified pair{'s' if len(pairs) != 1 else ''} (PNG) to {out}/left and {out}/right, "
          f"and {out}/calib.yaml (rectified: true)")
    return 0


def cmd_disparity(args: argparse.Namespace) -> int:
    from .pipeline import process_pair
    from .visualize import colorize_disparity

    config = _config(args)
    calibration = stereo_io.read_calibration(args.calib)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    folder = Path(args.left).is_dir()
    targets = [(_output_path(args.out, left.stem, folder, ".pfm", "--out"),
                _output_path(args.colormap, left.stem, folder, ".png", "--colormap") if args.colormap else None,
                _output_path(args.confidence, left.stem, folder, ".pfm", "--confidence") if args.confidence else None)
               for left, _ in pairs]
    lefts = [left for left, _ in pairs]
    named = [entry for k, option in enumerate(("--out", "--colormap", "--confidence"))
             for entry in _named_outputs(option, getattr(args, option[2:]), [t[k] for t in targets], lefts)]
    if folder:  # the resolved config goes beside the maps
        named[0] = ("--out", named[0][1], named[0][2] + ["config.yaml"])
    _check_apart(args, [(option, p) for pair in targets
                        for option, p in zip(("--out", "--colormap", "--confidence"), pair) if p]
                 + ([("--out", targets[0][0].parent / "config.yaml")] if folder else []), pairs)
    _pair_sizes(pairs, calibration, args.quiet)
    out = targets[0][0].parent
    with files_into("stereo disparity", named, args.overwrite):
        for (left_path, right_path), (pfm, colormap, confidence) in cli.progress(
                list(zip(pairs, targets)), quiet=args.quiet, desc="disparity", unit="pair"):
            result = process_pair(*stereo_io.read_pair(left_path, right_path), calibration, config)
            disparity = result.disparity.disparity_px
            stereo_io.write_disparity(pfm, disparity)
            if colormap is not None:
                write_image_atomic(colormap, colorize_disparity(disparity, result.disparity.max_disparity_px))
            if confidence is not None:
                values = result.disparity.confidence
                stereo_io.write_disparity(confidence,
                                          np.isfinite(disparity).astype(np.float32) if values is None else values)
        if folder:
            write_yaml_atomic(out / "config.yaml", to_dict(config))
    print(f"wrote {len(pairs)} disparity map{'s' if len(pairs) != 1 else ''} to {out if folder else targets[0][0]}")
    return 0


def cmd_depth_labels(args: argparse.Namespace) -> int:
    from .depth_labels import depth_from_disparity_labels
    from .rectify import rectification

    if not 0.0 <= args.min_confidence <= 1.0:
        raise ValueError(f"--min-confidence {args.min_confidence}: expected a value in 0..1")
    if not args.max_depth > 0:
        raise ValueError(f"--max-depth {args.max_depth}: expected a positive depth in metres")
    if not args.min_disparity >= 0:
        raise ValueError(f"--min-disparity {args.min_disparity}: expected pixels >= 0")
    if (args.left is None) != (args.right is None):
        raise ValueError("--left and --right go together (pseudo-labels from stereo pairs); ground-truth labels "
                         "come from --disparity alone")
    calibration = stereo_io.read_calibration(args.calib)
    out = Path(args.out)
    if args.disparity:
        maps = _map_files(args.disparity, "--disparity")
        names = [f"{m.stem}.pfm" for m in maps]
        check_unique_names(zip(maps, names), "--out")
        _check_apart(args, [("--out", out / n) for n in names], inputs=[("--disparity", m) for m in maps],
                     folders=[("--out", out)])
        with files_into("stereo depth-labels", [("--out", out, names)], args.overwrite):
            for path in cli.progress(maps, quiet=args.quiet, desc="depth labels", unit="map"):
                disparity = stereo_io.read_disparity(path, what="--disparity")
                calib = calibration.for_image_size((disparity.shape[1], disparity.shape[0]), what=f"--disparity {path}")
                stereo_io.write_disparity(out / f"{path.stem}.pfm", depth_from_disparity_labels(
                    disparity, rectification(calib).geometry, args.max_depth))
        print(f"wrote {len(maps)} depth map{'s' if len(maps) != 1 else ''} (metres) to {out}")
        return 0
    config = _config(args)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    lefts = [left for left, _ in pairs]
    check_unique_names([(left, f"{left.stem}.pfm") for left in lefts], "--out")
    _check_apart(args, [("--out", out / f"{left.stem}.pfm") for left in lefts]
                 + [("--out", out / "images" / f"{left.stem}.png") for left in lefts], pairs,
                 folders=[("--out", out)])
    _pair_sizes(pairs, calibration, args.quiet)
    names = [f"{left.stem}.pfm" for left in lefts] + ([f"images/{left.stem}.png" for left in lefts]
                                                      if not calibration.rectified else [])
    with files_into("stereo depth-labels", [("--out", out, names)], args.overwrite):
        coverage = _pseudo_labels(args, pairs, calibration, config, out)
    where = "" if calibration.rectified else f" (on the rectified grid: the left views are in {out / 'images'})"
    print(f"wrote {len(pairs)} pseudo-label map{'s' if len(pairs) != 1 else ''} (metres) to {out}{where}; "
          f"{100 * float(np.mean(coverage)):.1f} % of the pixels labelled on average")
    return 0


def _pseudo_labels(args: argparse.Namespace, pairs, calibration, config, out: Path) -> list[float]:
    """Write each pair's pseudo-label map (and rectified left view); returns their labelled shares."""
    from .depth_labels import pseudo_depth_labels
    from .pipeline import process_pair

    coverage = []
    for left_path, right_path in cli.progress(pairs, quiet=args.quiet, desc="depth labels", unit="pair"):
        result = process_pair(*stereo_io.read_pair(left_path, right_path), calibration, config)
        geometry = result.rectification.geometry
        max_depth = min(args.max_depth, float(geometry.depth_from_disparity(args.min_disparity)) if
                        args.min_disparity + geometry.doffs_px > 0 else np.inf)
        depth = pseudo_depth_labels(result.disparity, geometry, args.min_confidence, max_depth)
        stereo_io.write_disparity(out / f"{left_path.stem}.pfm", depth)
        if not result.rectification.identity:
            write_image_atomic(out / "images" / f"{left_path.stem}.png", result.left)
        coverage.append(float(np.mean(np.isfinite(depth))))
    return coverage


def cmd_ground(args: argparse.Namespace) -> int:
    from .ground import fit_ground_plane, ground_candidates
    from .pipeline import process_pair

    config = _config(args)
    calibration = stereo_io.read_calibration(args.calib)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    _check_apart(args, [("--out", Path(args.out))], pairs)
    _pair_sizes(pairs, calibration, args.quiet)
    fit = config.ground
    points, rotation = [], None
    for left_path, right_path in cli.progress(pairs, quiet=args.quiet, desc="ground", unit="pair"):
        result = process_pair(*stereo_io.read_pair(left_path, right_path), calibration, config)
        rect = result.rectification
        rotation = rect.R1
        points.append(ground_candidates(result.disparity.measured_px, rect.geometry, fit, result.disparity.confidence,
                                        config.localize.min_confidence))
    plane = fit_ground_plane(np.concatenate(points), fit)
    if plane is None:
        raise ValueError(f"no level ground plane found in the lower half of {len(pairs)} pair"
                         f"{'s' if len(pairs) != 1 else ''} of --left {args.left}: expected pairs that show flat "
                         f"ground in front of the camera (within {fit.max_tilt_deg:g} degrees of level)")
    raw = plane.rotated(np.asarray(rotation).T)  # rectified -> raw left camera frame
    write_yaml_atomic(args.out, raw.to_dict())
    print(f"ground plane: camera {raw.height_m:.3f} m above it, pitch {raw.pitch_deg:.2f} deg down, roll "
          f"{raw.roll_deg:.2f} deg (from {len(pairs)} pair{'s' if len(pairs) != 1 else ''})")
    print(f"wrote {args.out}")
    return 0


def detection_source(args: argparse.Namespace, left_paths: Sequence[Path],
                     sizes: Sequence[tuple[int, int]] | None = None,
                     mono_depth: bool = False) -> Callable[[Path, np.ndarray], Detections]:
    """The one place detections come from: a ``--detections`` file or a ``--checkpoint``.

    Args:
        args: the localize arguments.
        left_paths: the left images.
        sizes: their (width, height); given, every image's detections are checked against its
            image before any work (a detections file that does not fit fails up front).
        mono_depth: ``--depth mono``: the detections must carry a depth head's ``depth_mono_m``
            (checked up front: a model without a depth head, or a file whose entries lack it).

    Returns:
        ``source(left_path, left_image) -> Detections`` on the raw left image.
    """
    if args.checkpoint:
        if args.categories:
            raise ValueError(f"--categories {args.categories}: a checkpoint carries its own category names; "
                             "use --categories only with --detections")
        return _checkpoint_source(args.checkpoint, args.device, args.score_threshold, mono_depth)
    entries = stereo_io.read_detections(args.detections)
    names = stereo_io.read_category_names(args.categories) if args.categories else None
    entries = stereo_io.name_categories(entries, names, f"detections file {args.detections}",
                                        f"--categories {args.categories}")
    grouped = stereo_io.detections_by_image(entries, left_paths, args.detections)
    for name, numbers in grouped.items() if mono_depth else ():
        if numbers and all(entries[k].get("depth_mono_m") is None for k in numbers):
            raise ValueError(f"--depth mono: the detections of {name} in {args.detections} have no depth_mono_m: "
                             "expected the detect predict results of a model trained with --depth-head, or "
                             "--depth stereo/auto")

    def on_image(left_path: Path, width: int, height: int) -> Detections:
        numbers = grouped[left_path.name]
        return stereo_io.detections_from_entries([entries[k] for k in numbers], width, height,
                                                 f"detections file {args.detections}", numbers)

    for left_path, (width, height) in zip(left_paths, sizes or ()):
        on_image(left_path, width, height)  # decoded once to check, dropped: masks of every image won't fit
    return lambda left_path, left: on_image(left_path, left.shape[1], left.shape[0])


def _checkpoint_source(checkpoint: str, device: str, score_threshold: float, mono_depth: bool = False
                       ) -> Callable[[Path, np.ndarray], Detections]:
    """Detections from a ``detect train`` checkpoint, run on each raw left image.

    This is the one place where stereo meets the detector, so ``detect`` (and torch) are
    imported here only. The model is loaded once and used for every pair; it sees the raw left
    image, exactly as ``detect predict`` would, so results are the same as going through a
    predictions file.
    """
    from detect.predict import Predictor  # lazy: torch is imported on this path only

    if not 0.0 <= score_threshold <= 1.0:
        raise ValueError(f"--score-threshold {score_threshold}: expected a value in 0..1")
    predictor = Predictor.from_checkpoint(checkpoint, device=device, score_threshold=score_threshold)
    if mono_depth and predictor.spec.depth_head == "none":
        raise ValueError(f"--depth mono: checkpoint {checkpoint} has no depth head: expected a model trained with "
                         "--depth-head (and --depth-labels), or --depth stereo/auto")

    def on_image(left_path: Path, left: np.ndarray) -> Detections:
        found = predictor(left)
        n = len(found)
        masks = found.masks if n else None  # no detection, no mask array
        # The predictor's own Detections; stereo computes in float64, as from a results file.
        return dataclasses.replace(
            found, boxes_xyxy=found.boxes_xyxy.astype(np.float64), masks=masks, has_mask=np.full(n, masks is not None),
            scores=found.scores.astype(np.float64), depth_map_m=None,
            depth_mono_m=None if found.depth_mono_m is None else found.depth_mono_m.astype(np.float64))

    return on_image


def cmd_localize(args: argparse.Namespace) -> int:
    from .pipeline import process_pair
    from .visualize import draw_localization

    config = _config(args)
    calibration = stereo_io.read_calibration(args.calib)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    folder = Path(args.left).is_dir()
    overlays = [_output_path(args.overlay, left.stem, folder, ".png", "--overlay") if args.overlay else None
                for left, _ in pairs]
    clouds = [_output_path(args.ply, left.stem, folder, ".ply", "--ply") if args.ply else None for left, _ in pairs]
    lefts = [left for left, _ in pairs]
    named = _named_outputs("--overlay", args.overlay, overlays, lefts) + _named_outputs("--ply", args.ply, clouds, lefts)
    single_objects = None  # a single --ply file's object clouds: a folder of its own, recorded as written
    if args.ply_objects and args.ply and _folder_of(args.ply) is None:
        single_objects = _objects_folder(clouds[0])
        named.append(("--ply", single_objects, []))
    elif args.ply_objects and args.ply:  # each image's object clouds go in a folder of their own, recorded whole
        named[-1] = ("--ply", named[-1][1], named[-1][2] + [_objects_folder(Path(n)).as_posix() for n in named[-1][2]])
    _check_apart(args, [("--out", Path(args.out))] + [(option, p) for option, paths in (("--overlay", overlays),
                 ("--ply", clouds)) for p in paths if p], pairs,
                 folders=[("--ply", _objects_folder(c)) for c in clouds if c is not None and args.ply_objects])
    ground = stereo_io.read_ground(args.ground, calibration) if args.ground else None
    source = detection_source(args, [left for left, _ in pairs], _pair_sizes(pairs, calibration, args.quiet),
                              mono_depth=config.localize.depth == "mono")
    images, statuses = [], []
    with files_into("stereo localize", named, args.overwrite) as folders:
        for (left_path, right_path), overlay, cloud in cli.progress(list(zip(pairs, overlays, clouds)),
                                                                    quiet=args.quiet, desc="localize", unit="pair"):
            left, right = stereo_io.read_pair(left_path, right_path)
            detections = source(left_path, left)
            result = process_pair(left, right, calibration, config, detections, ground)
            loc = result.localization
            images.append(stereo_io.image_results(left_path.name, left.shape[1], left.shape[0], detections, loc))
            statuses += list(loc.status)
            if overlay is not None:
                picture = draw_localization(left, detections.boxes_xyxy, _drawable_masks(detections), loc,
                                            detections.categories)
                write_image_atomic(overlay, picture)
            if cloud is not None:
                objects = _write_point_clouds(cloud, result, _drawable_masks(detections) if args.ply_objects else None,
                                              config.localize.max_depth_m)
                if single_objects is not None:
                    folders[single_objects].record(objects)
    extra = {"calibration": str(args.calib), **({"ground_file": str(args.ground)} if args.ground else {})}
    stereo_io.write_results(args.out, images, {**to_dict(config), **extra})
    ok = statuses.count("ok")
    print(f"{len(statuses)} detections in {len(pairs)} pair{'s' if len(pairs) != 1 else ''}: {ok} with 3D"
          + (f", {len(statuses) - ok} without ({_status_counts(statuses)})" if ok < len(statuses) else ""))
    print(f"wrote {args.out}")
    return 0


def _objects_folder(cloud: Path) -> Path:
    """Where ``--ply-objects`` puts a cloud's object clouds: ``<cloud>_objects/``, a folder, which no
    other image's cloud (a ``.ply`` file) or objects folder (``<other stem>_objects``) can be."""
    return cloud.with_name(f"{cloud.stem}_objects")


def _write_point_clouds(target: Path, result, object_masks: np.ndarray | None, max_depth_m: float) -> list[str]:
    """The scene's coloured cloud (raw left camera frame), and one per object mask if given
    (``<cloud>_objects/object<k>.ply``); returns the object clouds' names."""
    from .ply import scene_points
    from .rectify import rectify_masks, to_raw_frame

    rect, disparity = result.rectification, result.disparity.disparity_px
    points, colors = scene_points(disparity, rect.geometry, result.left, max_depth_m=max_depth_m)
    stereo_io.write_ply(target, to_raw_frame(rect, points), colors)
    if object_masks is None:
        return []
    names = []
    for k, mask in enumerate(rectify_masks(rect, object_masks)):
        points, colors = scene_points(disparity, rect.geometry, result.left, mask=mask, max_depth_m=max_depth_m)
        names.append(f"object{k + 1}.ply")
        stereo_io.write_ply(_objects_folder(target) / names[-1], to_raw_frame(rect, points), colors)
    return names


def _drawable_masks(detections: Detections) -> np.ndarray | None:
    """Masks for drawing: real masks, and the box for box-only detections of a mixed file."""
    if detections.masks is None:
        return None
    masks = detections.masks.copy()
    h, w = masks.shape[1:]
    for k in np.flatnonzero(~detections.has_mask):
        x0, y0, x1, y1 = np.clip(np.round(detections.boxes_xyxy[k]), 0, [w, h, w, h]).astype(int)
        masks[k, y0:y1, x0:x1] = True
    return masks


def _status_counts(statuses: Sequence[str]) -> str:
    names = sorted(set(statuses) - {"ok"})
    return ", ".join(f"{statuses.count(n)} {n}" for n in names)


def cmd_eval_disparity(args: argparse.Namespace) -> int:
    from .evaluate import depth_metrics, disparity_metrics

    _check_apart(args, [("--json", args.json)],
                 inputs=[("--pred", args.pred), ("--gt", args.gt), ("--mask", args.mask)])
    pred = stereo_io.read_disparity(args.pred, args.pred_scale, what="--pred")
    gt = stereo_io.read_disparity(args.gt, args.gt_scale, what="--gt")
    if pred.shape != gt.shape:
        raise ValueError(f"--pred {args.pred} is {pred.shape[1]}x{pred.shape[0]} but --gt {args.gt} is "
                         f"{gt.shape[1]}x{gt.shape[0]}: expected one size")
    mask = stereo_io.read_eval_mask(args.mask, gt.shape) if args.mask else None
    calib = None  # every input read before any figure is computed
    if args.calib:
        calib = stereo_io.read_calibration(args.calib).for_image_size((gt.shape[1], gt.shape[0]),
                                                                       what=f"--gt {args.gt}")
    figures = disparity_metrics(pred, gt, mask)
    if calib is not None:
        from .rectify import rectification

        figures["depth"] = depth_metrics(pred, gt, rectification(calib).geometry, mask)
    print(_disparity_table(figures))
    if args.json:
        write_json_atomic(args.json, figures, indent=2)
        print(f"wrote {args.json}")
    return 0


def _fmt(value, percent: bool = False) -> str:
    if value is None:
        return "-"
    return f"{100 * value:.2f}%" if percent else f"{value:.3f}"


def _disparity_table(figures: dict) -> str:
    keys = ("epe", "rmse", "bad1", "bad2", "bad3", "bad4", "d1")
    lines = [f"{'':10s}" + "".join(f"{k:>9s}" for k in keys)]
    for section in ("all", "estimated"):
        row = figures[section]
        lines.append(f"{section:10s}" + "".join(f"{_fmt(row[k], k not in ('epe', 'rmse')):>9s}" for k in keys))
    lines.append(f"density {_fmt(figures['density'], True)} of {figures['pixels']} ground-truth pixels")
    depth = figures.get("depth")
    if depth:
        lines.append("depth: " + ", ".join(f"{k} {_fmt(v)}" for k, v in depth.items() if k != "pixels")
                     + f" over {depth['pixels']} pixels")
    return "\n".join(lines)


_MAP_SUFFIXES = (".pfm", ".npy", ".npz", ".png", ".tif", ".tiff")


def _map_files(path: str, option: str) -> list[Path]:
    """A map file, or the map files (PFM, NPY/NPZ, PNG, TIFF) of a folder, sorted."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in _MAP_SUFFIXES)
        if not files:
            raise FileNotFoundError(f"{option} {path} holds no depth or disparity map ({', '.join(_MAP_SUFFIXES)})")
        return files
    if not path.is_file():
        raise FileNotFoundError(f"{option} {path} does not exist")
    return [path]


def cmd_eval_depth(args: argparse.Namespace) -> int:
    from .evaluate import depth_map_metrics, mean_depth_metrics

    if not 0 <= args.min_depth < args.max_depth:
        raise ValueError(f"--min-depth {args.min_depth} and --max-depth {args.max_depth}: expected 0 <= min < max")
    pred_option, pred_path = ("--pred", args.pred) if args.pred else ("--pred-disparity", args.pred_disparity)
    gt_option, gt_path = ("--gt", args.gt) if args.gt else ("--gt-disparity", args.gt_disparity)
    disparity_inputs = [o for o in (pred_option, gt_option) if o.endswith("disparity")]
    if disparity_inputs and not args.calib:
        raise ValueError(f"{disparity_inputs[0]} needs --calib (the rig that turns disparity into depth)")
    preds, gts = _map_files(pred_path, pred_option), _map_files(gt_path, gt_option)
    _check_apart(args, [("--json", args.json)], inputs=[(pred_option, p) for p in preds]
                 + [(gt_option, p) for p in gts] + [("--mask", args.mask)])
    unpredicted: list[Path] = []  # ground truth without a prediction: counted as maps without a predicted pixel
    if len(preds) == 1 and len(gts) == 1 and not Path(pred_path).is_dir():
        pairs = [(preds[0], gts[0])]
    else:
        gt_by_stem, pred_by_stem = _by_stem(gts, gt_option), _by_stem(preds, pred_option)
        missing = [p.name for p in preds if p.stem not in gt_by_stem]
        if missing:
            raise ValueError(f"{pred_option} {pred_path}: {', '.join(missing[:3])} {'has' if len(missing) == 1 else 'have'}"
                             f" no ground truth of the same name in {gt_option} {gt_path}: expected maps named like "
                             "the ground truth's")
        pairs = [(p, gt_by_stem[p.stem]) for p in preds]
        unpredicted = [g for g in gts if g.stem not in pred_by_stem]
        if args.mask:
            raise ValueError(f"--mask {args.mask} applies to one pair of maps, not to folders")
    calibration = stereo_io.read_calibration(args.calib) if disparity_inputs else None

    def depth_of(path: Path, option: str, scale: float | None) -> np.ndarray:
        values = stereo_io.read_disparity(path, scale, what=option)
        if not option.endswith("disparity"):
            return values
        from .rectify import rectification

        calib = calibration.for_image_size((values.shape[1], values.shape[0]), what=f"{option} {path}")
        return rectification(calib).geometry.depth_from_disparity(values)

    per_image = {}
    for pred_file, gt_file in cli.progress(pairs, quiet=args.quiet, desc="eval-depth", unit="map"):
        pred = depth_of(pred_file, pred_option, args.pred_scale)
        gt = depth_of(gt_file, gt_option, args.gt_scale)
        if pred.shape != gt.shape:
            raise ValueError(f"{pred_option} {pred_file} is {pred.shape[1]}x{pred.shape[0]} but {gt_option} {gt_file} "
                             f"is {gt.shape[1]}x{gt.shape[0]}: expected one size")
        mask = stereo_io.read_eval_mask(args.mask, gt.shape) if args.mask else None
        per_image[pred_file.stem] = depth_map_metrics(pred, gt, mask, min_depth_m=args.min_depth,
                                                      max_depth_m=args.max_depth)
    for gt_file in unpredicted:
        gt = depth_of(gt_file, gt_option, args.gt_scale)
        per_image[gt_file.stem] = depth_map_metrics(np.full_like(gt, np.nan), gt, min_depth_m=args.min_depth,
                                                    max_depth_m=args.max_depth)
    figures = {**mean_depth_metrics(list(per_image.values())), "min_depth_m": args.min_depth,
               "max_depth_m": args.max_depth, "missing_predictions": sorted(g.name for g in unpredicted),
               "per_image": per_image}
    print(_depth_table(figures))
    if unpredicted:
        log.warning("%s", _depth_table(figures).splitlines()[-1])
    if args.json:
        write_json_atomic(args.json, figures, indent=2)
        print(f"wrote {args.json}")
    return 0


def _depth_table(figures: dict) -> str:
    keys = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "log10", "delta1", "delta2", "delta3")
    lines = ["".join(f"{k:>10s}" for k in keys),
             "".join(f"{_fmt(figures[k]):>10s}" for k in keys),
             f"{figures['images']} map{'s' if figures['images'] != 1 else ''}, {figures['pixels']} pixels with a "
             f"true depth in {figures['min_depth_m']:g}..{figures['max_depth_m']:g} m and a prediction "
             f"(coverage {_fmt(figures['coverage'], True)}); figures are means over the maps"]
    missing = figures.get("missing_predictions")
    if missing:
        lines.append(f"{len(missing)} of the {figures['images']} ground-truth maps have no prediction "
                     f"({', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''}): counted as maps without a "
                     "predicted pixel (coverage 0)")
    return "\n".join(lines)


def _by_stem(files: list[Path], option: str) -> dict[str, Path]:
    """Maps of a folder by file stem; two maps of one stem (``a.pfm`` and ``a.npy``) are refused."""
    found: dict[str, Path] = {}
    for path in files:
        if path.stem in found:
            raise ValueError(f"{option}: {found[path.stem]} and {path} have one name: maps are paired by file stem, "
                             "expected one map per name")
        found[path.stem] = path
    return found


def cmd_eval_localization(args: argparse.Namespace) -> int:
    from .evaluate import localization_metrics, localization_outcomes

    if not 0.0 < args.iou <= 1.0:
        raise ValueError(f"--iou {args.iou}: expected a value in (0, 1]")
    _check_apart(args, [("--json", args.json)], inputs=[("--results", args.results), ("--gt", args.gt)])
    results = stereo_io.read_results(args.results)
    dataset = stereo_io.read_localization_gt(args.gt)
    outcomes, false_positives = localization_outcomes(results, dataset, args.iou, where=f"results file {args.results}",
                                                      gt_where=f"--gt {args.gt}")
    figures = localization_metrics(outcomes, false_positives)
    print(_localization_table(figures))
    if args.json:
        write_json_atomic(args.json, figures, indent=2)
        print(f"wrote {args.json}")
    return 0


def _localization_table(figures: dict) -> str:
    lines = [f"matched {figures['matched']} of {figures['objects']} objects, missed {figures['missed']} "
             f"({figures['without_depth']} matched without depth), {figures['false_positives']} false positives",
             f"depth error: median {_fmt(figures['median_abs_depth_error_m'])} m, mean "
             f"{_fmt(figures['mean_abs_depth_error_m'])} m, median relative "
             f"{_fmt(figures['median_rel_depth_error'], True)}",
             f"3D RMSE: location_3d {_fmt(figures['rmse_location_3d_m'])} m, base_3d "
             f"{_fmt(figures['rmse_base_3d_m'])} m; diameter error: median "
             f"{_fmt(figures['median_abs_diameter_error_m'])} m ({_fmt(figures['median_rel_diameter_error'], True)})",
             f"{'distance':>10s}{'objects':>9s}{'matched':>9s}{'median m':>10s}{'mean m':>9s}{'median %':>10s}"]
    for name, row in figures["by_distance"].items():
        lines.append(f"{name + ' m':>10s}{row['objects']:>9d}{row['matched']:>9d}"
                     f"{_fmt(row['median_abs_depth_error_m']):>10s}{_fmt(row['mean_abs_depth_error_m']):>9s}"
                     f"{_fmt(row['median_rel_depth_error'], True):>10s}")
    rows = [(f"source {name}", row) for name, row in figures["by_source"].items() if row["objects"]]
    rows += [(name, row) for name, row in figures["by_estimate"].items() if row["matched"]]
    if rows and [name for name, _ in rows] != ["source stereo"]:
        lines.append(f"{'depth of':>16s}{'objects':>9s}{'median m':>10s}{'median %':>10s}   median % by distance "
                     + " ".join(figures["by_distance"]))
        for name, row in rows:
            bins = " ".join(_fmt(b["median_rel_depth_error"], True) for b in row["by_distance"].values())
            lines.append(f"{name:>16s}{row['matched']:>9d}{_fmt(row['median_abs_depth_error_m']):>10s}"
                         f"{_fmt(row['median_rel_depth_error'], True):>10s}   {bins}")
    fallback = figures["fallback"]
    if fallback["stereo_failed"]:
        lines.append(f"stereo failed on {fallback['stereo_failed']} matched objects: {fallback['recovered']} got a depth "
                     f"from another source (median error {_fmt(fallback['median_rel_depth_error'], True)})")
    return "\n".join(lines)


COMMANDS = {
    "calibrate": cmd_calibrate,
    "rectify": cmd_rectify,
    "disparity": cmd_disparity,
    "localize": cmd_localize,
    "ground": cmd_ground,
    "depth-labels": cmd_depth_labels,
    "eval-disparity": cmd_eval_disparity,
    "eval-depth": cmd_eval_depth,
    "eval-localization": cmd_eval_localization,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``stereo`` console script."""
    return cli.run(build_parser(), argv, lambda args: COMMANDS[args.command](args))
