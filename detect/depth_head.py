"""A dense monocular depth head on the detector's FPN, trained jointly with detection.

The head (``DepthHead``) is the DepthModule of Kohnstamm's RetinaNet depth study: it takes every
level of the FPN output dict (so it fits any backbone and every detector family), brings them
to stride 8 of the model input (area pooling for finer levels, bilinear upsampling for coarser
ones), reduces each with a 1x1 conv (256 -> 32 channels: concatenating 5 x 256 channels would
cost more than the detector's box head), concatenates them with the normalised image row
(for a fixed rig the ground's depth is a function of the row; the FPN's stride-8 features do
not carry their absolute position), and upsamples and reduces the result with three
deconvolution + batch norm + ReLU layers to stride 2, where a 3x3 conv predicts one value per
pixel. ``ModelSpec.depth_head`` chooses what that value is:

- ``inverse``: inverse depth in 1/m (softplus), the loss is L1 on inverse depth: errors weigh
  like stereo's, constant in disparity, and the far background (40-80 m) weighs little;
- ``metres``: depth in metres (softplus), the loss is L1 on metres.

Either loss is divided by the batch's mean absolute label in that unit, so it stays near 1
whatever the scene's depths and adds to the detection losses without a tuned weight. Pixels
whose label is 0 or NaN (unknown: sparse stereo pseudo-labels, padding) are left out.

The head hangs on the torchvision detector without changing its forward: ``attach_depth_head``
registers it as ``model.depth_head`` (state dict keys ``depth_head.*``) and hooks the model's
transform (the resized image sizes), backbone (the FPN features: the head runs on them) and
output (training: ``loss_depth`` joins the loss dict; inference: each image's result dict gets
``depth``, an (H, W) depth map in metres on the input image). A training target may carry
``depth``: a (1, H, W) float ``DepthMap`` in metres on the image grid (0 = unknown), which the
augmentation moves with the image; a zoom by s (scale jitter) divides it by s, because an image
magnified s times looks like the scene at 1/s of its depth.

``detection_depths`` gives each detection its depth: the median of the map over its mask,
eroded by 15 % of its width (at most 6 px; border pixels carry the background's depth), or over
the central part of its box for box-only models.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torchvision import tv_tensors
from torchvision.transforms import v2
from torchvision.transforms.v2 import functional as TF

from synthloc.fileio import read_pfm

DEPTH_HEADS = ("none", "inverse", "metres")
OUTPUT_STRIDE = 2
_BASE_STRIDE = 8
_REDUCED = 32
_CHANNELS = (96, 48, 24)
_MIN_INVERSE = 1e-3  # 1000 m: the farthest depth the inverse head can say
_EROSION_FRACTION, _MAX_EROSION_PX = 0.15, 6
_BOX_INNER = (0.5, 0.8)


# ------------------------------------------------------------------------------------ labels
class DepthMap(tv_tensors.TVTensor):
    """A (1, H, W) float32 depth label in metres (0 = unknown) that moves with its image.

    Flips flip it, resizing is nearest-neighbour (depths are never blended across an edge),
    crops pad with 0 (unknown); photometric changes leave it alone.
    """

    def __new__(cls, data) -> DepthMap:
        return torch.as_tensor(data, dtype=torch.float32).as_subclass(cls)


def _wrap(out: torch.Tensor) -> DepthMap:
    return out.as_subclass(DepthMap)


@TF.register_kernel(TF.horizontal_flip, DepthMap)
def _hflip(depth, *args, **kwargs):
    return _wrap(depth.as_subclass(torch.Tensor).flip(-1))


@TF.register_kernel(TF.vertical_flip, DepthMap)
def _vflip(depth, *args, **kwargs):
    return _wrap(depth.as_subclass(torch.Tensor).flip(-2))


@TF.register_kernel(TF.resize, DepthMap)
def _resize(depth, size, *args, **kwargs):
    return _wrap(TF.resize_image(depth.as_subclass(torch.Tensor), size, interpolation=v2.InterpolationMode.NEAREST))


@TF.register_kernel(TF.crop, DepthMap)
def _crop(depth, top, left, height, width):
    return _wrap(TF.crop_image(depth.as_subclass(torch.Tensor), top, left, height, width))


def load_depth_label(path: str | os.PathLike, height: int, width: int) -> DepthMap:
    """A depth label file (PFM, metres, NaN or <= 0 = unknown) as a ``DepthMap``.

    Raises:
        FileNotFoundError, ValueError: unreadable, or not of the image's size.
    """
    depth = read_pfm(path)
    if depth.shape != (height, width):
        raise ValueError(f"depth label {path} is {depth.shape[-1]}x{depth.shape[0]} but its image is {width}x{height}: "
                         "expected depth maps on the image grid (stereo depth-labels writes them)")
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    return DepthMap(torch.from_numpy(depth)[None])


def label_name(relative: str | os.PathLike) -> Path:
    """The label file name of an image, from its path relative to its source (the COCO
    ``file_name``, or the name inside a ``--depth-images`` folder): ``sub/a.png`` -> ``sub/a.pfm``."""
    return Path(str(relative).replace("\\", "/")).with_suffix(".pfm")


def depth_label_files(depth_dir: str | os.PathLike, records: Sequence, relative: Sequence[str | os.PathLike],
                      where: str) -> list[Path | None]:
    """The label file of each image record (``label_name`` of its path relative to its source,
    in ``depth_dir``; None: none), each checked against its image's size.

    Args:
        depth_dir: the folder of labels.
        records: the images (``path``, ``width``, ``height``).
        relative: each image's path relative to its source's image root.
        where: the source, for messages (``--train D1.json``).

    Raises:
        FileNotFoundError: no such folder.
        ValueError: it holds no label of these images, one of another size, or one that two
            images would share (``a.png`` and ``a.jpg``).
    """
    folder = Path(depth_dir)
    if not folder.is_dir():
        raise FileNotFoundError(f"--depth-labels {folder} is not a folder (expected depth maps <image path relative "
                                "to its source, suffix .pfm> from stereo depth-labels)")
    files = [folder / label_name(name) for name in relative]
    files = [f if f.is_file() else None for f in files]
    if not any(files):
        raise ValueError(f"--depth-labels {folder} holds no depth map named like an image of {where} (expected "
                         f"<image path relative to its source, suffix .pfm>, e.g. {label_name(relative[0])})")
    check_label_owners([(where, records, files)])
    for record, file in zip(records, files):
        if file is not None:
            load_depth_label(file, record.height, record.width)
    return files


def check_label_owners(sources: Sequence[tuple[str, Sequence, Sequence[Path | None]]]) -> None:
    """Refuse a depth label that would be paired with two image files (of one source or of two).

    Args:
        sources: ``(what, records, label files)`` of each source, as ``depth_label_files`` pairs them.

    Raises:
        ValueError: naming the label file and both images.
    """
    owner: dict[Path, tuple[str, Path]] = {}
    for what, records, files in sources:
        for record, file in zip(records, files):
            if file is None:
                continue
            key = file.resolve()
            if key in owner and owner[key][1].resolve() != Path(record.path).resolve():  # one image twice: fine
                other_what, other = owner[key]
                raise ValueError(f"--depth-labels: {file} would label both {other} ({other_what}) and {record.path} "
                                 f"({what}): labels are paired by the image's path relative to its source, so give "
                                 "each source its own folder (--depth-labels DIR ..., one per --train file, then "
                                 "--depth-images; 'none' for a source without labels) or images distinct names")
            owner[key] = (what, record.path)


def label_folders(depth_labels, sources: Sequence[str]) -> list[Path | None]:
    """The label folder of each source: one folder for all of them, or one per source in order
    (the ``--train`` files, then ``--depth-images``); ``none`` for a source without labels.

    Raises:
        ValueError: another number of folders than 1 or ``len(sources)``.
    """
    if depth_labels is None:
        return [None] * len(sources)
    folders = [depth_labels] if isinstance(depth_labels, (str, os.PathLike)) else list(depth_labels)
    if len(folders) == 1:
        folders = folders * len(sources)
    if len(folders) != len(sources):
        raise ValueError(f"--depth-labels: {len(folders)} folders for {len(sources)} sources ({', '.join(sources)}): "
                         "expected one folder for all, or one per source in that order ('none' for a source "
                         "without labels)")
    return [None if str(f).lower() == "none" else Path(f) for f in folders]


# -------------------------------------------------------------------------------------- head
class DepthHead(nn.Module):
    """FPN levels -> dense depth at ``OUTPUT_STRIDE`` of the (padded) model input.

    Args:
        in_channels: channels of every FPN level (``backbone.out_channels``).
        num_levels: how many levels the FPN returns.
        kind: ``inverse`` or ``metres`` (what the last conv predicts).
    """

    def __init__(self, in_channels: int, num_levels: int, kind: str) -> None:
        super().__init__()
        if kind not in DEPTH_HEADS[1:]:
            raise ValueError(f"depth head {kind!r}: expected one of {', '.join(DEPTH_HEADS[1:])}")
        self.kind = kind
        self.reduce = nn.ModuleList(nn.Sequential(nn.Conv2d(in_channels, _REDUCED, 1, bias=False),
                                                  nn.BatchNorm2d(_REDUCED), nn.ReLU(inplace=True))
                                    for _ in range(num_levels))
        c1, c2, c3 = _CHANNELS
        self.deconv = nn.Sequential(
            nn.ConvTranspose2d(_REDUCED * num_levels + 1, c1, 4, stride=2, padding=1, bias=False),  # -> stride 4
            nn.BatchNorm2d(c1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c1, c2, 3, stride=1, padding=1, bias=False),
            nn.BatchNorm2d(c2), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c2, c3, 4, stride=2, padding=1, bias=False),  # -> stride 2
            nn.BatchNorm2d(c3), nn.ReLU(inplace=True))
        self.predict = nn.Conv2d(c3, 1, 3, padding=1)
        nn.init.normal_(self.predict.weight, std=1e-3)
        start = 0.1 if kind == "inverse" else 10.0  # 10 m either way
        nn.init.constant_(self.predict.bias, math.log(math.expm1(start)))  # softplus^-1

    def forward(self, features: dict[str, torch.Tensor], image_sizes: Sequence[tuple[int, int]],
                padded_hw: tuple[int, int]) -> torch.Tensor:
        """(B, 1, Hp / 2, Wp / 2) depth in metres of the padded batch.

        Args:
            features: the FPN's levels, (B, C, h_l, w_l) each, finest first.
            image_sizes: each image's (h, w) inside the padded batch (rows below are padding).
            padded_hw: (Hp, Wp), the batch tensor's size (multiples of 32 in torchvision).
        """
        levels = list(features.values())
        finest = levels[0]
        size = (math.ceil(padded_hw[0] / _BASE_STRIDE), math.ceil(padded_hw[1] / _BASE_STRIDE))
        parts = [reduce(_resample(level, size)) for reduce, level in zip(self.reduce, levels)]
        rows = (torch.arange(size[0], device=finest.device, dtype=finest.dtype) + 0.5) * _BASE_STRIDE
        heights = torch.tensor([float(h) for h, _ in image_sizes], device=finest.device, dtype=finest.dtype)
        coordinate = (rows[None, :] / heights[:, None])[:, None, :, None].expand(-1, 1, -1, size[1])
        out = self.predict(self.deconv(torch.cat(parts + [coordinate], dim=1)))
        value = F.softplus(out)
        return 1.0 / value.clamp_min(_MIN_INVERSE) if self.kind == "inverse" else value

    def loss(self, depth_m: torch.Tensor, labels: Sequence[torch.Tensor | None],
             image_sizes: Sequence[tuple[int, int]]) -> torch.Tensor:
        """L1 between prediction and labels in the head's unit over labelled pixels, over the
        batch's mean absolute label in that unit (0 without labels, still on the graph).

        Args:
            depth_m: ``forward``'s output.
            labels: per image its (1, H, W) depth label in metres (0 = unknown) on the image as
                given to the model, or None.
            image_sizes: each image's (h, w) inside the padded batch.
        """
        full = F.interpolate(depth_m, scale_factor=OUTPUT_STRIDE, mode="bilinear", align_corners=False)
        predicted, wanted = [], []
        for i, (label, (h, w)) in enumerate(zip(labels, image_sizes)):
            if label is None:
                continue
            label = label.as_subclass(torch.Tensor).to(depth_m.device, torch.float32)
            if tuple(label.shape[-2:]) != (h, w):
                label = F.interpolate(label[None], size=(h, w), mode="nearest")[0]
            valid = torch.isfinite(label) & (label > 0)
            predicted.append(full[i, :, :h, :w][valid])
            wanted.append(label[valid])
        if not predicted or sum(p.numel() for p in predicted) == 0:
            return depth_m.sum() * 0.0
        p, t = torch.cat(predicted), torch.cat(wanted)
        if self.kind == "inverse":
            p, t = 1.0 / p, 1.0 / t
        return (p - t).abs().mean() / t.abs().mean().clamp_min(1e-6)


def _resample(level: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    if tuple(level.shape[-2:]) == size:
        return level
    if level.shape[-2] >= size[0] and level.shape[-1] >= size[1]:
        return F.adaptive_avg_pool2d(level, size)
    return F.interpolate(level, size=size, mode="bilinear", align_corners=False)


# ------------------------------------------------------------------------------ attachment
def attach_depth_head(model: nn.Module, kind: str) -> nn.Module:
    """Give a torchvision detector (Mask R-CNN or RetinaNet) a depth head (``model.depth_head``).

    The number of FPN levels is read off one small forward pass of the backbone.

    Returns:
        The same model, with the head and its hooks.
    """
    backbone = model.backbone
    was_training = backbone.training
    backbone.eval()
    with torch.no_grad():
        levels = backbone(torch.zeros(1, 3, 64, 64))
    backbone.train(was_training)
    head = DepthHead(backbone.out_channels, len(levels), kind)
    model.depth_head = head
    state: dict = {}

    def on_input(module, args):
        state.clear()
        state["original_sizes"] = [tuple(image.shape[-2:]) for image in args[0]]

    def on_transform(module, args, output):
        image_list, targets = output
        state["image_sizes"] = [tuple(int(v) for v in size) for size in image_list.image_sizes]
        state["labels"] = [t.get("depth") for t in targets] if targets is not None else None

    def on_backbone(module, args, output):
        if "image_sizes" in state:  # a direct backbone call (outside the detector) is left alone
            state["depth_m"] = head(output, state["image_sizes"], tuple(args[0].shape[-2:]))

    def on_output(module, args, output):
        found = dict(state)
        state.clear()
        if "depth_m" not in found:
            return output
        depth_m, sizes = found["depth_m"], found["image_sizes"]
        if isinstance(output, dict):  # training: the loss dict
            return {**output, "loss_depth": head.loss(depth_m, found["labels"] or [None] * len(sizes), sizes)}
        for result, image_depth, (h, w), original in zip(output, depth_m, sizes, found["original_sizes"]):
            result["depth"] = to_image(image_depth, (h, w), original)
        return output

    model.register_forward_pre_hook(on_input)
    model.transform.register_forward_hook(on_transform)
    backbone.register_forward_hook(on_backbone)
    model.register_forward_hook(on_output)
    model.depth_losses = lambda images, targets: _depth_only_losses(model, state, images, targets)
    return model


def to_image(depth_m: torch.Tensor, size: tuple[int, int], original: tuple[int, int]) -> torch.Tensor:
    """(H, W) depth on the input image from one image's (1, Hp/2, Wp/2) prediction."""
    h, w = size
    full = F.interpolate(depth_m[None], scale_factor=OUTPUT_STRIDE, mode="bilinear", align_corners=False)
    return F.interpolate(full[:, :, :h, :w], size=tuple(original), mode="bilinear", align_corners=False)[0, 0]


def _depth_only_losses(model: nn.Module, state: dict, images, targets) -> dict[str, torch.Tensor]:
    """``loss_depth_extra`` of images that have depth labels but no annotations (the detection
    heads do not see them: an unannotated image is no negative)."""
    state.clear()
    image_list, targets = model.transform(list(images), list(targets))
    model.backbone(image_list.tensors)
    found = dict(state)
    state.clear()
    return {"loss_depth_extra": model.depth_head.loss(found["depth_m"], [t.get("depth") for t in targets],
                                                      found["image_sizes"])}


# ------------------------------------------------------------------------- per detection
def detection_depths(depth_m: np.ndarray, boxes_xyxy: np.ndarray, masks: np.ndarray | None) -> np.ndarray:
    """Each detection's depth: the median of the map over its eroded mask (or inner box).

    Args:
        depth_m: (H, W) float depth map in metres.
        boxes_xyxy: (N, 4) float boxes in pixels.
        masks: (N, H, W) bool masks, or None for box-only detections.

    Returns:
        (N,) float32 metres; NaN where a detection covers no pixel.
    """
    h, w = depth_m.shape
    out = np.full(len(boxes_xyxy), np.nan, np.float32)
    for k, box in enumerate(np.asarray(boxes_xyxy, np.float64)):
        x0, y0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
        x1, y1 = min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3])))
        if x1 <= x0 or y1 <= y0:
            continue
        patch = depth_m[y0:y1, x0:x1]
        if masks is None:
            bw, bh = x1 - x0, y1 - y0
            mx, my = int(round(bw * (1 - _BOX_INNER[0]) / 2)), int(round(bh * (1 - _BOX_INNER[1]) / 2))
            region = np.zeros(patch.shape, bool)
            region[my:max(my + 1, bh - my), mx:max(mx + 1, bw - mx)] = True
        else:
            region = np.asarray(masks[k][y0:y1, x0:x1], bool)
            rows = np.count_nonzero(region.any(1))
            if rows == 0:
                continue
            radius = min(_MAX_EROSION_PX, int(round(_EROSION_FRACTION * np.count_nonzero(region) / rows)))
            if radius >= 1:
                kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
                eroded = cv2.erode(region.view(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
                if eroded.any():
                    region = eroded
        values = patch[region]
        values = values[np.isfinite(values)]
        if values.size:
            out[k] = np.median(values)
    return out
