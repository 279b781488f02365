"""synthgen.compose: layers, blending modes, pasting and background crops, on tiny arrays."""

import cv2
import numpy as np
import pytest

from synthgen import compose
from synthgen.footprint import paste_window
from synthgen.recipe import AppearanceRecipe, BackgroundRecipe, BlendRecipe, LayerRecipe
from synthgen.sources import premultiply, pyramid


def cutout(h=40, w=16, value=(40, 90, 160), soft_edge=False):
    """An RGBA rectangle with a transparent margin, as a pyramid (what Cutout holds)."""
    bgra = np.zeros((h + 4, w + 4, 4), np.uint8)
    bgra[2:-2, 2:-2, :3] = value
    bgra[2:-2, 2:-2, 3] = 255
    if soft_edge:
        bgra[2:-2, 2, 3] = 128
    bgra[0, 0, 3] = 1  # keep the margin inside the alpha > 0 box
    return pyramid(premultiply(bgra))


def layer_recipe(mode="hard", w=20, h=44, rotation=0.0, flip=False, appearance=AppearanceRecipe(), **blend):
    return LayerRecipe(0, w, h, flip, rotation, appearance, BlendRecipe(mode, **blend))


def test_hard_layer_of_an_opaque_rectangle_is_that_rectangle():
    layer = compose.prepare_layer(cutout(), layer_recipe("hard"))
    assert layer.alpha.dtype == np.float32 and layer.premultiplied_bgr.shape == layer.shape + (3,)
    assert set(np.unique(layer.alpha)) <= {0.0, 1.0}
    rows, cols = np.nonzero(layer.footprint)
    box = layer.footprint[rows.min(): rows.max() + 1, cols.min(): cols.max() + 1]
    assert box.all() and box.shape == (40, 16)
    colour = layer.premultiplied_bgr[layer.footprint]
    np.testing.assert_allclose(colour, np.broadcast_to([40, 90, 160], colour.shape), atol=1.0)


def test_rotation_and_flip_keep_the_area():
    flat = compose.prepare_layer(cutout(), layer_recipe("hard"))
    turned = compose.prepare_layer(cutout(), layer_recipe("hard", rotation=30.0, flip=True))
    assert turned.shape[1] > flat.shape[1]  # the rotated box is wider
    assert abs(int(turned.footprint.sum()) - int(flat.footprint.sum())) <= 0.03 * flat.footprint.sum()


def test_feathered_alpha_is_soft_but_keeps_the_outline_at_one_half():
    hard = compose.prepare_layer(cutout(), layer_recipe("hard"))
    soft = compose.prepare_layer(cutout(), layer_recipe("gaussian", feather_sigma=1.5))
    assert 0 < soft.alpha.min() or (soft.alpha == 0).any()
    assert ((soft.alpha > 0.05) & (soft.alpha < 0.95)).sum() > 40  # a real gradient at the edge
    assert abs(int(soft.footprint.sum()) - int(hard.footprint.sum())) <= 0.08 * hard.footprint.sum()
    # Premultiplied colour never exceeds alpha x 255 (no colour where there is no alpha).
    assert (soft.premultiplied_bgr <= soft.alpha[:, :, None] * 255 + 1e-3).all()


def test_motion_blur_smears_colour_and_alpha_alike():
    layer = compose.prepare_layer(cutout(), layer_recipe("motion", motion_length_px=9, motion_angle_deg=0.0))
    hard = compose.prepare_layer(cutout(), layer_recipe("hard"))
    assert layer.shape[1] >= hard.shape[1] + 6  # smeared sideways
    straight = layer.premultiplied_bgr[layer.alpha > 0.2] / layer.alpha[layer.alpha > 0.2][:, None]
    np.testing.assert_allclose(straight, np.broadcast_to([40, 90, 160], straight.shape), atol=2.0)


def test_motion_kernel_is_a_normalised_line():
    for length, angle in ((3, 0.0), (7, 45.0), (9, 100.0)):
        kernel = compose.motion_kernel(length, angle)
        assert kernel.shape == (length | 1, length | 1)
        assert kernel.sum() == pytest.approx(1.0, abs=1e-6)
        np.testing.assert_allclose(kernel, kernel[::-1, ::-1], atol=1e-6)  # symmetric about the centre


def test_neutral_appearance_changes_nothing_and_saturation_zero_gives_grey():
    rng = np.random.default_rng(0)
    colour = (rng.random((12, 9, 3)) * 255).astype(np.float32)
    alpha = np.ones((12, 9), np.float32)
    np.testing.assert_allclose(compose.apply_appearance(colour, alpha, AppearanceRecipe()), colour, atol=1e-4)
    grey = compose.apply_appearance(colour, alpha, AppearanceRecipe(saturation=0.0))
    np.testing.assert_allclose(grey[:, :, 0], grey[:, :, 2], atol=0.5)
    brighter = compose.apply_appearance(colour * 0.5, alpha, AppearanceRecipe(brightness=1.5))
    np.testing.assert_allclose(brighter, colour * 0.75, atol=0.01)


def test_noise_is_fixed_by_its_seed():
    a = compose.noise_field((30, 20, 3), 7)
    assert np.array_equal(a, compose.noise_field((30, 20, 3), 7))
    assert not np.array_equal(a, compose.noise_field((30, 20, 3), 8))
    assert abs(float(a.std()) - 1.0) < 0.15
    big = compose.noise_field((600, 10, 3), 7)  # larger than the tile: drawn afresh
    assert big.shape == (600, 10, 3) and np.array_equal(big, compose.noise_field((600, 10, 3), 7))


def test_paste_is_alpha_compositing_clipped_at_the_border():
    rng = np.random.default_rng(1)
    image = (rng.random((30, 40, 3)) * 255).astype(np.uint8)
    alpha = rng.random((12, 10)).astype(np.float32)
    colour = (rng.random((12, 10, 3)) * 255).astype(np.float32)
    layer = compose.Layer(colour * alpha[:, :, None], alpha)
    for x, y in ((5, 6), (-4, -3), (35, 25), (100, 0)):
        out = image.copy()
        compose.paste(out, layer, x, y)
        expected = image.astype(np.float64)
        canvas = np.zeros((30 + 24, 40 + 20, 3))
        canvas[12:42, 10:50] = expected
        a = np.zeros(canvas.shape[:2])
        p = np.zeros(canvas.shape)
        if -10 < x < 40 and -12 < y < 30:
            a[y + 12: y + 24, x + 10: x + 20] = alpha
            p[y + 12: y + 24, x + 10: x + 20] = layer.premultiplied_bgr
        canvas = canvas * (1 - a[:, :, None]) + p
        np.testing.assert_allclose(out, np.clip(np.rint(canvas[12:42, 10:50]), 0, 255), atol=1)


@pytest.mark.parametrize("h, w", [(40, 16), (220, 90)])  # solved at full and at half resolution
def test_poisson_paste_changes_exactly_the_footprint_and_keeps_the_texture(h, w):
    rng = np.random.default_rng(2)
    image = cv2.GaussianBlur((rng.random((h + 20, w + 34, 3)) * 255).astype(np.uint8), (0, 0), 2)
    striped = np.zeros((h + 4, w + 4, 4), np.uint8)
    striped[2:-2, 2:-2, 3] = 255
    striped[2:-2, 2:-2, :3] = np.where((np.arange(h) // 3 % 2)[:, None, None], 200, 60)
    striped[0, 0, 3] = 1
    layer = compose.prepare_layer(pyramid(premultiply(striped)), layer_recipe("poisson", w=w + 4, h=h + 4))
    assert layer.poisson
    height, width = image.shape[:2]
    for x, y in ((10, 8), (-6, height // 2)):
        out = image.copy()
        compose.paste(out, layer, x, y)
        changed = np.any(out != image, axis=2)
        footprint = np.zeros((height, width), bool)
        (rows, cols), (lrows, lcols) = paste_window(layer.shape, x, y, width, height)
        footprint[rows, cols] = layer.footprint[lrows, lcols]
        assert not (changed & ~footprint).any()
        assert changed[footprint].mean() > 0.9
        # Poisson keeps the object's gradients up to its outline: the stripes are still there.
        stripes = layer.premultiplied_bgr[lrows, lcols][layer.footprint[lrows, lcols]][:, 1]
        assert np.corrcoef(out[footprint][:, 1].astype(float), stripes)[0, 1] > 0.8


def test_background_is_cropped_to_the_output_aspect_never_stretched():
    bh, bw = 600, 1000
    ys, xs = np.mgrid[0:bh, 0:bw]
    background = np.dstack([xs * 255 // (bw - 1), ys * 255 // (bh - 1), np.zeros_like(xs)]).astype(np.uint8)
    for zoom, flip in ((1.0, False), (1.4, True)):
        out = compose.render_background(background, BackgroundRecipe(0, zoom, 0.3, 0.8, flip), 90, 150)
        assert out.shape == (150, 90, 3)
        span_x = abs(float(out[:, -1, 0].mean()) - float(out[:, 0, 0].mean())) / 255 * bw
        span_y = abs(float(out[-1, :, 1].mean()) - float(out[0, :, 1].mean())) / 255 * bh
        assert span_x / span_y == pytest.approx(90 / 150, rel=0.05)
        assert span_y == pytest.approx(bh / zoom, rel=0.05)  # covering the height, zoomed
        assert (out[:, -1, 0].mean() < out[:, 0, 0].mean()) == flip


def test_small_background_is_scaled_up_to_cover():
    background = np.full((10, 30, 3), 77, np.uint8)
    out = compose.render_background(background, BackgroundRecipe(0, 1.0, 0.5, 0.5, False), 64, 48)
    assert out.shape == (48, 64, 3) and (out == 77).all()


def test_render_image_paints_in_order():
    background = np.zeros((20, 20, 3), np.uint8)
    red = compose.Layer(np.full((10, 10, 3), (0, 0, 255), np.float32), np.ones((10, 10), np.float32))
    green = compose.Layer(np.full((10, 10, 3), (0, 255, 0), np.float32), np.ones((10, 10), np.float32))
    image = compose.render_image(background, [red, green], [(0, 0), (5, 5)])
    assert tuple(image[2, 2]) == (0, 0, 255) and tuple(image[7, 7]) == (0, 255, 0)
    assert (background == 0).all()  # the background itself is not modified
