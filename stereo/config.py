"""The stereo configuration: a preset plus YAML and command-line overrides.

Precedence (STYLE): command line > YAML file > the chosen preset > dataclass defaults. The
preset (``fast`` or ``accurate``) fills the ``disparity`` section; a YAML file may change any of
its keys, e.g. ``disparity: {block_size: 7}`` or ``disparity: {completion: {segment_px: 16}}``
(nested sections are merged key by key). ``configs/stereo/default.yaml`` lists every key.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Literal

from synthloc.config import from_dict, read_config_file, to_dict

from .disparity import DisparityConfig, preset
from .localize import LocalizeConfig

DEFAULT_PRESET = "accurate"


@dataclass(frozen=True)
class RectifyConfig:
    """Rectification parameters.

    Attributes:
        alpha: stereoRectify's free scaling: 0 keeps only valid pixels (zoomed in), 1 keeps every
            source pixel (black borders), -1 is OpenCV's default.
    """

    alpha: float = 0.0

    def __post_init__(self) -> None:
        if not (self.alpha == -1 or 0.0 <= self.alpha <= 1.0):
            raise ValueError(f"rectify.alpha {self.alpha}: expected a value in 0..1, or -1 for OpenCV's default")


@dataclass(frozen=True)
class StereoConfig:
    """Everything ``stereo disparity`` and ``stereo localize`` can be told.

    Attributes:
        preset: the disparity preset the ``disparity`` section starts from.
        max_disparity_px: largest disparity searched (pixels); None: from ``min_depth_m``.
        min_depth_m: nearest depth to resolve when ``max_disparity_px`` is None (SPEC default 1 m).
        rectify, disparity, localize: the sections.
    """

    preset: Literal["fast", "accurate"] = DEFAULT_PRESET
    max_disparity_px: float | None = None
    min_depth_m: float = 1.0
    rectify: RectifyConfig = field(default_factory=RectifyConfig)
    disparity: DisparityConfig = field(default_factory=lambda: preset(DEFAULT_PRESET))
    localize: LocalizeConfig = field(default_factory=LocalizeConfig)

    def __post_init__(self) -> None:
        if not self.min_depth_m > 0:
            raise ValueError(f"min_depth_m {self.min_depth_m}: expected a positive depth in metres")
        if self.max_disparity_px is not None and not self.max_disparity_px > 0:
            raise ValueError(f"max_disparity_px {self.max_disparity_px}: expected a positive number of pixels")


def _merged(base: dict, override: dict) -> dict:
    """``base`` with ``override``'s keys, nested sections merged key by key (not replaced)."""
    out = dict(base)
    for key, value in override.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_stereo_config(path: str | os.PathLike | None = None, *, preset_name: str | None = None,
                       max_disparity_px: float | None = None, min_depth_m: float | None = None,
                       depth: str | None = None) -> StereoConfig:
    """Resolve the configuration from an optional YAML file and command-line values.

    Args:
        path: YAML file with any of StereoConfig's keys, or None.
        preset_name: ``--preset`` (overrides the file's ``preset``).
        max_disparity_px: ``--max-disparity`` (overrides the file's search range).
        min_depth_m: ``--min-depth`` (overrides the file's, and drops its ``max_disparity_px``).
        depth: ``--depth`` (overrides the file's ``localize.depth``).

    Raises:
        FileNotFoundError, ValueError: unreadable file, unknown key (the valid ones are listed),
            bad value; messages name the file.
    """
    data = read_config_file(path) if path is not None else {}
    where = f"config file {path}" if path is not None else "config"
    try:
        name = preset_name or data.get("preset", DEFAULT_PRESET)
        disparity = data.get("disparity") or {}
        if not isinstance(disparity, dict):
            raise ValueError(f"disparity: expected a mapping, got {disparity!r}")
        data["preset"] = name
        data["disparity"] = _merged(to_dict(preset(name)), disparity)
        if min_depth_m is not None:
            data["min_depth_m"] = min_depth_m
            data["max_disparity_px"] = None
        if max_disparity_px is not None:
            data["max_disparity_px"] = max_disparity_px
        if depth is not None:
            localize = data.get("localize") or {}
            if not isinstance(localize, dict):
                raise ValueError(f"localize: expected a mapping, got {localize!r}")
            data["localize"] = {**localize, "depth": depth}
        return from_dict(StereoConfig, data, where="config")
    except ValueError as e:
        raise ValueError(f"{where}: {e}" if path is not None else str(e)) from None
