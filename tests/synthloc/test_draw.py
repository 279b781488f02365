"""synthloc.draw: overlays are deterministic, stay on the image grid, and reject bad shapes."""

import numpy as np
import pytest

from synthloc.draw import colormap_bgr, draw_instances, draw_label, image_grid, palette_bgr


def _scene():
    image = np.full((120, 160, 3), 90, np.uint8)
    masks = np.zeros((2, 120, 160), bool)
    masks[0, 30:90, 20:50] = True
    masks[1, 40:110, 100:140] = True
    boxes_xyxy = np.array([[20, 30, 50, 90], [100, 40, 140, 110]], float)
    return image, masks, boxes_xyxy


def test_palette_is_deterministic_and_distinct():
    a = palette_bgr(range(12))
    assert a.shape == (12, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, palette_bgr(list(range(12))))
    np.testing.assert_array_equal(palette_bgr([5]), a[5:6])
    assert palette_bgr([]).shape == (0, 3)
    # Every pair of the first 12 colours differs clearly (L1 distance in BGR).
    dist = np.abs(a[:, None].astype(int) - a[None].astype(int)).sum(-1)
    assert dist[~np.eye(12, dtype=bool)].min() > 40


def test_draw_instances_fills_masks_draws_boxes_and_keeps_input():
    image, masks, boxes = _scene()
    before = image.copy()
    out = draw_instances(image, masks=masks, boxes_xyxy=boxes, labels=["trunk", "trunk 0.5"])
    np.testing.assert_array_equal(image, before)  # the input is not modified
    assert out.shape == image.shape and out.dtype == np.uint8
    colours = palette_bgr([0, 1]).astype(float)
    # Inside a mask, away from edges and labels, the fill is the blend of image and colour.
    expected = np.round(0.55 * 90 + 0.45 * colours[0])
    np.testing.assert_allclose(out[60, 35], expected, atol=1)
    # Far from every instance the image is untouched.
    np.testing.assert_array_equal(out[5, 80], image[5, 80])
    # The box outline of instance 1 is drawn in its colour (bottom edge, below the label).
    np.testing.assert_allclose(out[109, 120], colours[1], atol=30)
    assert not np.array_equal(out, draw_instances(image, masks=masks, boxes_xyxy=boxes))  # labels drawn


def test_draw_instances_is_deterministic_and_accepts_partial_inputs():
    image, masks, boxes = _scene()
    a = draw_instances(image, masks=masks, labels=["a", "b"])
    np.testing.assert_array_equal(a, draw_instances(image, masks=masks, labels=["a", "b"]))
    only_boxes = draw_instances(image, boxes_xyxy=boxes)
    assert (only_boxes != image).any()
    np.testing.assert_array_equal(draw_instances(image), image)
    gray = draw_instances(image[..., 0], masks=masks[:1])
    assert gray.shape == (120, 160, 3)
    # Boxes reaching outside the image and per-category colours are fine.
    out = draw_instances(image, boxes_xyxy=[[-10, -10, 400, 400]], labels=["big"],
                         colors=palette_bgr([3]))
    assert out.shape == image.shape


@pytest.mark.parametrize("kwargs, match", [
    ({"masks": np.zeros((1, 10, 10), bool)}, r"masks of shape \(1, 10, 10\): expected \(N, 120, 160\)"),
    ({"masks": np.zeros((2, 120, 160), bool), "labels": ["x"]}, "labels has 1 entries but another argument has 2"),
    ({"boxes_xyxy": np.zeros((2, 4)), "colors": [[0, 0, 0]]}, "colors has 1 entries"),
    ({"alpha": 1.5}, r"alpha 1.5: expected a value in 0..1"),
])
def test_draw_instances_rejects_bad_shapes(kwargs, match):
    image, _, _ = _scene()
    with pytest.raises(ValueError, match=match):
        draw_instances(image, **kwargs)


def test_draw_instances_rejects_bad_image():
    with pytest.raises(ValueError, match="expected uint8"):
        draw_instances(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match=r"image of shape \(4, 4, 2\)"):
        draw_instances(np.zeros((4, 4, 2), np.uint8))


def test_draw_label_stays_inside_the_image():
    image = np.zeros((40, 60, 3), np.uint8)
    draw_label(image, "a long label text", (55, 2), (0, 255, 255))
    assert image.any()
    # The label moved inside: the right-most column got paint, and nothing wrapped around.
    assert image[:, -1].any() and image[:, 0].any()


def test_image_grid_layout_and_aspect():
    tall = np.full((200, 100, 3), 255, np.uint8)
    wide = np.full((50, 200, 3), 128, np.uint8)
    grid = image_grid([tall, wide, tall], cols=2, cell_size=(80, 60), gap_px=4)
    assert grid.shape == (2 * 64 + 4, 2 * 84 + 4, 3)
    # The tall image is letterboxed: 30x60 in the middle of an 80x60 cell.
    cell = grid[4:64, 4:84]
    assert (cell[:, 25:55] == 255).all() and (cell[:, :20] == 40).all()
    # The wide image fills the cell's width: 80x20.
    cell = grid[4:64, 88:168]
    assert (cell[20:40] == 128).all() and (cell[:15] == 40).all()
    # The fourth cell is empty background.
    assert (grid[68:128, 88:168] == 40).all()


def test_image_grid_captions_and_errors():
    images = [np.zeros((30, 30, 3), np.uint8)] * 2
    with_captions = image_grid(images, 2, (100, 100), captions=["one", ""])
    plain = image_grid(images, 2, (100, 100))
    assert (with_captions != plain).any()
    with pytest.raises(ValueError, match="at least one image"):
        image_grid([], 2, (10, 10))
    with pytest.raises(ValueError, match="cols 0: expected >= 1"):
        image_grid(images, 0, (10, 10))
    with pytest.raises(ValueError, match=r"cell size \(0, 10\)"):
        image_grid(images, 1, (0, 10))
    with pytest.raises(ValueError, match="1 captions for 2 images"):
        image_grid(images, 1, (10, 10), captions=["x"])


def test_colormap_spans_turbo_from_blue_to_red_and_blacks_out_unknown_pixels():
    values = np.tile(np.linspace(0, 10, 101, dtype=np.float32), (4, 1))
    values[0, 0] = np.nan
    values[0, 1] = np.inf
    colours, top = colormap_bgr(values, max_value=10)
    assert colours.shape == (4, 101, 3) and colours.dtype == np.uint8 and top == 10
    assert (colours[0, :2] == 0).all()
    low, high = colours[1, 0].astype(int), colours[1, -1].astype(int)
    assert low[0] > low[2] and high[2] > high[0]  # far blue(ish), near red
    _, default_top = colormap_bgr(values)
    assert default_top == pytest.approx(np.percentile(values[np.isfinite(values)], 99))
    assert colormap_bgr(np.full((2, 2), np.nan))[1] == 1.0
    with pytest.raises(ValueError, match=r"values of shape \(2, 2, 3\): expected an \(H, W\) array"):
        colormap_bgr(np.zeros((2, 2, 3)))
