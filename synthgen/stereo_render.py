"""The right view and the ground-truth disparity of a ``--stereo`` scene (pure numpy/OpenCV).

The scene is layered: a background photo given a depth per row (``Rig.background_disparity``:
ground plane below the horizon, a far plane above), and the recipe's items, each a billboard at
its depth Z, painted far to near. The left view is the mono compositor's image. The right view
is the same scene seen ``B`` metres to the right:

- the background moves left by its row's disparity: ``right(x, y) = left(x + d(y), y)``. Its
  disparity is constant along each row, so this backward warp hides and uncovers nothing and
  is exact; the left background is rendered ``ceil(max d)`` columns wider than the image so
  that the right view's last columns have content too;
- each item's layer (the very same layer: appearance, blend and alpha included) is resampled
  by the fractional part of ``x - d`` (Catmull-Rom, on premultiplied colour and alpha) and pasted
  at the whole part, in the same far-to-near order as in the left view, so that occlusions
  agree; what an object hides in one view and uncovers in the other is the background's
  complete layer behind it.

The ground-truth disparity of a left pixel is that of whatever has the largest share of its
colour (``annotate.layer_shares``: an object's alpha times the transparency of everything
painted after it; the background's share is what is left), so inside every visible mask it is
exactly the object's ``f * B / Z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .annotate import layer_shares
from .camera import Rig
from .compose import Layer, render_image, tiled_noise
from .config import ALPHA_THRESHOLD
from .recipe import ImageRecipe, StereoRecipe

_SHIFT_PAD = 2  # columns a cubic shift can spread a layer by, on each side
_WARP_MARGIN = 3  # extra background columns beyond the largest background disparity


@dataclass(frozen=True)
class StereoViews:
    """Both views of a scene on its grid and the left view's ground truth.

    Attributes:
        left_bgr, right_bgr: (H, W, 3) uint8 images (before camera differences).
        disparity_px: (H, W) float32 disparity of every left pixel, finite.
    """

    left_bgr: np.ndarray
    right_bgr: np.ndarray
    disparity_px: np.ndarray


def background_columns(rig: Rig, far_depth_m: float, ground: bool) -> int:
    """How many columns the left background must be rendered with (image width plus the
    largest background disparity and a margin)."""
    d_max = float(rig.background_disparity(far_depth_m, ground).max())
    return rig.width + int(math.ceil(d_max)) + _WARP_MARGIN


def catmull_rom_weights(u: np.ndarray | float) -> np.ndarray:
    """(..., 4) float32 weights of samples ``i - 1 .. i + 2`` for the value at ``i + u``, 0 <= u < 1.

    Catmull-Rom (Keys' cubic with a = -1/2) reproduces quadratics, so a shift by it moves
    smooth content by exactly the fraction asked; OpenCV's INTER_CUBIC (a = -3/4) lags by up
    to 0.05 px, and its remap quantises positions to 1/32 px.
    """
    u = np.asarray(u, np.float64)[..., None]
    u2, u3 = u * u, u * u * u
    return (np.concatenate([-u3 + 2 * u2 - u, 3 * u3 - 5 * u2 + 2, -3 * u3 + 4 * u2 + u, u3 - u2], axis=-1)
            / 2.0).astype(np.float32)


def shift_layer(layer: Layer, shift_px: float) -> tuple[Layer, int]:
    """A layer moved right by ``shift_px`` (any real number), as a layer and a whole offset.

    Pasting the returned layer at ``(x + offset, y)`` draws the input layer at ``(x +
    shift_px, y)``: the fractional part is resampled (Catmull-Rom, on premultiplied colour and
    alpha) into a layer ``2 * _SHIFT_PAD`` columns wider, clipped back to valid values. A
    Poisson layer stays binary (its resampled alpha thresholded at 0.5).

    Args:
        layer: from ``compose.prepare_layer``.
        shift_px: horizontal displacement in pixels (the right view's is ``-d``).
    """
    whole = math.floor(shift_px)
    frac = shift_px - whole
    if frac < 1e-6:
        return layer, whole
    pad = _SHIFT_PAD
    stacked = cv2.copyMakeBorder(cv2.merge([*cv2.split(layer.premultiplied_bgr), layer.alpha]), 0, 0, pad, pad,
                                 cv2.BORDER_CONSTANT, value=0)
    # out(x) = in(x - frac) = the value at (x - 1) + (1 - frac): taps x - 2 .. x + 1.
    kernel = catmull_rom_weights(1.0 - frac)[None, :]
    moved = cv2.filter2D(stacked, -1, kernel, anchor=(2, 0), borderType=cv2.BORDER_CONSTANT)
    alpha = np.clip(moved[:, :, 3], 0.0, 1.0)
    alpha[alpha < 1e-4] = 0.0  # ringing tails, as ``compose`` drops blur tails
    premul = np.minimum(np.maximum(moved[:, :, :3], 0.0), 255.0 * alpha[:, :, None])
    if layer.poisson:
        binary = (alpha > ALPHA_THRESHOLD).astype(np.float32)
        colour = premul / np.maximum(alpha, 1e-6)[:, :, None]
        return Layer(colour * binary[:, :, None], binary, True), whole - pad
    return Layer(premul, alpha), whole - pad


def warp_background(background_bgr: np.ndarray, disparity_rows_px: np.ndarray, width: int) -> np.ndarray:
    """The right view of a background whose disparity is constant along each row.

    Args:
        background_bgr: (H, W', 3) uint8 left background, W' >= width + max disparity + 3.
        disparity_rows_px: (H,) float32 disparity of each row, >= 0.
        width: output width.

    Returns:
        (H, width, 3) uint8 with ``right(x, y) = left(x + d(y), y)`` (Catmull-Rom along the row).
    """
    d = disparity_rows_px.astype(np.float64)
    whole = np.floor(d).astype(np.int64)
    weights = catmull_rom_weights(d - whole)
    # One replicated column in front: the tap x - 1 of x = 0.
    source = cv2.copyMakeBorder(background_bgr, 0, 0, 1, 0, cv2.BORDER_REPLICATE).astype(np.float32)
    out = np.empty((len(d), width, 3), np.float32)
    for y, (i, w) in enumerate(zip(whole, weights)):
        row = source[y]
        out[y] = w[0] * row[i:i + width] + w[1] * row[i + 1:i + 1 + width] + w[2] * row[i + 2:i + 2 + width] \
            + w[3] * row[i + 3:i + 3 + width]
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def disparity_map(shares: list, background_share: np.ndarray, disparities_px: list[float],
                  disparity_rows_px: np.ndarray) -> np.ndarray:
    """(H, W) float32: per pixel the disparity of the layer (or background) with the largest share.

    Args:
        shares, background_share: from ``annotate.layer_shares``.
        disparities_px: each layer's disparity.
        disparity_rows_px: (H,) the background's disparity per row.
    """
    height, width = background_share.shape
    disparity = np.repeat(disparity_rows_px.astype(np.float32)[:, None], width, axis=1)
    best = background_share.copy()
    for share, d in zip(shares, disparities_px):
        if share is None:
            continue
        rows, cols, value = share
        best_window, disparity_window = best[rows, cols], disparity[rows, cols]  # views
        wins = value > best_window
        best_window[wins] = value[wins]
        disparity_window[wins] = d
    return disparity


def seen_in_right(disparity_px: np.ndarray, tolerance_px: float = 0.5) -> np.ndarray:
    """(H, W) bool: left pixels whose match ``x - d`` lies in the right view and is not hidden
    there by something nearer (Middlebury's "non-occluded"), from a left disparity map.

    Each row's pixels are splatted onto their rounded right columns keeping the largest
    disparity (a z-buffer); a pixel counts as hidden when a disparity larger than its own by
    more than ``tolerance_px`` lands on its column or a neighbour.

    Args:
        disparity_px: (H, W) float disparity of the left view, finite.
    """
    h, w = disparity_px.shape
    target = np.round(np.arange(w)[None, :] - disparity_px).astype(np.int64)
    rows = np.repeat(np.arange(h)[:, None], w, axis=1)
    inside = (target >= 0) & (target < w)
    nearest = np.full((h, w + 2), -np.inf)
    np.maximum.at(nearest, (rows[inside], target[inside] + 1), disparity_px[inside])
    t = np.clip(target, 0, w - 1) + 1
    front = np.maximum(np.maximum(nearest[rows, t - 1], nearest[rows, t]), nearest[rows, t + 1])
    return inside & (front <= disparity_px + tolerance_px)


def render_views(background_bgr: np.ndarray, layers: list[Layer], recipe: ImageRecipe, rig: Rig,
                 ground: bool) -> StereoViews:
    """Left view, right view and left ground-truth disparity of a stereo recipe.

    Args:
        background_bgr: (H, W', 3) uint8 left background, ``background_columns`` wide.
        layers: the recipe's layers (paint order).
        recipe: items with ``depth_m``, and its ``stereo`` part.
        rig: the grid's camera (``recipe.width x recipe.height``).
        ground: the background's lower part is the ground plane (``scene.ground``).
    """
    width, height = recipe.width, recipe.height
    assert recipe.stereo is not None
    assert background_bgr.shape[1] >= background_columns(rig, recipe.stereo.far_depth_m, ground)
    disparity_rows = rig.background_disparity(recipe.stereo.far_depth_m, ground)
    positions = [(item.x_px, item.y_px) for item in recipe.items]
    disparities = [float(rig.disparity_px(item.depth_m)) for item in recipe.items]
    left = render_image(background_bgr[:, :width], layers, positions)
    right_layers, right_positions = [], []
    for layer, (x, y), d in zip(layers, positions, disparities):
        moved, offset = shift_layer(layer, -d)
        right_layers.append(moved)
        right_positions.append((x + offset, y))
    right = render_image(warp_background(background_bgr, disparity_rows, width), right_layers, right_positions)
    shares, background_share = layer_shares(layers, positions, width, height)
    return StereoViews(left, right, disparity_map(shares, background_share, disparities, disparity_rows))


def camera_differences(left_bgr: np.ndarray, right_bgr: np.ndarray,
                       stereo: StereoRecipe) -> tuple[np.ndarray, np.ndarray]:
    """Both views after the cameras' differences: the right one's gain and blur, each one's noise.

    Args:
        left_bgr, right_bgr: (H, W, 3) uint8 views.
        stereo: gain, blur sigma (px), noise std per view (8-bit levels) and the noise seed.

    Returns:
        The two (H, W, 3) uint8 views (rounded and saturated; the inputs themselves where
        nothing changes).
    """
    out = []
    for k, (image, gain, blur, noise) in enumerate((
            (left_bgr, 1.0, 0.0, stereo.noise_sigma_left),
            (right_bgr, stereo.right_gain, stereo.right_blur_sigma, stereo.noise_sigma_right))):
        if blur > 0:
            image = cv2.GaussianBlur(image, (0, 0), blur)
        if noise > 0:
            field = tiled_noise(image.shape, [stereo.noise_seed, k])
            image = cv2.addWeighted(image, gain, field, noise, 0.0, dtype=cv2.CV_8U)
        elif gain != 1.0:
            image = cv2.convertScaleAbs(image, alpha=gain)
        out.append(image)
    return out[0], out[1]
