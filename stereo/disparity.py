"""SGBM disparity with presets, on a rectified pair.

``disparity_from_sgbm`` is the one place where OpenCV's fixed-point int16 output (disparity x 16)
is divided by 16 and where invalid pixels become NaN; everything downstream works in float
pixels of the full-resolution rectified left grid.

Presets (``PRESETS``):

- ``fast``: half resolution, SGBM_3WAY, speckle filter and left-right check inside SGBM, then
  upsampled (NaN-aware) to the input grid.
- ``accurate``: full resolution, SGBM_3WAY with P1/P2 = 8/32 * channels * block^2, uniqueness
  and speckle filtering, a right matcher (``cv2.ximgproc.createRightMatcher``, run at half
  resolution: it only feeds the left-right check) and the ximgproc WLS filter, which uses the
  left-right consistency to fill and smooth the map and gives a confidence map (0..1) that
  localisation uses to keep only reliable pixels; localisation measures on SGBM's own matches
  (``DisparityMap.matched_px``), not on the filled and smoothed values.

Both pad the pair on the left by the search range before matching: SGBM leaves the first
``numDisparities`` columns without estimates otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from .geometry import StereoGeometry

SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


@dataclass(frozen=True)
class DisparityConfig:
    """StereoSGBM (and WLS) parameters; ``PRESETS`` holds the named ones.

    Attributes:
        scale: matching resolution relative to the input, in (0, 1] (0.5 = half size).
        mode: SGBM mode, one of ``SGBM_MODES``.
        grayscale: match on grey images (faster; colour changes little for SGBM).
        block_size: matched block size in pixels (odd, 1..11).
        p1_factor, p2_factor: smoothness penalties P = factor * channels * block_size^2.
        uniqueness_ratio: percent margin the best cost must win by.
        speckle_window_size: largest speckle (pixels) removed; 0 disables the filter.
        speckle_range: largest disparity step (pixels) inside one speckle region.
        disp12_max_diff: SGBM's own left-right check tolerance in pixels; -1 disables it.
        pre_filter_cap: clipping of the x-derivative prefilter.
        min_disparity: smallest disparity searched (full-resolution pixels).
        pad_left: pad the pair on the left by the search range so the left border gets estimates.
        wls: run the right matcher and the WLS filter.
        wls_lambda: WLS smoothness (larger = smoother).
        wls_sigma_color: WLS edge sensitivity to the guide image.
        wls_right_scale: resolution of the right matcher relative to the left one's, (0, 1]. The
            right view's disparity only serves WLS's left-right check (threshold 1.5 px), so
            half resolution costs an eighth of a full pass and changes Middlebury bad-2 by
            0.3 points (0.059 -> 0.062 mean over the four pairs).
    """

    scale: float = 1.0
    mode: Literal["sgbm", "hh", "3way", "hh4"] = "3way"
    grayscale: bool = True
    block_size: int = 5
    p1_factor: int = 8
    p2_factor: int = 32
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1
    pre_filter_cap: int = 63
    min_disparity: int = 0
    pad_left: bool = True
    wls: bool = False
    wls_lambda: float = 8000.0
    wls_sigma_color: float = 1.5
    wls_right_scale: float = 0.5

    def __post_init__(self) -> None:
        checks = [
            (0.0 < self.scale <= 1.0, "scale", "a value in (0, 1]"),
            (self.block_size % 2 == 1 and 1 <= self.block_size <= 11, "block_size", "an odd integer 1..11"),
            (0 <= self.p1_factor < self.p2_factor, "p1_factor/p2_factor", "0 <= p1_factor < p2_factor"),
            (0 <= self.uniqueness_ratio <= 100, "uniqueness_ratio", "0..100"),
            (self.speckle_window_size >= 0 and self.speckle_range >= 0, "speckle_*", "non-negative values"),
            (1 <= self.pre_filter_cap <= 63, "pre_filter_cap", "1..63"),
            (self.wls_lambda > 0 and self.wls_sigma_color > 0, "wls_lambda/wls_sigma_color", "positive values"),
            (0.0 < self.wls_right_scale <= 1.0, "wls_right_scale", "a value in (0, 1]"),
        ]
        for ok, name, accepted in checks:
            if not ok:
                raise ValueError(f"disparity.{name}: got {getattr(self, name.split('/')[0], None)!r}, expected {accepted}")


PRESETS: dict[str, DisparityConfig] = {
    "fast": DisparityConfig(scale=0.5, block_size=5, wls=False),
    "accurate": DisparityConfig(scale=1.0, block_size=5, wls=True),
}


def preset(name: str) -> DisparityConfig:
    """The named preset; a wrong name lists the valid ones."""
    if name not in PRESETS:
        raise ValueError(f"disparity preset {name!r}: expected one of {', '.join(PRESETS)}")
    return PRESETS[name]


@dataclass(frozen=True, eq=False)
class DisparityMap:
    """A disparity map on the full-resolution rectified left grid.

    Attributes:
        disparity_px: (H, W) float32 disparity in pixels; NaN where there is no estimate (after
            WLS: filled and smoothed, the map ``stereo disparity`` writes).
        confidence: (H, W) float32 in 0..1 (WLS confidence), or None when not computed.
        step_px: disparity quantisation in pixels (1/16 at full resolution).
        max_disparity_px: upper end of the searched range (pixels).
        matched_px: (H, W) float32 SGBM's own disparity before the WLS filter (NaN = no match),
            None when no filter ran. Depth per object is measured on it (``measured_px``): WLS
            pulls a thin trunk's disparity towards the background around it (on synthgen scenes
            20 of 57 trunks more than 2 % too far, against 2 of 57 from the matches).
    """

    disparity_px: np.ndarray
    confidence: np.ndarray | None
    step_px: float
    max_disparity_px: float
    matched_px: np.ndarray | None = None

    @property
    def measured_px(self) -> np.ndarray:
        """The disparity that measurements use: the matches themselves, never filled values."""
        return self.disparity_px if self.matched_px is None else self.matched_px


def num_disparities(max_disparity_px: float, min_disparity_px: int = 0) -> int:
    """SGBM's ``numDisparities``: the range min..max rounded up to a multiple of 16 (>= 16)."""
    span = max(1.0, float(max_disparity_px) - float(min_disparity_px) + 1.0)
    return int(16 * math.ceil(span / 16.0))


def search_range(geometry: StereoGeometry, image_width: int, *, max_disparity_px: float | None = None,
                 min_depth_m: float = 1.0) -> float:
    """The largest disparity to search (full-resolution pixels), per SPEC.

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
        raw: (H, W) int16 output of ``StereoSGBM.compute`` or of the WLS filter (disparity x 16).
        min_disparity, n_disparities: the matcher's search range; values outside it (SGBM's
            ``(min - 1) * 16`` marker, WLS overflow) are invalid.

    Returns:
        (H, W) float32 disparity in pixels.
    """
    assert raw.dtype == np.int16, f"expected SGBM's int16 output, got {raw.dtype}"
    disparity = raw.astype(np.float32) / 16.0
    invalid = (raw < min_disparity * 16) | (raw > (min_disparity + n_disparities) * 16)
    disparity[invalid] = np.nan
    return disparity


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


def _right_disparity(matcher, config: DisparityConfig, left: np.ndarray, right: np.ndarray,
                     max_disparity_px: float, channels: int) -> np.ndarray:
    """The right view's fixed-point disparity for WLS, at ``wls_right_scale`` then resized back."""
    if config.wls_right_scale >= 1.0:
        return cv2.ximgproc.createRightMatcher(matcher).compute(right, left)
    h, w = left.shape[:2]
    size = (max(16, round(w * config.wls_right_scale)), max(16, round(h * config.wls_right_scale)))
    factor = w / size[0]
    small = create_matcher(config, int(math.floor(matcher.getMinDisparity() / factor)),
                           num_disparities(max_disparity_px / factor), channels)
    raw = cv2.ximgproc.createRightMatcher(small).compute(cv2.resize(right, size, interpolation=cv2.INTER_AREA),
                                                         cv2.resize(left, size, interpolation=cv2.INTER_AREA))
    # Fixed-point values scale with the grid; invalid markers stay far outside any valid range.
    scaled = np.clip(raw.astype(np.float32) * np.float32(factor), -32768, 32767)
    return cv2.resize(scaled, (w, h), interpolation=cv2.INTER_NEAREST).astype(np.int16)


def compute_disparity(left: np.ndarray, right: np.ndarray, config: DisparityConfig,
                      max_disparity_px: float) -> DisparityMap:
    """Disparity of the left view of a rectified pair.

    Args:
        left, right: (H, W, 3) BGR or (H, W) grey uint8 rectified images of one size.
        config: matcher parameters (see ``PRESETS``).
        max_disparity_px: largest disparity to search, full-resolution pixels (``search_range``).

    Returns:
        The disparity (and, with WLS, confidence) on the input grid.
    """
    assert left.shape == right.shape, "the io layer checks that both views have one size"
    h, w = left.shape[:2]
    if config.grayscale and left.ndim == 3:
        left, right = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY), cv2.cvtColor(right, cv2.COLOR_BGR2GRAY)
    small_size = (max(16, round(w * config.scale)), max(16, round(h * config.scale)))
    if small_size != (w, h):
        left = cv2.resize(left, small_size, interpolation=cv2.INTER_AREA)
        right = cv2.resize(right, small_size, interpolation=cv2.INTER_AREA)
    sx = small_size[0] / w
    min_d = int(math.floor(config.min_disparity * sx))
    n_d = num_disparities(max_disparity_px * sx, min_d)
    pad = max(0, min_d + n_d) if config.pad_left else 0
    if pad:
        left = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        right = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    channels = 1 if left.ndim == 2 else left.shape[2]
    matcher = create_matcher(config, min_d, n_d, channels)
    raw = matcher.compute(left, right)
    confidence = matched = None
    if config.wls:
        raw_right = _right_disparity(matcher, config, left, right, max_disparity_px * sx, channels)
        wls = cv2.ximgproc.createDisparityWLSFilter(matcher)
        wls.setLambda(config.wls_lambda)
        wls.setSigmaColor(config.wls_sigma_color)
        matched = disparity_from_sgbm(np.ascontiguousarray(raw[:, pad:]), min_d, n_d)
        raw = wls.filter(raw, left, disparity_map_right=raw_right)
        confidence = wls.getConfidenceMap()[:, pad:] / np.float32(255.0)
    disparity = disparity_from_sgbm(np.ascontiguousarray(raw[:, pad:]), min_d, n_d)
    if small_size != (w, h):
        disparity = _upsample(disparity, (w, h)) / np.float32(sx)
        if matched is not None:
            matched = _upsample(matched, (w, h)) / np.float32(sx)
        if confidence is not None:
            confidence = cv2.resize(confidence, (w, h), interpolation=cv2.INTER_LINEAR)
    return DisparityMap(disparity_px=disparity, confidence=confidence, step_px=1.0 / 16.0 / sx,
                        max_disparity_px=float(max_disparity_px), matched_px=matched)

