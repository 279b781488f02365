"""Every knob of ``synthgen generate``, as frozen dataclasses (YAML keys = field names).

``configs/synthgen/default.yaml`` is these defaults, commented; a test keeps the two equal.
Sizes are in pixels unless a name says otherwise; fractions are in 0..1. Each class
checks its ranges (``synthloc.config``'s constraints, declared beside the fields) and names the
dotted key, the bad value and what is accepted.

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
from dataclasses import dataclass
from typing import Literal

from synthloc.config import (Config, Each, Fraction, Interval, Keys, Matches, NonNegative, Positive, Range, Satisfies,
                             require, setting, setting_from)

from .camera import Rig

ALPHA_THRESHOLD = 0.5
BLEND_MODES = ("hard", "gaussian", "poisson", "motion")
MAX_ITEMS = 10000  # per kind and image (placement indexes items with int16)
SPLIT_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")


@dataclass(frozen=True)
class RealSizeConfig(Config):
    """Real size in metres of one kind of cutout, used where the camera model places objects
    (``placement.mode: camera`` and ``--stereo``): its pixel size is ``f * size / Z``.

    ``height_range_m``: the height of the cutout's alpha box (base to top), drawn uniformly.
    ``width_range_m``: the true width (a trunk's diameter), drawn uniformly; the cutout's median
    row width (of its alpha > 0.5 pixels) is scaled to it. None: the width follows the cutout's
    aspect ratio (times the ``aspect_jitter`` factor), and the true width is measured from it.
    """

    width_range_m: tuple[float, float] | None = setting((0.15, 0.6), Interval(0.0, 100.0, low_open=True))
    height_range_m: tuple[float, float] = setting((1.5, 3.5), Interval(0.0, 1000.0, low_open=True))


@dataclass(frozen=True)
class PasteConfig(Config):
    """How many cutouts of one kind an image gets and how each is scaled, turned and flipped.

    ``height_mode: fraction`` reads ``height_range`` as the cutout's height over the image height;
    ``pixels`` reads it in pixels. The width follows the cutout's own aspect ratio, times a
    factor drawn log-uniformly in ``[1 / (1 + aspect_jitter), 1 + aspect_jitter]``. Where the
    camera model places objects, ``size_m`` replaces ``height_mode`` and ``height_range``.
    """

    min_count: int = setting(1, NonNegative())
    max_count: int = setting(8, Range(None, MAX_ITEMS))
    height_mode: Literal["fraction", "pixels"] = "fraction"
    height_range: tuple[float, float] = (0.35, 0.95)
    aspect_jitter: float = setting(0.15, Range(0, 2))
    rotation_deg: float = setting(4.0, Range(0, 180, unit="degrees"))
    flip_probability: float = setting(0.5, Fraction())
    size_m: RealSizeConfig = setting_from(RealSizeConfig)

    def rules(self) -> None:
        require(self.min_count <= self.max_count, "min_count", self.min_count,
                f"an integer 0 <= min_count <= max_count ({self.max_count})")
        if self.height_mode == "fraction":
            Interval(0.0, 4.0, low_open=True).verify(self.height_range, "height_range")
        else:
            Interval(1.0).verify(self.height_range, "height_range")


@dataclass(frozen=True)
class ObjectsConfig(PasteConfig):
    """Annotated objects: counts (``max_count`` is ``--max-objects``), negatives, categories.

    ``negative_fraction`` of the images get no annotated object at all (background and maybe
    distractors) and are kept with zero annotations. ``category_weights`` maps category names
    to relative sampling weights; unnamed categories weigh 1. ``category_size_m`` gives some
    categories their own real size (the others use ``size_m``).
    """

    negative_fraction: float = setting(0.05, Fraction())
    category_weights: dict[str, float] = setting_from(dict, Each(NonNegative()))
    category_size_m: dict[str, RealSizeConfig] = setting_from(dict)

    def rules(self) -> None:
        require(self.max_count >= 1, "max_count", self.max_count, "an integer >= 1")
        super().rules()

    def size_of(self, category: str) -> RealSizeConfig:
        """The real size of a category's objects."""
        return self.category_size_m.get(category, self.size_m)


@dataclass(frozen=True)
class DistractorsConfig(PasteConfig):
    """Unannotated look-alikes from ``--distractors``, pasted and occluding like objects."""

    min_count: int = 0
    max_count: int = 3
    height_range: tuple[float, float] = (0.2, 0.7)
    size_m: RealSizeConfig = setting_from(lambda: RealSizeConfig(None, (0.4, 2.0)))


@dataclass(frozen=True)
class AppearanceConfig(Config):
    """Per-object colour and quality jitter, applied to the cutout before blending.

    Brightness, contrast and saturation are factors drawn uniformly in ``[1 - v, 1 + v]``;
    hue shifts uniformly in ``[-hue_deg, hue_deg]``. With ``blur_probability`` the colour (not
    the outline) is Gaussian-blurred with sigma in ``blur_sigma_range`` px; with
    ``noise_probability`` Gaussian noise of std in ``noise_sigma_range`` (8-bit levels) is added.
    """

    brightness: float = setting(0.25, Fraction(high_open=True))
    contrast: float = setting(0.2, Fraction(high_open=True))
    saturation: float = setting(0.2, Fraction(high_open=True))
    hue_deg: float = setting(6.0, Range(0, 180, unit="degrees"))
    blur_probability: float = setting(0.25, Fraction())
    blur_sigma_range: tuple[float, float] = setting((0.5, 1.5), Interval(0.0, 20.0, low_open=True))
    noise_probability: float = setting(0.25, Fraction())
    noise_sigma_range: tuple[float, float] = setting((2.0, 6.0), Interval(0.0, 100.0))


@dataclass(frozen=True)
class BlendingConfig(Config):
    """How each cutout meets the image; one mode per object, drawn with these relative weights.

    ``hard``: the alpha thresholded at 0.5 (sharp edge). ``gaussian``: the alpha feathered with
    a Gaussian of sigma in ``feather_sigma_range`` px. ``poisson``: ``cv2.seamlessClone`` of
    the object's colour into the image under the thresholded alpha (costly: keep it rare).
    ``motion``: colour and alpha smeared along a line of ``motion_length_range`` px.
    """

    hard: float = setting(0.3, NonNegative())
    gaussian: float = setting(0.35, NonNegative())
    poisson: float = setting(0.1, NonNegative())
    motion: float = setting(0.25, NonNegative())
    feather_sigma_range: tuple[float, float] = setting((0.6, 2.0), Interval(0.0, 20.0, low_open=True))
    motion_length_range: tuple[int, int] = setting((3, 9), Interval(2, 64))

    def rules(self) -> None:
        weights = self.weights()
        require(sum(weights.values()) > 0, "", tuple(weights.values()),
                f"weights with at least one of {', '.join(BLEND_MODES)} above 0")

    def weights(self) -> dict[str, float]:
        """Relative weight of each blend mode, in ``BLEND_MODES`` order."""
        return {mode: getattr(self, mode) for mode in BLEND_MODES}


@dataclass(frozen=True)
class PlacementConfig(Config):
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
    ground_band: tuple[float, float] = setting((0.6, 1.0), Interval(0.0, 1.5))
    perspective: bool = True
    perspective_scale: tuple[float, float] = setting((0.55, 1.0), Interval(0.0, 10.0, low_open=True))
    max_occlusion: float = setting(0.6, Fraction())
    max_truncation: float = setting(0.4, Fraction(high_open=True))
    max_tries: int = setting(20, Range(1))


@dataclass(frozen=True)
class CameraConfig(Config):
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

    focal_px: float | None = setting(None, Positive("pixels (or null for hfov_deg)"))
    hfov_deg: float = setting(90.0, Range(0, 180, low_open=True, high_open=True, unit="degrees"))
    principal_point: tuple[float, float] | None = None
    baseline_m: float = setting(0.12, Range(0, 10, low_open=True, unit="metres"))
    height_m: float = setting(1.6, Range(0, 1000, low_open=True, unit="metres"))
    pitch_deg: float = setting(0.0, Range(-60, 60, unit="degrees"))
    rectified: bool = True
    distortion_left: tuple[float, float, float, float, float] = setting((-0.12, 0.03, 0.0005, -0.0004, 0.0),
                                                                        Each(Range(-2, 2)))
    distortion_right: tuple[float, float, float, float, float] = setting((-0.108, 0.033, -0.0005, -0.0004, 0.0),
                                                                         Each(Range(-2, 2)))
    rotation_deg: tuple[float, float, float] = setting((0.6, -1.2, 0.8), Each(Range(-10, 10, unit="degrees")))
    gain_range: tuple[float, float] = setting((0.97, 1.03), Interval(0.0, 10.0, low_open=True))
    blur_sigma_range: tuple[float, float] = setting((0.0, 0.0), Interval(0.0, 20.0))
    noise_sigma_range: tuple[float, float] = setting((0.0, 1.0), Interval(0.0, 100.0))

    def focal_length_px(self, width: int) -> float:
        """``focal_px``, or the focal length of ``hfov_deg`` over ``width`` pixels."""
        if self.focal_px is not None:
            return float(self.focal_px)
        return round((width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0), 6)


@dataclass(frozen=True)
class SceneConfig(Config):
    """Depths of the camera model's scene (``placement.mode: camera`` and ``--stereo``).

    Objects and distractors get a depth Z drawn uniformly in ``depth_range_m``. The background
    photo is given depth too (its ground-truth disparity in ``--stereo``): below the horizon the
    ground plane (``ground: true``), above it and wherever the ground lies farther, a
    camera-facing far plane at a depth drawn per image in ``far_depth_range_m``.
    """

    depth_range_m: tuple[float, float] = setting((2.0, 20.0), Interval(0.0, 10000.0, low_open=True))
    far_depth_range_m: tuple[float, float] = (40.0, 80.0)
    ground: bool = True

    def rules(self) -> None:
        Interval(self.depth_range_m[1], 1e6, low_open=True).verify(self.far_depth_range_m, "far_depth_range_m")


@dataclass(frozen=True)
class BackgroundConfig(Config):
    """Backgrounds are scaled to cover the image (never stretched), zoomed by a factor drawn in
    ``zoom_range`` and cropped at a random place; ``flip_probability`` mirrors them.

    ``max_magnification`` (None = no bound) bounds how many output pixels one pixel of the
    background file may become (each way): a background that must be magnified more than that
    just to cover the image is left out of the run (with a warning naming it; all left out is an
    error), and the drawn zoom of the others is capped at what the bound allows. With
    ``--stereo`` the bound applies to the image grid; the left view's background, drawn wider
    for the right view, is magnified a little more.
    """

    zoom_range: tuple[float, float] = setting((1.0, 1.5), Interval(1.0, 10.0))
    flip_probability: float = setting(0.5, Fraction())
    max_magnification: float | None = setting(None, Satisfies(lambda m: 1.0 <= m <= 100.0,
                                                               "a factor 1 <= value <= 100, or null for no bound"))


@dataclass(frozen=True)
class OccludersConfig(Config):
    """Occluders from ``--occluders`` pasted across annotated objects (``synthgen.occluders``).

    Each annotated object is crossed, with ``probability``, by a number of occluders drawn in
    ``count_range``; each occluder is drawn at the scale of its object's cutout (output pixels per
    pixel of the cutout file) times a factor drawn in ``size_range``, turned by an angle drawn in ``[-rotation_deg, rotation_deg]`` and mirrored
    with ``flip_probability``. Unused without ``--occluders``.
    """

    probability: float = setting(0.5, Fraction())
    count_range: tuple[int, int] = setting((1, 3), Interval(1, 100))
    size_range: tuple[float, float] = setting((0.7, 1.3), Interval(0.0, 3.0, low_open=True))
    rotation_deg: float = setting(180.0, Range(0, 180, unit="degrees"))
    flip_probability: float = setting(0.5, Fraction())


@dataclass(frozen=True)
class JpegConfig(Config):
    """JPEG compression of the finished image (both views with ``--stereo``), as a camera does.

    Real photos reach a detector as JPEGs: 8x8-block quantisation, softened chroma, ringing at
    strong edges. A composite of JPEG-decoded pieces is not one: its pasted edges are as sharp as
    the alpha made them and a zoomed background has blurred away its own blocks. With
    ``probability`` an image is encoded at a quality drawn in ``quality_range`` (1..100) and
    decoded again before it is written; annotations are unchanged (they come from the alphas).
    Written files stay PNG (lossless copies of the decoded image).
    """

    probability: float = setting(0.0, Fraction())
    quality_range: tuple[int, int] = setting((50, 95), Interval(1, 100))


@dataclass(frozen=True)
class AnnotationConfig(Config):
    """Which objects get an annotation: those with more visible pixels than both bounds."""

    min_visible_px: int = setting(64, Range(1))
    min_visible_fraction: float = setting(0.15, Fraction())


@dataclass(frozen=True)
class SplitsConfig(Config):
    """``fractions`` (``--split``) assigns each image to one split; ``disjoint_sources`` also
    partitions the cutouts of every category, the backgrounds and the distractors between the
    splits, so that validation measures generalisation rather than memory."""

    fractions: dict[str, float] = setting_from(
        dict, Keys(Matches(SPLIT_NAME.pattern, "split names of letters, digits, '_' and '-'")),
        Each(Range(0, 1, low_open=True)))
    disjoint_sources: bool = False

    def rules(self) -> None:
        if self.fractions:
            total = sum(self.fractions.values())
            require(abs(total - 1.0) < 1e-6, "fractions", self.fractions, f"fractions summing to 1 (not {total:g})")


MAX_IMAGES = 1_000_000  # images of one run (num_images): its annotations are held in memory to write the COCO files


@dataclass(frozen=True)
class LayoutConfig(Config):
    """An empirical layout of the annotated objects, fitted to labelled photos (``synthgen fit``).

    ``mode: empirical`` replaces the objects' count, height, aspect and position draws: the
    count is drawn from ``counts`` (objects per photo, 0 for a photo without any; capped at
    ``objects.max_count``; ``objects.negative_fraction`` adds negatives on top), and each object
    draws one observed ``[height_frac, aspect, x_center_frac, base_frac]`` row of ``objects``:
    box height over the image height, box width over box height (pixels, so any ``size``
    keeps the shapes), box centre column over the width and bottom row over the height. The row
    is jittered: the height by a factor log-uniform in ``[1 / (1 + size_jitter), 1 + size_jitter]``,
    the centre and base by up to ``position_jitter`` of the image width and height. ``width:
    cutout`` keeps the cutout's own aspect (times ``objects.aspect_jitter``); ``observed``
    stretches the cutout to the row's aspect. Ground or uniform placement (not camera, not
    ``--stereo``); the perspective factor and ``ground_band`` then apply to distractors only.
    ``mode: ranges`` (the default) ignores the rest of the section: the ``objects`` and
    ``placement`` ranges decide, as without a fitted layout.
    """

    mode: Literal["ranges", "empirical"] = "ranges"
    counts: tuple[int, ...] = setting((), Satisfies(
        lambda counts: all(0 <= n <= MAX_ITEMS for n in counts) and (not counts or max(counts) > 0),
        f"integers 0 <= count <= {MAX_ITEMS}, at least one above 0"))
    objects: tuple[tuple[float, float, float, float], ...] = setting((), Each(Satisfies(
        lambda row: 0 < row[0] <= 4 and 0 < row[1] <= 100 and -1 <= row[2] <= 2 and -1 <= row[3] <= 2,
        "[height_frac 0..4, aspect > 0, x_center_frac -1..2, base_frac -1..2]")))
    size_jitter: float = setting(0.05, Range(0, 2))
    position_jitter: float = setting(0.01, Range(0, 1))
    width: Literal["cutout", "observed"] = "cutout"

    def rules(self) -> None:
        if self.mode == "empirical":
            require(bool(self.counts) and bool(self.objects), "mode", self.mode,
                    "ranges, or empirical with non-empty layout.counts and layout.objects (synthgen fit writes them)")

    @property
    def active(self) -> bool:
        return self.mode == "empirical"


@dataclass(frozen=True)
class ColourMatchConfig(Config):
    """Colour and brightness of pasted cutouts pulled toward the background around them.

    With ``probability`` an item (object or distractor) gets a strength ``s`` drawn in
    ``strength_range``; its colour's CIELAB mean and std per channel move the fraction ``s``
    toward those of the rendered background in its box grown by ``context`` times its size
    (the pixels around the object, not under it): ``v' = mu_o + s (mu_b - mu_o) + (v - mu_o)
    ((1 - s) + s sigma_b / sigma_o)``. Colour only: alphas, masks and annotations are unchanged.
    ``probability: 0`` (the default) turns it off and leaves every other draw as it was.
    """

    probability: float = setting(0.0, Fraction())
    strength_range: tuple[float, float] = setting((0.2, 0.6), Interval(0.0, 1.0))
    context: float = setting(0.5, Range(0, 10, low_open=True))


@dataclass(frozen=True)
class GenerateConfig(Config):
    """The whole resolved configuration of one ``synthgen generate`` run.

    ``size`` is ``[width, height]`` in pixels. The output depends on this config, the seed and
    the input files only -- not on ``--workers`` or ``--shard``.
    """

    seed: int = setting(0, NonNegative())
    num_images: int = setting(100, Range(1, MAX_IMAGES))  # one run's annotations are held in memory
    size: tuple[int, int] = setting((640, 480), Each(Range(16, 16384)))
    mask_format: Literal["polygon", "rle"] = "polygon"
    save_masks: bool = False
    stereo: bool = False
    objects: ObjectsConfig = setting_from(ObjectsConfig)
    distractors: DistractorsConfig = setting_from(DistractorsConfig)
    appearance: AppearanceConfig = setting_from(AppearanceConfig)
    blending: BlendingConfig = setting_from(BlendingConfig)
    placement: PlacementConfig = setting_from(PlacementConfig)
    camera: CameraConfig = setting_from(CameraConfig)
    scene: SceneConfig = setting_from(SceneConfig)
    background: BackgroundConfig = setting_from(BackgroundConfig)
    occluders: OccludersConfig = setting_from(OccludersConfig)
    jpeg: JpegConfig = setting_from(JpegConfig)
    annotation: AnnotationConfig = setting_from(AnnotationConfig)
    splits: SplitsConfig = setting_from(SplitsConfig)
    layout: LayoutConfig = setting_from(LayoutConfig)
    colour_match: ColourMatchConfig = setting_from(ColourMatchConfig)

    def rules(self) -> None:
        if self.stereo:
            require(self.placement.mode != "uniform", "placement.mode", self.placement.mode,
                    "camera or ground with --stereo (objects stand on the rig's ground plane)")
            if self.placement.mode == "ground":  # the resolved config says what is done
                object.__setattr__(self, "placement", dataclasses.replace(self.placement, mode="camera"))
        else:
            require(self.camera.rectified, "camera.rectified", self.camera.rectified,
                    "true without --stereo (the raw pair is a stereo output)")
        if self.uses_camera:
            self._check_camera()
        require(not (self.layout.active and self.uses_camera), "layout.mode", self.layout.mode,
                "ranges with placement.mode camera or --stereo (an empirical layout places in the image plane)")

    def _check_camera(self) -> None:
        camera, (w, h) = self.camera, self.size
        if camera.principal_point is not None:
            cx, cy = camera.principal_point
            require(-0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5, "camera.principal_point",
                    camera.principal_point, f"[cx, cy] inside the {w}x{h} image")
        horizon = rig_from_config(camera, self.size).horizon_row
        require(horizon < h - 1, "camera.pitch_deg", camera.pitch_deg,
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
