"""Disparity of a rectified pair: SGBM matches, filtered, then completed guided by the image.

``disparity_from_sgbm`` is the one place where OpenCV's fixed-point int16 output (disparity x 16)
is divided by 16 and where invalid pixels become NaN; everything downstream works in float
pixels of the full-resolution rectified left grid.

The pipeline (``compute_disparity``), one parameter set for every scene:

1. **Match**: SGBM_3WAY on the grey pair, block 3 (a smaller block fattens foreground edges
   less; the filter and the completion take care of its extra noise), P1/P2 = 8/32 * block^2,
   uniqueness 10, speckle filter 100 px / 2 px, SGBM's own disp12 check. The pair is padded on
   the left by the search range so that SGBM searches the left border too.
2. **Filter**: the right view is matched too (the mirrored pair, the same matcher without its
   speckle filter, full resolution) and a match is kept only when the right view's disparity
   at its target agrees within ``lr_tolerance_px``, and when its target lies inside the right
   image (a left-border pixel whose match falls in the padding is not a measurement).
3. **Complete** (``stereo.completion``): slanted planes per superpixel fitted to the kept
   matches fill every other pixel; occluded pixels take the background's disparity; a
   per-pixel confidence says which rule gave each value.

Presets (``PRESETS``): ``accurate`` runs this at full resolution; ``fast`` at half resolution
(the result is resized back to the input grid). ``tuned_sgbm`` is the baseline every figure of
ours is compared with (benchmarks and tests use it, never a copy of its parameters).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from synthloc.stereo_geometry import StereoGeometry

from .completion import complete
from .config import PRESETS, CompletionConfig, DisparityConfig, preset  # noqa: F401 - their old home re-exports them

SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


@dataclass(frozen=True, eq=False)
class DisparityMap:
    """A disparity map on the full-resolution rectified left grid.

    Attributes:
        disparity_px: (H, W) float32 disparity in pixels, the map ``stereo disparity`` writes:
            dense after the completion, NaN where there is no estimate without it.
        confidence: (H, W) float32 in 0..1 (``stereo.completion.CONFIDENCE``), or None when
            the completion did not run.
        step_px: disparity quantisation in pixels (1/16 at full resolution).
        max_disparity_px: upper end of the searched range (pixels).
        matched_px: (H, W) float32 the matches that passed the filters (NaN elsewhere), None
            when nothing was filled (``disparity_px`` is then the matches themselves).
            Localisation measures on ``disparity_px`` with ``confidence``: each detection on
            its most confident pixels that are enough (``stereo.localize``), i.e. on these
            matches wherever they cover enough of it.
    """

    disparity_px: np.ndarray
    confidence: np.ndarray | None
    step_px: float
    max_disparity_px: float
    matched_px: np.ndarray | None = None

    @property
    def measured_px(self) -> np.ndarray:
        """The matches themselves, never filled values (for fits that want measurements only,
        e.g. the ground plane and pseudo-labels)."""
        return self.disparity_px if self.matched_px is None else self.matched_px


def num_disparities(max_disparity_px: float, min_disparity_px: int = 0) -> int:
    """SGBM's ``numDisparities``: the range min..max rounded up to a multiple of 16 (>= 16)."""
    span = max(1.0, float(max_disparity_px) - float(min_disparity_px) + 1.0)
    return int(16 * math.ceil(span / 16.0))


def search_range(geometry: StereoGeometry, image_width: int, *, max_disparity_px: float | None = None,
                 min_depth_m: float = 1.0) -> float:
    """The largest disparity to search (full-resolution pixels), per docs/formats.md.

    ``max_disparity_px`` when given, else ``f * B / min_depth_m - doffs``; capped at the image
    width (a match cannot lie outside the right image).

    Raises:
        ValueError: a non-positive value, or a range that leaves nothing to search.
    """
    if max_disparity_px is not None:
        if not max_disparity_px > 0:
            raise ValueError(f"--max-disparity {max_disparity_px}: expected a positive number of pixels")
        value = float(max_disparity_px)
    else:
        value = geometry.max_disparity_for(min_depth_m)
        if not value > 0:
            raise ValueError(f"--min-depth {min_depth_m} m gives max disparity {value:.1f} px (doffs "
                             f"{geometry.doffs_px:.1f} px): expected a smaller minimum depth or --max-disparity")
    return min(value, float(image_width - 1))


def disparity_from_sgbm(raw: np.ndarray, min_disparity: int, n_disparities: int) -> np.ndarray:
    """OpenCV's fixed-point disparity -> float pixels, NaN where invalid (the only /16).

    Args:
        raw: (H, W) int16 output of ``StereoSGBM.compute`` (disparity x 16).
        min_disparity, n_disparities: the matcher's search range; values outside it (SGBM's
            ``(min - 1) * 16`` marker for "no match") are invalid.

    Returns:
        (H, W) float32 disparity in pixels.
    """
    assert raw.dtype == np.int16, f"expected SGBM's int16 output, got {raw.dtype}"
    disparity = raw.astype(np.float32) / 16.0
    invalid = (raw < min_disparity * 16) | (raw > (min_disparity + n_disparities) * 16)
    disparity[invalid] = np.nan
    return disparity


def tuned_sgbm(left: np.ndarray, right: np.ndarray, max_disparity_px: float) -> np.ndarray:
    """The baseline every figure of ours is compared with: a tuned OpenCV SGBM, nothing else.

    ``cv2.StereoSGBM_create(minDisparity=0, numDisparities=N, blockSize=5, P1=8*3*5*5,
    P2=32*3*5*5, disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
    mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)`` on the colour images, N = ``num_disparities(max)``
    (the range rounded up to 16), output / 16, negative = missing (no padding: its first N
    columns have no estimate, as any plain SGBM call).

    Args:
        left, right: (H, W, 3) BGR uint8 rectified images.
        max_disparity_px: the largest disparity to search (e.g. the ground truth's).

    Returns:
        (H, W) float32 disparity in pixels, NaN = missing.
    """
    n = num_disparities(max_disparity_px)
    matcher = cv2.StereoSGBM_create(minDisparity=0, numDisparities=n, blockSize=5, P1=8 * 3 * 5 * 5,
                                    P2=32 * 3 * 5 * 5, disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100,
                                    speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    return disparity_from_sgbm(matcher.compute(left, right), 0, n)


def _upsample(values: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Bilinear resize that ignores NaN (normalised by the resized validity)."""
    valid = np.isfinite(values)
    weight = cv2.resize(valid.astype(np.float32), size, interpolation=cv2.INTER_LINEAR)
    total = cv2.resize(np.where(valid, values, 0.0).astype(np.float32), size, interpolation=cv2.INTER_LINEAR)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(weight >= 0.5, total / weight, np.nan).astype(np.float32)


def create_matcher(config: DisparityConfig, min_disparity: int, n_disparities: int, channels: int):
    """The ``cv2.StereoSGBM`` of a config for a given search range and image channel count."""
    area = config.block_size ** 2
    return cv2.StereoSGBM_create(
        minDisparity=int(min_disparity), numDisparities=int(n_disparities), blockSize=config.block_size,
        P1=config.p1_factor * channels * area, P2=config.p2_factor * channels * area,
        disp12MaxDiff=config.disp12_max_diff, preFilterCap=config.pre_filter_cap,
        uniquenessRatio=config.uniqueness_ratio, speckleWindowSize=config.speckle_window_size,
        speckleRange=config.speckle_range, mode=SGBM_MODES[config.mode])


def _match(matcher, left: np.ndarray, right: np.ndarray, pad: int, min_d: int, n_d: int) -> np.ndarray:
    """SGBM of a pair padded on the left by ``pad`` columns, as float pixels on the input grid."""
    if pad:
        left = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        right = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    return disparity_from_sgbm(np.ascontiguousarray(matcher.compute(left, right)[:, pad:]), min_d, n_d)


def left_right_consistent(left_px: np.ndarray, right_px: np.ndarray, tolerance_px: float) -> np.ndarray:
    """Matches whose target lies in the right image and whose right disparity agrees with them.

    Args:
        left_px: (H, W) float32 left view's disparity (pixel (x, y) matches right (x - d, y)).
        right_px: (H, W) float32 right view's disparity (right (x, y) matches left (x + d, y)).
        tolerance_px: largest accepted |left - right| at the (rounded) target.

    Returns:
        (H, W) bool.
    """
    h, w = left_px.shape
    with np.errstate(invalid="ignore"):
        target = np.round(np.arange(w, dtype=np.float32)[None, :] - np.nan_to_num(left_px, nan=0.0)).astype(np.int32)
        inside = np.isfinite(left_px) & (target >= 0) & (target < w)
        there = np.take_along_axis(right_px, np.clip(target, 0, w - 1), axis=1)
        return inside & (np.abs(left_px - there) <= tolerance_px)


def compute_disparity(left: np.ndarray, right: np.ndarray, config: DisparityConfig,
                      max_disparity_px: float) -> DisparityMap:
    """Disparity of the left view of a rectified pair (see the module docstring).

    Args:
        left, right: (H, W, 3) BGR or (H, W) grey uint8 rectified images of one size.
        config: matcher, filter and completion parameters (see ``PRESETS``).
        max_disparity_px: largest disparity to search, full-resolution pixels (``search_range``).

    Returns:
        The disparity (and, with the completion, its confidence) on the input grid.
    """
    assert left.shape == right.shape, "the io layer checks that both views have one size"
    h, w = left.shape[:2]
    guide = left
    if config.grayscale and left.ndim == 3:
        left, right = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY), cv2.cvtColor(right, cv2.COLOR_BGR2GRAY)
    small_size = (max(16, round(w * config.scale)), max(16, round(h * config.scale)))
    if small_size != (w, h):
        left = cv2.resize(left, small_size, interpolation=cv2.INTER_AREA)
        right = cv2.resize(right, small_size, interpolation=cv2.INTER_AREA)
        guide = cv2.resize(guide, small_size, interpolation=cv2.INTER_AREA)
    sx = small_size[0] / w
    min_d = int(math.floor(config.min_disparity * sx))
    n_d = num_disparities(max_disparity_px * sx, min_d)
    pad = max(0, min_d + n_d) if config.pad_left else 0
    channels = 1 if left.ndim == 2 else left.shape[2]
    matcher = create_matcher(config, min_d, n_d, channels)
    matched = _match(matcher, left, right, pad, min_d, n_d)
    if config.lr_check:
        # The right view's disparity: the mirrored pair is an ordinary left-right pair. It only
        # serves the check, so it skips the speckle filter (a serial pass over the map that
        # changes nothing on the development pairs).
        right_matcher = create_matcher(dataclasses.replace(config, speckle_window_size=0), min_d, n_d, channels)
        right_px = cv2.flip(_match(right_matcher, cv2.flip(right, 1), cv2.flip(left, 1), pad, min_d, n_d), 1)
        matched[~left_right_consistent(matched, right_px, config.lr_tolerance_px)] = np.nan
    disparity, confidence = matched, None
    if config.complete:
        disparity, confidence = complete(guide, matched, np.isfinite(matched), config.completion,
                                         (float(min_d), float(min_d + n_d - 1)))
    if small_size != (w, h):
        dense = np.isfinite(disparity).all()
        disparity = (cv2.resize(disparity, (w, h), interpolation=cv2.INTER_LINEAR) if dense
                     else _upsample(disparity, (w, h))) / np.float32(sx)
        matched = _upsample(matched, (w, h)) / np.float32(sx)
        if confidence is not None:
            confidence = cv2.resize(confidence, (w, h), interpolation=cv2.INTER_NEAREST)
    return DisparityMap(disparity_px=disparity, confidence=confidence, step_px=1.0 / 16.0 / sx,
                        max_disparity_px=float(max_disparity_px),
                        matched_px=matched if config.complete else None)
