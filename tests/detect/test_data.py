"""The COCO dataset for training: targets, lazy masks, negatives, augmentation, bad input."""

import json

import numpy as np
import pytest
import torch

from detect.data import CocoDetection, CocoDetectionSets, category_ids_by_name, load_coco_images
from detect.transforms import AugmentConfig, train_transforms
from synthloc.masks import decode_segmentation


def test_items_match_the_coco_file_and_negatives_stay(tiny_coco):
    data = json.loads(tiny_coco.train.read_text())
    dataset = CocoDetection(tiny_coco.train)
    assert len(dataset) == len(data["images"])
    annotated = {a["image_id"] for a in data["annotations"]}
    assert dataset.num_negatives == sum(im["id"] not in annotated for im in data["images"]) >= 1
    assert dataset.category_names == ["trunk"]
    for index, record in enumerate(dataset.records):
        image, target = dataset[index]
        assert image.shape == (3, 96, 128) and image.dtype == torch.uint8
        anns = [a for a in data["annotations"] if a["image_id"] == record.image_id]
        assert target["boxes"].shape == (len(anns), 4) and target["labels"].tolist() == [1] * len(anns)
        assert target["masks"].shape == (len(anns), 96, 128)
        for ann, box, mask in zip(anns, target["boxes"], target["masks"]):
            expected = decode_segmentation(ann["segmentation"], 96, 128)
            assert np.array_equal(mask.numpy().astype(bool), expected)
            x, y, w, h = ann["bbox"]
            assert box.tolist() == [x, y, x + w, y + h]


def test_scale_jitter_keeps_the_aspect_and_the_objects_scale_varies():
    from torchvision import tv_tensors

    from detect.transforms import FitJitterCrop

    mask = torch.zeros(1, 200, 80, dtype=torch.uint8)
    mask[0, 20:180, 30:50] = 1  # a 20 px wide, 160 px tall trunk in a portrait photo
    image = tv_tensors.Image(torch.full((3, 200, 80), 100, dtype=torch.uint8))
    target = {"boxes": tv_tensors.BoundingBoxes(torch.tensor([[30.0, 20.0, 50.0, 180.0]]), format="XYXY",
                                                canvas_size=(200, 80)),
              "masks": tv_tensors.Mask(mask), "labels": torch.tensor([1])}
    jitter = FitJitterCrop(100, (0.5, 1.5))
    torch.manual_seed(0)
    widths = []
    for _ in range(20):
        out, moved = jitter(image, target)
        assert out.shape == (3, 100, 40)  # longer side 100, aspect of the input, every time
        ys, xs = np.nonzero(moved["masks"][0].numpy())
        x0, y0, x1, y1 = moved["boxes"][0].tolist()
        assert abs(xs.min() - x0) <= 1 and abs(ys.min() - y0) <= 1 and abs(xs.max() + 1 - x1) <= 1.5
        widths.append(x1 - x0)  # never clipped: the trunk stands mid-image
        if (out[:, 0, 0] == 0).all():  # a corner outside the shrunken photo is zero padding
            assert out.float().mean() < 100
    assert min(widths) < 0.7 * 10 < 10 * 1.3 < max(widths)  # 10 px at scale 1: it is jittered both ways


def test_several_training_files_are_one_set_with_the_same_categories(tiny_coco, tmp_path):
    one, two = CocoDetection(tiny_coco.train), CocoDetection(tiny_coco.val)
    both = CocoDetectionSets([tiny_coco.train, tiny_coco.val])
    assert len(both) == len(one) + len(two) and both.category_names == ["trunk"]
    assert both.num_negatives == one.num_negatives + two.num_negatives
    assert both[len(one)][1]["image_id"] == two[0][1]["image_id"]  # the second file's items follow
    data = json.loads(tiny_coco.val.read_text())
    data["categories"] = [{"id": 1, "name": "post"}]
    (tiny_coco.root / "posts.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"posts.json has categories \['post'\] but .*annotations_train.json has "
                                         r"\['trunk'\]: training files must have the same category names"):
        CocoDetectionSets([tiny_coco.train, tiny_coco.root / "posts.json"])


def test_box_models_skip_mask_decoding(tiny_coco):
    _, target = CocoDetection(tiny_coco.train, with_masks=False)[0]
    assert "masks" not in target


def test_flip_blur_and_scale_jitter_move_boxes_with_masks(tiny_coco):
    augment = AugmentConfig(hflip_prob=1.0, scale_range=(0.6, 1.4), photometric_prob=1.0, blur_prob=1.0)
    dataset = CocoDetection(tiny_coco.train, transforms=train_transforms(augment, 128))
    torch.manual_seed(0)
    for index in range(len(dataset)):
        image, target = dataset[index]
        # The 128x96 images keep their aspect ratio: jittered, then cut back to 128x96 (no square padding).
        assert image.shape == (3, 96, 128) and image.dtype == torch.float32 and 0 <= image.min() <= image.max() <= 1
        for box, mask in zip(target["boxes"], target["masks"]):
            ys, xs = np.nonzero(mask.numpy())
            if len(xs):  # the mask's box lies within the (clamped) object box
                assert box[0] - 1 <= xs.min() and xs.max() + 1 <= box[2] + 1
                assert box[1] - 1 <= ys.min() and ys.max() + 1 <= box[3] + 1


def test_bad_files_are_reported_by_name(tiny_coco, tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.json does not exist"):
        CocoDetection(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(ValueError, match="broken.json is not valid JSON"):
        CocoDetection(broken)
    data = json.loads(tiny_coco.train.read_text())
    data["images"][0]["file_name"] = "nowhere.png"
    moved = tiny_coco.root / "moved.json"
    moved.write_text(json.dumps(data))
    with pytest.raises(FileNotFoundError, match="image 'nowhere.png' of .*moved.json not found"):
        CocoDetection(moved)
    data = json.loads(tiny_coco.train.read_text())
    data["categories"], data["annotations"] = [], []
    empty = tiny_coco.root / "no_categories.json"
    empty.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="no_categories.json has no categories"):
        load_coco_images(empty)


def test_categories_are_matched_by_name():
    categories = [{"id": 7, "name": "branch"}, {"id": 3, "name": "trunk"}]
    assert category_ids_by_name(["trunk"], categories, "real.json") == {1: 3}
    with pytest.raises(ValueError, match=r"real.json has categories \['branch', 'trunk'\] but the model knows"):
        category_ids_by_name(["pole"], categories, "real.json")
