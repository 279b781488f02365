"""synthgen stats: counts, histograms and the text table of a COCO dataset."""

import json
import re

import pytest

from synthgen.cli import main
from synthgen.stats import dataset_stats, format_stats, histogram
from synthloc import coco


def test_stats_of_the_tiny_dataset(tiny_coco):
    stats = dataset_stats(coco.load_dataset(tiny_coco))
    assert (stats["images"], stats["annotations"], stats["categories"], stats["negatives"]) == (3, 3, 2, 1)
    assert stats["per_category"] == {"post": {"annotations": 1, "images": 1},
                                     "trunk": {"annotations": 2, "images": 2}}
    assert stats["objects_per_image"]["counts"] == [1, 1, 1]
    # Areas 280 (8x35), 375 (20x20 minus a 5x5 hole) and 280 (14x20) pixels.
    assert stats["area_px"]["counts"][2] == 3 and sum(stats["area_px"]["counts"]) == 3
    assert stats["area_px"]["median"] == 280 and stats["area_px"]["max"] == 375
    assert stats["height_px"]["counts"][1:3] == [2, 1]  # heights 20, 20 (16..32) and 35 (32..64)
    assert stats["coco_size"] == {"small": 3, "medium": 0, "large": 0}
    assert stats["visible_fraction"]["counts"][5] == 1 and stats["visible_fraction"]["counts"][-1] == 1
    assert stats["truncated"] == 1 and stats["occluded"] == 1


def test_histogram_edges_and_closed_last_bin():
    hist = histogram([0, 0.1, 0.95, 1.0], [0, 0.5, 1.0])
    assert hist == {"bins": [0, 0.5, 1.0], "counts": [2, 2]}
    assert histogram([5, 1e9], [0, 10, float("inf")])["bins"] == [0, 10, None]


def test_fields_absent_from_plain_coco_are_left_out(tiny_coco):
    data = json.loads(tiny_coco.read_text())
    for ann in data["annotations"]:
        for key in ("visible_fraction", "occluded_fraction", "truncated"):
            ann.pop(key)
    stats = dataset_stats(data)
    assert not {"visible_fraction", "occluded_fraction", "truncated", "occluded"} & set(stats)
    text = format_stats(stats)
    assert "visible fraction" not in text and "truncated" not in text


def test_empty_dataset():
    stats = dataset_stats(coco.new_dataset(coco.categories_from_names(["trunk"])))
    assert stats["images"] == 0 and stats["area_px"]["median"] is None
    assert "images 0 (negatives 0, -), annotations 0" in format_stats(stats)


def test_cli_prints_a_table_and_writes_json(tiny_coco, tmp_path, capsys):
    out = tmp_path / "stats.json"
    assert main(["stats", str(tiny_coco.parent), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "images 3 (negatives 1, 33.3%), annotations 3, categories 2" in text
    assert "  trunk               2        2   66.7%" in text
    assert "truncated 1 (33.3%), occluded 1 (33.3%)" in text
    assert not any(line != line.rstrip() for line in text.splitlines())
    assert json.loads(out.read_text()) == dataset_stats(coco.load_dataset(tiny_coco))
    assert main(["stats", str(tiny_coco), "--quiet"]) == 0  # a COCO file works as well as the folder


@pytest.mark.parametrize("make, message", [
    (lambda p: p, r"dataset .*nothing does not exist: expected a generate output folder or a COCO JSON"),
    (lambda p: (p.mkdir(), p)[1], r"holds no annotations.json: expected a synthgen generate output folder"),
    (lambda p: (p.write_text("[1"), p)[1], r"is not valid JSON"),
    (lambda p: (p.write_text('{"images": []}'), p)[1], r"missing or non-list 'annotations'"),
    (lambda p: (p.write_text(json.dumps({"images": [{"id": 1, "file_name": "a.png", "width": 4, "height": 4}],
                                         "categories": [{"id": 1, "name": "trunk"}],
                                         "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [0, 0, 1, 1],
                                                          "segmentation": [[0, 0, 1, 0, 1, 1]]}]})), p)[1],
     r"annotation 1 \(image 1\): area None: expected a finite number"),
])
def test_cli_bad_input(tmp_path, capsys, make, message):
    target = make(tmp_path / "nothing")
    assert main(["stats", str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err
