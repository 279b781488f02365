import json
import re

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from synthloc import coco
from synthloc.boxes import boxes_xywh_to_xyxy, boxes_xyxy_to_xywh, mask_bbox_xywh
from synthloc.coco_schema import check_file_name
from synthloc.masks import (decode_segmentation, encode_rle, mask_to_polygons, mask_to_segmentation,
                            rle_run_lengths, segmentation_to_rles)


def random_masks(seed, count):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        h, w = rng.integers(4, 70, 2)
        field = cv2.GaussianBlur(rng.random((h, w)), (0, 0), rng.uniform(0.3, 4))
        yield field > np.quantile(field, rng.uniform(0.2, 0.97))


def test_polygons_rasterise_back_exactly_or_fall_back_to_rle():
    polygons_seen = 0
    for mask in random_masks(0, 400):
        seg = mask_to_segmentation(mask, "polygon")
        if isinstance(seg, list):
            polygons_seen += 1
        decoded = decode_segmentation(seg, *mask.shape)
        assert np.array_equal(decoded, mask)
    assert polygons_seen > 100


def test_every_piece_of_a_split_mask_gets_a_polygon_and_one_pixel_lines_survive():
    mask = np.zeros((20, 30), bool)
    mask[2:10, 3] = True          # a one-pixel-wide line
    mask[12:18, 10:25] = True     # a second piece
    mask[0, 29] = True            # a single pixel in the corner
    polygons = mask_to_polygons(mask)
    assert polygons is not None and len(polygons) == 3
    assert np.array_equal(decode_segmentation(polygons, 20, 30), mask)


def test_mask_with_hole_is_written_as_rle_even_in_polygon_mode():
    mask = np.zeros((12, 12), bool)
    mask[2:10, 2:10] = True
    mask[5:7, 5:7] = False
    assert mask_to_polygons(mask) is None
    seg = mask_to_segmentation(mask, "polygon")
    assert isinstance(seg, dict) and isinstance(seg["counts"], str)
    assert np.array_equal(decode_segmentation(seg, 12, 12), mask)


def test_rle_format_and_uncompressed_rle_decode():
    mask = np.zeros((6, 5), bool)
    mask[1:4, 2:5] = True
    seg = mask_to_segmentation(mask, "rle")
    assert seg["size"] == [6, 5] and isinstance(seg["counts"], str)
    uncompressed = {"size": [6, 5], "counts": [13, 3, 3, 3, 3, 3, 2]}
    assert np.array_equal(decode_segmentation(uncompressed, 6, 5), mask)
    with pytest.raises(ValueError, match=r"does not match the image's \[height, width\] \[7, 5\]"):
        decode_segmentation(seg, 7, 5)
    with pytest.raises(ValueError, match="expected polygons or RLE"):
        decode_segmentation(3, 6, 5)
    with pytest.raises(ValueError, match="expected one of polygon, rle"):
        mask_to_segmentation(mask, "bitmap")


def test_box_conversions_round_trip_and_mask_bbox():
    boxes_xywh = np.array([[1.5, 2.0, 3.0, 4.0], [0, 0, 10, 1]])
    assert np.allclose(boxes_xyxy_to_xywh(boxes_xywh_to_xyxy(boxes_xywh)), boxes_xywh)
    mask = np.zeros((10, 10), bool)
    mask[3:6, 2:9] = True
    assert mask_bbox_xywh(mask) == [2, 3, 7, 3]
    assert mask_bbox_xywh(np.zeros((3, 3), bool)) == [0, 0, 0, 0]


def test_check_file_name_rejects_escapes():
    assert check_file_name("a/b.png") == "a/b.png"
    for bad in ["../x.png", "/etc/passwd", "a/../../x.png", "C:\\x.png", "..\\x.png", ""]:
        with pytest.raises(ValueError, match="file_name"):
            check_file_name(bad)


def test_resolve_image_path_order(tmp_path):
    ann = tmp_path / "annotations.json"
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "a.png").write_bytes(b"x")
    (tmp_path / "b.png").write_bytes(b"x")
    other = tmp_path / "other"
    other.mkdir()
    (other / "a.png").write_bytes(b"x")
    assert coco.resolve_image_path(ann, "a.png") == tmp_path / "images" / "a.png"
    assert coco.resolve_image_path(ann, "b.png") == tmp_path / "b.png"
    assert coco.resolve_image_path(ann, "a.png", other) == other / "a.png"
    with pytest.raises(FileNotFoundError, match="c.png"):
        coco.resolve_image_path(ann, "c.png")


def test_dataset_round_trip_through_pycocotools_and_cocoeval_gives_ap_1(tmp_path):
    categories = coco.categories_from_names(["trunk", "stone"])
    assert [c["id"] for c in categories] == [1, 2] and categories[0]["name"] == "stone"
    dataset = coco.new_dataset(categories)
    ann_id = 1
    for image_id, mask_group in enumerate([list(random_masks(1, 3)), list(random_masks(2, 2))], 1):
        h, w = 80, 90
        dataset["images"].append({"id": image_id, "file_name": f"{image_id}.png", "width": w, "height": h})
        for k, small in enumerate(mask_group):
            mask = np.zeros((h, w), bool)
            mask[5 + k * 3 : 5 + k * 3 + small.shape[0], 7 : 7 + small.shape[1]] |= small
            if not mask.any():
                continue
            dataset["annotations"].append(coco.annotation_from_mask(
                mask, annotation_id=ann_id, image_id=image_id, category_id=1 + k % 2,
                mask_format="polygon", visible_fraction=1.0))
            ann_id += 1
    path = tmp_path / "annotations.json"
    path.write_text(json.dumps(dataset))
    gt = COCO(str(path))
    for ann in dataset["annotations"]:
        image = gt.imgs[ann["image_id"]]
        mask = gt.annToMask(gt.anns[ann["id"]])
        assert mask.sum() == ann["area"]
        assert mask_bbox_xywh(mask) == ann["bbox"]
        del image
    results = []
    for ann in dataset["annotations"]:
        rle = mask_utils.merge(segmentation_to_rles(ann["segmentation"], 80, 90))
        results.append({"image_id": ann["image_id"], "category_id": ann["category_id"],
                        "segmentation": {"size": rle["size"], "counts": rle["counts"].decode()},
                        "bbox": ann["bbox"], "score": 1.0})
    for iou_type in ("bbox", "segm"):
        evaluator = COCOeval(gt, gt.loadRes(results), iou_type)
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
        assert evaluator.stats[0] == pytest.approx(1.0)


def test_load_dataset_errors(tmp_path):
    path = tmp_path / "a.json"
    with pytest.raises(FileNotFoundError, match="a.json does not exist"):
        coco.load_dataset(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        coco.load_dataset(path)
    path.write_text(json.dumps({"images": []}))
    with pytest.raises(ValueError, match="'annotations'"):
        coco.load_dataset(path)
    good = {"images": [{"id": 1, "file_name": "../x.png", "width": 4, "height": 4}],
            "annotations": [], "categories": [{"id": 1, "name": "trunk"}]}
    path.write_text(json.dumps(good))
    with pytest.raises(ValueError, match="escapes the images folder"):
        coco.load_dataset(path)
    good["images"][0]["file_name"] = "x.png"
    good["annotations"] = [{"id": 1, "image_id": 2, "category_id": 1, "bbox": [0, 0, 1, 1], "area": 1}]
    path.write_text(json.dumps(good))
    with pytest.raises(ValueError, match=r"annotation 1 \(image 2\): image_id 2 is not a listed image"):
        coco.load_dataset(path)
    good["annotations"] = [{"id": 7, "image_id": 1, "category_id": 1, "area": 1}]
    path.write_text(json.dumps(good))
    with pytest.raises(ValueError, match=r"annotation 7 \(image 1\): bbox None: expected \[x, y, w, h\] of finite numbers"):
        coco.load_dataset(path)
    good["annotations"] = [{"id": 7, "image_id": 1, "category_id": 1, "bbox": [0, 0, 1, 1]}]
    path.write_text(json.dumps(good))
    with pytest.raises(ValueError, match=r"annotation 7 \(image 1\): area None: expected a finite number"):
        coco.load_dataset(path)
    good["annotations"] = []
    path.write_text(json.dumps(good))
    assert coco.annotations_by_image(coco.load_dataset(path)) == {1: []}


def test_polygons_with_nan_or_huge_coordinates_are_refused_or_clipped():
    with pytest.raises(ValueError, match="non-numeric or non-finite coordinate"):
        decode_segmentation([[float("nan"), 1, 5, 1, 5, 5]], 10, 10)
    with pytest.raises(ValueError, match="non-numeric or non-finite coordinate"):
        decode_segmentation([["a", 1, 5, 1, 5, 5]], 10, 10)
    huge = decode_segmentation([[1e9, 2, 1e9, 6, 2, 6, 2, 2]], 10, 10)
    expected = np.zeros((10, 10), bool)
    expected[2:6, 2:] = True
    assert np.array_equal(huge, expected)


def test_rle_whose_runs_do_not_cover_the_image_is_refused_by_the_decoder():
    # pycocotools would decode these from uninitialised memory (a different mask every run).
    for counts, words in [("", "RLE runs cover 0 pixels"), ([], "RLE runs cover 0 pixels"),
                          ("0", "RLE runs cover 0 pixels"), ("0T3", "RLE runs cover 100 pixels"),
                          ("ab~", "outside the RLE alphabet"), ("P", "truncated RLE counts"),
                          ("a\u00e9", "non-ASCII")]:
        with pytest.raises(ValueError, match=re.escape(words)):
            decode_segmentation({"size": [48, 64], "counts": counts}, 48, 64)
    with pytest.raises(ValueError, match="RLE 'size' None"):
        decode_segmentation({"counts": "0"}, 48, 64)


def _run_lengths_reference(counts: bytes) -> list[int]:
    """pycocotools' rleFrString, transcribed (the vectorised reader must agree with it)."""
    runs, p = [], 0
    while p < len(counts):
        x, k, more = 0, 0, True
        while more:
            c = counts[p] - 48
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p, k = p + 1, k + 1
            if not more and c & 0x10:
                x |= -1 << (5 * k)
        if len(runs) > 2:
            x += runs[-2]
        runs.append(x)
    return runs


def test_rle_run_lengths_match_pycocotools_on_random_masks():
    rng = np.random.default_rng(1)
    # Short strings are read in a loop, long ones (>= 1024 characters) vectorised: both are covered.
    for shape, density in [((23, 17), 0.3), ((200, 150), 0.02), ((64, 64), 0.9), ((1, 1), 1.0), ((90, 80), 0.5)]:
        mask = rng.random(shape) < density
        counts = encode_rle(mask)["counts"]
        runs = rle_run_lengths(counts)
        assert runs.tolist() == _run_lengths_reference(counts.encode())
        assert runs.sum() == mask.size and runs[1::2].sum() == mask.sum()
    assert len(encode_rle(np.random.default_rng(2).random((90, 80)) < 0.5)["counts"]) >= 1024
    for bad, words in [("ab~" * 400, "outside the RLE alphabet"), ("0" * 1023 + "P", "truncated RLE counts"),
                       ("0" * 1100 + "PPPPPPPPPPPPP0", "more than 12 characters")]:
        with pytest.raises(ValueError, match=words):
            rle_run_lengths(bad)
