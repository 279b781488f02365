"""``stereo`` command line: parses arguments, calls the library (``stereo.runs``, ``stereo.localizer``,
``stereo.map_eval``; docs/stereo.md "From Python"), prints; ``synthloc.cli`` maps errors to exit 2.
Nothing here imports torch or ``detect`` but ``_checkpoint_source`` (``--checkpoint``), lazily.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from synthloc import cli
from synthloc.config import add_set_option
from synthloc.fileio import write_json_atomic

from . import io as stereo_io
from . import tables
from .localizer import Localizer, Source, detections_file_source, plan_localize, predictor_detections
from .plan import check_apart, pair_sizes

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


def _read_files(args: argparse.Namespace) -> list[tuple[str, str | None]]:
    """Every file option a command reads: no output may overwrite one."""
    return [(option, getattr(args, name, None)) for option, name in (
        ("--calib", "calib"), ("--config", "config"), ("--detections", "detections"),
        ("--checkpoint", "checkpoint"), ("--categories", "categories"), ("--ground", "ground"))]


def _check_apart(args: argparse.Namespace, outputs, pairs=(), inputs=(), folders=()) -> None:
    """``plan.check_apart`` with the command's file options among the inputs."""
    check_apart(outputs, pairs, _read_files(args) + list(inputs), folders)


def _config(args: argparse.Namespace):
    from .config import load_stereo_config

    return load_stereo_config(getattr(args, "config", None), preset_name=getattr(args, "preset", None),
                              max_disparity_px=getattr(args, "max_disparity", None),
                              min_depth_m=getattr(args, "min_depth", None), depth=getattr(args, "depth", None),
                              sets=getattr(args, "set", ()))


# ----------------------------------------------------------------------------------- commands
def cmd_calibrate(args: argparse.Namespace) -> int:
    from .runs import calibrate_pairs, chessboard_pairs

    board = cli.parse_size(args.board, what="--board")
    if not (args.square > 0):
        raise ValueError(f"--square {args.square}: expected the square size in metres (> 0), e.g. 0.025")
    if min(board) < 2:
        raise ValueError(f"--board {args.board}: expected at least 2x2 inner corners, e.g. 9x6")
    pairs = chessboard_pairs(args.left, args.right)
    _check_apart(args, [("--out", Path(args.out))], pairs)
    result, unusable = calibrate_pairs(pairs, board, args.square, args.out, args.quiet, board_name=args.board)
    print(f"RMS reprojection error {result.rms_px:.3f} px (left {result.rms_left_px:.3f}, right "
          f"{result.rms_right_px:.3f}) over {result.pairs_used} pairs; baseline "
          f"{result.calibration.baseline_m:.4f} m; {len(unusable)} pairs unusable")
    print(f"wrote {args.out}")
    return 0


def cmd_rectify(args: argparse.Namespace) -> int:
    from .config import RectifyConfig
    from .runs import rectify_pairs

    alpha = RectifyConfig(**({} if args.alpha is None else {"alpha": args.alpha})).alpha
    calibration = stereo_io.read_calibration(args.calib)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    out = rectify_pairs(calibration, pairs, args.out, alpha, args.overwrite, args.quiet, _read_files(args))
    print(f"wrote {len(pairs)} rectified pair{'s' if len(pairs) != 1 else ''} (PNG) to {out}/left and {out}/right, "
          f"and {out}/calib.yaml (rectified: true)")
    return 0


def cmd_disparity(args: argparse.Namespace) -> int:
    from .runs import disparity_maps

    config = _config(args)
    calibration = stereo_io.read_calibration(args.calib)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    out = disparity_maps(calibration, config, pairs, args.out, args.colormap, args.confidence,
                         Path(args.left).is_dir(), args.overwrite, args.quiet, _read_files(args))
    print(f"wrote {len(pairs)} disparity map{'s' if len(pairs) != 1 else ''} to {out}")
    return 0


def cmd_depth_labels(args: argparse.Namespace) -> int:
    from .runs import PseudoLabelSettings, depth_labels_from_disparity, depth_labels_from_pairs

    settings = PseudoLabelSettings(args.min_confidence, args.max_depth, args.min_disparity)
    if (args.left is None) != (args.right is None):
        raise ValueError("--left and --right go together (pseudo-labels from stereo pairs); ground-truth labels "
                         "come from --disparity alone")
    calibration = stereo_io.read_calibration(args.calib)
    out = Path(args.out)
    if args.disparity:
        maps = depth_labels_from_disparity(calibration, args.disparity, out, args.max_depth, args.overwrite,
                                           args.quiet, _read_files(args))
        print(f"wrote {len(maps)} depth map{'s' if len(maps) != 1 else ''} (metres) to {out}")
        return 0
    config = _config(args)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    coverage = depth_labels_from_pairs(calibration, config, pairs, out, settings, args.overwrite, args.quiet,
                                       _read_files(args))
    where = "" if calibration.rectified else f" (on the rectified grid: the left views are in {out / 'images'})"
    print(f"wrote {len(pairs)} pseudo-label map{'s' if len(pairs) != 1 else ''} (metres) to {out}{where}; "
          f"{100 * float(np.mean(coverage)):.1f} % of the pixels labelled on average")
    return 0


def cmd_ground(args: argparse.Namespace) -> int:
    from .runs import fit_ground

    config = _config(args)
    calibration = stereo_io.read_calibration(args.calib)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    _check_apart(args, [("--out", Path(args.out))], pairs)
    raw = fit_ground(calibration, config, pairs, args.out, args.quiet, where=f" of --left {args.left}")
    print(f"ground plane: camera {raw.height_m:.3f} m above it, pitch {raw.pitch_deg:.2f} deg down, roll "
          f"{raw.roll_deg:.2f} deg (from {len(pairs)} pair{'s' if len(pairs) != 1 else ''})")
    print(f"wrote {args.out}")
    return 0


def detection_source(args: argparse.Namespace, left_paths: Sequence[Path],
                     sizes: Sequence[tuple[int, int]] | None = None, mono_depth: bool = False) -> Source:
    """The one place the CLI's detections come from: a ``--detections`` file
    (``localizer.detections_file_source``) or a ``--checkpoint`` (``_checkpoint_source``)."""
    if args.checkpoint:
        if args.categories:
            raise ValueError(f"--categories {args.categories}: a checkpoint carries its own category names; "
                             "use --categories only with --detections")
        return _checkpoint_source(args.checkpoint, args.device, args.score_threshold, mono_depth)
    return detections_file_source(args.detections, left_paths, sizes, args.categories, mono_depth)


def _checkpoint_source(checkpoint: str, device: str, score_threshold: float, mono_depth: bool = False
                       ) -> Source:
    """Detections from a ``detect train`` checkpoint, run on each raw left image.

    The one place where stereo meets the detector: ``detect`` (and torch) are imported here only.
    The model, loaded once, sees the raw left image as ``detect predict`` would, so results are
    the same as going through a predictions file.
    """
    from detect.predict import Predictor  # lazy: torch is imported on this path only

    if not 0.0 <= score_threshold <= 1.0:
        raise ValueError(f"--score-threshold {score_threshold}: expected a value in 0..1")
    predictor = Predictor.from_checkpoint(checkpoint, device=device, score_threshold=score_threshold)
    if mono_depth and predictor.spec.depth_head == "none":
        raise ValueError(f"--depth mono: checkpoint {checkpoint} has no depth head: expected a model trained with "
                         "--depth-head (and --depth-labels), or --depth stereo/auto")

    return lambda left_path, left: predictor_detections(predictor(left))


def cmd_localize(args: argparse.Namespace) -> int:
    config = _config(args)
    calibration = stereo_io.read_calibration(args.calib)
    pairs = stereo_io.stereo_pairs(args.left, args.right)
    plan = plan_localize(pairs, args.out, args.overlay, args.ply, args.ply_objects, _read_files(args),
                         folder_mode=Path(args.left).is_dir())
    ground = stereo_io.read_ground(args.ground, calibration) if args.ground else None
    source = detection_source(args, [left for left, _ in pairs], pair_sizes(pairs, calibration, args.quiet),
                              mono_depth=config.localize.depth == "mono")
    extra = {"calibration": str(args.calib), **({"ground_file": str(args.ground)} if args.ground else {})}
    print(Localizer(calibration, config, ground).run(plan, source, args.overwrite, args.quiet, extra).summary())
    print(f"wrote {args.out}")
    return 0


def cmd_eval_disparity(args: argparse.Namespace) -> int:
    from .map_eval import evaluate_disparity_file

    _check_apart(args, [("--json", args.json)],
                 inputs=[("--pred", args.pred), ("--gt", args.gt), ("--mask", args.mask)])
    figures = evaluate_disparity_file(args.pred, args.gt, args.pred_scale, args.gt_scale, args.mask, args.calib)
    return _report(tables.disparity_table(figures), figures, args.json)


def _report(table: str, figures: dict, json_path: str | None, warning: str | None = None) -> int:
    """Print an evaluation's table (and warn), write its figures as JSON when asked."""
    print(table)
    if warning:
        log.warning("%s", warning)
    if json_path:
        write_json_atomic(json_path, figures, indent=2)
        print(f"wrote {json_path}")
    return 0


def cmd_eval_depth(args: argparse.Namespace) -> int:
    from .map_eval import depth_inputs, evaluate_depth_maps

    pred, gt = depth_inputs(args.pred, args.pred_disparity, args.gt, args.gt_disparity, args.calib, args.pred_scale,
                            args.gt_scale, args.min_depth, args.max_depth)
    _check_apart(args, [("--json", args.json)], inputs=pred.inputs() + gt.inputs() + [("--mask", args.mask)])
    calibration = stereo_io.read_calibration(args.calib) if pred.is_disparity or gt.is_disparity else None
    figures = evaluate_depth_maps(pred, gt, calibration, args.mask, args.min_depth, args.max_depth, args.quiet)
    table = tables.depth_table(figures)  # its last line names the ground-truth maps without a prediction
    return _report(table, figures, args.json, warning=figures["missing_predictions"] and table.splitlines()[-1])


def cmd_eval_localization(args: argparse.Namespace) -> int:
    from .map_eval import evaluate_localization_files

    if not 0.0 < args.iou <= 1.0:
        raise ValueError(f"--iou {args.iou}: expected a value in (0, 1]")
    _check_apart(args, [("--json", args.json)], inputs=[("--results", args.results), ("--gt", args.gt)])
    figures = evaluate_localization_files(args.results, args.gt, args.iou)
    return _report(tables.localization_table(figures), figures, args.json)


COMMANDS = {"calibrate": cmd_calibrate, "rectify": cmd_rectify, "disparity": cmd_disparity, "localize": cmd_localize,
            "ground": cmd_ground, "depth-labels": cmd_depth_labels, "eval-disparity": cmd_eval_disparity,
            "eval-depth": cmd_eval_depth, "eval-localization": cmd_eval_localization}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``stereo`` console script."""
    return cli.run(build_parser(), argv, lambda args: COMMANDS[args.command](args))
