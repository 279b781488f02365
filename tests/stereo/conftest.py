"""Shared scenes for the stereo tests: ray-cast pairs with exact geometry, written to files."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereo import synthetic
from synthloc import coco
from synthloc.fileio import write_yaml_atomic
from synthloc.masks import encode_rle

FOCAL_PX = 500.0
BASELINE_M = 0.12
SIZE = (480, 360)


@pytest.fixture(scope="session")
def forest():
    """A rectified rig, a forest scene of flat trunks and its two rendered views."""
    rig = synthetic.rectified_rig(SIZE, FOCAL_PX, BASELINE_M)
    scene = synthetic.forest_scene(np.random.default_rng(7), n_trunks=4, depth_range_m=(2.5, 8.0),
                                   focal_px=FOCAL_PX)
    left, right = synthetic.render_pair(scene, rig)
    return rig, scene, left, right


def _trunk_masks(scene, view, min_pixels: int = 200) -> list[tuple[object, np.ndarray]]:
    out = []
    for trunk in scene.trunks:
        mask = view.object_id == trunk.object_index
        if mask.sum() >= min_pixels:
            out.append((trunk, mask))
    return out


@pytest.fixture(scope="session")
def forest_trunks(forest):
    """(trunk ground truth, visible left mask) of the forest's trunks that show 200+ pixels."""
    _, scene, left, _ = forest
    return _trunk_masks(scene, left)


@pytest.fixture
def forest_files(tmp_path, forest):
    """``write(box_only=False)`` writes the forest as files under tmp_path; returns their paths."""
    return lambda box_only=False: _write_forest(tmp_path / "scene", forest, box_only=box_only)


def _write_forest(folder: Path, forest, *, box_only: bool = False) -> dict[str, Path]:
    """Write the forest pair as a synthgen-like stereo dataset plus detections from its GT masks.

    Returns:
        Paths: ``left``, ``right`` (folders), ``calib``, ``preds`` and ``gt`` (annotations.json).
    """
    rig, scene, left, right = forest
    (folder / "images").mkdir(parents=True, exist_ok=True)
    (folder / "right").mkdir(exist_ok=True)
    cv2.imwrite(str(folder / "images" / "pair.png"), left.image)
    cv2.imwrite(str(folder / "right" / "pair.png"), right.image)
    write_yaml_atomic(folder / "calib.yaml", rig.calibration.to_dict())
    geometry = rig.calibration.rectified_geometry()
    dataset = coco.new_dataset(coco.categories_from_names(["trunk"]))
    dataset["images"].append({"id": 1, "file_name": "pair.png", "width": SIZE[0], "height": SIZE[1],
                              "right_file_name": "pair.png", "disparity_file_name": "pair.pfm"})
    preds = []
    for k, (trunk, mask) in enumerate(_trunk_masks(scene, left), start=1):
        ys, xs = np.nonzero(mask)
        location = geometry.backproject(xs.mean(), ys.mean(), trunk.depth_m).tolist()
        ann = coco.annotation_from_mask(mask, annotation_id=k, image_id=1, category_id=1, depth_m=trunk.depth_m,
                                        location_3d=location, base_3d=list(trunk.base_3d), width_m=trunk.width_m)
        dataset["annotations"].append(ann)
        pred = {"file_name": "pair.png", "category_id": 1, "category": "trunk", "bbox": ann["bbox"], "score": 0.9}
        if not box_only:
            pred["segmentation"] = encode_rle(mask)
        preds.append(pred)
    (folder / "annotations.json").write_text(json.dumps(dataset))
    (folder / "preds.json").write_text(json.dumps(preds))
    return {"left": folder / "images", "right": folder / "right", "calib": folder / "calib.yaml",
            "preds": folder / "preds.json", "gt": folder / "annotations.json"}


@pytest.fixture(scope="session")
def chessboard():
    """``render(camera, board_to_world, board, square_m)``: a chessboard (with a white margin)
    seen by a camera, 2x2 supersampled, grey uint8; ``board_to_world`` is (R, t) with
    X_world = R @ X_board + t, the board lying in its z = 0 plane."""
    rays_of: dict[int, tuple[synthetic.Camera, np.ndarray]] = {}

    def supersampled_rays(camera: synthetic.Camera):
        if id(camera) not in rays_of:  # the same cameras see every pose: cast their rays once
            w, h = camera.size
            k2 = np.asarray(camera.K, np.float64) * [[2, 2, 2], [1, 2, 2], [1, 1, 1]] + [[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]]
            big = synthetic.Camera(k2, camera.D, camera.R, camera.centre, (2 * w, 2 * h))
            rays_of[id(camera)] = (camera, synthetic.camera_rays(big))
        return rays_of[id(camera)][1]

    def render(camera, board_to_world, board, square_m):
        w, h = camera.size
        rays = supersampled_rays(camera)
        rotation, origin = board_to_world
        centre = np.asarray(camera.centre, np.float64)
        normal = rotation[:, 2]
        t = ((origin - centre) @ normal) / (rays @ normal)
        local = (centre + t[..., None] * rays - origin) @ rotation  # board coordinates (x, y, ~0)
        u, v = local[..., 0] / square_m, local[..., 1] / square_m
        cols, rows = board
        inside = (u >= -1) & (u < cols) & (v >= -1) & (v < rows) & (t > 0)
        margin = (u >= -2) & (u < cols + 1) & (v >= -2) & (v < rows + 1) & (t > 0)
        dark = (np.floor(u).astype(int) + np.floor(v).astype(int)) % 2 == 0
        image = np.full((2 * h, 2 * w), 90.0, np.float32)
        image[margin] = 235.0
        image[inside & dark] = 25.0
        return cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA).round().astype(np.uint8)

    return render
