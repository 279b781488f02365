"""The per-image recipe: every random choice of one image, drawn first, rendered afterwards.

``sample_recipe`` draws from ``np.random.default_rng([seed, index])`` alone, so an image is the
same whichever worker or shard makes it. The recipe lists, in paint order (back to front),
each pasted item's source, transform, appearance, blend and position; rendering it
(``compose.prepare_layer`` + ``compose.render_image``) is a pure function of the recipe and the
loaded sources. Sampling needs the layers too (placement checks their footprints), so it
returns them alongside the recipe instead of making the renderer prepare them again.

In camera mode (``placement.mode: camera``, always with ``--stereo``) each item draws a depth
Z, a real height and width (``size_m``) and the usual rotation, flip, appearance and blend;
its pixel size is ``f * size / Z`` and its base stands on the ground row of Z
(``camera.base_edge_row``, which makes Z exact for that row). An item whose top and bottom
would leave the frame by more than half of ``max_truncation`` is moved farther away. Items
are then painted far to near by their final Z, each placed at a drawn column. ``--stereo``
then draws the far plane's depth and the two cameras' differences (``StereoRecipe``), last,
so that a stereo run's left layout is that of the same config in mono camera mode.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .camera import Rig, base_edge_row
from .compose import Layer, prepare_layer
from .config import BLEND_MODES, AppearanceConfig, BlendingConfig, GenerateConfig, PasteConfig, RealSizeConfig
from .placement import Occupancy, footprint_box, perspective_factor, place, sample_bottom_row
from .sources import Cutout, Sources
from .splits import Pool, split_of

_MAX_FITS = 8  # rounds of shrinking a layer that is too large for the image
_FARTHER = 1.25  # depth factor of each such round in camera mode
# A layer is first drawn at most this many times the canvas (its rotated box, each way); the
# rounds of shrinking then fit it exactly. Without the bound a 30:1 log would be drawn tens of
# thousands of pixels long before being shrunk (or exhaust memory).
_MAX_DRAWN = 2.0


@dataclass(frozen=True)
class BackgroundRecipe:
    """Which background and how it is cropped (see ``compose.render_background``)."""

    source: int
    zoom: float
    crop_x: float
    crop_y: float
    flip: bool


@dataclass(frozen=True)
class AppearanceRecipe:
    """Colour factors (1 = unchanged), hue shift in degrees, blur and noise (0 = none)."""

    brightness: float = 1.0
    contrast: float = 1.0
    saturation: float = 1.0
    hue_deg: float = 0.0
    blur_sigma: float = 0.0
    noise_sigma: float = 0.0
    noise_seed: int = 0


@dataclass(frozen=True)
class BlendRecipe:
    """Blend mode (one of ``BLEND_MODES``) and its parameters."""

    mode: str = "hard"
    feather_sigma: float = 0.0
    motion_length_px: int = 0
    motion_angle_deg: float = 0.0


@dataclass(frozen=True)
class LayerRecipe:
    """How one cutout becomes a layer, independent of where it is pasted.

    Attributes:
        source: index into ``Sources.cutouts`` (objects) or ``Sources.distractors``.
        width_px, height_px: size of the cutout's alpha box after scaling, before rotation.
        flip: mirror left-right.
        rotation_deg: counter-clockwise rotation about the centre.
    """

    source: int
    width_px: int
    height_px: int
    flip: bool
    rotation_deg: float
    appearance: AppearanceRecipe
    blend: BlendRecipe


@dataclass(frozen=True)
class ItemRecipe:
    """One pasted item: an annotated object (``category_id`` >= 1) or a distractor (0).

    ``x_px, y_px`` is the top-left of the layer array in the (left) image. Placed by the camera
    model, an item also has its depth Z and true width in metres (None otherwise).
    """

    kind: Literal["object", "distractor"]
    category_id: int
    layer: LayerRecipe
    x_px: int
    y_px: int
    depth_m: float | None = None
    width_m: float | None = None


@dataclass(frozen=True)
class StereoRecipe:
    """What ``--stereo`` draws beyond the left view: the background's far plane and the
    differences between the two cameras (see ``config.CameraConfig``)."""

    far_depth_m: float
    right_gain: float
    right_blur_sigma: float
    noise_sigma_left: float
    noise_sigma_right: float
    noise_seed: int


@dataclass(frozen=True)
class ImageRecipe:
    """Everything random about image ``index``; ``items`` are in paint order.

    ``width, height`` is the grid the items are placed on: the image, or with an unrectified
    ``--stereo`` pair the rectified canvas around it (``synthgen.unrectified``).
    """

    index: int
    width: int
    height: int
    split: str | None
    background: BackgroundRecipe
    items: tuple[ItemRecipe, ...]
    stereo: StereoRecipe | None = None
    jpeg_quality: int | None = None  # JPEG round trip of the finished image (``jpeg``), None = none


def image_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of image ``index``: depends on ``(seed, index)`` only."""
    return np.random.default_rng([int(seed), int(index)])


# ------------------------------------------------------------------------------- sampling
def sample_appearance(rng: np.random.Generator, config: AppearanceConfig) -> AppearanceRecipe:
    def factor(v: float) -> float:
        return float(rng.uniform(1.0 - v, 1.0 + v))

    brightness, contrast, saturation = factor(config.brightness), factor(config.contrast), factor(config.saturation)
    hue = float(rng.uniform(-config.hue_deg, config.hue_deg))
    blur = float(rng.uniform(*config.blur_sigma_range)) if rng.random() < config.blur_probability else 0.0
    noise = float(rng.uniform(*config.noise_sigma_range)) if rng.random() < config.noise_probability else 0.0
    return AppearanceRecipe(brightness, contrast, saturation, hue, blur, noise, int(rng.integers(2**63)))


def sample_blend(rng: np.random.Generator, config: BlendingConfig) -> BlendRecipe:
    weights = np.array([config.weights()[m] for m in BLEND_MODES], dtype=np.float64)
    mode = BLEND_MODES[int(rng.choice(len(BLEND_MODES), p=weights / weights.sum()))]
    sigma = float(rng.uniform(*config.feather_sigma_range))
    length = int(rng.integers(config.motion_length_range[0], config.motion_length_range[1] + 1))
    angle = float(rng.uniform(0.0, 180.0))
    if mode == "gaussian":
        return BlendRecipe(mode, feather_sigma=sigma)
    if mode == "motion":
        return BlendRecipe(mode, motion_length_px=length, motion_angle_deg=angle)
    return BlendRecipe(mode)


def category_probabilities(sources: Sources, config: GenerateConfig) -> np.ndarray:
    """Sampling probability of each category id - 1, from ``objects.category_weights``.

    Raises:
        ValueError: a weight names no category, or every weight is 0.
    """
    weights = config.objects.category_weights
    unknown = sorted(set(weights) - set(sources.categories))
    if unknown:
        raise ValueError(f"objects.category_weights names {unknown[0]!r}, which is no category "
                         f"(categories: {', '.join(sources.categories)})")
    w = np.array([weights.get(name, 1.0) for name in sources.categories], dtype=np.float64)
    if w.sum() <= 0:
        raise ValueError("objects.category_weights gives every category weight 0: expected one above 0")
    return w / w.sum()


def _sample_layer(rng: np.random.Generator, source: Cutout, index: int, paste: PasteConfig,
                  config: GenerateConfig, size_factor: float) -> LayerRecipe:
    h0, w0 = source.premultiplied_bgra.shape[:2]
    value = float(rng.uniform(*paste.height_range))
    height_px = (value * config.height if paste.height_mode == "fraction" else value) * size_factor
    jitter = math.log1p(paste.aspect_jitter)
    aspect = math.exp(rng.uniform(-jitter, jitter))
    width_px = height_px * (w0 / h0) * aspect
    rotation = float(rng.uniform(-paste.rotation_deg, paste.rotation_deg))
    flip = bool(rng.random() < paste.flip_probability)
    appearance = sample_appearance(rng, config.appearance)
    blend = sample_blend(rng, config.blending)
    factor = _canvas_factor(width_px, height_px, rotation, config.width, config.height)
    width_px, height_px = width_px * factor, height_px * factor
    return LayerRecipe(index, max(1, round(width_px)), max(2, round(height_px)), flip, rotation, appearance, blend)


def _canvas_factor(width_px: float, height_px: float, rotation_deg: float, width: int, height: int) -> float:
    """Scale factor (<= 1) that keeps a layer's rotated box within ``_MAX_DRAWN`` times the canvas.

    Args:
        width_px, height_px: the layer's size before rotation (pixels).
        rotation_deg: its rotation.
        width, height: the canvas (image or camera grid) in pixels.
    """
    c, s = abs(math.cos(math.radians(rotation_deg))), abs(math.sin(math.radians(rotation_deg)))
    box_w, box_h = width_px * c + height_px * s, width_px * s + height_px * c
    return min(1.0, _MAX_DRAWN * width / box_w, _MAX_DRAWN * height / box_h)


def _fit(source: Cutout, layer: LayerRecipe, config: GenerateConfig, bottom_row: int | None):
    """Prepare a layer, shrinking it until it fits the image (and the ground band's bounds).

    Returns:
        ``(layer recipe, layer or None when nothing is left above the threshold, bottom row)``.
    """
    width, height, t = config.width, config.height, config.placement.max_truncation
    for attempt in range(_MAX_FITS):
        prepared = prepare_layer(source.pyramid, layer)
        footprint = prepared.footprint
        if not footprint.any():
            return layer, None, bottom_row
        row0, row1, col0, col1 = footprint_box(footprint)
        box_h, box_w = row1 - row0 + 1, col1 - col0 + 1
        factor = min(1.0, width / box_w, height / box_h)
        if bottom_row is not None:
            # At most half the allowed truncation below the frame; shrink for the part above it.
            bottom_row = min(bottom_row, height - 1 + int(0.5 * t * box_h))
            y = bottom_row - row1
            profile = footprint.sum(axis=1)
            outside = profile[: max(0, -y)].sum() + profile[max(0, height - y):].sum()
            if outside > t * profile.sum():
                factor = min(factor, 0.97 * (bottom_row + 1) / ((1.0 - t) * box_h))
        if factor >= 1.0 or attempt == _MAX_FITS - 1:
            return layer, prepared, bottom_row  # the recipe always describes the layer returned
        layer = dataclasses.replace(layer, width_px=max(1, math.floor(layer.width_px * factor)),
                                    height_px=max(2, math.floor(layer.height_px * factor)))
    raise AssertionError("unreachable")


def _sample_source(rng: np.random.Generator, kind: str, config: GenerateConfig, sources: Sources, pool: Pool,
                   category_p: np.ndarray) -> tuple[int, int, Cutout, PasteConfig]:
    """An item's category id (0 for a distractor), source index, cutout and paste config."""
    if kind == "object":
        category_id = int(rng.choice(len(category_p), p=category_p)) + 1
        members = pool.cutouts_by_category[category_id - 1]
        source_index = int(members[rng.integers(len(members))])
        return category_id, source_index, sources.cutouts[source_index], config.objects
    source_index = int(pool.distractors[rng.integers(len(pool.distractors))])
    return 0, source_index, sources.distractors[source_index], config.distractors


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


def _fit_camera(draft: _CameraDraft, config: GenerateConfig, rig: Rig):
    """Depth, base row and layer of a draft, moved farther until it is no wider than the frame
    and at most half of ``max_truncation`` of it leaves the frame at the top and bottom.

    Returns:
        ``(layer recipe, layer, depth_m, base row, width_m)``, or None when nothing of the
        cutout is left above the threshold.
    """
    t = config.placement.max_truncation
    depth = draft.depth_m
    size, _ = _camera_layer(draft, depth, rig)  # pixel size is f * size / Z: bound it before drawing
    depth /= _canvas_factor(size.width_px, size.height_px, draft.rotation_deg, rig.width, rig.height)
    for attempt in range(_MAX_FITS):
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
        if fits or attempt == _MAX_FITS - 1:
            return layer, prepared, depth, bottom_row, width_m
        depth *= max(_FARTHER, (col1 - col0 + 1) / rig.width)  # smaller, and its base nearer the horizon
    raise AssertionError("unreachable")


def _sample_camera_items(rng: np.random.Generator, kinds: list[str], config: GenerateConfig, sources: Sources,
                         pool: Pool, category_p: np.ndarray, rig: Rig) -> tuple[list[ItemRecipe], list[Layer]]:
    """The camera model's items (see ``placement.mode: camera``), far to near."""
    drafts = []
    for kind in kinds:
        category_id, source_index, source, paste = _sample_source(rng, kind, config, sources, pool, category_p)
        size = config.distractors.size_m if kind == "distractor" else \
            config.objects.size_of(sources.categories[category_id - 1])
        drafts.append(_sample_camera_draft(rng, kind, category_id, source, source_index, paste, size, config))
    fitted = [(draft, fit) for draft in drafts if (fit := _fit_camera(draft, config, rig)) is not None]
    fitted.sort(key=lambda pair: -pair[1][2])  # far to near by the final depth (stable)
    occupancy = Occupancy(rig.width, rig.height)
    items, layers = [], []
    for draft, (layer, prepared, depth, bottom_row, width_m) in fitted:
        position = place(rng, prepared.footprint, occupancy, config.placement, bottom_row)
        if position is None:
            continue
        occupancy.add(prepared.footprint, *position)
        items.append(ItemRecipe(draft.kind, draft.category_id, layer, *position, depth_m=depth, width_m=width_m))
        layers.append(prepared)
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


def sample_jpeg_quality(rng: np.random.Generator, config: GenerateConfig) -> int | None:
    """The JPEG quality of one image, or None; drawn last, and not at all when it is off, so
    that turning it on changes nothing else about an image."""
    jpeg = config.jpeg
    if jpeg.probability <= 0 or rng.random() >= jpeg.probability:
        return None
    return int(rng.integers(jpeg.quality_range[0], jpeg.quality_range[1] + 1))


def check_category_sizes(sources: Sources, config: GenerateConfig) -> None:
    """Raises ValueError when ``objects.category_size_m`` names no category."""
    unknown = sorted(set(config.objects.category_size_m) - set(sources.categories))
    if unknown:
        raise ValueError(f"objects.category_size_m names {unknown[0]!r}, which is no category "
                         f"(categories: {', '.join(sources.categories)})")


def sample_recipe(index: int, config: GenerateConfig, sources: Sources, pools: dict[str | None, Pool],
                  category_p: np.ndarray, rig: Rig | None = None) -> tuple[ImageRecipe, list[Layer]]:
    """Draw image ``index``'s recipe and prepare its layers.

    Args:
        index: 0-based image index.
        config: the resolved run config.
        sources: loaded inputs.
        pools: the input files each split may use (``splits.make_pools``).
        category_p: ``category_probabilities(sources, config)``.
        rig: the camera model's grid and geometry; needed (and used) in camera mode only.

    Returns:
        ``(recipe, layers)``, layers in the recipe's paint order.
    """
    rng = image_rng(config.seed, index)
    width, height = (rig.width, rig.height) if config.uses_camera else (config.width, config.height)
    split = split_of(index, config.splits.fractions)
    pool = pools[split]
    bg = config.background
    background = BackgroundRecipe(
        source=int(pool.backgrounds[rng.integers(len(pool.backgrounds))]),
        zoom=float(rng.uniform(*bg.zoom_range)), crop_x=float(rng.random()), crop_y=float(rng.random()),
        flip=bool(rng.random() < bg.flip_probability))
    negative = rng.random() < config.objects.negative_fraction
    n_objects = 0 if negative else int(rng.integers(config.objects.min_count, config.objects.max_count + 1))
    n_distractors = 0
    if pool.distractors:
        n_distractors = int(rng.integers(config.distractors.min_count, config.distractors.max_count + 1))
    kinds = ["object"] * n_objects + ["distractor"] * n_distractors
    kinds = [kinds[i] for i in rng.permutation(len(kinds))]
    if config.uses_camera:
        assert rig is not None, "camera mode samples on a rig"
        items, layers = _sample_camera_items(rng, kinds, config, sources, pool, category_p, rig)
        stereo = sample_stereo(rng, config) if config.stereo else None
        return ImageRecipe(index, width, height, split, background, tuple(items), stereo,
                           sample_jpeg_quality(rng, config)), layers

    placement = config.placement
    ground = placement.mode == "ground"
    drafts = []
    for kind in kinds:
        category_id, source_index, source, paste_config = _sample_source(rng, kind, config, sources, pool, category_p)
        bottom_row = sample_bottom_row(rng, placement, height) if ground else None
        factor = perspective_factor(bottom_row, placement, height) if ground else 1.0
        layer = _sample_layer(rng, source, source_index, paste_config, config, factor)
        drafts.append((kind, category_id, source, layer, bottom_row))
    if ground:  # far (high in the frame) first, near last, as a camera sees the ground
        drafts.sort(key=lambda d: d[4])

    occupancy = Occupancy(width, height)
    items, layers = [], []
    for kind, category_id, source, layer, bottom_row in drafts:
        layer, prepared, bottom_row = _fit(source, layer, config, bottom_row)
        if prepared is None:
            continue
        footprint = prepared.footprint
        position = place(rng, footprint, occupancy, placement, bottom_row)
        if position is None:
            continue
        occupancy.add(footprint, *position)
        items.append(ItemRecipe(kind, category_id, layer, *position))
        layers.append(prepared)
    recipe = ImageRecipe(index, width, height, split, background, tuple(items),
                         jpeg_quality=sample_jpeg_quality(rng, config))
    return recipe, layers
