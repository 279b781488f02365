"""Initial weights: none, a checkpoint to fine-tune, a bare state dict, ImageNet backbone files."""

import pytest
import torch
import torchvision

from detect.checkpoint import load_checkpoint
from detect.models import ModelSpec, build_model
from detect.weights import initial_model, parse_weights, resolve_weights

SMALL = dict(name="retinanet", backbone="mobilenet_v3_large", num_classes=2, image_size=128)


def test_keywords_in_any_case():
    assert parse_weights("none") == parse_weights("None") == "none"
    assert parse_weights("default") == "DEFAULT" and parse_weights("runs/a.pt") == "runs/a.pt"


def test_none_trains_everything_with_batchnorm():
    model, spec = initial_model(resolve_weights("none", "retinanet", "mobilenet_v3_large", ["trunk"]), **SMALL)
    assert not spec.frozen_batchnorm and spec.trainable_backbone_layers == 6
    assert all(p.requires_grad for p in model.parameters())


def test_a_checkpoint_fine_tunes_with_its_heads_when_categories_agree(tiny_run):
    ckpt = load_checkpoint(tiny_run.dir / "best.pt")
    same = resolve_weights(str(tiny_run.dir / "best.pt"), "maskrcnn", "resnet18", ["trunk"])
    assert same.keep_class_heads and same.pretrained
    model, spec = initial_model(same, name="maskrcnn", backbone="resnet18", num_classes=2, image_size=128)
    for key, value in model.state_dict().items():
        torch.testing.assert_close(value, ckpt["model"][key])
    other = resolve_weights(str(tiny_run.dir / "best.pt"), "maskrcnn", "resnet18", ["pole", "trunk"])
    model, _ = initial_model(other, name="maskrcnn", backbone="resnet18", num_classes=3, image_size=128)
    state = model.state_dict()
    assert state["roi_heads.box_predictor.cls_score.weight"].shape == (3, 1024)  # re-initialised head
    torch.testing.assert_close(state["backbone.body.layer1.0.conv1.weight"],
                               ckpt["model"]["backbone.body.layer1.0.conv1.weight"])


def test_bare_state_dicts_of_a_detector_or_a_backbone(tmp_path):
    torch.manual_seed(1)
    source = build_model(ModelSpec(**SMALL)).state_dict()
    torch.save({"model": source, "epoch": 3}, tmp_path / "reference_style.pth")  # torchvision references
    weights = resolve_weights(str(tmp_path / "reference_style.pth"), "retinanet", "mobilenet_v3_large", ["trunk"])
    assert not weights.frozen_batchnorm  # BatchNorm2d's num_batches_tracked is in the file
    model, _ = initial_model(weights, **SMALL)
    for key, value in model.state_dict().items():
        if not key.startswith("head.classification_head.cls_logits."):
            torch.testing.assert_close(value, source[key])

    network = torchvision.models.mobilenet_v3_large(weights=None).state_dict()  # an ImageNet-style file
    torch.save(network, tmp_path / "mobilenet_v3_large-imagenet.pth")
    weights = resolve_weights(str(tmp_path / "mobilenet_v3_large-imagenet.pth"), "retinanet",
                              "mobilenet_v3_large", ["trunk"])
    assert weights.network_state is not None and weights.detector_state is None
    model, spec = initial_model(weights, **SMALL)
    assert spec.trainable_backbone_layers == 3  # torchvision's default on pretrained weights
    torch.testing.assert_close(model.state_dict()["backbone.body.0.0.weight"], network["features.0.0.weight"])


def test_files_that_do_not_fit_are_refused(tmp_path):
    torch.save(build_model(ModelSpec(**SMALL)).state_dict(), tmp_path / "retina.pth")
    with pytest.raises(ValueError, match=r"weights .*retina.pth do not fit maskrcnn/mobilenet_v3_large: .*missing"):
        model, _ = initial_model(resolve_weights(str(tmp_path / "retina.pth"), "maskrcnn", "mobilenet_v3_large",
                                                 ["trunk"]), **dict(SMALL, name="maskrcnn"))
    torch.save([1, 2, 3], tmp_path / "list.pth")
    with pytest.raises(ValueError, match="list.pth is not a state dict"):
        resolve_weights(str(tmp_path / "list.pth"), "retinanet", "mobilenet_v3_large", ["trunk"])
    with pytest.raises(FileNotFoundError, match="weights file .*absent.pth does not exist"):
        resolve_weights(str(tmp_path / "absent.pth"), "retinanet", "mobilenet_v3_large", ["trunk"])
