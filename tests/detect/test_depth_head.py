"""The depth head: labels through the augmentation, the masked loss, every family, training,
prediction (depth_mono_m, dense maps), and stereo localize --checkpoint passing it on."""

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torchvision import tv_tensors

from detect.data import CocoDetectionSets
from detect.depth_head import DepthHead, DepthMap, check_label_owners, detection_depths, label_folders, label_name
from detect.models import ModelSpec, build_model
from detect.predict import Predictor, coco_results
from detect.train import train
from detect.transforms import AugmentConfig, train_transforms
from synthloc.coco import load_dataset
from synthloc.fileio import read_pfm, write_pfm


def sample(h=24, w=32):
    """An image whose red channel and depth label both encode each pixel's position."""
    index = np.arange(h * w, dtype=np.float32).reshape(h, w)
    image = np.zeros((3, h, w), np.uint8)
    image[0] = (index % 251).astype(np.uint8)
    target = {"boxes": tv_tensors.BoundingBoxes(torch.tensor([[2.0, 2.0, 20.0, 20.0]]), format="XYXY",
                                                canvas_size=(h, w)),
              "labels": torch.tensor([1]), "depth": DepthMap(torch.from_numpy(index + 1.0)[None])}
    return tv_tensors.Image(torch.from_numpy(image)), target, index + 1.0


def test_depth_labels_move_with_flips_zooms_and_crops():
    quiet = dict(photometric_prob=0.0, blur_prob=0.0)
    image, target, depth = sample()
    out_image, out = train_transforms(AugmentConfig(hflip_prob=1.0, scale_range=(1.0, 1.0), **quiet), 32)(image, target)
    np.testing.assert_array_equal(out["depth"][0].numpy(), depth[:, ::-1])  # flipped like the image
    assert out_image.shape == (3, 24, 32)

    torch.manual_seed(0)
    image, target, depth = sample()
    _, out = train_transforms(AugmentConfig(hflip_prob=0.0, scale_range=(2.0, 2.0), **quiet), 32)(image, target)
    zoomed = out["depth"][0].numpy()
    assert zoomed.shape == (24, 32) and np.all(zoomed > 0)  # a crop inside the magnified label
    # magnified twice, the scene looks half as deep; nearest-neighbour: every value is one of the label's
    assert set(np.unique(zoomed * 2.0)) <= set(depth.ravel())

    image, target, depth = sample()
    _, out = train_transforms(AugmentConfig(hflip_prob=0.0, scale_range=(0.5, 0.5), **quiet), 32)(image, target)
    shrunk = out["depth"][0].numpy()
    assert np.mean(shrunk > 0) == pytest.approx(0.25, abs=0.01)  # the padding around it is unknown (0)
    assert set(np.unique(shrunk[shrunk > 0] * 0.5)) <= set(depth.ravel())


def test_loss_is_l1_in_the_heads_unit_over_labelled_pixels():
    sizes = [(4, 6)]
    depth_m = torch.full((1, 1, 2, 3), 4.0)  # stride 2: upsampled to 4 x 6, all 4 m
    label = torch.zeros((1, 4, 6))
    label[0, :2] = 2.0
    label[0, 2, :3] = float("nan")
    inverse, metres = DepthHead(8, 2, "inverse"), DepthHead(8, 2, "metres")
    # inverse: |1/4 - 1/2| / (1/2); metres: |4 - 2| / 2
    assert float(inverse.loss(depth_m, [label], sizes)) == pytest.approx(0.5)
    assert float(metres.loss(depth_m, [label], sizes)) == pytest.approx(1.0)
    assert float(metres.loss(depth_m, [torch.zeros((1, 4, 6))], sizes)) == 0.0
    assert float(metres.loss(depth_m, [None], sizes)) == 0.0


@pytest.mark.parametrize("name,backbone,fpn_channels", [("maskrcnn", "resnet18", 256), ("retinanet", "resnet18", 256),
                                                        ("maskrcnn_v2", "mobilenet_v3_large", 256),
                                                        ("retinanet_v2", "mobilenet_v3_large", 256),
                                                        ("maskrcnn", "efficientnet_lite0", 128)])
def test_every_family_gets_a_depth_head(name, backbone, fpn_channels):
    torch.manual_seed(0)
    spec = ModelSpec(name, backbone, 2, image_size=64, depth_head="inverse", proposals_train=50, proposals_test=20,
                     roi_samples_per_image=16, fpn_channels=fpn_channels)
    model = build_model(spec)
    assert any(k.startswith("depth_head.") for k in model.state_dict())
    assert model.depth_head.reduce[0][0].in_channels == fpn_channels  # the head reads the FPN's width
    images = [torch.rand(3, 48, 64), torch.rand(3, 48, 64)]
    labelled = {"boxes": torch.tensor([[8.0, 8.0, 30.0, 40.0]]), "labels": torch.tensor([1]),
                "masks": torch.ones((1, 48, 64), dtype=torch.uint8), "depth": DepthMap(torch.full((1, 48, 64), 5.0))}
    unlabelled = {"boxes": torch.zeros((0, 4)), "labels": torch.zeros(0, dtype=torch.int64),
                  "masks": torch.zeros((0, 48, 64), dtype=torch.uint8)}
    model.train()
    losses = model(images, [labelled, unlabelled])
    # the head starts at 10 m everywhere: |1/10 - 1/5| / (1/5)
    assert float(losses["loss_depth"].detach()) == pytest.approx(0.5, abs=0.02)
    assert {"loss_depth"} < set(losses)
    sum(losses.values()).backward()
    assert model.depth_head.predict.weight.grad.abs().sum() > 0
    assert float(model.depth_losses(images, [labelled, unlabelled])["loss_depth_extra"].detach()) == \
        pytest.approx(0.5, abs=0.02)
    model.eval()
    with torch.no_grad():
        out = model([torch.rand(3, 40, 70)])
    assert out[0]["depth"].shape == (40, 70) and float(out[0]["depth"].mean()) == pytest.approx(10.0, rel=0.05)


def test_detection_depths_take_the_eroded_mask_or_the_inner_box():
    depth = np.full((40, 60), 30.0, np.float32)  # the background
    depth[10:30, 20:40] = 5.0  # the object, 20 x 20 px
    depth[10:30, 20:22] = 30.0  # its left border pixels carry the background's depth
    mask = np.zeros((1, 40, 60), bool)
    mask[0, 10:30, 20:40] = True
    box = np.array([[19.5, 9.5, 39.5, 29.5]])
    assert detection_depths(depth, box, mask)[0] == 5.0
    depth[10:30, 20:26] = 30.0  # a third of the mask: erosion (3 px) does not remove it, the median does
    assert detection_depths(depth, box, mask)[0] == 5.0
    assert detection_depths(depth, box, None)[0] == 5.0  # the inner half of the box
    assert np.isnan(detection_depths(depth, np.array([[70.0, 0.0, 80.0, 5.0]]), None)[0])  # outside the image


def depth_labels(folder, images, dataset_path):
    """Labels for a dataset's images: depth grows down the image (like the ground), 0 where unknown."""
    folder.mkdir(parents=True, exist_ok=True)
    for image in load_dataset(dataset_path)["images"]:
        h, w = image["height"], image["width"]
        depth = np.repeat(np.linspace(20.0, 2.0, h, dtype=np.float32)[:, None], w, axis=1)
        depth[:, :5] = np.nan
        write_pfm(folder / f"{image['file_name'].rsplit('.', 1)[0]}.pfm", depth)
    return folder


@pytest.fixture(scope="module")
def depth_run(tiny_coco, tmp_path_factory, make_config):
    root = tmp_path_factory.mktemp("depth")
    labels = depth_labels(root / "labels", tiny_coco.images, tiny_coco.train)
    extra = root / "extra"
    extra.mkdir()
    for name in tiny_coco.file_names("val")[:2]:  # unannotated images with labels: the depth head only
        cv2.imwrite(str(extra / name), cv2.imread(str(tiny_coco.images / name)))
    depth_labels(labels, extra, tiny_coco.val)
    cfg = make_config(model={"depth_head": "inverse"}, train={"epochs": 2})
    result = train(cfg, train_path=tiny_coco.train, out_dir=root / "run", quiet=True, depth_labels=labels,
                   depth_images=extra)
    return root / "run", result, labels


def test_training_with_depth_labels_and_unannotated_images(depth_run):
    run, result, _ = depth_run
    first, last = result.history
    assert first["loss_depth"] > 0 and first["loss_depth_extra"] > 0
    assert last["loss_depth"] < first["loss_depth"]  # it learns
    ckpt = torch.load(run / "last.pt", weights_only=True)
    assert ckpt["model_spec"]["depth_head"] == "inverse" and any(k.startswith("depth_head.") for k in ckpt["model"])


def test_predict_gives_depth_mono_m_and_dense_maps(depth_run, tiny_coco, tmp_path, detect_cli):
    run, _, _ = depth_run
    predictor = Predictor.from_checkpoint(run / "last.pt", device="cpu", score_threshold=0.0)
    image = cv2.imread(str(tiny_coco.images / tiny_coco.file_names("val")[0]))
    dets = predictor(image)
    assert dets.depth_map_m.shape == (96, 128) and np.all(dets.depth_map_m > 0)
    assert dets.depth_mono_m.shape == (len(dets),)
    np.testing.assert_allclose(dets.depth_mono_m, detection_depths(dets.depth_map_m, dets.boxes_xyxy, dets.masks))
    entries = coco_results(dets, file_name="a.png")
    assert all(e["depth_mono_m"] == pytest.approx(float(d), abs=1e-4) for e, d in zip(entries, dets.depth_mono_m))
    out = tmp_path / "preds.json"
    code, _, err = detect_cli("predict", "--checkpoint", run / "last.pt", "--images", tiny_coco.images, "--out", out,
                              "--score-threshold", "0.0", "--depth-maps", tmp_path / "maps", "--workers", "0",
                              "--quiet")
    assert code == 0, err
    assert all("depth_mono_m" in e for e in json.loads(out.read_text()))
    maps = sorted(p.stem for p in (tmp_path / "maps").iterdir() if not p.name.startswith("."))  # less the record
    assert maps == sorted(n.rsplit(".", 1)[0] for n in tiny_coco.file_names("train") + tiny_coco.file_names("val"))
    assert read_pfm(tmp_path / "maps" / f"{maps[0]}.pfm").shape == (96, 128)


def test_depth_maps_are_never_replaced_silently_nor_written_twice(depth_run, tiny_coco, tmp_path, detect_cli):
    """Issue 20 items 7 and 8: --depth-maps follows the output-folder rule, and a.png with a.jpg
    (one map name, a.pfm) is refused before anything is written."""
    run, _, _ = depth_run
    name = tiny_coco.file_names("val")[0]
    images = tmp_path / "photos"
    images.mkdir()
    shutil.copy(tiny_coco.images / name, images / "a.png")
    predict = ["predict", "--checkpoint", run / "last.pt", "--images", images, "--out", tmp_path / "p.json",
               "--score-threshold", "0.0", "--depth-maps", tmp_path / "maps", "--workers", "0", "--quiet"]
    assert detect_cli(*predict)[0] == 0
    first = (tmp_path / "maps" / "a.pfm").read_bytes()
    code, _, err = detect_cli(*predict)
    assert code == 2 and f"--depth-maps {tmp_path / 'maps'} already holds files: pass --overwrite" in err
    assert detect_cli(*predict, "--overwrite")[0] == 0 and (tmp_path / "maps" / "a.pfm").read_bytes() == first
    cv2.imwrite(str(images / "a.jpg"), cv2.imread(str(images / "a.png")))
    code, _, err = detect_cli(*predict, "--overwrite")
    assert code == 2 and err.count("\n") == 1
    assert f"--depth-maps: {images / 'a.jpg'} and {images / 'a.png'} would both be written as a.pfm" in err
    assert (tmp_path / "maps" / "a.pfm").read_bytes() == first


def test_stereo_localize_checkpoint_passes_depth_mono_m_on(depth_run, tiny_coco, tmp_path):
    from stereo.cli import main as stereo

    run, _, _ = depth_run
    name = tiny_coco.file_names("val")[0]
    for side in ("left", "right"):
        (tmp_path / side).mkdir()
        cv2.imwrite(str(tmp_path / side / name), cv2.imread(str(tiny_coco.images / name)))
    calib = {"image_size": [128, 96], "K1": [[64.0, 0, 63.5], [0, 64.0, 47.5], [0, 0, 1]], "D1": [0.0] * 5,
             "K2": [[64.0, 0, 63.5], [0, 64.0, 47.5], [0, 0, 1]], "D2": [0.0] * 5,
             "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T": [-0.12, 0, 0], "rectified": True}
    (tmp_path / "calib.yaml").write_text(json.dumps(calib))
    out = tmp_path / "results.json"
    assert stereo(["localize", "--calib", str(tmp_path / "calib.yaml"), "--left", str(tmp_path / "left"), "--right",
                   str(tmp_path / "right"), "--checkpoint", str(run / "last.pt"), "--score-threshold", "0.0",
                   "--depth", "mono", "--out", str(out), "--quiet"]) == 0
    dets = json.loads(out.read_text())["images"][0]["detections"]
    assert dets and all(d["depth_mono_m"] > 0 for d in dets)
    placed = [d for d in dets if d["status"] == "ok"]
    assert placed and all(d["depth_source"] == "mono" and d["location_3d"][2] == pytest.approx(d["depth_mono_m"],
                                                                                               rel=1e-3)
                          for d in placed)


def test_depth_input_errors(depth_run, tiny_run, tiny_coco, tmp_path, detect_cli, make_config):
    run, _, labels = depth_run
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "a", "--depth-labels", labels,
                              "--quiet")
    assert code == 2 and "--depth-head inverse" in err
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "b", "--depth-head", "inverse",
                              "--depth-labels", tmp_path / "none", "--quiet")
    assert code == 2 and "--depth-labels" in err and "is not a folder" in err
    (tmp_path / "empty").mkdir()
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "c", "--depth-head", "inverse",
                              "--depth-labels", tmp_path / "empty", "--quiet")
    assert code == 2 and "holds no depth map named like an image" in err
    wrong = tmp_path / "wrong"
    wrong.mkdir()
    first = load_dataset(tiny_coco.train)["images"][0]["file_name"].rsplit(".", 1)[0]
    write_pfm(wrong / f"{first}.pfm", np.ones((10, 10), np.float32))
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "d", "--depth-head", "inverse",
                              "--depth-labels", wrong, "--quiet")
    assert code == 2 and f"{first}.pfm is 10x10 but its image is 128x96" in err
    code, _, err = detect_cli("predict", "--checkpoint", tiny_run.dir / "best.pt", "--images", tiny_coco.images,
                              "--out", tmp_path / "p.json", "--depth-maps", tmp_path / "maps", "--quiet")
    assert code == 2 and "has no depth head" in err and not (tmp_path / "p.json").exists()
    code, _, err = detect_cli("export", "--checkpoint", run / "last.pt", "--format", "torchscript", "--out",
                              tmp_path / "m.pt", "--quiet")
    assert code == 2 and "depth head" in err and not (tmp_path / "m.pt").exists()


def test_depth_labels_are_paired_by_path_within_each_source(tiny_coco, tmp_path):
    """Issue 20 (5): two sets naming their images alike each get their own labels, from one folder
    per source; one folder for both is refused rather than giving the second set the first's maps."""
    import shutil

    other = tmp_path / "other"
    shutil.copytree(tiny_coco.images, other / "images")
    shutil.copy(tiny_coco.train, other / "annotations.json")
    mine = depth_labels(tmp_path / "mine", None, tiny_coco.train)
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    for image in load_dataset(tiny_coco.train)["images"]:
        write_pfm(theirs / label_name(image["file_name"]), np.full((image["height"], image["width"]), 7.0, np.float32))
    sources = ["--train a", "--train b"]
    sets = CocoDetectionSets([tiny_coco.train, other / "annotations.json"], depth_dirs=label_folders([mine, theirs],
                                                                                                    sources))
    first, second = sets.sets
    assert [f.parent for f in first.depth_files] == [mine] * len(first) and set(second.depth_files) <= set(
        theirs.iterdir())
    _, target = second[0]
    assert torch.all(target["depth"] == 7.0)
    check_label_owners([(w, part.records, part.depth_files) for w, part in zip(sources, sets.sets)])
    shared = CocoDetectionSets([tiny_coco.train, other / "annotations.json"], depth_dirs=label_folders(mine, sources))
    with pytest.raises(ValueError, match=r"--depth-labels: .*mine/.*\.pfm would label both .* \(--train a\) and "
                                         r".*other/images/.* \(--train b\)"):
        check_label_owners([(w, part.records, part.depth_files) for w, part in zip(sources, shared.sets)])
    assert label_folders([mine, "none"], sources) == [mine, None]
    assert label_name("sub/a.png") == Path("sub/a.pfm") and label_name("a.b.jpg") == Path("a.b.pfm")
    with pytest.raises(ValueError, match="3 folders for 2 sources"):
        label_folders([mine, mine, mine], sources)
