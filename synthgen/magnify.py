"""The bound on background magnification (``background.max_magnification``).

A background is scaled to cover the image, then zoomed: one pixel of the file becomes
``cover_scale * zoom`` output pixels each way. A narrow crop beside a trunk that must cover a
whole frame becomes a blur of a few source pixels; the bound keeps such backgrounds out of a run
and caps the zoom of the others. Both depend on the files' sizes and the config alone, so the
images stay the same for any ``--workers`` and ``--shard``.
"""

from __future__ import annotations

import dataclasses
import logging

from .config import GenerateConfig
from .sources import Sources

log = logging.getLogger(__name__)


def cover_scale(size_wh: tuple[int, int], width: int, height: int) -> float:
    """Output pixels per background pixel (each way) that just cover ``width x height``."""
    return max(width / size_wh[0], height / size_wh[1])


def capped_zoom(zoom: float, size_wh: tuple[int, int], width: int, height: int, bound: float | None) -> float:
    """``zoom``, lowered where it would magnify a ``size_wh`` background past ``bound`` (None: no bound).

    Never below 1: the backgrounds ``usable_backgrounds`` keeps need no more than the bound to cover.
    """
    if bound is None:
        return zoom
    return max(1.0, min(zoom, bound / cover_scale(size_wh, width, height)))


def usable_backgrounds(sources: Sources, config: GenerateConfig, width: int, height: int,
                       folder: str = "--backgrounds") -> Sources:
    """``sources`` without the backgrounds that must be magnified past the bound to cover the grid.

    Args:
        sources: loaded inputs (``background_sizes`` measured).
        config: ``background.max_magnification`` (None: ``sources`` unchanged).
        width, height: the grid the images are drawn on.
        folder: the backgrounds' folder, for messages.

    Raises:
        ValueError: every background is too small.
    """
    bound = config.background.max_magnification
    if bound is None:
        return sources
    keep = [k for k, size in enumerate(sources.background_sizes) if cover_scale(size, width, height) <= bound]
    if len(keep) == len(sources.backgrounds):
        return sources
    need = f"{width / bound:.0f}x{height / bound:.0f} px"
    if not keep:
        largest = max(sources.background_sizes, key=lambda s: min(s[0] * height, s[1] * width))
        raise ValueError(f"background.max_magnification {bound:g}: every background of {folder} is smaller than "
                         f"{need} (the largest is {largest[0]}x{largest[1]}) and would be magnified more to cover "
                         f"{width}x{height}: expected larger backgrounds, a smaller --size, or a higher bound")
    dropped = [sources.backgrounds[k].name for k in range(len(sources.backgrounds)) if k not in set(keep)]
    log.warning("background.max_magnification %g: %d of %d backgrounds are smaller than %s and are left out: %s",
                bound, len(dropped), len(sources.backgrounds), need,
                ", ".join(dropped[:5]) + (" ..." if len(dropped) > 5 else ""))
    return dataclasses.replace(sources, backgrounds=tuple(sources.backgrounds[k] for k in keep),
                               background_sizes=tuple(sources.background_sizes[k] for k in keep))
