"""detect eval: COCOeval figures, ground truth as predictions, name matching, --predictions."""

import json

import pytest

from detect.evaluate import coco_evaluate, format_table
from synthloc.coco import load_dataset
from synthloc.masks import decode_segmentation, encode_rle


def gt_as_results(dataset: dict, by_file_name: bool = False) -> list[dict]:
    sizes = {im["id"]: (im["height"], im["width"], im["file_name"]) for im in dataset["images"]}
    results = []
    for ann in dataset["annotations"]:
        h, w, file_name = sizes[ann["image_id"]]
        entry = {"file_name": file_name} if by_file_name else {"image_id": ann["image_id"]}
        entry.update(category_id=ann["category_id"], bbox=ann["bbox"], score=1.0,
                     segmentation=encode_rle(decode_segmentation(ann["segmentation"], h, w)))
        results.append(entry)
    return results


def test_ground_truth_as_predictions_scores_ap_one(tiny_coco):
    dataset = load_dataset(tiny_coco.train)
    metrics = coco_evaluate(dataset, gt_as_results(dataset), ["bbox", "segm"])
    for iou_type in ("bbox", "segm"):
        assert set(metrics[iou_type]) == {"AP", "AP50", "AP75", "APs", "APm", "APl", "AR100"}
        assert metrics[iou_type]["AP"] == pytest.approx(1.0)
        assert metrics[iou_type]["AR100"] == pytest.approx(1.0)
        assert metrics["per_category"][iou_type] == {"trunk": pytest.approx(1.0)}
    table = format_table(metrics)
    assert "AR100" in table and "trunk" in table


def test_no_predictions_score_zero_and_a_detection_on_a_negative_costs(tiny_coco):
    dataset = load_dataset(tiny_coco.train)
    assert coco_evaluate(dataset, [], ["bbox"])["bbox"]["AP"] == 0.0
    negative = [im["id"] for im in dataset["images"]
                if not any(a["image_id"] == im["id"] for a in dataset["annotations"])][0]
    results = [dict(r, score=0.9) for r in gt_as_results(dataset)]
    results.append({"image_id": negative, "category_id": 1, "bbox": [10, 10, 12, 40], "score": 0.95})
    assert coco_evaluate(dataset, results, ["bbox"])["bbox"]["AP"] < 1.0


def test_cli_scores_a_predictions_file_matched_by_file_name(tiny_coco, tmp_path, detect_cli):
    dataset = load_dataset(tiny_coco.val)
    preds = tmp_path / "preds.json"
    preds.write_text(json.dumps(gt_as_results(dataset, by_file_name=True)))
    code, out, err = detect_cli("eval", "--predictions", preds, "--data", tiny_coco.val, "--out",
                                tmp_path / "metrics.json")
    assert code == 0, err
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["bbox"]["AP"] == pytest.approx(1.0) and metrics["segm"]["AP"] == pytest.approx(1.0)
    assert "segm" in out and "trunk" in out


def test_cli_refuses_predictions_of_unknown_images(tiny_coco, tmp_path, detect_cli):
    preds = tmp_path / "preds.json"
    preds.write_text(json.dumps([{"file_name": "elsewhere.png", "category_id": 1, "bbox": [0, 0, 4, 4],
                                  "score": 0.5}]))
    code, _, err = detect_cli("eval", "--predictions", preds, "--data", tiny_coco.val)
    assert code == 2 and "entry 0 has no image_id, and its file_name 'elsewhere.png'" in err
    assert len(err.strip().splitlines()) == 1


def test_a_model_scores_on_another_file_by_category_name(any_run, tmp_path, detect_cli):
    tiny_run = any_run
    # The same ground truth with the category renamed to id 5 and an extra unused category.
    data = json.loads(tiny_run.data.val.read_text())
    data["categories"] = [{"id": 2, "name": "branch"}, {"id": 5, "name": "trunk"}]
    for ann in data["annotations"]:
        ann["category_id"] = 5
    renamed = tiny_run.data.root / "val_renamed.json"
    renamed.write_text(json.dumps(data))
    ckpt = tiny_run.dir / "best.pt"
    code, _, err = detect_cli("eval", "--checkpoint", ckpt, "--data", tiny_run.data.val, "--out",
                              tmp_path / "a.json", "--workers", "0", "--quiet")
    assert code == 0, err
    code, out, err = detect_cli("eval", "--checkpoint", ckpt, "--data", renamed, "--out", tmp_path / "b.json",
                                "--workers", "0", "--quiet")
    assert code == 0, err
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert a == b and set(a) == {"bbox", "segm", "per_category"}
    assert list(b["per_category"]["segm"]) == ["trunk"]  # 'branch' is unknown to the model: not scored
