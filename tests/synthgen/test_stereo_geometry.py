"""synthgen's camera model and stereo rendering, in memory: the rig's ground plane, camera-mode
recipes (depth, real size, base row, paint order), sub-pixel layer shifts, the background warp
and the ground-truth disparity rule."""

import math

import cv2
import numpy as np
import pytest

from synthgen.annotate import layer_shares
from synthgen.camera import Rig, base_edge_row
from synthgen.compose import Layer, paste
from synthgen.config import CameraConfig, GenerateConfig, rig_from_config
from synthgen.footprint import base_point, footprint_box
from synthgen.draws import category_probabilities
from synthgen.recipe import StereoRecipe
from synthgen.sampling import sample_recipe
from synthgen.sources import Cutout, Sources, premultiply, pyramid
from synthgen.splits import make_pools
from synthgen.stereo_render import camera_differences, disparity_map, seen_in_right, shift_layer, warp_background
from synthloc.config import from_dict


def test_rig_from_config_focal_length_and_principal_point():
    rig = rig_from_config(CameraConfig(), (960, 600))
    assert rig.focal_px == pytest.approx(480.0) and (rig.cx_px, rig.cy_px) == (479.5, 299.5)
    rig = rig_from_config(CameraConfig(focal_px=700.0, principal_point=(400.0, 280.0)), (960, 600))
    assert (rig.focal_px, rig.cx_px, rig.cy_px) == (700.0, 400.0, 280.0)
    focal = rig_from_config(CameraConfig(hfov_deg=60.0), (800, 600)).focal_px
    assert focal == pytest.approx(400 / math.tan(math.pi / 6))


@pytest.mark.parametrize("pitch_deg", [0.0, 4.0, -3.0])
def test_ground_rows_and_depths_invert_each_other_and_lie_on_the_ground_plane(pitch_deg):
    rig = Rig(640, 480, 320.0, 319.5, 239.5, 0.12, 1.6, pitch_deg)
    for depth in (2.0, 5.5, 19.0):
        row = rig.ground_row(depth)
        assert row > rig.horizon_row
        assert float(rig.ground_depth(row)) == pytest.approx(depth, rel=1e-12)
        point = rig.backproject(100.0, row, depth)
        assert rig.ground_height_m(point) == pytest.approx(0.0, abs=1e-12)
    assert np.isinf(rig.ground_depth(rig.horizon_row - 1.0))
    # The integer base row: its bottom edge is where the ground of the returned depth meets the image.
    row, depth = base_edge_row(rig, 7.3)
    assert abs(rig.ground_row(depth) - (row + 0.5)) < 1e-9 and abs(depth - 7.3) < 0.2
    # Nearer ground is lower in the image and has a larger disparity.
    d = rig.background_disparity(far_depth_m=50.0)
    assert d.shape == (480,) and np.all(np.diff(d) >= 0)
    far = rig.disparity_px(50.0)
    assert d[0] == pytest.approx(far) and d[-1] == pytest.approx(rig.disparity_px(float(rig.ground_depth(479))))
    assert np.all(rig.background_disparity(50.0, ground=False) == np.float32(far))


def test_the_rectified_calibration_is_what_the_stereo_reader_expects():
    from stereo.calib import from_mapping

    rig = Rig(960, 600, 480.0, 479.5, 299.5, 0.12, 1.6, 0.0)
    geometry = from_mapping(rig.calibration(), "rig").rectified_geometry()
    assert (geometry.focal_px, geometry.cx_px, geometry.baseline_m, geometry.doffs_px) == (480.0, 479.5, 0.12, 0.0)
    window = rig.crop(-10, -20, 1000, 640)
    assert (window.cx_px, window.cy_px) == (489.5, 319.5)


# ------------------------------------------------------------------------------ camera recipes
def drawn_cutout(rng, name, category):
    h, w = int(rng.integers(60, 120)), int(rng.integers(12, 30))
    bgra = np.zeros((h, w, 4), np.uint8)
    bgra[:, 2:w - 2, 3] = 255
    bgra[:, :, :3] = (rng.random((h, w, 3)) * 150 + 50).astype(np.uint8)
    return Cutout(name, category, pyramid(premultiply(bgra)))


def camera_sources():
    rng = np.random.default_rng(3)
    cutouts = tuple(drawn_cutout(rng, f"trunk/{i}.png", "trunk") for i in range(3))
    distractors = tuple(drawn_cutout(rng, f"d{i}.png", None) for i in range(2))
    return Sources(("trunk",), cutouts, (), distractors, "in-memory")


@pytest.mark.parametrize("pitch_deg", [0.0, 5.0])
def test_camera_mode_places_real_sizes_on_the_ground_far_to_near(pitch_deg):
    config = from_dict(GenerateConfig, {
        "size": [320, 240], "placement": {"mode": "camera", "max_truncation": 0.3},
        "objects": {"min_count": 4, "max_count": 8, "rotation_deg": 0.0, "negative_fraction": 0.0},
        "blending": {"hard": 1.0, "gaussian": 0.0, "poisson": 0.0, "motion": 0.0},
        "camera": {"pitch_deg": pitch_deg}, "scene": {"depth_range_m": [2.0, 15.0]}})
    sources = camera_sources()
    rig = rig_from_config(config.camera, config.size)
    pools = make_pools([1, 1, 1], sources.categories, 1, 2, config.splits, 0)  # one background, never read
    seen = 0
    for index in range(6):
        recipe, layers = sample_recipe(index, config, sources, pools, category_probabilities(sources, config), rig)
        depths = [item.depth_m for item in recipe.items]
        assert depths == sorted(depths, reverse=True)  # painted far to near
        for item, layer in zip(recipe.items, layers):
            footprint = layer.footprint
            bottom = item.y_px + footprint_box(footprint)[1]
            assert rig.ground_row(item.depth_m) == pytest.approx(bottom + 0.5, abs=1e-6)  # stands on the ground
            base = rig.backproject(item.x_px + base_point(footprint)[0], bottom + 0.5, item.depth_m)
            assert rig.ground_height_m(base) == pytest.approx(0.0, abs=1e-9)
            assert 2.0 - 0.1 <= item.depth_m <= 15.0 * 1.25 ** 7  # moved farther only to fit the frame
            # pixel height = f * H / Z with H in the configured range (to within the pixel rounding)
            low, high = (config.objects if item.kind == "object" else config.distractors).size_m.height_range_m
            height_m, pixel_m = item.layer.height_px * item.depth_m / rig.focal_px, item.depth_m / rig.focal_px
            assert low - pixel_m <= height_m <= high + pixel_m
            if item.kind == "object":
                assert 0.15 * 0.9 <= item.width_m <= 0.6 * 1.1
                source = sources.cutouts[item.layer.source]
                widths = np.count_nonzero(footprint, axis=1)
                measured = np.median(widths[widths > 0]) * item.depth_m / rig.focal_px
                assert measured == pytest.approx(item.width_m, abs=1.5 * item.depth_m / rig.focal_px)
                assert source.median_width_px > 0
            seen += 1
    assert seen >= 12


def test_stereo_promotes_ground_placement_and_refuses_uniform():
    assert from_dict(GenerateConfig, {"stereo": True}).placement.mode == "camera"
    assert from_dict(GenerateConfig, {"stereo": False}).placement.mode == "ground"
    with pytest.raises(ValueError, match=r"^placement.mode: got 'uniform', expected camera or ground with --stereo"):
        from_dict(GenerateConfig, {"stereo": True, "placement": {"mode": "uniform"}})
    with pytest.raises(ValueError, match=r"^camera.rectified: got false, expected true without --stereo"):
        from_dict(GenerateConfig, {"camera": {"rectified": False}})
    with pytest.raises(ValueError, match=r"^scene.far_depth_range_m: got \[10.0, 20.0\], expected \[low, high\] with 20 <"):
        from_dict(GenerateConfig, {"stereo": True, "scene": {"depth_range_m": [2, 20], "far_depth_range_m": [10, 20]}})
    with pytest.raises(ValueError, match=r"^camera.pitch_deg: got -50.0, expected a pitch that keeps the horizon"):
        from_dict(GenerateConfig, {"stereo": True, "camera": {"pitch_deg": -50.0}})
    with pytest.raises(ValueError, match=r"^camera.principal_point: got \[700.0, 10.0\], expected \[cx, cy\] inside"):
        from_dict(GenerateConfig, {"stereo": True, "size": [640, 480], "camera": {"principal_point": [700, 10]}})
    with pytest.raises(ValueError, match=r"^objects.size_m.width_range_m: got \[0.0, 0.5\]"):
        from_dict(GenerateConfig, {"objects": {"size_m": {"width_range_m": [0.0, 0.5]}}})


# ----------------------------------------------------------------------------- stereo rendering
def smooth_layer(h=30, w=20, poisson=False):
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    alpha = 0.8 * np.exp(-((xx - w / 2) ** 2 / 18 + (yy - h / 2) ** 2 / 60)).astype(np.float32)
    colour = np.dstack([100 + 3 * xx, 80 + 2 * yy, 60 + xx + yy]).astype(np.float32)
    if poisson:
        alpha = (alpha > 0.5).astype(np.float32)
    return Layer(colour * alpha[:, :, None], alpha, poisson)


@pytest.mark.parametrize("shift", [-7.3, -0.5, 2.75, -4.0])
def test_shift_layer_moves_the_layer_by_a_fraction_of_a_pixel(shift):
    layer = smooth_layer()
    moved, offset = shift_layer(layer, shift)
    xs = np.arange(layer.shape[1])
    centroid = (layer.alpha.sum(axis=0) * xs).sum() / layer.alpha.sum()
    xs_moved = np.arange(moved.shape[1]) + offset
    moved_centroid = (moved.alpha.sum(axis=0) * xs_moved).sum() / moved.alpha.sum()
    assert moved_centroid == pytest.approx(centroid + shift, abs=2e-3)
    assert moved.alpha.sum() == pytest.approx(layer.alpha.sum(), rel=1e-3)
    assert np.all(moved.premultiplied_bgr <= 255 * moved.alpha[:, :, None] + 1e-3)
    assert moved.premultiplied_bgr.min() >= 0
    if shift == int(shift):
        assert moved is layer and offset == shift
    # Pasted, the shifted layer draws what the input layer draws at the shifted place.
    canvas = np.full((40, 60, 3), 30, np.uint8)
    a, b = canvas.copy(), canvas.copy()
    paste(a, moved, 25 + offset, 5)
    paste(b, layer, 25, 5)
    reference = cv2.warpAffine(b, np.float32([[1, 0, shift], [0, 1, 0]]), (60, 40), flags=cv2.INTER_CUBIC,
                               borderMode=cv2.BORDER_REPLICATE)
    assert np.abs(a.astype(int) - reference.astype(int))[:, 5:-5].max() <= 2


def test_a_shifted_poisson_layer_stays_binary():
    moved, _ = shift_layer(smooth_layer(poisson=True), -3.4)
    assert moved.poisson and set(np.unique(moved.alpha)) <= {0.0, 1.0}


def test_warp_background_moves_each_row_by_its_disparity():
    rng = np.random.default_rng(0)
    background = (rng.random((6, 40, 3)) * 255).astype(np.uint8)
    rows = np.array([0, 1, 2, 3, 4, 5], np.float32)
    right = warp_background(background, rows, 30)
    for y in range(6):
        assert np.array_equal(right[y], background[y, y:y + 30])


def test_disparity_is_that_of_the_largest_share():
    full = np.ones((4, 6), np.float32)
    back = Layer(np.zeros((4, 6, 3), np.float32), full.copy())
    front = Layer(np.zeros((4, 3, 3), np.float32), np.array([[0.3, 0.6, 1.0]] * 4, np.float32))
    shares, background = layer_shares([back, front], [(0, 0), (2, 0)], 8, 4)
    d = disparity_map(shares, background, [5.0, 9.0], np.full(4, 1.5, np.float32))
    # columns 0-1: back only; 2: back's 0.7 beats front's 0.3; 3-4: front; 5: back; 6-7: the background
    assert d[0].tolist() == [5.0, 5.0, 5.0, 9.0, 9.0, 5.0, 1.5, 1.5]


def test_camera_differences_are_the_right_gain_and_blur_and_each_views_own_noise():
    image = np.full((300, 600, 3), 100, np.uint8)
    stereo = StereoRecipe(far_depth_m=50.0, right_gain=1.1, right_blur_sigma=0.0, noise_sigma_left=2.0,
                          noise_sigma_right=2.0, noise_seed=123)
    left, right = camera_differences(image, image, stereo)
    assert abs(left.mean() - 100) < 0.05 and abs(right.mean() - 110) < 0.05
    assert np.std(left.astype(np.float64)) == pytest.approx(2.0, rel=0.05)
    assert abs(np.corrcoef(left.ravel().astype(float), right.ravel().astype(float))[0, 1]) < 0.02  # independent
    assert all(np.array_equal(a, b) for a, b in zip((left, right), camera_differences(image, image, stereo)))
    quiet = StereoRecipe(50.0, 1.0, 0.0, 0.0, 0.0, 1)
    assert all(a is image for a in camera_differences(image, image, quiet))
    edge = np.zeros((20, 20, 3), np.uint8)
    edge[:, 10:] = 200
    blurred = camera_differences(edge, edge, StereoRecipe(50.0, 1.0, 1.5, 0.0, 0.0, 1))[1]
    assert 0 < blurred[10, 9, 0] < 200 and np.array_equal(camera_differences(edge, edge, quiet)[0], edge)


def test_seen_in_right_marks_what_a_nearer_object_hides_and_what_leaves_the_view():
    disparity = np.full((3, 40), 2.0, np.float32)
    disparity[:, 20:30] = 6.0  # an object: right columns 14..23, hiding background columns 16..19
    seen = seen_in_right(disparity)
    hidden = sorted(set(range(40)) - set(np.flatnonzero(seen[1])))
    # 0-1 leave the view; 16-19 are hidden; 15 lands next to the object (counted hidden)
    assert hidden == [0, 1, 15, 16, 17, 18, 19]
    assert np.array_equal(seen[0], seen[2])
