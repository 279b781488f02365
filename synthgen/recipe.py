"""The per-image recipe: every random choice of one image, as frozen dataclasses.

An ``ImageRecipe`` lists, in paint order (back to front), each pasted item's source,
transform, appearance, blend and position; rendering it (``compose.prepare_layer`` +
``compose.render_image``, ``stereo_render`` for ``--stereo``) is a pure function of the recipe
and the loaded sources. ``synthgen.sampling.sample_recipe`` draws it (sample first, then
apply). These types import nothing of synthgen: every other module may use them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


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
    """One pasted item: an annotated object (``category_id`` >= 1), a distractor, an occluder
    (0; an occluder's ``layer.source`` indexes ``Sources.occluders``) or an object's context (0;
    ``layer.source`` is its object's, indexing ``Sources.contexts``).

    ``x_px, y_px`` is the top-left of the layer array in the (left) image. Placed by the camera
    model, an item also has its depth Z and true width in metres (None otherwise).
    """

    kind: Literal["object", "distractor", "occluder", "context"]
    category_id: int
    layer: LayerRecipe
    x_px: int
    y_px: int
    depth_m: float | None = None
    width_m: float | None = None
    colour_match: float = 0.0  # strength of the colour match to the background (``colour_match``), 0 = none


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
