"""Every knob of ``synthgen generate``, as frozen dataclasses (YAML keys = field names).

``configs/synthgen/default.yaml`` is these defaults, commented; a test keeps the two equal.
Sizes are in pixels unless a name says otherwise; fractions are in 0..1. Each ``__post_init__``
checks its ranges and names the dotted key, the bad value and what is accepted.

Visibility rule (used by placement, compositing and annotation alike): a layer covers a pixel
where its effective alpha after blending is above ``ALPHA_THRESHOLD``, and an object is
*visible* at a pixel where its share of the final colour, ``alpha_k * prod_{j later}(1 -
alpha_j)``, is above ``ALPHA_THRESHOLD`` -- so at most one object is visible per pixel and the
annotated mask is exactly where the drawn pixel is mostly that object.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Literal

from .camera import Rig

ALPHA_THRESHOLD = 0.5
BLEND_MODES = ("hard", "gaussian", "poisson", "motion")
MAX_ITEMS = 10000  # per kind and image (placement indexes items with int16)
SPLIT_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")


def _check(ok: bool, key: str, value: object, accepted: str) -> None:
    if not ok:
        shown = list(value) if isinstance(value, tuple) else value
        raise ValueError(f"{key} {shown!r}: expected {accepted}")


def _check_range(key: str, value: tuple[float, float], low: float, high: float | None = None,
                 strict_low: bool = False) -> None:
    a, b = value
    ok = (a > low if strict_low else a >= low) and a <= b and (high is None or b <= high)
    upper = f" <= {high}" if high is not None else ""
    _check(ok, key, value, f"[low, high] with {low} {'<' if strict_low else '<='} low <= high{upper}")


def _check_fraction(key: str, value: float, high_open: bool = False) -> None:
    ok = 0.0 <= value < 1.0 if high_open else 0.0 <= value <= 1.0
    _check(ok, key, value, f"a fraction 0 <= value {'<' if high_open else '<='} 1")


@dataclass(frozen=True)
class RealSizeConfig:
    """Real size in metres of one kind of cutout, used where the camera model places objects
    (``placement.mode: camera`` and ``--stereo``): its pixel size is ``f * size / Z``.

    ``height_range_m``: the height of the cutout's alpha box (base to top), drawn uniformly.
    ``width_range_m``: the true width (a trunk's diameter), drawn uniformly; the cutout's median
    row width (of its alpha > 0.5 pixels) is scaled to it. None: the width follows the cutout's
    aspect ratio (times the ``aspect_jitter`` factor), and the true width is measured from it.
    """

    width_range_m: tuple[float, float] | None = (0.15, 0.6)
    height_range_m: tuple[float, float] = (1.5, 3.5)

    def _validate(self, section: str) -> None:
        if self.width_range_m is not None:
            _check_range(f"{section}.width_range_m", self.width_range_m, 0.0, 100.0, strict_low=True)
        _check_range(f"{section}.height_range_m", self.height_range_m, 0.0, 1000.0, strict_low=True)


@dataclass(frozen=True)
class PasteConfig:
    """How many cutouts of one kind an image gets and how each is scaled, turned and flipped.

    ``height_mode: fraction`` reads ``height_range`` as the cutout's height over the image height;
    ``pixels`` reads it in pixels. The width follows the cutout's own aspect ratio, times a
    factor drawn log-uniformly in ``[1 / (1 + aspect_jitter), 1 + aspect_jitter]``. Where the
    camera model places objects, ``size_m`` replaces ``height_mode`` and ``height_range``.
    """

    min_count: int = 1
    max_count: int = 8
    height_mode: Literal["fraction", "pixels"] = "fraction"
    height_range: tuple[float, float] = (0.35, 0.95)
    aspect_jitter: float = 0.15
    rotation_deg: float = 4.0
    flip_probability: float = 0.5
    size_m: RealSizeConfig = field(default_factory=RealSizeConfig)

    def _validate(self, section: str) -> None:
        _check(0 <= self.min_count <= self.max_count, f"{section}.min_count", self.min_count,
               f"an integer 0 <= min_count <= max_count ({self.max_count})")
        _check(self.max_count <= MAX_ITEMS, f"{section}.max_count", self.max_count, f"an integer <= {MAX_ITEMS}")
        if self.height_mode == "fraction":
            _check_range(f"{section}.height_range", self.height_range, 0.0, 4.0, strict_low=True)
        else:
            _check_range(f"{section}.height_range", self.height_range, 1.0)
        _check(0 <= self.aspect_jitter <= 2, f"{section}.aspect_jitter", self.aspect_jitter, "0 <= value <= 2")
        _check(0 <= self.rotation_deg <= 180, f"{section}.rotation_deg", self.rotation_deg,
               "degrees 0 <= value <= 180")
        _check_fraction(f"{section}.flip_probability", self.flip_probability)
        self.size_m._validate(f"{section}.size_m")


@dataclass(frozen=True)
class ObjectsConfig(PasteConfig):
    """Annotated objects: counts (``max_count`` is ``--max-objects``), negatives, categories.

    ``negative_fraction`` of the images get no annotated object at all (background and maybe
    distractors) and are kept with zero annotations. ``category_weights`` maps category names
    to relative sampling weights; unnamed categories weigh 1. ``category_size_m`` gives some
    categories their own real size (the others use ``size_m``).
    """

    negative_fraction: float = 0.05
    category_weights: dict[str, float] = field(default_factory=dict)
    category_size_m: dict[str, RealSizeConfig] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check(self.max_count >= 1, "objects.max_count", self.max_count, "an integer >= 1")
        self._validate("objects")
        _check_fraction("objects.negative_fraction", self.negative_fraction)
        for name, weight in self.category_weights.items():
            _check(weight >= 0, f"objects.category_weights.{name}", weight, "a weight >= 0")
        for name, size in self.category_size_m.items():
            size._validate(f"objects.category_size_m.{name}")

    def size_of(self, category: str) -> RealSizeConfig:
        """The real size of a category's objects."""
        return self.category_size_m.get(category, self.size_m)


@dataclass(frozen=True)
class DistractorsConfig(PasteConfig):
    """Unannotated look-alikes from ``--distractors``, pasted and occluding like objects."""

    min_count: int = 0
    max_count: int = 3
    height_range: tuple[float, float] = (0.2, 0.7)
    size_m: RealSizeConfig = field(default_factory=lambda: RealSizeConfig(None, (0.4, 2.0)))

    def __post_init__(self) -> None:
        self._validate("distractors")


@dataclass(frozen=True)
class AppearanceConfig:
    """Per-object colour and quality jitter, applied to the cutout before blending.

    Brightness, contrast and saturation are factors drawn uniformly in ``[1 - v, 1 + v]``;
    hue shifts uniformly in ``[-hue_deg, hue_deg]``. With ``blur_probability`` the colour (not
    the outline) is Gaussian-blurred with sigma in ``blur_sigma_range`` px; with
    ``noise_probability`` Gaussian noise of std in ``noise_sigma_range`` (8-bit levels) is added.
    """

    brightness: float = 0.25
    contrast: float = 0.2
    saturation: float = 0.2
    hue_deg: float = 6.0
    blur_probability: float = 0.25
    blur_sigma_range: tuple[float, float] = (0.5, 1.5)
    noise_probability: float = 0.25
    noise_sigma_range: tuple[float, float] = (2.0, 6.0)

    def __post_init__(self) -> None:
        for key in ("brightness", "contrast", "saturation"):
            _check_fraction(f"appearance.{key}", getattr(self, key), high_open=True)
        _check(0 <= self.hue_deg <= 180, "appearance.hue_deg", self.hue_deg, "degrees 0 <= value <= 180")
        _check_fraction("appearance.blur_probability", self.blur_probability)
        _check_range("appearance.blur_sigma_range", self.blur_sigma_range, 0.0, 20.0, strict_low=True)
        _check_fraction("appearance.noise_probability", self.noise_probability)
        _check_range("appearance.noise_sigma_range", self.noise_sigma_range, 0.0, 100.0)


@dataclass(frozen=True)
class BlendingConfig:
    """How each cutout meets the image; one mode per object, drawn with these relative weights.

    ``hard``: the alpha thresholded at 0.5 (sharp edge). ``gaussian``: the alpha feathered with
    a Gaussian of sigma in ``feather_sigma_range`` px. ``poisson``: ``cv2.seamlessClone`` of
    the object's colour into the image under the thresholded alpha (costly: keep it rare).
    ``motion``: colour and alpha smeared along a line of ``motion_length_range`` px.
    """

    hard: float = 0.3
    gaussian: float = 0.35
    poisson: float = 0.1
    motion: float = 0.25
    feather_sigma_range: tuple[float, float] = (0.6, 2.0)
    motion_length_range: tuple[int, int] = (3, 9)

    def __post_init__(self) -> None:
        weights = self.weights()
        for mode, weight in weights.items():
            _check(weight >= 0, f"blending.{mode}", weight, "a weight >= 0")
        _check(sum(weights.values()) > 0, "blending weights", tuple(weights.values()),
               f"at least one of {', '.join(BLEND_MODES)} above 0")
        _check_range("blending.feather_sigma_range", self.feather_sigma_range, 0.0, 20.0, strict_low=True)
        _check_range("blending.motion_length_range", self.motion_length_range, 2, 64)

    def weights(self) -> dict[str, float]:
        """Relative weight of each blend mode, in ``BLEND_MODES`` order."""
        return {mode: getattr(self, mode) for mode in BLEND_MODES}


@dataclass(frozen=True)
class PlacementConfig:
    """Where cutouts land.

    ``uniform``: anywhere. ``ground``: the lowest pixel of the cutout lands on a row drawn in
    ``ground_band`` (fractions of the image height, values above 1 put the base below the
    frame), and cutouts are painted far (high) to near (low). ``perspective: true`` (ground
    mode) multiplies the height by a factor going linearly from ``perspective_scale[0]`` at the
    top of the band to ``perspective_scale[1]`` at its bottom. ``camera``: the rig of the
    ``camera`` section decides instead (``synthgen.camera``): each cutout gets a depth Z in
    ``scene.depth_range_m`` and a real size (``size_m``), its pixel size is ``f * size / Z``
    and its base stands on the ground plane's row of Z; cutouts are painted far to near by Z
    (``ground_band``, ``perspective`` and ``perspective_scale`` are then unused). ``--stereo``
    always places with the camera: ``ground`` is promoted to ``camera``, ``uniform`` refused.

    ``max_occlusion`` bounds the fraction of an earlier cutout that later ones may cover in
    total; a new cutout is re-positioned up to ``max_tries`` times and left out if it cannot
    respect the bound. ``max_truncation`` bounds the fraction of a cutout outside the image: it
    is clipped, never rejected. A cutout larger than the image is scaled down to fit (in camera
    mode: moved farther away, until it is no wider than the image and at most half of
    ``max_truncation`` leaves the frame at the top and bottom); however large it is asked to be,
    it is drawn at most about twice the image's size before that.
    """

    mode: Literal["uniform", "ground", "camera"] = "ground"
    ground_band: tuple[float, float] = (0.6, 1.0)
    perspective: bool = True
    perspective_scale: tuple[float, float] = (0.55, 1.0)
    max_occlusion: float = 0.6
    max_truncation: float = 0.4
    max_tries: int = 20

    def __post_init__(self) -> None:
        _check_range("placement.ground_band", self.ground_band, 0.0, 1.5)
        _check_range("placement.perspective_scale", self.perspective_scale, 0.0, 10.0, strict_low=True)
        _check_fraction("placement.max_occlusion", self.max_occlusion)
        _check_fraction("placement.max_truncation", self.max_truncation, high_open=True)
        _check(self.max_tries >= 1, "placement.max_tries", self.max_tries, "an integer >= 1")


@dataclass(frozen=True)
class CameraConfig:
    """The virtual camera (``placement.mode: camera``) and stereo rig (``--stereo``).

    Pixel coordinates put pixel centres at integers. The focal length is ``focal_px``, or when
    that is None ``(width / 2) / tan(hfov_deg / 2)``; ``principal_point`` None is the image
    centre ``((width - 1) / 2, (height - 1) / 2)``. Both cameras share these intrinsics; the
    right one sits ``baseline_m`` to the right. The rig stands ``height_m`` above flat ground
    with its optical axis ``pitch_deg`` below the horizontal.

    ``rectified: false`` (``--stereo`` only) writes a raw pair instead of a rectified one: lens
    distortion ``distortion_left``/``distortion_right`` (OpenCV k1, k2, p1, p2, k3) and a small
    rotation of the right camera (Rodrigues vector ``rotation_deg``); see ``synthgen.unrectified``.

    Differences between the two cameras (``--stereo``): the right view's brightness times a
    gain in ``gain_range`` and blurred with sigma in ``blur_sigma_range`` px (0 = none); each
    view gets its own sensor noise of std in ``noise_sigma_range`` (8-bit levels).
    """

    focal_px: float | None = None
    hfov_deg: float = 90.0
    principal_point: tuple[float, float] | None = None
    baseline_m: float = 0.12
    height_m: float = 1.6
    pitch_deg: float = 0.0
    rectified: bool = True
    distortion_left: tuple[float, float, float, float, float] = (-0.12, 0.03, 0.0005, -0.0004, 0.0)
    distortion_right: tuple[float, float, float, float, float] = (-0.108, 0.033, -0.0005, -0.0004, 0.0)
    rotation_deg: tuple[float, float, float] = (0.6, -1.2, 0.8)
    gain_range: tuple[float, float] = (0.97, 1.03)
    blur_sigma_range: tuple[float, float] = (0.0, 0.0)
    noise_sigma_range: tuple[float, float] = (0.0, 1.0)

    def __post_init__(self) -> None:
        if self.focal_px is not None:
            _check(self.focal_px > 0, "camera.focal_px", self.focal_px, "pixels > 0, or null for hfov_deg")
        _check(0 < self.hfov_deg < 180, "camera.hfov_deg", self.hfov_deg, "degrees 0 < value < 180")
        _check(0 < self.baseline_m <= 10, "camera.baseline_m", self.baseline_m, "metres 0 < value <= 10")
        _check(0 < self.height_m <= 1000, "camera.height_m", self.height_m, "metres 0 < value <= 1000")
        _check(-60 <= self.pitch_deg <= 60, "camera.pitch_deg", self.pitch_deg, "degrees -60 <= value <= 60")
        for key in ("distortion_left", "distortion_right"):
            _check(all(abs(v) <= 2 for v in getattr(self, key)), f"camera.{key}", getattr(self, key),
                   "[k1, k2, p1, p2, k3] with |each| <= 2")
        _check(all(abs(v) <= 10 for v in self.rotation_deg), "camera.rotation_deg", self.rotation_deg,
               "[rx, ry, rz] degrees with |each| <= 10 (a small relative rotation)")
        _check_range("camera.gain_range", self.gain_range, 0.0, 10.0, strict_low=True)
        _check_range("camera.blur_sigma_range", self.blur_sigma_range, 0.0, 20.0)
        _check_range("camera.noise_sigma_range", self.noise_sigma_range, 0.0, 100.0)

    def focal_length_px(self, width: int) -> float:
        """``focal_px``, or the focal length of ``hfov_deg`` over ``width`` pixels."""
        if self.focal_px is not None:
            return float(self.focal_px)
        return round((width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0), 6)


@dataclass(frozen=True)
class SceneConfig:
    """Depths of the camera model's scene (``placement.mode: camera`` and ``--stereo``).

    Objects and distractors get a depth Z drawn uniformly in ``depth_range_m``. The background
    photo is given depth too (its ground-truth disparity in ``--stereo``): below the horizon the
    ground plane (``ground: true``), above it and wherever the ground lies farther, a
    camera-facing far plane at a depth drawn per image in ``far_depth_range_m``.
    """

    depth_range_m: tuple[float, float] = (2.0, 20.0)
    far_depth_range_m: tuple[float, float] = (40.0, 80.0)
    ground: bool = True

    def __post_init__(self) -> None:
        _check_range("scene.depth_range_m", self.depth_range_m, 0.0, 10000.0, strict_low=True)
        _check_range("scene.far_depth_range_m", self.far_depth_range_m, self.depth_range_m[1], 1e6, strict_low=True)


@dataclass(frozen=True)
class BackgroundConfig:
    """Backgrounds are scaled to cover the image (never stretched), zoomed by a factor drawn in
    ``zoom_range`` and cropped at a random place; ``flip_probability`` mirrors them."""

    zoom_range: tuple[float, float] = (1.0, 1.5)
    flip_probability: float = 0.5

    def __post_init__(self) -> None:
        _check_range("background.zoom_range", self.zoom_range, 1.0, 10.0)
        _check_fraction("background.flip_probability", self.flip_probability)


@dataclass(frozen=True)
class JpegConfig:
    """JPEG compression of the finished image (both views with ``--stereo``), as a camera does.

    Real photos reach a detector as JPEGs: 8x8-block quantisation, softened chroma, ringing at
    strong edges. A composite of JPEG-decoded pieces is not one: its pasted edges are as sharp as
    the alpha made them and a zoomed background has blurred away its own blocks. With
    ``probability`` an image is encoded at a quality drawn in ``quality_range`` (1..100) and
    decoded again before it is written; annotations are unchanged (they come from the alphas).
    Written files stay PNG (lossless copies of the decoded image).
    """

    probability: float = 0.0
    quality_range: tuple[int, int] = (50, 95)

    def __post_init__(self) -> None:
        _check_fraction("jpeg.probability", self.probability)
        low, high = self.quality_range
        _check(isinstance(low, int) and isinstance(high, int) and 1 <= low <= high <= 100, "jpeg.quality_range",
               list(self.quality_range), "[low, high] integers with 1 <= low <= high <= 100")


@dataclass(frozen=True)
class AnnotationConfig:
    """Which objects get an annotation: those with more visible pixels than both bounds."""

    min_visible_px: int = 64
    min_visible_fraction: float = 0.15

    def __post_init__(self) -> None:
        _check(self.min_visible_px >= 1, "annotation.min_visible_px", self.min_visible_px, "an integer >= 1")
        _check_fraction("annotation.min_visible_fraction", self.min_visible_fraction)


@dataclass(frozen=True)
class SplitsConfig:
    """``fractions`` (``--split``) assigns each image to one split; ``disjoint_sources`` also
    partitions the cutouts of every category, the backgrounds and the distractors between the
    splits, so that validation measures generalisation rather than memory."""

    fractions: dict[str, float] = field(default_factory=dict)
    disjoint_sources: bool = False

    def __post_init__(self) -> None:
        for name, fraction in self.fractions.items():
            _check(bool(SPLIT_NAME.match(name)), "splits.fractions", name,
                   "split names of letters, digits, '_' and '-'")
            _check(0 < fraction <= 1, f"splits.fractions.{name}", fraction, "a fraction 0 < value <= 1")
        if self.fractions:
            total = sum(self.fractions.values())
            _check(abs(total - 1.0) < 1e-6, "splits.fractions", self.fractions, f"fractions summing to 1 (not {total:g})")


MAX_IMAGES = 1_000_000  # images of one run (num_images): its annotations are held in memory to write the COCO files


@dataclass(frozen=True)
class GenerateConfig:
    """The whole resolved configuration of one ``synthgen generate`` run.

    ``size`` is ``[width, height]`` in pixels. The output depends on this config, the seed and
    the input files only -- not on ``--workers`` or ``--shard``.
    """

    seed: int = 0
    num_images: int = 100
    size: tuple[int, int] = (640, 480)
    mask_format: Literal["polygon", "rle"] = "polygon"
    save_masks: bool = False
    stereo: bool = False
    objects: ObjectsConfig = field(default_factory=ObjectsConfig)
    distractors: DistractorsConfig = field(default_factory=DistractorsConfig)
    appearance: AppearanceConfig = field(default_factory=AppearanceConfig)
    blending: BlendingConfig = field(default_factory=BlendingConfig)
    placement: PlacementConfig = field(default_factory=PlacementConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    background: BackgroundConfig = field(default_factory=BackgroundConfig)
    jpeg: JpegConfig = field(default_factory=JpegConfig)
    annotation: AnnotationConfig = field(default_factory=AnnotationConfig)
    splits: SplitsConfig = field(default_factory=SplitsConfig)

    def __post_init__(self) -> None:
        _check(self.seed >= 0, "seed", self.seed, "an integer >= 0")
        _check(1 <= self.num_images <= MAX_IMAGES, "num_images", self.num_images,
               f"an integer 1..{MAX_IMAGES} (one run's annotations are held in memory; more images: runs with "
               "other seeds, each under the limit)")
        _check(min(self.size) >= 16 and max(self.size) <= 16384, "size", self.size,
               "[width, height] with 16 <= each <= 16384")
        if self.stereo:
            _check(self.placement.mode != "uniform", "placement.mode", self.placement.mode,
                   "camera or ground with --stereo (objects stand on the rig's ground plane)")
            if self.placement.mode == "ground":  # the resolved config says what is done
                object.__setattr__(self, "placement", dataclasses.replace(self.placement, mode="camera"))
        else:
            _check(self.camera.rectified, "camera.rectified", self.camera.rectified,
                   "true without --stereo (the raw pair is a stereo output)")
        if self.uses_camera:
            self._check_camera()

    def _check_camera(self) -> None:
        camera, (w, h) = self.camera, self.size
        if camera.principal_point is not None:
            cx, cy = camera.principal_point
            _check(-0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5, "camera.principal_point",
                   camera.principal_point, f"[cx, cy] inside the {w}x{h} image")
        horizon = rig_from_config(camera, self.size).horizon_row
        _check(horizon < h - 1, "camera.pitch_deg", camera.pitch_deg,
               f"a pitch that keeps the horizon (now row {horizon:.0f}) above the image bottom: the ground "
               "must be in view")

    @property
    def uses_camera(self) -> bool:
        """Whether objects are placed by the camera model (``synthgen.camera``)."""
        return self.placement.mode == "camera"

    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]


def rig_from_config(camera: CameraConfig, size: tuple[int, int]) -> Rig:
    """The rig of a ``camera`` config section for images of ``size`` = (width, height)."""
    width, height = size
    cx, cy = camera.principal_point or ((width - 1) / 2.0, (height - 1) / 2.0)
    return Rig(width, height, camera.focal_length_px(width), float(cx), float(cy), camera.baseline_m,
               camera.height_m, camera.pitch_deg)
