"""A robust 3D position, ground contact and diameter for every detection (pure numpy).

Inputs live on the rectified left grid: the disparity map, its confidence, and per detection a
box and (for mask models) a mask, located by its own pixels (``regions.MaskCrop``). For each
detection:

1. The sampling region: the mask eroded by a fraction of its width (border pixels carry the
   background's disparity), or for a box-only detection the box's central part.
2. Pixels with a finite disparity of the highest confidence that covers enough of the region
   (``_most_confident``: the matches where there are enough, else the completed values) give
   depths Z = f * B / (d + doffs); outliers further than ``outlier_mad`` robust standard
   deviations (1.4826 * MAD, at least one disparity quantisation step in depth) from the
   median are dropped.
3. With the rectified images at hand, the inliers' disparity is refined photometrically
   (``stereo.refine.refine_disparities``, all detections of an image in one batched Gauss-Newton): SGBM's
   sub-pixel values lean towards whole pixels, a bias of 1-2 % of depth on a trunk that no
   median removes.
4. ``location_3d``: the mask's pixel centroid back-projected at the surface's depth there (the
   final points' disparity with their fitted slope removed, a median, the slope put back at
   the centroid: ``_disparity_at``), the definition synthgen's ground truth uses. ``base_3d``: the bottom edge
   of the mask's lowest rows (their median centre) at the median depth of those rows; NaN when
   the mask is cut by the bottom of the image or those rows are cut at a side. ``diameter_m``:
   the mask's width at breast height (1.3 m above the base) when visible, else its
   90th-percentile row width, times Z / f; rows that end at the image's left or right border
   (or where the rectified frame shows no raw pixel) are cut and never measured, and when no
   measurable row remains the diameter is NaN with ``diameter_status`` "cut_by_image_border".
   ``depth_std_m``: sqrt(spread^2 + sigma_Z^2) of the final points: spread = 1.4826 * MAD of
   their depths, sigma_Z = Z^2 * sigma_d / (f * B) with sigma_d = step / sqrt(12), the standard
   deviation of rounding to the map's disparity step.

Per detection the work is a few vectorised operations on its own crop (statistics on at most
``_MAX_SAMPLES`` evenly spread pixels, the refinement on ``REFINE_PIXELS``); nothing touches
the full image per detection (``benchmarks/bench_stereo_speed.py`` measures 20 detections on a
2-Mpixel pair). Failures are statuses, never exceptions: ``empty_mask``, ``no_valid_depth``,
``too_few_pixels``, ``out_of_range``.

Other depth sources (``LocalizeConfig.depth``): a detection may carry a monocular depth (a depth
head's ``depth_mono_m``), and with a ``GroundPlane`` its ground-plane depth is the depth where the
ray of its base pixel (``regions.base_band``) meets the ground (``ground.ray_depth``; NaN with
``base_not_visible`` when the base is cut by the image or an unobserved area, ``base_occluded``
when the pixels just below it belong to another detection, ``above_horizon``). ``stereo`` uses
stereo only, ``mono`` / ``ground`` only that source, and ``auto`` stereo, falling back per
detection, when stereo says ``no_valid_depth`` or ``too_few_pixels``, to the first source of
``fallback_order`` that has a depth. Whatever the source, ``location_3d``, ``base_3d`` and
``diameter_m`` follow from the depth by the same rules as above (the base at the base band's
depth for stereo, at the object's depth otherwise); ``depth_source`` says which source it was
and ``stereo_status`` keeps stereo's own status. ``depth_std_m`` is stereo's spread, the ground
depth's change over +-0.5 px of the base row divided by sqrt(3) (a uniform row error), and
unknown (NaN) for a monocular depth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from synthloc.stereo_geometry import StereoGeometry

from .config import DEPTH_POLICIES, LocalizeConfig  # noqa: F401 - DEPTH_POLICIES: re-exported
from .ground import GroundPlane, ray_depth
from .refine import MAD_TO_SIGMA, REFINE_PIXELS, refine_disparities
from .regions import MaskCrop, base_band, box_extent, crop_mask, row_extents

STATUSES = ("ok", "empty_mask", "no_valid_depth", "too_few_pixels", "out_of_range", "no_mono_depth",
            "no_ground_plane", "base_not_visible", "base_occluded", "above_horizon")
DEPTH_SOURCES = ("stereo", "mono", "ground")
FALLBACK_STATUSES = ("no_valid_depth", "too_few_pixels")  # stereo failures that ``auto`` replaces
DIAMETER_CUT = "cut_by_image_border"
_ROUNDING_SIGMA = 1.0 / math.sqrt(12.0)  # std of a uniform rounding error over one step
_MAX_SAMPLES = 4096


@dataclass(frozen=True, eq=False)
class Localization:
    """Per-detection results (N detections); NaN wherever a value could not be measured.

    Attributes:
        location_3d: (N, 3) float64 X, Y, Z in metres (rectified left camera frame).
        base_3d: (N, 3) float64 ground contact, metres.
        distance_m: (N,) Euclidean distance of ``location_3d`` from the left camera centre.
        diameter_m: (N,) trunk diameter (mask width at breast height times Z / f).
        depth_std_m: (N,) depth uncertainty.
        valid_fraction: (N,) share of the sampling region with a usable disparity (0..1).
        status: N strings from ``STATUSES``.
        diameter_status: N strings: "ok" (diameter measured), ``DIAMETER_CUT`` (the 3D is
            measured but every usable row of the mask is cut by the image border), or the
            detection's ``status`` when it has no 3D at all.
        depth_source: N of ``DEPTH_SOURCES``, or None where no depth placed the detection.
        stereo_status: N strings: the status of the stereo measurement itself.
        depth_mono_m: (N,) the detections' monocular depths as given (NaN: none).
        depth_ground_m: (N,) their ground-plane depths (NaN: none, see ``ground_status``).
        ground_status: N strings: "ok", or why there is no ground-plane depth.
    """

    location_3d: np.ndarray
    base_3d: np.ndarray
    distance_m: np.ndarray
    diameter_m: np.ndarray
    depth_std_m: np.ndarray
    valid_fraction: np.ndarray
    status: tuple[str, ...]
    diameter_status: tuple[str, ...]
    depth_source: tuple[str | None, ...]
    stereo_status: tuple[str, ...]
    depth_mono_m: np.ndarray
    depth_ground_m: np.ndarray
    ground_status: tuple[str, ...]


def _sampling_region(shape: np.ndarray, from_box: bool, config: LocalizeConfig, step: int = 1) -> np.ndarray:
    """Where a detection's depth is sampled, on its crop's grid taken every ``step`` pixels.

    Args:
        shape: (h, w) bool crop of the mask (all True for a box-only detection).
        from_box: sample the box's central part instead of the eroded mask.
        step: grid stride (large masks are sampled on a coarser grid; radii stay in pixels).

    Returns:
        (ceil(h / step), ceil(w / step)) bool region.
    """
    grid = shape[::step, ::step]
    h, w = grid.shape
    if from_box:
        fw, fh = config.box_inner_fraction
        region = np.zeros_like(grid)
        mw, mh = (w - w * fw) / 2.0, (h - h * fh) / 2.0
        region[int(round(mh)) : max(int(round(mh)) + 1, int(round(h - mh))),
               int(round(mw)) : max(int(round(mw)) + 1, int(round(w - mw)))] = True
        return region
    has, first, last = row_extents(grid)
    radius = min(config.max_erosion_px, round(config.erosion_fraction * step * np.median((last - first + 1)[has])))
    if radius < 1:
        return grid
    # Erosion by a disk of the radius: keep pixels farther than it from the background (outside
    # the crop is background). A distance transform costs the same whatever the radius.
    padded = cv2.copyMakeBorder(np.ascontiguousarray(grid).view(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    eroded = cv2.distanceTransform(padded, cv2.DIST_L2, 5)[1:-1, 1:-1] * step > radius
    return eroded if np.count_nonzero(eroded) >= config.min_pixels else grid


@dataclass(frozen=True, eq=False)
class _Frame:
    """What every detection of one image shares."""

    disparity_px: np.ndarray
    confidence: np.ndarray | None
    observed: np.ndarray | None
    geometry: StereoGeometry
    step_px: float
    config: LocalizeConfig

    def seen(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Which grid pixels (rows, cols int arrays) lie inside the frame and show the scene."""
        h, w = self.disparity_px.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        if self.observed is None:
            return inside
        seen = inside.copy()
        seen[inside] = self.observed[rows[inside], cols[inside]]
        return seen


@dataclass(frozen=True, eq=False)
class _Samples:
    """One detection's inlier pixels (grid coordinates) with their SGBM disparity and depth."""

    index: int
    crop: MaskCrop
    xs: np.ndarray
    ys: np.ndarray
    disparity_px: np.ndarray
    depth_m: np.ndarray


def _choose_sources(frame: _Frame, crops: list, status: list[str], stereo: dict, mono: np.ndarray,
                    ground: tuple[np.ndarray, np.ndarray, list[str]], out: dict) -> tuple[list[str], list]:
    """Per detection, the first of ``localize.depth``'s sources that places it (into ``out``):
    returns each detection's status (the first source's failure when none does) and source."""
    config, n = frame.config, len(crops)
    ground_m, ground_std, ground_status = ground
    final, source = list(status), [None] * n
    for i in range(n):
        for candidate in _sources(config, status[i]):
            if candidate == "stereo":
                found = status[i]
                if found == "ok":
                    for key in ("location_3d", "base_3d", "distance_m", "diameter_m", "depth_std_m"):
                        out[key][i] = stereo[key][i]
            elif crops[i] is None:
                found = "empty_mask"
            else:
                depth, spread = (mono[i], np.nan) if candidate == "mono" else (ground_m[i], ground_std[i])
                found = (ground_status[i] if candidate == "ground" else "no_mono_depth") if not np.isfinite(depth) \
                    else _place(frame, crops[i], _contact(frame, crops[i]), float(depth), float(depth), out, i)
                if found == "ok":
                    out["depth_std_m"][i] = spread
            if found == "ok":
                final[i], source[i] = "ok", candidate
                break
            if candidate == _sources(config, status[i])[0]:
                final[i] = found  # the first source's failure is the one reported
    return final, source


def localize(disparity_px: np.ndarray, geometry: StereoGeometry, boxes_xyxy: np.ndarray, *,
             masks: np.ndarray | Sequence[MaskCrop | None] | None = None, confidence: np.ndarray | None = None,
             images: tuple[np.ndarray, np.ndarray] | None = None, observed: np.ndarray | None = None,
             disparity_step_px: float = 1.0 / 16.0, depth_mono_m: np.ndarray | None = None,
             ground: GroundPlane | None = None, config: LocalizeConfig = LocalizeConfig()) -> Localization:
    """Attach 3D to detections on one rectified left image.

    Args:
        disparity_px: (H, W) float32 disparity in pixels, NaN = no estimate.
        geometry: the rectified camera model.
        boxes_xyxy: (N, 4) float boxes on the rectified grid, pixels (used for box-only
            detections; a mask is located by its own pixels wherever its box is).
        masks: (N, H, W) bool masks on the rectified grid, or N ``MaskCrop`` (None = empty
            mask) on it, or None for box-only detections.
        confidence: (H, W) float 0..1 per-pixel confidence, or None (every estimate counts).
        images: the rectified (left, right) pair as (H, W) float32 grey images, for the
            photometric refinement (skipped when None or ``config.refine`` is off).
        observed: (H, W) bool, the grid pixels that show the scene (``Rectification.observed``);
            None: all. A mask row ending next to an unobserved pixel is cut, as at the border.
        disparity_step_px: the map's disparity quantisation (for sigma_Z).
        depth_mono_m: (N,) float monocular depths in metres (NaN = none), or None.
        ground: the ground in the rectified left camera frame, or None (no ground depths).
        config: parameters.

    Returns:
        The per-detection measurements.
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    h, w = disparity_px.shape
    if masks is None:
        crops = [_box_crop(box, w, h) for box in boxes]
    elif isinstance(masks, np.ndarray):
        assert masks.shape[1:] == (h, w), "masks must lie on the disparity grid"
        crops = [crop_mask(m) for m in masks]
    else:
        crops = list(masks)
    n = len(crops)
    frame = _Frame(disparity_px, confidence, observed, geometry, float(disparity_step_px), config)
    out = {"location_3d": np.full((n, 3), np.nan), "base_3d": np.full((n, 3), np.nan),
           "distance_m": np.full(n, np.nan), "diameter_m": np.full(n, np.nan), "depth_std_m": np.full(n, np.nan),
           "valid_fraction": np.zeros(n)}
    status = ["empty_mask"] * n
    samples: list[_Samples] = []
    for i, crop in enumerate(crops):
        if crop is not None:
            found = _inliers(frame, crop, masks is None, out, i)
            if isinstance(found, str):
                status[i] = found
            else:
                samples.append(found)
    refined: list[np.ndarray | None] = [None] * len(samples)
    if images is not None and config.refine and samples:
        refined = refine_disparities(images[0], images[1], [(s.xs, s.ys, s.disparity_px) for s in samples],
                                     iterations=config.refine_iterations)
    stereo = {key: values.copy() for key, values in out.items()}
    for s, d in zip(samples, refined):
        status[s.index] = _measure(frame, s, d, stereo)
    mono = np.full(n, np.nan) if depth_mono_m is None else np.asarray(depth_mono_m, np.float64).reshape(n)
    ground_m, ground_std, ground_status = np.full(n, np.nan), np.full(n, np.nan), ["no_ground_plane"] * n
    if ground is not None:
        for i, crop in enumerate(crops):
            if crop is None:
                ground_status[i] = "empty_mask"
            else:
                ground_m[i], ground_std[i], ground_status[i] = _ground_depth(frame, crops, i, ground)
    final, source = _choose_sources(frame, crops, status, stereo, mono, (ground_m, ground_std, ground_status), out)
    out["valid_fraction"] = stereo["valid_fraction"]
    diameter_status = tuple(DIAMETER_CUT if st == "ok" and np.isnan(out["diameter_m"][i]) else st
                            for i, st in enumerate(final))
    return Localization(status=tuple(final), diameter_status=diameter_status, depth_source=tuple(source),
                        stereo_status=tuple(status), depth_mono_m=mono, depth_ground_m=ground_m,
                        ground_status=tuple(ground_status), **out)


def _sources(config: LocalizeConfig, stereo_status: str) -> tuple[str, ...]:
    """The depth sources a detection tries, in order, under the configured policy."""
    if config.depth == "auto":
        return ("stereo", *config.fallback_order) if stereo_status in FALLBACK_STATUSES else ("stereo",)
    return (config.depth,)


def _box_crop(box_xyxy: np.ndarray, width: int, height: int) -> MaskCrop | None:
    extent = box_extent(box_xyxy, width, height)
    if extent is None:
        return None
    r0, r1, c0, c1 = extent
    return MaskCrop(r0, c0, np.ones((r1 - r0, c1 - c0), bool))


def _robust_sigma(values: np.ndarray, centre: float) -> float:
    return MAD_TO_SIGMA * float(np.median(np.abs(values - centre)))


def _most_confident(usable: np.ndarray, confidence: np.ndarray, region_pixels: int, config: LocalizeConfig) -> np.ndarray:
    """The usable pixels of the highest confidence that are enough to measure on.

    From the most confident level down, the first whose pixels (with every more confident one)
    cover ``min_confident_share`` of the sampling region and ``min_pixels``: a detection on
    well-matched pixels is measured on its matches alone, one in an occluded or unmatched area
    on the completed values of its own surface rather than not at all. Nothing below
    ``min_confidence`` (with ``depth: auto``, ``auto_min_confidence``) is ever used.
    """
    floor = max(config.min_confidence, config.auto_min_confidence) if config.depth == "auto" else config.min_confidence
    usable = usable & (confidence >= floor)
    levels = np.unique(confidence[usable])[::-1]
    need = max(config.min_pixels, config.min_confident_share * region_pixels)
    for level in levels[:-1]:
        chosen = usable & (confidence >= level)
        if np.count_nonzero(chosen) >= need:
            return chosen
    return usable


def _inliers(frame: _Frame, crop: MaskCrop, from_box: bool, out: dict[str, np.ndarray], i: int) -> _Samples | str:
    """Steps 1-2 for detection ``i``: its usable pixels without depth outliers, or a status."""
    config, geometry = frame.config, frame.geometry
    r0, r1, c0, c1 = crop.extent
    # A large mask is sampled on a coarser grid: the statistics take _MAX_SAMPLES evenly spread
    # pixels anyway, and every pass over the crop costs in proportion to its size.
    step = max(1, int(math.sqrt(crop.mask.size / (4 * _MAX_SAMPLES))))
    region = _sampling_region(crop.mask, from_box, config, step)
    d_crop = frame.disparity_px[r0:r1:step, c0:c1:step]
    with np.errstate(invalid="ignore"):
        usable = region & (d_crop > -geometry.doffs_px) & np.isfinite(d_crop)
    if frame.confidence is not None:
        usable = _most_confident(usable, frame.confidence[r0:r1:step, c0:c1:step], int(np.count_nonzero(region)),
                                 config)
    n_usable = int(np.count_nonzero(usable))
    out["valid_fraction"][i] = n_usable / max(1, int(np.count_nonzero(region)))
    if n_usable == 0:
        return "no_valid_depth"
    if n_usable < config.min_pixels:
        return "too_few_pixels"
    flat = np.flatnonzero(usable)
    if n_usable > _MAX_SAMPLES:  # evenly spread samples: the statistics need no more, costs stay flat
        flat = flat[np.linspace(0, n_usable - 1, _MAX_SAMPLES).astype(np.int64)]
    ys, xs = np.divmod(flat, usable.shape[1])
    d = d_crop[ys, xs].astype(np.float64)
    ys, xs = ys * step, xs * step
    z = geometry.depth_from_disparity(d)  # finite: d + doffs > 0 on usable pixels
    median = float(np.median(z))
    # A depth one quantisation step away is no outlier, however tight the rest of the points.
    band = config.outlier_mad * max(_robust_sigma(z, median), float(geometry.depth_sigma(median, frame.step_px)))
    inlier = np.abs(z - median) <= band
    if np.count_nonzero(inlier) < config.min_pixels:
        return "too_few_pixels"
    return _Samples(i, crop, xs[inlier] + c0, ys[inlier] + r0, d[inlier], z[inlier])


def _disparity_at(xs: np.ndarray, ys: np.ndarray, d: np.ndarray, x: float, y: float) -> float:
    """The surface's disparity at (x, y): slopes by least squares, the level a median.

    On a surface seen at an angle (a road, a wall, a trunk leaning towards the camera) the
    median over the sampled pixels is the disparity of wherever most of them lie, not at the
    mask's centroid: the eroded, outlier-free samples need not be centred on it. Removing the
    fitted slope first and taking the median of what is left keeps the median's robustness.
    """
    u, v = xs - xs.mean(), ys - ys.mean()
    basis = np.stack([u, v], 1)
    normal = basis.T @ basis
    if len(d) < 3 or np.linalg.cond(normal) > 1e8:
        return float(np.median(d))
    slope = np.linalg.solve(normal, basis.T @ (d - d.mean()))
    level = float(np.median(d - basis @ slope))
    return level + float(slope[0] * (x - xs.mean()) + slope[1] * (y - ys.mean()))


def _centroid(crop: MaskCrop) -> tuple[float, float]:
    """(x, y) pixel centroid of a mask on its grid."""
    pixels = crop.mask.view(np.uint8)
    per_row = cv2.reduce(pixels, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()  # a fraction of numpy's bool sums
    per_col = cv2.reduce(pixels, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
    count = float(per_row.sum())
    return (float(per_col @ np.arange(len(per_col))) / count + crop.col0,
            float(per_row @ np.arange(len(per_row))) / count + crop.row0)


def _measure(frame: _Frame, s: _Samples, refined_px: np.ndarray | None, out: dict[str, np.ndarray]) -> str:
    """Steps 3-4 for one detection with inliers: fill its row of ``out``, return its status."""
    config, geometry, i = frame.config, frame.geometry, s.index
    d = s.disparity_px if refined_px is None else refined_px
    z = s.depth_m if refined_px is None else geometry.depth_from_disparity_clamped(refined_px)
    depth = float(geometry.depth_from_disparity_clamped(_disparity_at(s.xs, s.ys, d, *_centroid(s.crop))))
    if not config.min_depth_m <= depth <= config.max_depth_m:
        return "out_of_range"
    contact = _contact(frame, s.crop)
    in_band = s.ys - s.crop.row0 >= contact.rows[contact.band][0]
    base_depth = float(np.median(z[in_band])) if np.count_nonzero(in_band) >= max(5, config.min_pixels // 3) else depth
    _place(frame, s.crop, contact, depth, base_depth, out, i)
    quantisation = float(geometry.depth_sigma(depth, _ROUNDING_SIGMA * frame.step_px))
    out["depth_std_m"][i] = math.hypot(_robust_sigma(z, float(np.median(z))), quantisation)
    return "ok"


@dataclass(frozen=True, eq=False)
class _Contact:
    """A mask's rows and where it meets the ground (crop coordinates unless said otherwise).

    Attributes:
        rows, first, last: the crop rows holding pixels and their first/last columns.
        cut: per such row, whether it ends at the image border or an unobserved pixel.
        band, base_row: ``regions.base_band``'s band (over ``rows``) and contact row.
        base_u, base_v: the contact point on the grid (the bottom edge of ``base_row``).
        visible: the contact is in view (not cut by the image bottom or at a side).
    """

    rows: np.ndarray
    first: np.ndarray
    last: np.ndarray
    cut: np.ndarray
    band: np.ndarray
    base_row: int
    base_u: float
    base_v: float
    visible: bool


def _contact(frame: _Frame, crop: MaskCrop) -> _Contact:
    shape, x0, y0 = crop.mask, crop.col0, crop.row0
    has, first, last = row_extents(shape)
    rows = np.flatnonzero(has)
    first, last = first[rows], last[rows]
    grid_rows = rows + y0
    cut = ~frame.seen(grid_rows, first + x0 - 1) | ~frame.seen(grid_rows, last + x0 + 1)
    band, base_row, base_col = base_band(rows, first, last, frame.config.base_band_fraction)
    below = np.arange(first[-1], last[-1] + 1) + x0
    # Cut by the image bottom (or an unobserved area below it), or its lowest rows cut at a side:
    # the ground contact is not seen.
    visible = bool(frame.seen(np.full_like(below, int(rows[-1]) + y0 + 1), below).all()) and not cut[band].any()
    return _Contact(rows, first, last, cut, band, base_row, base_col + x0, base_row + 0.5 + y0, visible)


def _place(frame: _Frame, crop: MaskCrop, contact: _Contact, depth: float, base_depth: float,
           out: dict[str, np.ndarray], i: int) -> str:
    """``location_3d``, ``base_3d``, ``distance_m`` and ``diameter_m`` of detection ``i`` at
    ``depth`` (its base at ``base_depth``); "out_of_range" (nothing written) outside the range."""
    config, geometry = frame.config, frame.geometry
    if not config.min_depth_m <= depth <= config.max_depth_m:
        return "out_of_range"
    y0 = crop.row0
    location = geometry.backproject(*_centroid(crop), depth)

    rows, cut = contact.rows, contact.cut
    widths = contact.last - contact.first + 1
    if contact.visible:
        out["base_3d"][i] = geometry.backproject(contact.base_u, contact.base_v, base_depth)
    breast_row = contact.base_v - y0 - config.breast_height_m * geometry.focal_px / base_depth
    at_breast = np.abs(rows - breast_row) <= max(1.0, 0.05 * geometry.focal_px / depth)  # +-5 cm
    if contact.visible and breast_row >= rows[0] and np.any(at_breast):
        measurable = at_breast & ~cut
        width_px = float(np.median(widths[measurable])) if measurable.any() else np.nan
    elif np.any(~cut):  # the widest reliable row: a high percentile, not the maximum (one stray row)
        width_px = float(np.percentile(widths[~cut], 90))
    else:
        width_px = np.nan

    out["location_3d"][i] = location
    out["distance_m"][i] = float(np.linalg.norm(location))
    out["diameter_m"][i] = width_px * depth / geometry.focal_px
    return "ok"


def _ground_depth(frame: _Frame, crops: Sequence[MaskCrop | None], i: int,
                  plane: GroundPlane) -> tuple[float, float, str]:
    """Detection ``i``'s ground-plane depth, its uncertainty and status ("ok" or why not)."""
    crop = crops[i]
    contact = _contact(frame, crop)
    if not contact.visible:
        return np.nan, np.nan, "base_not_visible"
    # A nearer detection right below the base hides where this one meets the ground.
    v = crop.row0 + contact.base_row + 1
    band_rows = contact.band & (contact.rows == contact.base_row)
    cols = np.arange(int(contact.first[band_rows][0]), int(contact.last[band_rows][0]) + 1) + crop.col0
    for j, other in enumerate(crops):
        if j == i or other is None:
            continue
        r0, r1, c0, c1 = other.extent
        if r0 <= v < r1:
            inside = cols[(cols >= c0) & (cols < c1)]
            if inside.size and other.mask[v - r0, inside - c0].any():
                return np.nan, np.nan, "base_occluded"
    depths = ray_depth(frame.geometry, plane, contact.base_u, np.array([contact.base_v, contact.base_v - 0.5,
                                                                        contact.base_v + 0.5]))
    if not np.isfinite(depths[0]):
        return np.nan, np.nan, "above_horizon"
    if not frame.config.min_depth_m <= depths[0] <= frame.config.max_depth_m:
        return np.nan, np.nan, "out_of_range"
    spread = abs(depths[1] - depths[2]) / math.sqrt(12.0) if np.isfinite(depths[1:]).all() else np.nan
    return float(depths[0]), float(spread), "ok"
