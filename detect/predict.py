"""Running a trained detector: the Python API and COCO results.

    from detect.predict import Predictor

    predictor = Predictor.from_checkpoint("runs/trunks/best.pt", device="auto", score_threshold=0.5)
    dets = predictor(image_bgr)          # (H, W, 3) uint8 BGR, as cv2.imread gives
    dets.boxes_xyxy, dets.scores, dets.category_ids, dets.categories, dets.masks
    many = predictor([img1, img2])       # a list in, a list out, run in batches

``Detections`` is ``synthloc.detections``' (the class ``stereo`` consumes); ``category_ids`` are
the training dataset's, ``predictor.categories`` maps them to names.
Importing this module loads no model and touches no file.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence

import cv2
import numpy as np
import torch
from torch import nn

from synthloc.boxes import boxes_xyxy_to_xywh
from synthloc.detections import Detections

from .checkpoint import load_checkpoint, model_from_checkpoint
from .data import ImageFiles, LabelMap, collate, worker_errors
from .depth_head import detection_depths
from .engine import resolve_device
from .models import ModelSpec, set_score_threshold

MASK_THRESHOLD = 0.5


class Predictor:
    """A detector ready for inference on numpy images or uint8 tensors.

    Args:
        model: a torchvision detector built from ``spec``.
        spec: its architecture.
        categories: the training dataset's ``[{"id", "name"}]`` in label order.
        device: ``auto``, ``cpu``, ``cuda``, ``cuda:N`` or a torch device.
        score_threshold: detections below this score are dropped.
        batch_size: images per forward pass when called on a list.
    """

    def __init__(self, model: nn.Module, spec: ModelSpec, categories: Sequence[dict], *,
                 device: str | torch.device = "auto", score_threshold: float = 0.5, batch_size: int = 4) -> None:
        if not 0.0 <= score_threshold <= 1.0:
            raise ValueError(f"score threshold {score_threshold}: expected a value in 0..1")
        if batch_size < 1:
            raise ValueError(f"batch size {batch_size}: expected >= 1")
        self.device = device if isinstance(device, torch.device) else resolve_device(device)
        self.spec = spec
        self.categories = {int(c["id"]): str(c["name"]) for c in categories}
        self.label_map = LabelMap.of(categories)
        self.score_threshold = float(score_threshold)
        self.batch_size = batch_size
        # Dropping low scores inside the model spares it pasting their full-size masks. The model
        # keeps scores above its threshold, this class those at or above its own: the largest
        # float32 below ours makes the two agree.
        set_score_threshold(model, float(np.nextafter(np.float32(self.score_threshold), np.float32(-1))))
        self.model = model.to(self.device).eval()

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, device: str | torch.device = "auto",
                        score_threshold: float | None = 0.5, batch_size: int = 4) -> Predictor:
        """Load a ``detect train`` checkpoint (``last.pt``/``best.pt``) for inference.

        ``score_threshold=None`` keeps the model's own (low) threshold, as evaluation wants.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a detect checkpoint, or CUDA asked for where there is none.
        """
        ckpt = load_checkpoint(path)
        model, spec = model_from_checkpoint(ckpt, path)
        threshold = spec.score_threshold if score_threshold is None else score_threshold
        return cls(model, spec, ckpt["categories"], device=device, score_threshold=threshold,
                   batch_size=batch_size)

    @property
    def has_masks(self) -> bool:
        return self.spec.has_masks

    def category_map(self, categories: Sequence[dict], where: str) -> dict[int, int]:
        """This model's category ids -> the ids of ``categories`` (another dataset's), by name.

        Raises:
            ValueError: no category name in common.
        """
        return self.label_map.to_dataset(categories, where)

    def __call__(self, images_bgr: np.ndarray | Sequence[np.ndarray]) -> Detections | list[Detections]:
        """Detect on one (H, W, 3) uint8 BGR image, or on a list of them (batched).

        Returns:
            ``Detections`` for one image, a list of them for a list.

        Raises:
            ValueError: an image is not (H, W, 3) uint8.
        """
        single = isinstance(images_bgr, np.ndarray)
        images = [images_bgr] if single else list(images_bgr)
        tensors = [_bgr_to_tensor(image, i) for i, image in enumerate(images)]
        out: list[Detections] = []
        for start in range(0, len(tensors), self.batch_size):
            out += self.predict_tensors(tensors[start:start + self.batch_size])
        return out[0] if single else out

    @torch.inference_mode()
    def predict_tensors(self, images_rgb: Sequence[torch.Tensor]) -> list[Detections]:
        """Detect on (3, H, W) uint8 RGB tensors, all in one forward pass."""
        batch = [image.to(self.device, non_blocking=True).float().div_(255.0) for image in images_rgb]
        outputs = self.model(batch) if batch else []
        return [self._detections(o) for o in outputs]

    def _detections(self, output: dict) -> Detections:
        keep = output["scores"] >= self.score_threshold
        scores = output["scores"][keep].float().cpu().numpy()
        boxes = output["boxes"][keep].float().cpu().numpy()
        labels = output["labels"][keep].cpu().numpy()
        masks = None
        if "masks" in output:
            masks = (output["masks"][keep][:, 0] >= MASK_THRESHOLD).cpu().numpy()
        depth_map = depth = None
        if "depth" in output:
            depth_map = output["depth"].float().cpu().numpy()
            depth = detection_depths(depth_map, boxes, masks)
        return Detections(boxes_xyxy=boxes.astype(np.float32), masks=masks,
                          has_mask=np.full(len(scores), masks is not None), scores=scores.astype(np.float32),
                          category_ids=self.label_map.category_ids(labels),
                          categories=self.label_map.category_names(labels), depth_mono_m=depth, depth_map_m=depth_map)


def _bgr_to_tensor(image: np.ndarray, index: int) -> torch.Tensor:
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image {index} has shape {image.shape} and dtype {image.dtype}: "
                         "expected (H, W, 3) uint8 BGR")
    rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return torch.from_numpy(rgb).permute(2, 0, 1)


def coco_results(dets: Detections, *, file_name: str | None = None, image_id: int | None = None,
                 category_map: dict[int, int] | None = None) -> list[dict]:
    """COCO results entries (docs/formats.md's ``detect predict`` format) for one image.

    Args:
        dets: detections on the image.
        file_name: written as ``file_name`` when given.
        image_id: written as ``image_id`` when given.
        category_map: training category id -> output category id; detections of ids not in
            it are left out. None keeps the training ids.

    Returns:
        One dict per detection: [``image_id``], [``file_name``], ``category_id``, ``bbox``
        ``[x, y, w, h]``, ``score``, for mask models ``segmentation`` as RLE (str counts), and
        for models with a depth head ``depth_mono_m`` (metres, null where not measured).
    """
    boxes_xywh = boxes_xyxy_to_xywh(dets.boxes_xyxy)
    entries = []
    for i in range(len(dets)):
        category_id = int(dets.category_ids[i])
        if category_map is not None:
            if category_id not in category_map:
                continue
            category_id = category_map[category_id]
        entry: dict = {}
        if image_id is not None:
            entry["image_id"] = int(image_id)
        if file_name is not None:
            entry["file_name"] = file_name
        entry["category_id"] = category_id
        entry["bbox"] = [round(float(v), 2) for v in boxes_xywh[i]]
        entry["score"] = round(float(dets.scores[i]), 5)
        if dets.masks is not None:
            entry["segmentation"] = dets.coco_segmentation(i)
        if dets.depth_mono_m is not None:
            depth = float(dets.depth_mono_m[i])
            entry["depth_mono_m"] = round(depth, 4) if np.isfinite(depth) else None
        entries.append(entry)
    return entries


def predict_files(predictor: Predictor, paths: Sequence[str | os.PathLike], *, workers: int = 0,
                  wrap=None) -> Iterator[tuple[int, torch.Tensor, Detections]]:
    """Detect on image files, read by a DataLoader and run ``predictor.batch_size`` at a time.

    Args:
        predictor: the detector.
        paths: image files.
        workers: DataLoader worker processes reading and decoding images.
        wrap: optional ``wrap(iterable, total)`` around the batches (a progress bar).

    Yields:
        ``(index into paths, (3, H, W) uint8 RGB image, Detections)`` in order.
    """
    loader = torch.utils.data.DataLoader(ImageFiles(paths), batch_size=predictor.batch_size,
                                         num_workers=workers, collate_fn=collate)
    batches = wrap(worker_errors(loader), len(loader)) if wrap is not None else worker_errors(loader)
    for indices, images in batches:
        for index, image, dets in zip(indices, images, predictor.predict_tensors(images)):
            yield index, image, dets
