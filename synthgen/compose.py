"""Rendering an image from its recipe: background crop, per-object layers, blending, pasting.

Pure functions on numpy arrays (no file IO). Everything here is deterministic: the same recipe
and sources give the same bytes. The work per object happens on object-sized crops.

A *layer* is a cutout after scaling, flipping, rotation, colour jitter and blending-mode
shaping, as premultiplied colour plus an effective alpha; it does not depend on where it is
pasted, so a stereo renderer can paste the same layer at ``x`` in the left view and ``x - d``
in the right. Pasting is ``out = image * (1 - alpha) + premultiplied`` (Poisson layers instead
clone their colour into the image under their binary alpha), and the annotation code derives
visibility from the same alphas (see ``synthgen.config`` for the rule).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from .config import ALPHA_THRESHOLD
from .footprint import paste_window
from .recipe import AppearanceRecipe, BackgroundRecipe, BlendRecipe, LayerRecipe


@dataclass(frozen=True)
class Layer:
    """A cutout ready to paste, cropped to its effective alpha > 0.

    Attributes:
        premultiplied_bgr: (h, w, 3) float32, colour (0..255) times alpha.
        alpha: (h, w) float32 in [0, 1], the effective alpha after the blending mode.
        poisson: paste by Poisson cloning (alpha is then binary).
        centre_xy: where the centre of the scaled cutout lies in this array (``prepare_layer``;
            None for layers made otherwise): what registers a context to its object.
    """

    premultiplied_bgr: np.ndarray
    alpha: np.ndarray
    poisson: bool = False
    centre_xy: tuple[float, float] | None = None

    @functools.cached_property
    def footprint(self) -> np.ndarray:
        """(h, w) bool: the pixels this layer covers (alpha above the threshold)."""
        return self.alpha > ALPHA_THRESHOLD

    @property
    def shape(self) -> tuple[int, int]:
        return self.alpha.shape


EMPTY_LAYER = Layer(np.zeros((0, 0, 3), np.float32), np.zeros((0, 0), np.float32))


# --------------------------------------------------------------------------------- layers
def prepare_layer(pyramid: Sequence[np.ndarray], recipe: LayerRecipe) -> Layer:
    """Turn a cutout into a layer: scale, flip, rotate, jitter colours, shape the alpha.

    Args:
        pyramid: the cutout's levels (``Cutout.pyramid``): (h0, w0, 4) uint8 BGRA with colour
            premultiplied by alpha, then each level half the size of the one before.
        recipe: target size, flip, rotation, appearance and blend parameters.

    Returns:
        The layer; ``EMPTY_LAYER`` when nothing of the cutout is left above alpha 0.
    """
    premul, alpha = _geometry(pyramid, recipe, _margin(recipe))
    colour = _unpremultiply(premul, alpha)
    colour = apply_appearance(colour, alpha, recipe.appearance)
    # The scaled cutout's centre (pixel edges at integers): rotation turns it about it in place.
    centre = (alpha.shape[1] / 2.0, alpha.shape[0] / 2.0)
    return _crop_layer(*_blend_alpha(colour, alpha, recipe.blend), centre=centre)


def _geometry(pyramid: Sequence[np.ndarray], recipe: LayerRecipe, pad: int) -> tuple[np.ndarray, np.ndarray]:
    """Premultiplied colour and alpha (float32) of the scaled, flipped, rotated cutout, padded."""
    w, h = int(recipe.width_px), int(recipe.height_px)
    # The smallest level still at least the target size: then a bilinear resize never skips
    # pixels (each level was low-pass filtered when it was made).
    level = pyramid[0]
    for candidate in pyramid[1:]:
        if candidate.shape[0] < h or candidate.shape[1] < w:
            break
        level = candidate
    image = cv2.resize(level, (w, h), interpolation=cv2.INTER_LINEAR)
    if image.ndim == 2:  # cv2 drops a singleton axis of 1x1 images
        image = image.reshape(h, w, 4)
    if recipe.flip:
        image = cv2.flip(image, 1)
    angle = float(recipe.rotation_deg)
    if abs(angle) > 1e-3:
        # Rotate about the centre into a canvas large enough for every corner, plus the padding.
        m = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), angle, 1.0)
        c, s = abs(m[0, 0]), abs(m[0, 1])
        out_w = int(math.ceil(w * c + h * s)) + 2 * pad
        out_h = int(math.ceil(w * s + h * c)) + 2 * pad
        m[0, 2] += (out_w - w) / 2.0
        m[1, 2] += (out_h - h) / 2.0
        image = cv2.warpAffine(image, m, (out_w, out_h), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    elif pad:
        image = cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    premultiplied = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR).astype(np.float32)
    return premultiplied, cv2.extractChannel(image, 3).astype(np.float32) * np.float32(1.0 / 255.0)


def _margin(recipe: LayerRecipe) -> int:
    """Padding so that blurs and smears never hit the array edge."""
    blend = recipe.blend
    if blend.mode == "gaussian":
        return math.ceil(4 * blend.feather_sigma) + 1
    if blend.mode == "motion":
        return blend.motion_length_px // 2 + 1
    return 1


def _three(plane: np.ndarray) -> np.ndarray:
    return cv2.merge([plane, plane, plane])


def _unpremultiply(premul: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Straight colour (0 where alpha is 0)."""
    inverse = np.divide(np.float32(1.0), alpha, out=np.zeros_like(alpha), where=alpha > 0)
    return cv2.multiply(premul, _three(inverse))


# RGB <-> YIQ: hue is a rotation of the (I, Q) chroma plane, saturation its scaling.
_RGB_TO_YIQ = np.array([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])
_BGR_TO_YIQ = _RGB_TO_YIQ[:, ::-1]
_YIQ_TO_BGR = np.linalg.inv(_BGR_TO_YIQ)


def colour_matrix(recipe: AppearanceRecipe, mean_bgr: np.ndarray) -> np.ndarray:
    """(3, 4) affine BGR transform of brightness, contrast (about ``mean_bgr``), saturation, hue."""
    theta = np.radians(recipe.hue_deg)
    c, s = np.cos(theta) * recipe.saturation, np.sin(theta) * recipe.saturation
    chroma = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    m = _YIQ_TO_BGR @ chroma @ _BGR_TO_YIQ
    gain = recipe.brightness * recipe.contrast
    offset = recipe.brightness * (1.0 - recipe.contrast) * (m @ mean_bgr)
    return np.hstack([gain * m, offset[:, None]]).astype(np.float32)


_NOISE_TILE_PX = 512


@functools.lru_cache(maxsize=1)
def _noise_tile() -> np.ndarray:
    return np.random.default_rng(0x6015E).standard_normal((_NOISE_TILE_PX, _NOISE_TILE_PX, 3), dtype=np.float32)


def noise_field(shape: tuple[int, int, int], seed: int) -> np.ndarray:
    """(h, w, 3) float32 unit Gaussian noise determined by ``seed``.

    A window of a fixed noise tile at a seed-given offset (drawing fresh normals per layer
    costs more than everything else done to it); layers larger than the tile draw fresh noise.
    """
    h, w = shape[:2]
    if h > _NOISE_TILE_PX or w > _NOISE_TILE_PX:
        return np.random.default_rng(seed).standard_normal((h, w, 3), dtype=np.float32)
    rng = np.random.default_rng(seed)
    y, x = (int(v) for v in rng.integers(0, (_NOISE_TILE_PX - h + 1, _NOISE_TILE_PX - w + 1)))
    return _noise_tile()[y:y + h, x:x + w]


def tiled_noise(shape: tuple[int, int, int], seed: int | list[int], block_px: int = _NOISE_TILE_PX // 2) -> np.ndarray:
    """(h, w, 3) float32 unit Gaussian noise of any size, determined by ``seed``: blocks of
    ``block_px`` squared, each a window of the noise tile at its own seed-given offset (for
    whole-image sensor noise, where fresh normals would cost 0.15 s per 2-Mpixel image)."""
    h, w = shape[:2]
    rng = np.random.default_rng(seed)
    tile = _noise_tile()
    out = np.empty((h, w, 3), np.float32)
    for y0 in range(0, h, block_px):
        for x0 in range(0, w, block_px):
            bh, bw = min(block_px, h - y0), min(block_px, w - x0)
            y, x = (int(v) for v in rng.integers(0, (_NOISE_TILE_PX - bh + 1, _NOISE_TILE_PX - bw + 1)))
            out[y0:y0 + bh, x0:x0 + bw] = tile[y:y + bh, x:x + bw]
    return out


def apply_appearance(colour: np.ndarray, alpha: np.ndarray, recipe: AppearanceRecipe) -> np.ndarray:
    """Colour jitter, blur and noise of a layer's straight colour.

    Brightness and contrast scale the colour (contrast about the object's mean colour);
    saturation and hue scale and rotate its chroma in YIQ space -- all one affine transform.

    Args:
        colour: (h, w, 3) float32 BGR 0..255, straight (not premultiplied).
        alpha: (h, w) float32 in [0, 1]; the mean and the blur use only covered pixels.
        recipe: factors and noise seed.

    Returns:
        (h, w, 3) float32 BGR clipped to 0..255 (meaningful where alpha > 0).
    """
    out = colour
    if (recipe.contrast, recipe.brightness, recipe.saturation, recipe.hue_deg) != (1.0, 1.0, 1.0, 0.0):
        covered = (alpha > 0).view(np.uint8)
        mean = np.array(cv2.mean(out, mask=covered)[:3], dtype=np.float64)
        out = cv2.transform(out, colour_matrix(recipe, mean))
    if recipe.blur_sigma > 0:
        # Normalised convolution: blur colour x alpha and alpha alike, so no dark fringe.
        premul = cv2.GaussianBlur(out * alpha[:, :, None], (0, 0), recipe.blur_sigma)
        weight = cv2.GaussianBlur(alpha, (0, 0), recipe.blur_sigma)
        out = premul / np.maximum(weight, 1e-6)[:, :, None]
    if recipe.noise_sigma > 0:
        out = out + noise_field(out.shape, recipe.noise_seed) * np.float32(recipe.noise_sigma)
    return np.clip(out, 0.0, 255.0, out=out if out is not colour else None)


def motion_kernel(length_px: int, angle_deg: float) -> np.ndarray:
    """(L, L) float32 line kernel of ``length_px`` at ``angle_deg`` (0 = horizontal), sum 1.

    Each tap weighs by its distance to the segment (an anti-aliased one-pixel line), so the
    kernel is point-symmetric and the smear does not shift the object.
    """
    size = int(length_px) | 1
    c = (size - 1) / 2.0
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64) - c
    cos, sin = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    along, across = xx * cos + yy * sin, -xx * sin + yy * cos
    kernel = np.clip(1.0 - np.abs(across), 0.0, 1.0) * np.clip(c + 0.5 - np.abs(along), 0.0, 1.0)
    return (kernel / kernel.sum()).astype(np.float32)


def _blend_alpha(colour: np.ndarray, alpha: np.ndarray, blend: BlendRecipe):
    """(premultiplied colour, effective alpha, poisson?) of one blending mode."""
    mode = blend.mode
    if mode in ("hard", "poisson"):
        effective = (alpha > ALPHA_THRESHOLD).astype(np.float32)
        return cv2.multiply(colour, _three(effective)), effective, mode == "poisson"
    premul = cv2.multiply(colour, _three(alpha))
    if mode == "gaussian":
        sigma = blend.feather_sigma
        effective = cv2.GaussianBlur(alpha, (0, 0), sigma)
        # Inside the old outline: the object's colour under the feathered alpha. Outside, where
        # the feathered alpha now reaches: the blurred premultiplied colour, i.e. the nearby
        # object colour times that alpha.
        out = cv2.GaussianBlur(premul, (0, 0), sigma)
        out = cv2.copyTo(cv2.multiply(colour, _three(effective)), (alpha > 0).view(np.uint8), out)
        return out, effective, False
    if mode == "motion":
        kernel = motion_kernel(blend.motion_length_px, blend.motion_angle_deg)
        out = cv2.filter2D(premul, -1, kernel, borderType=cv2.BORDER_CONSTANT)
        effective = cv2.filter2D(alpha, -1, kernel, borderType=cv2.BORDER_CONSTANT)
        return out, effective, False
    raise AssertionError(f"unknown blend mode {mode!r}")  # the config admits only BLEND_MODES


def _crop_layer(premul: np.ndarray, alpha: np.ndarray, poisson: bool,
                centre: tuple[float, float] | None = None) -> Layer:
    keep = (alpha >= 1e-4).view(np.uint8)  # blur tails far below one grey level are dropped
    x, y, w, h = cv2.boundingRect(keep)
    if w == 0 or h == 0:
        return EMPTY_LAYER
    ys, xs = slice(y, y + h), slice(x, x + w)
    keep = keep[ys, xs].astype(np.float32)
    alpha = np.minimum(alpha[ys, xs], np.float32(1.0)) * keep
    premul = cv2.multiply(np.ascontiguousarray(premul[ys, xs]), _three(keep))  # none where alpha is 0
    return Layer(premul, alpha, poisson, None if centre is None else (centre[0] - x, centre[1] - y))


# --------------------------------------------------------------------------------- images
def render_background(image_bgr: np.ndarray, recipe: BackgroundRecipe, width: int, height: int) -> np.ndarray:
    """Scale a background to cover ``width x height`` (zoomed), crop it, maybe mirror it.

    Never stretches: the crop has the output's aspect ratio (to within a pixel of rounding).

    Args:
        image_bgr: (h, w, 3) uint8 background.
        recipe: zoom >= 1, crop position in [0, 1] of the slack, flip.

    Returns:
        (height, width, 3) uint8.
    """
    bh, bw = image_bgr.shape[:2]
    scale = max(width / bw, height / bh) * recipe.zoom
    crop_w, crop_h = min(bw, width / scale), min(bh, height / scale)
    x0 = recipe.crop_x * (bw - crop_w)
    y0 = recipe.crop_y * (bh - crop_h)
    ix0, iy0 = int(round(x0)), int(round(y0))
    ix1, iy1 = min(bw, max(ix0 + 1, int(round(x0 + crop_w)))), min(bh, max(iy0 + 1, int(round(y0 + crop_h))))
    crop = image_bgr[iy0:iy1, ix0:ix1]
    # Bilinear up to a 2x shrink (``BackgroundCache`` keeps backgrounds near the size needed);
    # area averaging, several times slower, only beyond.
    shrink = max((ix1 - ix0) / width, (iy1 - iy0) / height)
    out = cv2.resize(crop, (width, height), interpolation=cv2.INTER_AREA if shrink > 2 else cv2.INTER_LINEAR)
    if recipe.flip:
        out = cv2.flip(out, 1)
    return out


def paste(image_bgr: np.ndarray, layer: Layer, x: int, y: int) -> None:
    """Paste a layer with its top-left at ``(x, y)``, in place, clipped to the image.

    Args:
        image_bgr: (H, W, 3) uint8, modified.
        layer: from ``prepare_layer``.
        x, y: top-left of the layer array in image pixels (may be negative).
    """
    height, width = image_bgr.shape[:2]
    window = paste_window(layer.shape, x, y, width, height)
    if window is None:
        return
    (rows, cols), (lrows, lcols) = window
    if layer.poisson:
        _paste_poisson(image_bgr, layer, rows, cols, lrows, lcols)
        return
    keep = _three(1.0 - layer.alpha[lrows, lcols])
    region = cv2.multiply(image_bgr[rows, cols], keep, dtype=cv2.CV_32F)
    # convertScaleAbs rounds to nearest and saturates to uint8 (values are >= 0 here).
    image_bgr[rows, cols] = cv2.convertScaleAbs(cv2.add(region, layer.premultiplied_bgr[lrows, lcols]))


# OpenCV erodes the clone mask by 3 px (and clears its outermost pixel) before using the
# source gradients; growing the mask by this much makes them reach the footprint's edge.
_POISSON_GROW = 4
_POISSON_MARGIN = _POISSON_GROW + 2
# Larger clones solve for the smooth correction at half resolution (4x fewer unknowns).
_POISSON_FULL_RES_PX = 128 * 128


def _paste_poisson(image_bgr, layer, rows, cols, lrows, lcols) -> None:
    """Poisson blending (``cv2.seamlessClone``) of a layer, kept exactly on its footprint.

    Inside the footprint the result is the object's texture plus a smooth correction that
    makes it meet the image at its outline: colour and brightness adapt, gradients stay. The
    object's colour is spread a few pixels past its outline first, so that its own gradients
    reach the footprint's edge. For a large object the correction (harmonic inside the mask,
    hence smooth) is solved at half resolution and upsampled.
    """
    mask = layer.footprint[lrows, lcols]
    if not mask.any():
        return
    region = image_bgr[rows, cols]
    weight = mask.astype(np.float32)
    sigma = _POISSON_GROW / 2
    colour = cv2.GaussianBlur(layer.premultiplied_bgr[lrows, lcols], (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    colour /= np.maximum(cv2.GaussianBlur(weight, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT), 1e-6)[:, :, None]
    colour[mask] = layer.premultiplied_bgr[lrows, lcols][mask]
    h, w = mask.shape
    if h * w <= _POISSON_FULL_RES_PX:
        cloned = _seamless_clone(np.clip(colour + 0.5, 0, 255).astype(np.uint8), region, mask).astype(np.float32)
    else:
        size = ((w + 1) // 2, (h + 1) // 2)
        small_colour = cv2.resize(colour, size, interpolation=cv2.INTER_AREA)
        small_mask = cv2.resize(weight, size, interpolation=cv2.INTER_AREA) > 0.25
        small_src = np.clip(small_colour + 0.5, 0, 255).astype(np.uint8)
        small = _seamless_clone(small_src, cv2.resize(region, size, interpolation=cv2.INTER_AREA), small_mask)
        correction = cv2.resize(small.astype(np.float32) - small_src, (w, h), interpolation=cv2.INTER_LINEAR)
        cloned = colour + correction
    out = np.clip(cloned + 0.5, 0, 255).astype(np.uint8)
    image_bgr[rows, cols] = np.where(mask[:, :, None], out, region)


def _seamless_clone(src: np.ndarray, dst: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``cv2.seamlessClone`` of aligned (h, w, 3) uint8 arrays under a (h, w) bool mask.

    The arrays are padded (the image reflected) so that the grown mask never touches their
    edge, and the result is cut back to (h, w).
    """
    m = _POISSON_MARGIN
    dst = cv2.copyMakeBorder(dst, m, m, m, m, cv2.BORDER_REFLECT)
    src = cv2.copyMakeBorder(src, m, m, m, m, cv2.BORDER_REPLICATE)
    grown = cv2.copyMakeBorder(mask.view(np.uint8) * 255, m, m, m, m, cv2.BORDER_CONSTANT, value=0)
    grown = cv2.dilate(grown, np.ones((3, 3), np.uint8), iterations=_POISSON_GROW)
    bx, by, bw, bh = cv2.boundingRect(grown)
    # With this centre OpenCV lays the source's mask box exactly over the destination's.
    cloned = cv2.seamlessClone(src, dst, grown, (bx + bw // 2, by + bh // 2), cv2.NORMAL_CLONE)
    return cloned[m:-m, m:-m]


def jpeg_round_trip(image_bgr: np.ndarray, quality: int | None) -> np.ndarray:
    """The image after JPEG encoding at ``quality`` (1..100) and decoding; itself for None.

    Args:
        image_bgr: (H, W, 3) uint8.
    """
    if quality is None:
        return image_bgr
    ok, encoded = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    assert ok, "OpenCV encodes any uint8 BGR image as JPEG"
    return cv2.imdecode(encoded, cv2.IMREAD_COLOR)


def render_image(background_bgr: np.ndarray, layers: list[Layer], positions: list[tuple[int, int]]) -> np.ndarray:
    """Paste layers in paint order (back to front) onto a copy of a rendered background.

    Args:
        background_bgr: (H, W, 3) uint8 from ``render_background`` (or a warped view of it).
        layers: one layer per item, paint order.
        positions: top-left ``(x, y)`` of each layer; a stereo view passes shifted ``x``.

    Returns:
        (H, W, 3) uint8 image.
    """
    image = background_bgr.copy()
    for layer, (x, y) in zip(layers, positions):
        paste(image, layer, x, y)
    return image
