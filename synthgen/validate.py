"""Checks of a COCO instance-segmentation file against the project's COCO conventions.

``check_dataset`` is pure (a parsed JSON value in, a list of problems out): it is
``synthloc.coco_schema.dataset_problems``, the one COCO validator that ``load_dataset`` also uses (and
stops at the first problem of), with the project's exact conventions and the stereo image fields
(``right_file_name`` in ``right/``, ``disparity_file_name`` a ``.pfm`` in ``disparity/``).
``check_image_files`` looks at the referenced images; ``validate_file`` does both for a file.
Each problem is one line that names the record it is about (``image 3``, ``annotation 12
(image 3)``, ``category 2``). Referenced files must exist, decode, and have the recorded size;
for stereo records the right view and the disparity PFM too (``right/`` and ``disparity/``
beside ``images/``)."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from synthloc import coco, fileio
from synthloc.coco_schema import check_file_name, dataset_problems

from .output import DISPARITY_DIR, RIGHT_DIR

# Stereo image fields and the folder beside images/ their files live in (synthgen generate --stereo).
STEREO_FOLDERS = {"right_file_name": RIGHT_DIR, "disparity_file_name": DISPARITY_DIR}


def check_dataset(dataset: Any, tolerance_px: float = 0.0) -> list[str]:
    """Every convention problem of a parsed COCO dataset (no file access): ``synthloc.coco_schema``'s
    one validator with the project's conventions (``exact``) and the stereo file names.

    Args:
        dataset: the parsed JSON value.
        tolerance_px: see ``synthloc.coco_schema.dataset_problems``.

    Returns:
        Problem lines, empty when the dataset is valid.
    """
    return list(dataset_problems(dataset, tolerance_px, exact=True, image_problems=_stereo_name_problems))


def _stereo_name_problem(key: str, file_name: Any) -> str | None:
    """Why a ``right_file_name``/``disparity_file_name`` value is unusable, or None."""
    try:
        check_file_name(file_name)
    except ValueError:
        return f"{key} {file_name!r}: expected a relative path inside {STEREO_FOLDERS[key]}/ without '..'"
    if key == "disparity_file_name" and not file_name.lower().endswith(".pfm"):
        return f"{key} {file_name!r}: expected a .pfm file"
    return None


def _stereo_name_problems(image: Mapping) -> Iterable[str]:
    return [problem for key in STEREO_FOLDERS if key in image
            for problem in [_stereo_name_problem(key, image[key])] if problem]


def read_dataset_image(annotations_path: str | os.PathLike, image: Mapping,
                       images_dir: str | os.PathLike | None = None) -> np.ndarray:
    """Read the image of a COCO image record and check it has the recorded size.

    Args:
        annotations_path: the COCO file; the image resolves as docs/formats.md says (``images_dir``, else
            ``images/`` beside the file, else its folder).
        image: the record (``file_name``, ``width``, ``height``).
        images_dir: the images folder, when given.

    Returns:
        (H, W, 3) uint8 BGR image.

    Raises:
        FileNotFoundError: the file is missing.
        ValueError: the name escapes the images folder, the file does not decode, or its size
            differs from the record's (each message names the file).
    """
    path = coco.resolve_image_path(annotations_path, image.get("file_name"), images_dir)
    pixels = fileio.read_image(path)
    if pixels.shape[:2] != (image.get("height"), image.get("width")):
        raise ValueError(f"image {path} is {pixels.shape[1]}x{pixels.shape[0]}{fileio.orientation_note(path)} "
                         f"but {annotations_path} says {image.get('width')}x{image.get('height')}")
    return pixels


def resolve_stereo_path(annotations_path: str | os.PathLike, key: str, file_name: str,
                        images_dir: str | os.PathLike | None = None) -> Path:
    """Where the right view or disparity of a stereo image record lives.

    ``right_file_name`` resolves in ``right/`` and ``disparity_file_name`` in ``disparity/``,
    folders beside ``images/`` as ``synthgen generate --stereo`` writes them: beside
    ``images_dir`` when given, else beside the annotations file.

    Raises:
        ValueError: the name escapes its folder (or a disparity name is not a .pfm).
        FileNotFoundError: no candidate exists (the message lists where it looked).
    """
    problem = _stereo_name_problem(key, file_name)
    if problem:
        raise ValueError(problem)
    roots = ([Path(images_dir).parent] if images_dir is not None else []) + [Path(annotations_path).parent]
    candidates = list(dict.fromkeys(root / STEREO_FOLDERS[key] / file_name for root in roots))
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{key} {file_name!r} of {annotations_path} not found (looked at "
                            f"{', '.join(map(str, candidates))})")


def _stereo_file_problem(annotations_path: str | os.PathLike, image: Mapping, key: str,
                         images_dir: str | os.PathLike | None) -> str | None:
    """Why the right view or disparity file of an image record is unusable, or None (an unusable
    name is left to ``check_dataset``)."""
    if _stereo_name_problem(key, image[key]):
        return None
    try:
        path = resolve_stereo_path(annotations_path, key, image[key], images_dir)
        if key == "right_file_name":
            shape = fileio.read_image_size(path)[::-1]  # (height, width), as the PFM's
        else:
            shape = fileio.read_pfm(path).shape
    except (ValueError, FileNotFoundError) as e:
        return str(e)
    if shape != (image.get("height"), image.get("width")):
        size = f"{shape[1]}x{shape[0]}" if len(shape) == 2 else f"of shape {shape} (3 channels)"
        return f"{key} {path} is {size} but {annotations_path} says {image.get('width')}x{image.get('height')}"
    return None


def check_image_files(dataset: Mapping, annotations_path: str | os.PathLike,
                      images_dir: str | os.PathLike | None = None,
                      progress: Callable[[Iterable], Iterable] = lambda it: it) -> list[str]:
    """Problems of the referenced files: missing, undecodable, or of another size.

    Checks each image and, for stereo records, its right view and its disparity PFM (see
    ``resolve_stereo_path``). Records with an unusable ``file_name`` are left to
    ``check_dataset``.
    """
    problems = []
    for image in progress(dataset.get("images", [])):
        if not isinstance(image, Mapping):
            continue
        try:
            check_file_name(image.get("file_name"))
        except ValueError:
            continue
        try:
            read_dataset_image(annotations_path, image, images_dir)
        except (ValueError, FileNotFoundError) as e:
            problems.append(f"image {image.get('id')!r}: {e}")
        for key in STEREO_FOLDERS:
            problem = _stereo_file_problem(annotations_path, image, key, images_dir) if key in image else None
            if problem:
                problems.append(f"image {image.get('id')!r}: {problem}")
    return problems


def validate_file(path: str | os.PathLike, images_dir: str | os.PathLike | None = None,
                  tolerance_px: float = 0.0, check_images: bool = True,
                  progress: Callable[[Iterable], Iterable] = lambda it: it) -> tuple[Any, list[str]]:
    """Read a COCO file and list its problems (conventions first, then image files).

    Raises:
        FileNotFoundError: no such file, or ``images_dir`` is not a folder.
        ValueError: the file is not JSON.
    """
    if images_dir is not None and not Path(images_dir).is_dir():
        raise FileNotFoundError(f"--images {images_dir} does not exist or is not a folder")
    dataset = fileio.read_json(path, "COCO file")
    problems = check_dataset(dataset, tolerance_px)
    if check_images and isinstance(dataset, Mapping) and isinstance(dataset.get("images"), list):
        problems += check_image_files(dataset, path, images_dir, progress)
    return dataset, problems


def summary(dataset: Any, problems: Sequence[str]) -> str:
    """One line: what the dataset holds, and OK or the number of problems."""
    if isinstance(dataset, Mapping) and all(isinstance(dataset.get(k), list)
                                            for k in ("images", "annotations", "categories")):
        annotated = {a.get("image_id") for a in dataset["annotations"] if isinstance(a, Mapping)}
        negatives = sum(1 for i in dataset["images"] if isinstance(i, Mapping) and i.get("id") not in annotated)
        held = (f"{len(dataset['images'])} images ({negatives} without annotations), "
                f"{len(dataset['annotations'])} annotations, {len(dataset['categories'])} categories")
    else:
        held = "not a COCO dataset"
    if not problems:
        return f"OK: {held}"
    return f"{len(problems)} problem{'s' * (len(problems) != 1)} in {held}"
