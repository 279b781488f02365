"""Fixtures shared by the synthgen tool tests (validate, preview, stats): a tiny COCO dataset."""

import json

import cv2
import numpy as np
import pytest

from synthloc import coco


def make_tiny_dataset(root):
    """Write ``root/images/*.png`` and ``root/annotations.json``: 3 images, 3 annotations, a negative.

    Image 1 holds a trunk (polygon) and a post with a hole (RLE), image 2 a truncated trunk,
    image 3 nothing. Returns the annotations path.
    """
    h, w = 48, 64
    dataset = coco.new_dataset(coco.categories_from_names(["trunk", "post"]))  # post=1, trunk=2
    masks = {1: [], 2: [], 3: []}
    m = np.zeros((h, w), bool)
    m[5:40, 10:18] = True
    masks[1].append((2, m, {"visible_fraction": 1.0, "occluded_fraction": 0.0, "truncated": False}))
    m = np.zeros((h, w), bool)
    m[10:30, 30:50] = True
    m[15:20, 35:40] = False  # a hole: written as RLE
    masks[1].append((1, m, {"visible_fraction": 0.8, "occluded_fraction": 0.2, "truncated": False}))
    m = np.zeros((h, w), bool)
    m[0:20, 50:64] = True
    masks[2].append((2, m, {"visible_fraction": 0.5, "occluded_fraction": 0.0, "truncated": True}))
    (root / "images").mkdir(parents=True, exist_ok=True)
    ann_id = 1
    for image_id in (1, 2, 3):
        name = f"img_{image_id:03d}.png"
        image = np.full((h, w, 3), 60 * image_id, np.uint8)
        for _, mask, _ in masks[image_id]:
            image[mask] = (30, 60, 120)
        cv2.imwrite(str(root / "images" / name), image)
        dataset["images"].append({"id": image_id, "file_name": name, "width": w, "height": h})
        for category_id, mask, extra in masks[image_id]:
            dataset["annotations"].append(coco.annotation_from_mask(
                mask, annotation_id=ann_id, image_id=image_id, category_id=category_id, **extra))
            ann_id += 1
    path = root / "annotations.json"
    path.write_text(json.dumps(dataset))
    return path


@pytest.fixture
def tiny_coco(tmp_path):
    """Path of a tiny valid COCO file with its images/ folder beside it (see make_tiny_dataset)."""
    return make_tiny_dataset(tmp_path / "data")


def exif_rotated_jpeg(path, stored_bgr):
    """Write ``stored_bgr`` as a JPEG whose EXIF orientation (6) says "turn 90 degrees clockwise".

    A phone photo as stored: OpenCV (and LabelMe) read it upright, (w, h) instead of (h, w).
    """
    ok, jpeg = cv2.imencode(".jpg", stored_bgr, [cv2.IMWRITE_JPEG_QUALITY, 100])
    assert ok
    exif = (b"Exif\0\0" + b"MM\0*\0\0\0\x08" + b"\0\x01" + b"\x01\x12\0\x03\0\0\0\x01\0\x06\0\0" + b"\0\0\0\0")
    segment = b"\xff\xe1" + (len(exif) + 2).to_bytes(2, "big") + exif
    data = jpeg.tobytes()
    path.write_bytes(data[:2] + segment + data[2:])
    return path


@pytest.fixture
def rotated_jpeg():
    """``exif_rotated_jpeg(path, stored_bgr)``: write a JPEG with EXIF orientation 6."""
    return exif_rotated_jpeg
