"""3D per detection from Python: a ``Localizer`` for frames one by one and for folders of pairs.

``stereo localize`` is this module plus argument parsing. A caller with its own frames (a video,
a ROS callback) builds a ``Localizer`` once and calls ``localize(left, right, detections)`` per
frame; the returned ``Frame`` gives the results.json entry (``entry()``), the overlay picture
and the point clouds. A folder of pairs, with the command's outputs, is ``localize_folder``::

    from stereo import io as stereo_io
    from stereo.config import load_stereo_config
    from stereo.localizer import Localizer, detections_file_source

    localizer = Localizer(stereo_io.read_calibration("calib.yaml"), load_stereo_config())
    frame = localizer.localize(left_bgr, right_bgr, detections)     # synthloc.detections.Detections
    print(frame.entry()["detections"][0]["location_3d"])

Detections come from the caller: stereo never imports a detector. ``predictor_detections``
turns a ``detect.predict.Predictor``'s output into what ``--checkpoint`` hands over;
``detections_file_source`` reads a ``detect predict`` results list (``--detections``).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from synthloc.config import to_dict
from synthloc.detections import Detections
from synthloc.fileio import write_image_atomic
from synthloc.outputs import files_into
from synthloc.progress import progress

from . import io as stereo_io
from .calib import StereoCalibration
from .config import StereoConfig, load_stereo_config
from .ground import GroundPlane
from .localize import Localization
from .pipeline import PairResult, process_pair
from .plan import PathLike, Pair, check_apart, folder_of, named_outputs, objects_folder, output_paths, pair_sizes

Source = Callable[[Path, np.ndarray], Detections]
"""``source(left_path, left_image) -> Detections`` on the raw left image."""


@dataclass(frozen=True, eq=False)
class Frame:
    """One localised pair: its detections, the pipeline's result and the name it is stored under."""

    file_name: str
    left: np.ndarray  # the raw left view (what the detections are on)
    detections: Detections
    result: PairResult
    max_depth_m: float

    @property
    def localization(self) -> Localization:
        return self.result.localization

    def entry(self) -> dict:
        """The frame's entry of results.json's ``images`` (file_name, size, one dict per detection)."""
        return stereo_io.image_results(self.file_name, self.left.shape[1], self.left.shape[0], self.detections,
                                       self.localization)

    def overlay(self) -> np.ndarray:
        """The raw left image with boxes, masks and each detection's depth and diameter drawn."""
        from .visualize import draw_localization

        return draw_localization(self.left, self.detections.boxes_xyxy, drawable_masks(self.detections),
                                 self.localization, self.detections.categories)

    def write_clouds(self, target: PathLike, objects: bool = False) -> list[str]:
        """The scene's coloured cloud (raw left camera frame) as PLY, and with ``objects`` one per
        detection mask (``<cloud>_objects/object<k>.ply``); returns the object clouds' names."""
        from .ply import scene_points
        from .rectify import rectify_masks, to_raw_frame

        target, result = Path(target), self.result
        rect, disparity = result.rectification, result.disparity.disparity_px
        points, colors = scene_points(disparity, rect.geometry, result.left, max_depth_m=self.max_depth_m)
        stereo_io.write_ply(target, to_raw_frame(rect, points), colors)
        masks = drawable_masks(self.detections) if objects else None
        if masks is None:
            return []
        names = []
        for k, mask in enumerate(rectify_masks(rect, masks)):
            points, colors = scene_points(disparity, rect.geometry, result.left, mask=mask,
                                          max_depth_m=self.max_depth_m)
            names.append(f"object{k + 1}.ply")
            stereo_io.write_ply(objects_folder(target) / names[-1], to_raw_frame(rect, points), colors)
        return names


@dataclass(frozen=True)
class LocalizePlan:
    """Every output of a folder run, named and checked before anything is written (``plan_localize``)."""

    pairs: list[Pair]
    out: Path
    overlays: list[Path | None]
    clouds: list[Path | None]
    folders: list[tuple[str, Path, list[str]]]
    ply_objects: bool = False
    single_objects: Path | None = None  # a single --ply file's object clouds: a folder recorded as written


@dataclass
class LocalizeRun:
    """What a folder run produced: results.json's ``images`` entries and every detection's status."""

    images: list[dict] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """``"7 detections in 3 pairs: 4 with 3D, 3 without (3 base_not_visible)"``."""
        n, ok = len(self.images), self.statuses.count("ok")
        return (f"{len(self.statuses)} detections in {n} pair{'s' if n != 1 else ''}: {ok} with 3D"
                + (f", {len(self.statuses) - ok} without ({status_counts(self.statuses)})"
                   if ok < len(self.statuses) else ""))


def plan_localize(pairs: Sequence[Pair], out: PathLike, overlay: PathLike | None = None, ply: PathLike | None = None,
                  ply_objects: bool = False, inputs: Sequence[tuple[str, PathLike | None]] = (),
                  folder_mode: bool | None = None) -> LocalizePlan:
    """Name a run's outputs (results.json ``out``; per pair an overlay PNG and a PLY cloud when
    given: a file for one pair, a folder for several) and refuse any that would overwrite one of
    the pairs, one of ``inputs`` (``(option, path)``) or another output."""
    pairs = list(pairs)
    folder_mode = len(pairs) > 1 if folder_mode is None else folder_mode
    overlays = output_paths(overlay, pairs, folder_mode, ".png", "--overlay")
    clouds = output_paths(ply, pairs, folder_mode, ".ply", "--ply")
    lefts = [left for left, _ in pairs]
    named = named_outputs("--overlay", overlay, overlays, lefts) + named_outputs("--ply", ply, clouds, lefts)
    single_objects = None
    if ply_objects and ply and folder_of(ply) is None:
        single_objects = objects_folder(clouds[0])
        named.append(("--ply", single_objects, []))
    elif ply_objects and ply:  # each image's object clouds go in a folder of their own, recorded whole
        named[-1] = ("--ply", named[-1][1], named[-1][2] + [objects_folder(Path(n)).as_posix() for n in named[-1][2]])
    check_apart([("--out", Path(out))] + [(option, p) for option, paths in (("--overlay", overlays),
                ("--ply", clouds)) for p in paths if p], pairs, inputs,
                folders=[("--ply", objects_folder(c)) for c in clouds if c is not None and ply_objects])
    return LocalizePlan(pairs, Path(out), overlays, clouds, named, bool(ply_objects and ply), single_objects)


class Localizer:
    """A 3D position and diameter per detection, pair after pair, with one calibration and config.

    Args:
        calibration: the rig (``stereo_io.read_calibration``); scaled to each pair's size.
        config: ``StereoConfig`` (``load_stereo_config``); the defaults when None.
        ground: a known ground plane (``stereo_io.read_ground``) for ``localize.depth`` ground or
            auto; without it those modes fit one to each pair.
    """

    def __init__(self, calibration: StereoCalibration, config: StereoConfig | None = None,
                 ground: GroundPlane | None = None):
        self.calibration = calibration
        self.config = load_stereo_config() if config is None else config
        self.ground = ground

    def localize(self, left: np.ndarray, right: np.ndarray, detections: Detections, file_name: str = "") -> Frame:
        """Rectify, match and localise one pair (BGR or grey uint8 arrays, raw views)."""
        result = process_pair(left, right, self.calibration, self.config, detections, self.ground)
        return Frame(file_name, left, detections, result, self.config.localize.max_depth_m)

    def results_config(self, extra: Mapping[str, Any] | None = None) -> dict:
        """results.json's ``config``: the resolved config, plus ``extra`` (e.g. the calibration's path)."""
        return {**to_dict(self.config), **(extra or {})}

    def run(self, plan: LocalizePlan, source: Source, overwrite: bool = False, quiet: bool = True,
            extra: Mapping[str, Any] | None = None) -> LocalizeRun:
        """Localise every pair of ``plan``, write its overlays and clouds, then results.json."""
        run = LocalizeRun()
        with files_into("stereo localize", plan.folders, overwrite) as folders:
            for (left_path, right_path), overlay, cloud in progress(
                    list(zip(plan.pairs, plan.overlays, plan.clouds)), quiet=quiet, desc="localize", unit="pair"):
                left, right = stereo_io.read_pair(left_path, right_path)
                frame = self.localize(left, right, source(left_path, left), left_path.name)
                run.images.append(frame.entry())
                run.statuses += list(frame.localization.status)
                if overlay is not None:
                    write_image_atomic(overlay, frame.overlay())
                if cloud is not None:
                    objects = frame.write_clouds(cloud, plan.ply_objects)
                    if plan.single_objects is not None:
                        folders[plan.single_objects].record(objects)
        stereo_io.write_results(plan.out, run.images, self.results_config(extra))
        return run

    def localize_folder(self, left: PathLike, right: PathLike, detections: PathLike | Source, out: PathLike,
                        overlay: PathLike | None = None, ply: PathLike | None = None, ply_objects: bool = False,
                        overwrite: bool = False, quiet: bool = True) -> LocalizeRun:
        """``stereo localize`` from Python: pairs of an image or folder (matched by name), detections
        from a results list file or a ``Source``; writes results.json (and overlays, clouds)."""
        pairs = stereo_io.stereo_pairs(left, right)
        inputs = [("--detections", detections)] if isinstance(detections, (str, os.PathLike)) else []
        plan = plan_localize(pairs, out, overlay, ply, ply_objects, inputs, folder_mode=Path(left).is_dir())
        sizes = pair_sizes(pairs, self.calibration, quiet)
        source = detections if callable(detections) else detections_file_source(
            detections, [p for p, _ in pairs], sizes, mono_depth=self.config.localize.depth == "mono")
        return self.run(plan, source, overwrite, quiet)


def detections_file_source(path: PathLike, left_paths: Sequence[Path], sizes: Sequence[tuple[int, int]] | None = None,
                           categories: PathLike | None = None, mono_depth: bool = False) -> Source:
    """Detections from a ``detect predict`` results list, by the left images' file names.

    Args:
        path: the results list (COCO results JSON).
        left_paths: the left images.
        sizes: their (width, height); given, every image's detections are checked against its
            image before any work (a detections file that does not fit fails up front).
        categories: a COCO file whose categories name the category ids.
        mono_depth: the detections must carry a depth head's ``depth_mono_m`` (checked up front).
    """
    entries = stereo_io.read_detections(path)
    names = stereo_io.read_category_names(categories) if categories else None
    entries = stereo_io.name_categories(entries, names, f"detections file {path}", f"--categories {categories}")
    grouped = stereo_io.detections_by_image(entries, left_paths, path)
    for name, numbers in grouped.items() if mono_depth else ():
        if numbers and all(entries[k].get("depth_mono_m") is None for k in numbers):
            raise ValueError(f"--depth mono: the detections of {name} in {path} have no depth_mono_m: "
                             "expected the detect predict results of a model trained with --depth-head, or "
                             "--depth stereo/auto")

    def on_image(left_path: Path, width: int, height: int) -> Detections:
        numbers = grouped[left_path.name]
        return stereo_io.detections_from_entries([entries[k] for k in numbers], width, height,
                                                 f"detections file {path}", numbers)

    for left_path, (width, height) in zip(left_paths, sizes or ()):
        on_image(left_path, width, height)  # decoded once to check, dropped: masks of every image won't fit
    return lambda left_path, left: on_image(left_path, left.shape[1], left.shape[0])


def predictor_detections(found: Detections) -> Detections:
    """A detector's ``Detections`` (``detect.predict.Predictor``'s, float32) as stereo reads a
    results file's: float64 boxes, scores and mono depths, no masks without a detection, no
    depth map. Use it on a ``Predictor``'s output before ``Localizer.localize``."""
    n = len(found)
    masks = found.masks if n else None  # no detection, no mask array
    return dataclasses.replace(
        found, boxes_xyxy=found.boxes_xyxy.astype(np.float64), masks=masks, has_mask=np.full(n, masks is not None),
        scores=found.scores.astype(np.float64), depth_map_m=None,
        depth_mono_m=None if found.depth_mono_m is None else found.depth_mono_m.astype(np.float64))


def drawable_masks(detections: Detections) -> np.ndarray | None:
    """Masks for drawing: real masks, and the box for box-only detections of a mixed file."""
    if detections.masks is None:
        return None
    masks = detections.masks.copy()
    h, w = masks.shape[1:]
    for k in np.flatnonzero(~detections.has_mask):
        x0, y0, x1, y1 = np.clip(np.round(detections.boxes_xyxy[k]), 0, [w, h, w, h]).astype(int)
        masks[k, y0:y1, x0:x1] = True
    return masks


def status_counts(statuses: Sequence[str]) -> str:
    """``"3 base_not_visible, 1 no_depth"``: how many detections have each status but ok."""
    names = sorted(set(statuses) - {"ok"})
    return ", ".join(f"{statuses.count(n)} {n}" for n in names)
