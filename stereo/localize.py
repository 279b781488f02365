"""A robust 3D position, ground contact and diameter for every detection (pure numpy).

Inputs live on the rectified left grid: the disparity map, its confidence, and per detection a
box and (for mask models) a mask. For each detection:

1. The sampling region: the mask eroded by a fraction of its width (border pixels carry the
   background's disparity), or for a box-only detection the box's central part.
2. Pixels with a finite, confident disparity give depths Z = f * B / (d + doffs); outliers
   further than ``outlier_mad`` robust standard deviations (1.4826 * MAD, at least the
   disparity quantisation's sigma_Z) from the median are dropped.
3. With the rectified images at hand, the inliers' disparity is refined photometrically
   (``refine_disparity``): SGBM's sub-pixel values lean towards whole pixels, a bias of 1-2 %
   of depth on a trunk that no median removes.
4. ``location_3d``: the mask's pixel centroid back-projected at the median inlier depth (the
   definition synthgen's ground truth uses). ``base_3d``: the bottom edge of the mask's lowest
   rows (their median centre) at the median depth of those rows; None (NaN) when the mask is
   cut by the bottom of the image. ``diameter_m``: the mask's width at breast height (1.3 m
   above the base) when visible, else its 90th-percentile row width, times Z / f.
   ``depth_std_m``: sqrt(spread^2 + sigma_Z^2) with sigma_Z = Z^2 * step / (f * B).

Each detection is a few vectorised operations on its own crop (its statistics on at most 20000
evenly spread pixels), so 20 detections on a 2-Mpixel image take about a tenth of a second
(``benchmarks/bench_stereo_speed.py``). Failures are statuses, never exceptions: ``empty_mask``,
``no_valid_depth``, ``too_few_pixels``, ``out_of_range``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .geometry import StereoGeometry
from .regions import box_extent, mask_extent

STATUSES = ("ok", "empty_mask", "no_valid_depth", "too_few_pixels", "out_of_range")
_MAD_TO_SIGMA = 1.4826
_SAMPLE_COLUMNS = 1024
_MAX_SAMPLES = 20000


@dataclass(frozen=True)
class LocalizeConfig:
    """Parameters of the 3D attachment.

    Attributes:
        erosion_fraction: erosion radius as a fraction of the mask's median row width.
        max_erosion_px: upper bound of that radius in pixels.
        min_confidence: smallest WLS confidence (0..1) of a usable pixel; ignored without WLS.
        min_pixels: fewest inlier pixels for a measurement.
        outlier_mad: inlier band in robust standard deviations around the median depth.
        base_band_fraction: share of the mask's rows, from the bottom, that estimate the base.
        breast_height_m: height above the base where the diameter is measured.
        min_depth_m, max_depth_m: depths outside this range are reported ``out_of_range``.
        box_inner_fraction: (width, height) share of a box sampled for box-only detections.
        refine: refine the inliers' disparity photometrically (needs the rectified images).
        refine_iterations: most Gauss-Newton iterations of that refinement.
    """

    erosion_fraction: float = 0.15
    max_erosion_px: int = 6
    min_confidence: float = 0.3
    min_pixels: int = 15
    outlier_mad: float = 3.0
    base_band_fraction: float = 0.1
    breast_height_m: float = 1.3
    min_depth_m: float = 0.1
    max_depth_m: float = 500.0
    box_inner_fraction: tuple[float, float] = (0.5, 0.8)
    refine: bool = True
    refine_iterations: int = 10

    def __post_init__(self) -> None:
        checks = [
            (0.0 <= self.erosion_fraction < 0.5, "erosion_fraction", "0 <= value < 0.5"),
            (self.max_erosion_px >= 0, "max_erosion_px", ">= 0"),
            (0.0 <= self.min_confidence <= 1.0, "min_confidence", "0..1"),
            (self.min_pixels >= 1, "min_pixels", ">= 1"),
            (self.outlier_mad > 0, "outlier_mad", "> 0"),
            (0.0 < self.base_band_fraction <= 1.0, "base_band_fraction", "(0, 1]"),
            (self.breast_height_m > 0, "breast_height_m", "> 0"),
            (0 < self.min_depth_m < self.max_depth_m, "min_depth_m", "0 < min_depth_m < max_depth_m"),
            (all(0 < f <= 1 for f in self.box_inner_fraction), "box_inner_fraction", "values in (0, 1]"),
            (self.refine_iterations >= 1, "refine_iterations", ">= 1"),
        ]
        for ok, name, accepted in checks:
            if not ok:
                raise ValueError(f"localize.{name}: got {getattr(self, name)!r}, expected {accepted}")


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
    """

    location_3d: np.ndarray
    base_3d: np.ndarray
    distance_m: np.ndarray
    diameter_m: np.ndarray
    depth_std_m: np.ndarray
    valid_fraction: np.ndarray
    status: tuple[str, ...]


def _row_extents(shape: np.ndarray):
    """Per row of a crop: has-pixels flag, first column, last column (vectorised)."""
    has = shape.any(1)
    first = shape.argmax(1)
    last = shape.shape[1] - 1 - shape[:, ::-1].argmax(1)
    return has, first, last


def _sampling_region(shape: np.ndarray, from_box: bool, config: LocalizeConfig) -> np.ndarray:
    h, w = shape.shape
    if from_box:
        fw, fh = config.box_inner_fraction
        region = np.zeros_like(shape)
        mw, mh = (w - w * fw) / 2.0, (h - h * fh) / 2.0
        region[int(round(mh)) : max(int(round(mh)) + 1, int(round(h - mh))),
               int(round(mw)) : max(int(round(mw)) + 1, int(round(w - mw)))] = True
        return region
    has, first, last = _row_extents(shape)
    radius = int(min(config.max_erosion_px, round(config.erosion_fraction * np.median((last - first + 1)[has]))))
    if radius < 1:
        return shape
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    eroded = cv2.erode(shape.view(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    return eroded if np.count_nonzero(eroded) >= config.min_pixels else shape


@dataclass(frozen=True, eq=False)
class _Frame:
    """What every detection of one image shares."""

    disparity_px: np.ndarray
    confidence: np.ndarray | None
    left: np.ndarray | None
    right: np.ndarray | None
    geometry: StereoGeometry
    step_px: float
    config: LocalizeConfig


def localize(disparity_px: np.ndarray, geometry: StereoGeometry, boxes_xyxy: np.ndarray, *,
             masks: np.ndarray | None = None, confidence: np.ndarray | None = None,
             images: tuple[np.ndarray, np.ndarray] | None = None, disparity_step_px: float = 1.0 / 16.0,
             config: LocalizeConfig = LocalizeConfig()) -> Localization:
    """Attach 3D to detections on one rectified left image.

    Args:
        disparity_px: (H, W) float32 disparity in pixels, NaN = no estimate.
        geometry: the rectified camera model.
        boxes_xyxy: (N, 4) float boxes on the rectified grid, pixels.
        masks: (N, H, W) bool masks on the rectified grid, or None for box-only detections; a
            mask is read inside its box plus a 3-pixel margin.
        confidence: (H, W) float 0..1 per-pixel confidence, or None (every estimate counts).
        images: the rectified (left, right) pair as (H, W) float32 grey images, for the
            photometric refinement (skipped when None or ``config.refine`` is off).
        disparity_step_px: the map's disparity quantisation (for sigma_Z).
        config: parameters.

    Returns:
        The per-detection measurements.
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    n = len(boxes) if masks is None else len(masks)
    h, w = disparity_px.shape
    assert masks is None or masks.shape[1:] == (h, w), "masks must lie on the disparity grid"
    left, right = images if images is not None and config.refine else (None, None)
    frame = _Frame(disparity_px, confidence, left, right, geometry, float(disparity_step_px), config)
    nan3 = np.full((n, 3), np.nan)
    out = {"location_3d": nan3.copy(), "base_3d": nan3.copy(), "distance_m": np.full(n, np.nan),
           "diameter_m": np.full(n, np.nan), "depth_std_m": np.full(n, np.nan), "valid_fraction": np.zeros(n)}
    status = ["empty_mask"] * n
    for i in range(n):
        crop = box_extent(boxes[i], w, h) if masks is None else mask_extent(masks[i], boxes[i])
        if crop is not None:
            r0, r1, c0, c1 = crop
            shape = np.ones((r1 - r0, c1 - c0), bool) if masks is None else np.ascontiguousarray(masks[i, r0:r1, c0:c1])
            status[i] = _localize_one(frame, shape, masks is None, (c0, r0), out, i)
    return Localization(status=tuple(status), **out)


def _localize_one(frame: _Frame, shape: np.ndarray, from_box: bool, offset: tuple[int, int],
                  out: dict[str, np.ndarray], i: int) -> str:
    """Fill row ``i`` of ``out`` for one detection; ``shape`` is its crop at ``offset`` (x, y)."""
    config, geometry = frame.config, frame.geometry
    x0, y0 = offset
    region = _sampling_region(shape, from_box, config)
    ys, xs = np.nonzero(region)
    ys, xs = ys + y0, xs + x0
    d = frame.disparity_px[ys, xs].astype(np.float64)
    usable = np.isfinite(d) & (d + geometry.doffs_px > 0)
    if frame.confidence is not None and config.min_confidence > 0:
        usable &= frame.confidence[ys, xs] >= config.min_confidence
    n_usable = int(np.count_nonzero(usable))
    out["valid_fraction"][i] = n_usable / max(1, len(ys))
    if n_usable == 0:
        return "no_valid_depth"
    if n_usable < config.min_pixels:
        return "too_few_pixels"
    ys, xs, d = ys[usable], xs[usable], d[usable]
    if n_usable > _MAX_SAMPLES:  # evenly spread samples: the statistics need no more, costs stay flat
        pick = np.linspace(0, n_usable - 1, _MAX_SAMPLES).astype(np.int64)
        ys, xs, d = ys[pick], xs[pick], d[pick]
    z = geometry.fb / (d + geometry.doffs_px)
    median = np.median(z)
    spread = _MAD_TO_SIGMA * np.median(np.abs(z - median))
    inlier = np.abs(z - median) <= config.outlier_mad * max(spread, float(geometry.depth_sigma(median, frame.step_px)))
    if np.count_nonzero(inlier) < config.min_pixels:
        return "too_few_pixels"
    ys, xs, d, z = ys[inlier], xs[inlier], d[inlier], z[inlier]
    spread = _MAD_TO_SIGMA * np.median(np.abs(z - np.median(z)))
    if frame.left is not None:
        refined = refine_disparity(frame.left, frame.right, xs, ys, d, iterations=config.refine_iterations)
        if refined is not None:
            d = refined
            z = geometry.fb / np.maximum(d + geometry.doffs_px, 1e-9)
    depth = float(np.median(z))
    if not config.min_depth_m <= depth <= config.max_depth_m:
        return "out_of_range"
    sy, sx = np.nonzero(shape)
    location = geometry.backproject(sx.mean() + x0, sy.mean() + y0, depth)

    has, first, last = _row_extents(shape)
    rows = np.flatnonzero(has)
    widths = (last - first + 1)[rows]
    top, bottom = int(rows[0]), int(rows[-1])
    band = rows >= bottom - max(2, int(round(config.base_band_fraction * (bottom - top + 1)))) + 1
    band_width = np.median(widths[band])
    base_row = int(rows[band][widths[band] >= 0.5 * band_width].max())
    in_band = ys - y0 >= rows[band][0]
    base_depth = float(np.median(z[in_band])) if np.count_nonzero(in_band) >= max(5, config.min_pixels // 3) else depth
    base_u = float(np.median(((first + last) / 2.0)[rows[band]])) + x0
    base_v = base_row + 0.5 + y0
    base_visible = bottom + y0 < frame.disparity_px.shape[0] - 1  # cut by the image bottom: base unseen
    if base_visible:
        out["base_3d"][i] = geometry.backproject(base_u, base_v, base_depth)
    breast_row = base_v - y0 - config.breast_height_m * geometry.focal_px / base_depth
    at_breast = np.abs(rows - breast_row) <= max(1.0, 0.05 * geometry.focal_px / depth)  # +-5 cm
    if base_visible and breast_row >= top and np.any(at_breast):
        width_px = float(np.median(widths[at_breast]))
    else:  # the widest reliable row: a high percentile, not the maximum (one stray row)
        width_px = float(np.percentile(widths, 90))

    out["location_3d"][i] = location
    out["distance_m"][i] = float(np.linalg.norm(location))
    out["diameter_m"][i] = width_px * depth / geometry.focal_px
    out["depth_std_m"][i] = float(np.hypot(spread, geometry.depth_sigma(depth, frame.step_px)))
    return "ok"


def refine_disparity(left: np.ndarray, right: np.ndarray, xs: np.ndarray, ys: np.ndarray,
                     disparity_px: np.ndarray, iterations: int = 10, max_shift_px: float = 1.0,
                     max_pixels: int = 4096) -> np.ndarray | None:
    """Sub-pixel photometric refinement of one surface's disparities (Gauss-Newton).

    SGBM's sub-pixel interpolation is biased towards whole pixels ("pixel locking"), and on a
    surface of nearly constant disparity that bias does not average out. Here the disparity
    over the pixels is modelled as a plane d = a + b*u + c*v (u, v about their centroid) and,
    with a gain and offset between the views, fitted so that left(x, y) matches
    right(x - d, y), starting from a least-squares plane through SGBM's values; Huber weights
    keep stray pixels from pulling it.

    Args:
        left, right: (H, W) float32 grey rectified images.
        xs, ys: (n,) int pixel coordinates of the surface on the left image.
        disparity_px: (n,) float initial (SGBM) disparities.
        iterations: most Gauss-Newton steps.
        max_shift_px: the refined plane may move at most this far from the initial one.
        max_pixels: the fit uses at most this many (evenly spread) pixels: five parameters
            need no more, and the cost stays flat for large objects.

    Returns:
        (n,) float64 refined disparities, or None when the fit does not improve the match.
    """
    centre_x, centre_y = xs.mean(), ys.mean()

    def plane(p: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return p[0] + p[1] * (x - centre_x) + p[2] * (y - centre_y)

    if len(xs) > max_pixels:
        pick = np.linspace(0, len(xs) - 1, max_pixels).astype(np.int64)
        all_xs, all_ys, xs, ys, disparity_px = xs, ys, xs[pick], ys[pick], disparity_px[pick]
    else:
        all_xs, all_ys = xs, ys
    basis = np.stack([np.ones(len(xs)), xs - centre_x, ys - centre_y], axis=1)
    initial, *_ = np.linalg.lstsq(basis, disparity_px, rcond=None)
    params = np.concatenate([initial, [1.0, 0.0]])  # plane a, b, c; gain; offset
    target = left[ys, xs].astype(np.float64)
    n = len(xs)
    rows = -(-n // _SAMPLE_COLUMNS)  # cv2.remap maps must stay under 32767 a side: fold into rows

    def fold(values: np.ndarray) -> np.ndarray:
        folded = np.zeros(rows * _SAMPLE_COLUMNS, np.float32)
        folded[:n] = values
        return folded.reshape(rows, _SAMPLE_COLUMNS)

    map_y = fold(ys)

    def sample(x: np.ndarray) -> np.ndarray:
        values = cv2.remap(right, fold(x), map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return values.reshape(-1)[:n].astype(np.float64)

    def residual(p: np.ndarray):
        x = xs - basis @ p[:3]
        warped = sample(x)
        return target - (p[3] * warped + p[4]), warped, x

    r, warped, x = residual(params)
    scale = max(1.0, 1.4826 * float(np.median(np.abs(r))))
    cost0 = _huber_cost(r, scale)
    for _ in range(iterations):
        gradient = sample(x + 0.5) - sample(x - 0.5)  # dR/dx, central difference over one pixel
        jac = np.column_stack([params[3] * gradient[:, None] * basis, -warped, -np.ones_like(warped)])
        weight = np.minimum(1.0, 1.345 * scale / np.maximum(np.abs(r), 1e-12))
        jw = jac * weight[:, None]
        try:
            step = np.linalg.solve(jw.T @ jac + 1e-6 * np.eye(5), -(jw.T @ r))
        except np.linalg.LinAlgError:
            return None
        params = params + step
        r, warped, x = residual(params)
        if abs(step[0]) < 1e-3:
            break
    refined = plane(params, all_xs, all_ys)
    moved = np.abs(refined - plane(initial, all_xs, all_ys))
    if not (np.all(np.isfinite(params)) and moved.max() <= max_shift_px and 0.5 < params[3] < 2.0
            and _huber_cost(r, scale) < cost0):
        return None
    return refined


def _huber_cost(r: np.ndarray, scale: float) -> float:
    a = np.abs(r) / scale
    return float(np.sum(np.where(a <= 1.345, 0.5 * a * a, 1.345 * a - 0.5 * 1.345 ** 2)))
