"""Every stereo config class, and how a configuration is resolved (``load_stereo_config``).

Precedence (``synthloc.config``): dataclass defaults < the chosen preset < the YAML file <
command-line flags (``--preset``, ``--max-disparity``, ``--min-depth``, ``--depth``, then each
``--set KEY=VALUE``). The preset (``fast`` or ``accurate``, ``PRESETS``) fills the ``disparity``
section; a YAML file may change any of its keys, e.g. ``disparity: {block_size: 7}`` or
``disparity: {completion: {segment_px: 16}}`` (nested sections are merged key by key).
``configs/stereo/default.yaml`` lists every key. The sections: ``rectify`` (``RectifyConfig``),
``disparity`` (``DisparityConfig`` with its ``completion``, ``CompletionConfig``), ``localize``
(``LocalizeConfig``) and ``ground`` (``GroundFitConfig``, the ground-plane fit of ``stereo
ground`` and of ``--depth ground/auto`` without ``--ground``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

from synthloc.config import (Config, Each, Fraction, NonNegative, OneOf, Positive, Range, Satisfies, load_config,
                             require, setting, setting_from, to_dict)

DEFAULT_PRESET = "accurate"
DEPTH_POLICIES = ("stereo", "mono", "ground", "auto")


@dataclass(frozen=True)
class RectifyConfig(Config):
    """Rectification parameters.

    Attributes:
        alpha: stereoRectify's free scaling: 0 keeps only valid pixels (zoomed in), 1 keeps every
            source pixel (black borders), -1 is OpenCV's default.
    """

    alpha: float = setting(0.0, Satisfies(lambda a: a == -1 or 0.0 <= a <= 1.0,
                                          "a value in [0, 1], or -1 for OpenCV's default"))


@dataclass(frozen=True)
class CompletionConfig(Config):
    """Parameters of the plane completion (one set for every scene; see ``complete``).

    Attributes:
        segment_px: superpixel size in pixels (the side of an average superpixel).
        max_pixels: larger images are completed on a grid of at most this many pixels (their
            matches are kept as they are; the fills are smooth planes, so a coarser grid only
            moves where one plane gives way to another, by a pixel or two).
        max_segments: at most this many superpixels: larger images get larger superpixels, so
            that each keeps enough matches to fit a plane on the fitting grid and the cost of
            handing planes on stays bounded.
        max_segment_pixels: superpixels are computed on a copy at most this large.
        support_fraction: a plane is supported when its inliers cover this share of its area.
        min_support_px: and at least this many pixels.
        inlier_px: a match within this distance of a plane is its inlier (and "on the plane").
        occlusion_step_px: a hole is occluded when the match right of it is this much nearer.
        max_fit_points: the plane fits use at most about this many matches (an even subsample).
    """

    segment_px: int = setting(12, Range(4, 200))
    max_pixels: int = setting(700_000, Range(1000))
    max_segments: int = setting(4000, Range(16))
    max_segment_pixels: int = setting(300_000, Range(10_000))
    support_fraction: float = setting(0.3, Range(0.0, 1.0, low_open=True))
    min_support_px: int = setting(12, Range(3))
    inlier_px: float = setting(1.0, Positive())
    occlusion_step_px: float = setting(1.0, NonNegative())
    max_fit_points: int = setting(100_000, Range(1000))


@dataclass(frozen=True)
class DisparityConfig(Config):
    """Matcher, filter and completion parameters; ``PRESETS`` holds the named ones.

    Attributes:
        scale: matching resolution relative to the input, in (0, 1] (0.5 = half size).
        mode: SGBM mode, one of ``SGBM_MODES``.
        grayscale: match on grey images (on the development pairs grey wins over colour at
            SGBM's P1/P2 scaling, and costs three quarters of the time).
        block_size: matched block size in pixels (odd, 1..11).
        p1_factor, p2_factor: smoothness penalties P = factor * channels * block_size^2.
        uniqueness_ratio: percent margin the best cost must win by.
        speckle_window_size: largest speckle (pixels) removed; 0 disables the filter.
        speckle_range: largest disparity step (pixels) inside one speckle region.
        disp12_max_diff: SGBM's own left-right check tolerance in pixels; -1 disables it.
        pre_filter_cap: clipping of the x-derivative prefilter (15, OpenCV's default: a tighter clip
            is more robust to exposure differences between the views; 63 lost on every development pair).
        min_disparity: smallest disparity searched (full-resolution pixels).
        pad_left: pad the pair on the left by the search range so the left border gets estimates.
        lr_check: match the right view too and keep only matches both views agree on.
        lr_tolerance_px: largest left-right disagreement of a kept match (matching-grid pixels).
        complete: fill every pixel from slanted planes per superpixel (``stereo.completion``);
            off: the filtered matches only, NaN elsewhere.
        completion: the completion's parameters.
    """

    scale: float = setting(1.0, Range(0.0, 1.0, low_open=True))
    mode: Literal["sgbm", "hh", "3way", "hh4"] = "3way"
    grayscale: bool = True
    block_size: int = setting(3, Range(1, 11), Satisfies(lambda v: v % 2 == 1, "an odd size"))
    p1_factor: int = setting(8, NonNegative())
    p2_factor: int = 32
    uniqueness_ratio: int = setting(10, Range(0, 100))
    speckle_window_size: int = setting(100, NonNegative())
    speckle_range: int = setting(2, NonNegative())
    disp12_max_diff: int = 1
    pre_filter_cap: int = setting(15, Range(1, 63))
    min_disparity: int = 0
    pad_left: bool = True
    lr_check: bool = True
    lr_tolerance_px: float = setting(1.0, NonNegative())
    complete: bool = True
    completion: CompletionConfig = setting_from(CompletionConfig)

    def rules(self) -> None:
        require(self.p1_factor < self.p2_factor, "p2_factor", self.p2_factor,
                f"a value above p1_factor ({self.p1_factor})")


PRESETS: dict[str, DisparityConfig] = {
    "fast": DisparityConfig(scale=0.5),
    "accurate": DisparityConfig(scale=1.0),
}


def preset(name: str) -> DisparityConfig:
    """The named preset; a wrong name lists the valid ones."""
    if name not in PRESETS:
        raise ValueError(f"disparity preset {name!r}: expected one of {', '.join(PRESETS)}")
    return PRESETS[name]


@dataclass(frozen=True)
class LocalizeConfig(Config):
    """Parameters of the 3D attachment.

    Attributes:
        erosion_fraction: erosion radius as a fraction of the mask's median row width.
        max_erosion_px: upper bound of that radius in pixels.
        min_confidence: smallest confidence (0..1) of a usable pixel; ignored without a confidence
            map.
        min_confident_share: a detection is measured on its most confident pixels that cover at
            least this share of its sampling region (``_most_confident``).
        auto_min_confidence: with ``depth: auto``, the smallest confidence of a stereo pixel
            (0.75: a match, ``stereo.completion.CONFIDENCE``): a detection without enough
            matches falls back to the other sources instead of the completed values.
        min_pixels: fewest inlier pixels for a measurement.
        outlier_mad: inlier band in robust standard deviations around the median depth.
        base_band_fraction: share of the mask's rows, from the bottom, that estimate the base.
        breast_height_m: height above the base where the diameter is measured.
        min_depth_m, max_depth_m: depths outside this range are reported ``out_of_range``.
        box_inner_fraction: (width, height) share of a box sampled for box-only detections.
        refine: refine the inliers' disparity photometrically (needs the rectified images).
        refine_iterations: most Gauss-Newton iterations of that refinement.
        depth: which depth places a detection: ``stereo``, ``mono``, ``ground`` or ``auto``
            (stereo, else the first source of ``fallback_order`` with a depth).
        fallback_order: the sources ``auto`` tries, in order, where stereo fails.
    """

    erosion_fraction: float = setting(0.15, Range(0.0, 0.5, high_open=True))
    max_erosion_px: int = setting(6, NonNegative())
    min_confidence: float = setting(0.2, Fraction())
    min_confident_share: float = setting(0.25, Fraction())
    auto_min_confidence: float = setting(0.75, Fraction())
    min_pixels: int = setting(15, Range(1))
    outlier_mad: float = setting(3.0, Positive())
    base_band_fraction: float = setting(0.1, Range(0.0, 1.0, low_open=True))
    breast_height_m: float = setting(1.3, Positive("m"))
    min_depth_m: float = setting(0.1, Positive("m"))
    max_depth_m: float = 500.0
    box_inner_fraction: tuple[float, float] = setting((0.5, 0.8), Each(Range(0.0, 1.0, low_open=True)))
    refine: bool = True
    refine_iterations: int = setting(10, Range(1))
    depth: str = setting("stereo", OneOf(*DEPTH_POLICIES))
    fallback_order: tuple[str, ...] = setting(("ground", "mono"), Each(OneOf("ground", "mono")), Satisfies(
        lambda v: len(v) >= 1 and len(set(v)) == len(v), "a list of ground and/or mono, each once"))

    def rules(self) -> None:
        require(self.min_depth_m < self.max_depth_m, "max_depth_m", self.max_depth_m,
                f"a depth above min_depth_m ({self.min_depth_m})")


@dataclass(frozen=True)
class GroundFitConfig(Config):
    """Parameters of ``fit_ground_plane``.

    Attributes:
        lower_fraction: share of the image rows, from the bottom, whose points may be ground.
        max_points: the lower part is sampled on a regular grid of about this many pixels.
        max_depth_m: points farther than this are left out (their depth is least certain).
        inlier_m, inlier_rel: a point is an inlier within inlier_m + inlier_rel * Z of the
            plane (stereo depth errors grow with Z).
        iterations: RANSAC hypotheses.
        max_tilt_deg: the plane's normal lies within this of the camera's down axis.
        min_inliers: fewest inliers (and share of the sampled points, ``min_inlier_fraction``)
            of an accepted plane.
        seed: RANSAC's random generator (a fit is reproducible).
    """

    lower_fraction: float = setting(0.5, Range(0.0, 1.0, low_open=True))
    max_points: int = setting(6000, Range(3))
    max_depth_m: float = setting(30.0, Positive("m"))
    inlier_m: float = setting(0.03, Positive("m"))
    inlier_rel: float = setting(0.005, NonNegative())
    iterations: int = setting(256, Range(1))
    max_tilt_deg: float = setting(30.0, Range(0, 90, low_open=True, high_open=True, unit="degrees"))
    min_inliers: int = setting(200, Range(3))
    min_inlier_fraction: float = setting(0.15, Fraction())
    seed: int = setting(0, NonNegative())


@dataclass(frozen=True)
class StereoConfig(Config):
    """Everything ``stereo disparity``, ``localize``, ``ground`` and ``depth-labels`` can be told.

    Attributes:
        preset: the disparity preset the ``disparity`` section starts from.
        max_disparity_px: largest disparity searched (pixels); None: from ``min_depth_m``.
        min_depth_m: nearest depth to resolve when ``max_disparity_px`` is None (default 1 m).
        rectify, disparity, localize, ground: the sections.
    """

    preset: Literal["fast", "accurate"] = DEFAULT_PRESET
    max_disparity_px: float | None = setting(None, Positive("pixels"))
    min_depth_m: float = setting(1.0, Positive("m"))
    rectify: RectifyConfig = setting_from(RectifyConfig)
    disparity: DisparityConfig = setting_from(lambda: preset(DEFAULT_PRESET))
    localize: LocalizeConfig = setting_from(LocalizeConfig)
    ground: GroundFitConfig = setting_from(GroundFitConfig)


# Command-line flags of the stereo commands and the config keys they set.
FLAG_KEYS = {"preset": "preset", "max_disparity": "max_disparity_px", "min_depth": "min_depth_m",
             "depth": "localize.depth"}


def _preset_values(data: Mapping[str, Any]) -> dict[str, Any]:
    """The ``disparity`` section of the preset the file or ``--preset`` chose."""
    name = data.get("preset", DEFAULT_PRESET)
    if not isinstance(name, str) or name not in PRESETS:
        return {}  # the loader reports the bad preset name on its ``preset`` key
    return {"disparity": to_dict(PRESETS[name])}


def load_stereo_config(path: str | os.PathLike | None = None, *, preset_name: str | None = None,
                       max_disparity_px: float | None = None, min_depth_m: float | None = None,
                       depth: str | None = None, sets: Iterable[str] = ()) -> StereoConfig:
    """Resolve the configuration from an optional YAML file and command-line values.

    Args:
        path: YAML file with any of StereoConfig's keys, or None.
        preset_name: ``--preset`` (overrides the file's ``preset``).
        max_disparity_px: ``--max-disparity`` (overrides the file's search range).
        min_depth_m: ``--min-depth`` (overrides the file's, and drops its ``max_disparity_px``).
        depth: ``--depth`` (overrides the file's ``localize.depth``).
        sets: ``--set KEY=VALUE`` items, applied last.

    Raises:
        FileNotFoundError, ValueError: unreadable file, unknown key (the valid ones are listed),
            bad value; messages name the file when the file is at fault.
    """
    flags = {"preset": preset_name, "max_disparity_px": max_disparity_px, "min_depth_m": min_depth_m,
             "localize.depth": depth}
    cleared = [("max_disparity_px", None)] if min_depth_m is not None and max_disparity_px is None else []
    names = {key: "--" + dest.replace("_", "-") for dest, key in FLAG_KEYS.items()}
    return load_config(StereoConfig, path, flags, sets=[*cleared, *sets], preset=_preset_values, flags=names)
