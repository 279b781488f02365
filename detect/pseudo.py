"""``detect pseudo-label``: a trained model's confident masks on unlabelled photos as a COCO set.

Self-training: a teacher (trained on synthgen images and any labelled photos) labels the
user's unlabelled photos of the place; ``detect train --train REAL.json PSEUDO.json`` then
trains a student on both. Each detection with score >= ``min_score`` whose mask has at least
``min_area`` pixels becomes an annotation: segmentation (polygons, RLE where a polygon cannot
hold the mask), bbox and area from the mask, as ``synthloc.coco.annotation_from_mask`` writes
every mask. Photos without such a detection are left out: the trees on them are not labelled,
so as training images they would teach the model that trees are background.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from synthloc.coco import annotation_from_mask, new_dataset
from synthloc.fileio import check_outputs_apart, images_from, write_json_atomic

log = logging.getLogger(__name__)


def image_file_name(image: Path, out: Path) -> str:
    """``image``'s COCO ``file_name`` for a file written at ``out``: relative to ``images/``
    beside it, else to its folder (where ``detect train`` looks, per docs/formats.md).

    Raises:
        ValueError: the image lies in neither.
    """
    image = Path(os.path.abspath(image))  # links kept as they are: the names are resolved as given
    folder = Path(os.path.abspath(out.parent))
    for base in (folder / "images", folder):
        if image.is_relative_to(base):
            return image.relative_to(base).as_posix()
    raise ValueError(f"--out {out}: image {image} is neither under {out.parent / 'images'} nor under "
                     f"{out.parent}: write the pseudo-labels beside the images folder (e.g. PHOTOS/pseudo.json "
                     "for PHOTOS/images/), so that detect train finds the images")


def pseudo_label(checkpoint: str | os.PathLike, images: str | os.PathLike, out: str | os.PathLike, *,
                 min_score: float = 0.5, min_area: int = 100, device: str = "auto", batch_size: int = 4,
                 workers: int = 0, wrap=None) -> dict:
    """Write the pseudo-labels of ``images`` (a file or folder) to ``out``; returns the dataset.

    Raises:
        ValueError: a score outside 0..1, a negative area, a model without masks, an ``out``
            from which the images cannot be found, ``out`` among the inputs.
    """
    from .predict import Predictor, predict_files

    if not 0.0 <= min_score <= 1.0:
        raise ValueError(f"--min-score {min_score}: expected a value in 0..1")
    if min_area < 1:
        raise ValueError(f"--min-area {min_area}: expected >= 1 pixel")
    out = Path(out)
    paths = images_from(images, what="--images")
    check_outputs_apart([("--checkpoint", checkpoint)] + [("--images", p) for p in paths], outputs=[("--out", out)])
    names = [image_file_name(p, out) for p in paths]
    predictor = Predictor.from_checkpoint(checkpoint, device, min_score, batch_size)
    if not predictor.spec.name.startswith("maskrcnn"):
        raise ValueError(f"--checkpoint {checkpoint} is a {predictor.spec.name} model: pseudo-labels need masks "
                         "(a maskrcnn checkpoint)")
    dataset = new_dataset([{"id": i, "name": n, "supercategory": n} for i, n in predictor.categories.items()],
                          info={"description": f"pseudo-labels of {images} by {checkpoint}",
                                "min_score": min_score, "min_area": min_area})
    skipped = 0
    for index, image, dets in predict_files(predictor, paths, workers=workers, wrap=wrap):
        keep = [k for k in range(len(dets)) if dets.scores[k] >= min_score and dets.masks is not None
                and dets.has_mask[k] and int(dets.masks[k].sum()) >= min_area]
        if not keep:
            skipped += 1
            continue
        image_id = len(dataset["images"]) + 1
        dataset["images"].append({"id": image_id, "file_name": names[index], "width": int(image.shape[2]),
                                  "height": int(image.shape[1])})
        for k in keep:
            dataset["annotations"].append(annotation_from_mask(
                dets.masks[k], annotation_id=len(dataset["annotations"]) + 1, image_id=image_id,
                category_id=int(dets.category_ids[k]), score=round(float(dets.scores[k]), 5)))
    if skipped:
        log.info("%d of %d images without a detection of score >= %g and >= %d px: left out", skipped, len(paths),
                 min_score, min_area)
    if not dataset["images"]:
        raise ValueError(f"{checkpoint} finds nothing of score >= {min_score} and >= {min_area} px on {images}: "
                         "no pseudo-labels written (lower --min-score, or train the teacher longer)")
    write_json_atomic(out, dataset)
    return dataset
