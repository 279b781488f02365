"""The model registry: names, torchvision compatibility of the resnet50 builds, spec checks."""

import pytest
import torchvision

from detect.models import BACKBONES, MODELS, ModelSpec, build_model, get_backbone, get_family

TORCHVISION_BUILDERS = {
    "maskrcnn": torchvision.models.detection.maskrcnn_resnet50_fpn,
    "maskrcnn_v2": torchvision.models.detection.maskrcnn_resnet50_fpn_v2,
    "retinanet": torchvision.models.detection.retinanet_resnet50_fpn,
    "retinanet_v2": torchvision.models.detection.retinanet_resnet50_fpn_v2,
}


def test_registries_hold_the_issue_names():
    assert list(MODELS) == ["maskrcnn", "maskrcnn_v2", "retinanet", "retinanet_v2"]
    assert list(BACKBONES) == ["resnet18", "resnet34", "resnet50", "resnet101", "mobilenet_v3_large"]


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown model 'yolo'.*maskrcnn, maskrcnn_v2, retinanet, retinanet_v2"):
        get_family("yolo")
    with pytest.raises(ValueError, match=r"unknown backbone 'vgg16'.*resnet18.*mobilenet_v3_large"):
        get_backbone("vgg16")


@pytest.mark.parametrize("name", list(MODELS))
def test_resnet50_builds_are_torchvisions_so_its_coco_weights_fit(name):
    # BatchNorm2d on both sides (torchvision uses it whenever no weights are given).
    ours = build_model(ModelSpec(name, "resnet50", 91, frozen_batchnorm=False)).state_dict()
    theirs = TORCHVISION_BUILDERS[name](weights=None, weights_backbone=None, num_classes=91).state_dict()
    assert {k: v.shape for k, v in ours.items()} == {k: v.shape for k, v in theirs.items()}


def test_spec_checks_ranges():
    with pytest.raises(ValueError, match="trainable_backbone_layers 7: expected 0..5 for resnet18"):
        ModelSpec("maskrcnn", "resnet18", 2, trainable_backbone_layers=7)
    with pytest.raises(ValueError, match="at least one category"):
        ModelSpec("retinanet", "resnet18", 1)
