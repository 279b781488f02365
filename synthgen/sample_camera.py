"""Items of the camera placement mode (``placement.mode: camera``, always with ``--stereo``).

Each item draws a depth Z, a real height and width (``size_m``) and the usual rotation, flip,
appearance and blend; its pixel size is ``f * size / Z`` and its base stands on the ground row
of Z (``camera.base_edge_row``, which makes Z exact for that row). An item whose top and bottom
would leave the frame by more than half of ``max_truncation`` is moved farther away. Items are
then painted far to near by their final Z, each placed at a drawn column. ``--stereo`` then
draws the far plane's depth and the two cameras' differences (``sample_stereo``), last, so
that a stereo run's left layout is that of the same config in mono camera mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .camera import Rig, base_edge_row
from .compose import Layer, prepare_layer
from .config import GenerateConfig, PasteConfig, RealSizeConfig
from .draws import MAX_FITS, canvas_factor, sample_appearance, sample_blend, sample_source
from .footprint import footprint_box
from .placement import Occupancy, place
from .recipe import AppearanceRecipe, BlendRecipe, ItemRecipe, LayerRecipe, StereoRecipe
from .sources import Cutout, Sources
from .splits import Pool

_FARTHER = 1.25  # depth factor of each round of moving a layer that is too large farther away


@dataclass(frozen=True)
class _CameraDraft:
    """An item's random choices under the camera model, before its depth is final."""

    kind: Literal["object", "distractor"]
    category_id: int
    source: Cutout
    source_index: int
    depth_m: float
    height_m: float
    width_m: float | None  # None: the width follows the cutout's aspect ratio times ``aspect``
    aspect: float
    flip: bool
    rotation_deg: float
    appearance: AppearanceRecipe
    blend: BlendRecipe


def _sample_camera_draft(rng: np.random.Generator, kind: Literal["object", "distractor"], category_id: int,
                         source: Cutout, index: int, paste: PasteConfig, size: RealSizeConfig,
                         config: GenerateConfig) -> _CameraDraft:
    depth = float(rng.uniform(*config.scene.depth_range_m))
    height_m = float(rng.uniform(*size.height_range_m))
    width_m = float(rng.uniform(*size.width_range_m)) if size.width_range_m is not None else None
    jitter = math.log1p(paste.aspect_jitter)
    aspect = math.exp(rng.uniform(-jitter, jitter))
    rotation = float(rng.uniform(-paste.rotation_deg, paste.rotation_deg))
    flip = bool(rng.random() < paste.flip_probability)
    appearance = sample_appearance(rng, config.appearance)
    blend = sample_blend(rng, config.blending)
    return _CameraDraft(kind, category_id, source, index, depth, height_m, width_m, aspect, flip, rotation,
                        appearance, blend)


def _camera_layer(draft: _CameraDraft, depth_m: float, rig: Rig) -> tuple[LayerRecipe, float]:
    """The layer recipe of a draft at depth Z, and the object's true width in metres."""
    h0, w0 = draft.source.premultiplied_bgra.shape[:2]
    f = rig.focal_px
    height_px = f * draft.height_m / depth_m
    if draft.width_m is not None:  # the cutout's median row width becomes f * W / Z
        width_px = f * draft.width_m / depth_m * (w0 / draft.source.median_width_px)
    else:
        width_px = height_px * (w0 / h0) * draft.aspect
    layer = LayerRecipe(draft.source_index, max(1, round(width_px)), max(2, round(height_px)), draft.flip,
                        draft.rotation_deg, draft.appearance, draft.blend)
    width_m = draft.source.median_width_px * (layer.width_px / w0) * depth_m / f  # of the rounded size
    return layer, width_m


@dataclass(frozen=True)
class CameraFit:
    """A camera draft at its final depth (``fit_camera``).

    Attributes:
        recipe: the layer's recipe at that depth.
        layer: the prepared layer.
        depth_m: the final depth Z (exact for ``bottom_row``).
        bottom_row: the pixel row the item stands on (may lie below the image).
        width_m: the object's true width at the rounded pixel size.
    """

    recipe: LayerRecipe
    layer: Layer
    depth_m: float
    bottom_row: int
    width_m: float


def fit_camera(draft: _CameraDraft, config: GenerateConfig, rig: Rig) -> CameraFit | None:
    """Depth, base row and layer of a draft, moved farther until it is no wider than the frame
    and at most half of ``max_truncation`` of it leaves the frame at the top and bottom.

    Returns:
        the fitted draft, or None when nothing of the cutout is left above the threshold.
    """
    t = config.placement.max_truncation
    depth = draft.depth_m
    size, _ = _camera_layer(draft, depth, rig)  # pixel size is f * size / Z: bound it before drawing
    depth /= canvas_factor(size.width_px, size.height_px, draft.rotation_deg, rig.width, rig.height)
    for attempt in range(MAX_FITS):
        bottom_row, depth = base_edge_row(rig, depth)
        layer, width_m = _camera_layer(draft, depth, rig)
        prepared = prepare_layer(draft.source.pyramid, layer)
        footprint = prepared.footprint
        if not footprint.any():
            return None
        row0, row1, col0, col1 = footprint_box(footprint)
        y = bottom_row - row1
        profile = footprint.sum(axis=1)
        outside = profile[: max(0, -y)].sum() + profile[max(0, rig.height - y):].sum()
        fits = outside <= 0.5 * t * profile.sum() and col1 - col0 + 1 <= rig.width
        if fits or attempt == MAX_FITS - 1:
            return CameraFit(layer, prepared, depth, bottom_row, width_m)
        depth *= max(_FARTHER, (col1 - col0 + 1) / rig.width)  # smaller, and its base nearer the horizon
    raise AssertionError("unreachable")


def sample_camera_items(rng: np.random.Generator, kinds: list[str], config: GenerateConfig, sources: Sources,
                         pool: Pool, category_p: np.ndarray, rig: Rig) -> tuple[list[ItemRecipe], list[Layer]]:
    """The camera model's items (see ``placement.mode: camera``), far to near."""
    drafts = []
    for kind in kinds:
        category_id, source_index, source, paste = sample_source(rng, kind, config, sources, pool, category_p)
        size = config.distractors.size_m if kind == "distractor" else \
            config.objects.size_of(sources.categories[category_id - 1])
        drafts.append(_sample_camera_draft(rng, kind, category_id, source, source_index, paste, size, config))
    fitted = [(draft, fit) for draft in drafts if (fit := fit_camera(draft, config, rig)) is not None]
    fitted.sort(key=lambda pair: -pair[1].depth_m)  # far to near by the final depth (stable)
    occupancy = Occupancy(rig.width, rig.height)
    items, layers = [], []
    for draft, fit in fitted:
        position = place(rng, fit.layer.footprint, occupancy, config.placement, fit.bottom_row)
        if position is None:
            continue
        occupancy.add(fit.layer.footprint, *position)
        items.append(ItemRecipe(draft.kind, draft.category_id, fit.recipe, *position, depth_m=fit.depth_m,
                                width_m=fit.width_m))
        layers.append(fit.layer)
    return items, layers


def sample_stereo(rng: np.random.Generator, config: GenerateConfig) -> StereoRecipe:
    """The far plane's depth and the two cameras' differences of one ``--stereo`` image."""
    camera = config.camera
    return StereoRecipe(
        far_depth_m=float(rng.uniform(*config.scene.far_depth_range_m)),
        right_gain=float(rng.uniform(*camera.gain_range)),
        right_blur_sigma=float(rng.uniform(*camera.blur_sigma_range)),
        noise_sigma_left=float(rng.uniform(*camera.noise_sigma_range)),
        noise_sigma_right=float(rng.uniform(*camera.noise_sigma_range)),
        noise_seed=int(rng.integers(2**63)))
