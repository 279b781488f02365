"""The output folder of ``generate`` and ``merge``: layout, run manifest, per-image records.

Layout (docs/formats.md): ``images/<name>.png``, ``masks/<name>.png`` (``--save-masks``),
``right/<name>.png``, ``disparity/<stem>.pfm`` and ``calib.yaml`` (``--stereo``),
``annotations.json``, ``annotations_<split>.json``; plus ``config.yaml`` (the resolved config)
and ``.synthgen/``: ``manifest.json`` (config, input fingerprint, shards) and
``records/<name>.json``, one per finished image (its COCO image entry and annotations),
written after the image itself. Records are what ``--resume`` skips and what the COCO files
are assembled from, streaming, in index order, so memory stays flat in the number of images.
Every file is written atomically. OUT is locked for the run and its record lists these paths
(``synthloc.outputs``): ``--overwrite`` removes only them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata
import json
import os
import shutil
import tempfile
import typing
from collections.abc import Iterable, Iterator
from pathlib import Path

from synthloc import outputs
from synthloc.config import to_dict
from synthloc.fileio import atomic_path, read_json, remove_temporaries, write_json_atomic, write_yaml_atomic

from .config import GenerateConfig

IMAGES_DIR = "images"
MASKS_DIR = "masks"
RIGHT_DIR = "right"
DISPARITY_DIR = "disparity"
STATE_DIR = ".synthgen"
RECORDS_DIR = f"{STATE_DIR}/records"
MANIFEST = f"{STATE_DIR}/manifest.json"
CONFIG_FILE = "config.yaml"
CALIB_FILE = "calib.yaml"
ANNOTATIONS = "annotations.json"
MANIFEST_FORMAT = 1
# What generate may write (and --overwrite removes); anything else in OUT is left alone.
OWNED = (IMAGES_DIR, MASKS_DIR, RIGHT_DIR, DISPARITY_DIR, STATE_DIR, CONFIG_FILE, CALIB_FILE)


def image_stem(index: int, num_images: int) -> str:
    """``000123``: the zero-padded index, wide enough for the whole run."""
    return f"{index:0{max(6, len(str(num_images - 1)))}d}"


def image_folders(save_masks: bool, stereo: bool) -> tuple[str, ...]:
    """The folders holding one file per image."""
    return (IMAGES_DIR,) + ((MASKS_DIR,) if save_masks else ()) + ((RIGHT_DIR, DISPARITY_DIR) if stereo else ())


def annotations_name(split: str | None) -> str:
    return ANNOTATIONS if split is None else f"annotations_{split}.json"


def shard_indices(shards: list[list[int]], num_images: int) -> Iterator[int]:
    """Image indices ``i`` (ascending) with ``i mod N == I - 1`` for some shard ``[I, N]``."""
    for i in range(num_images):
        if any(i % n == k - 1 for k, n in shards):
            yield i


# --------------------------------------------------------------------------- output folder
# The folder rule, its lock and its record are synthloc.outputs'; here is what generate (and
# merge, which writes a generate output) owns in OUT. Anything else in OUT is left alone.
COMMAND = "synthgen generate"


def open_output(out: Path, overwrite: bool = False, resume: bool = False, lock: bool = True):
    """``synthloc.outputs.output_folder`` for a generate (or merge) OUT: locked for the run.

    An existing non-empty folder is refused unless ``resume`` (continue the run in it) or
    ``overwrite`` (remove what an earlier generate wrote, refuse its paths if no generate run
    is recorded there, keep anything else).

    Raises:
        FileExistsError: ``out`` is non-empty and neither flag is given, or holds generate's
            paths that no generate run wrote.
        NotADirectoryError: ``out`` is a file.
        FolderInUseError: another run writes ``out``.
    """
    return outputs.output_folder(out, COMMAND, overwrite=overwrite, resume=resume, scope=_owned_names,
                                 legacy=_legacy_record, hint=" (or --resume to continue the run in it)", lock=lock)


def prepare_output(folder: outputs.OutputFolder, resume: bool = False, splits: Iterable[str] = ()) -> bool:
    """Make an opened OUT ready and record what this run writes; True when an earlier run in it
    is to be continued.

    Raises:
        ValueError: ``resume`` on a folder that holds no synthgen run.
    """
    out = folder.path
    resuming = resume and bool(outputs.visible_entries(out))
    if resuming and not (out / MANIFEST).is_file():
        raise ValueError(f"--resume: {out} holds no synthgen run to continue (no {MANIFEST}); "
                         "expected the OUT of an interrupted generate")
    if not resuming:
        folder.remove_earlier()
    folder.record([*OWNED, *(annotations_name(s) for s in (None, *splits))])
    return resuming


def _owned_names(out: Path) -> list[str]:
    """Generate's paths that exist in ``out`` (its folders as wholes)."""
    names = [name for name in OWNED if (out / name).exists() or (out / name).is_symlink()]
    return names + [p.name for p in sorted(out.glob("annotations*.json"))]


def _legacy_record(out: Path) -> list[str] | None:
    """An output of a synthgen from before the record: its manifest marks it."""
    return _owned_names(out) if (out / MANIFEST).is_file() else None


def owned_outputs(out: Path, splits: Iterable[str] = ()) -> list[Path]:
    """Every path generate (or merge) writes or removes in ``out``: none may be an input."""
    return [out / name for name in OWNED] + [out / annotations_name(s) for s in (None, *splits)] \
        + [p for p in sorted(out.glob("annotations*.json"))]


# ------------------------------------------------------------------------ cutouts folder
# Before the shared record, ``synthgen cutouts`` listed the files it wrote in this hidden file of
# its --out; such a folder still counts as a cutouts output.
CUTOUTS_RECORD = ".synthgen-cutouts.json"


def legacy_cutouts(out: Path) -> list[str] | None:
    """The files an earlier ``cutouts`` run listed in its own record (and the record), or None.

    Raises:
        ValueError: the record is malformed.
    """
    record = out / CUTOUTS_RECORD
    if not record.is_file():
        return None
    data = read_json(record, "cutouts record")
    names = data.get("files") if isinstance(data, dict) else None
    if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
        raise ValueError(f"cutouts record {record} is malformed (expected {{\"files\": [names]}}): remove the "
                         "earlier cutouts yourself or choose another --out")
    # Only plain names of this folder: a record that lists "../x" removes nothing outside it.
    return [n for n in names if n and Path(n).name == n and n not in (".", "..")] + [CUTOUTS_RECORD]


CUTOUTS_COCO = "synthgen cutouts:"  # how the info.description of a --coco-out file starts


def written_by_cutouts(path: Path) -> bool:
    """Whether a COCO file is one that ``cutouts --coco-out`` wrote (its info block says so): the
    only file ``--coco-out --overwrite`` replaces."""
    try:
        data = read_json(path)
    except (ValueError, OSError):
        return False
    info = data.get("info") if isinstance(data, dict) else None
    return isinstance(info, dict) and str(info.get("description", "")).startswith(CUTOUTS_COCO)


def remove_partial_files(out: Path) -> None:
    """Delete temporary files a killed run left behind (``synthloc.fileio.remove_temporaries``)."""
    for folder in (*image_folders(True, True), RECORDS_DIR, STATE_DIR, "."):
        remove_temporaries(out / folder)


# -------------------------------------------------------------------------------- manifest
def new_manifest(config: GenerateConfig, fingerprint: str, categories: list[dict],
                 shards: list[list[int]]) -> dict:
    """What identifies a run: config, inputs, categories, shards, and the COCO ``info`` block."""
    return {"format": MANIFEST_FORMAT, "config": to_dict(config), "sources_sha256": fingerprint,
            "categories": categories, "shards": normalise_shards(shards, config.num_images),
            "info": dataset_info(config, fingerprint)}


def dataset_info(config: GenerateConfig, fingerprint: str) -> dict:
    """The ``info`` block of annotations.json: the resolved config and the inputs' hash."""
    try:
        version = importlib.metadata.version("synthloc")
    except importlib.metadata.PackageNotFoundError:  # running from a source tree
        version = "unknown"
    return {"description": "synthgen synthetic instance-segmentation dataset",
            "version": version, "sources_sha256": fingerprint,
            "visibility": "an object is annotated where its share of the pixel colour is above 0.5",
            "config": to_dict(config)}


def normalise_shards(shards: list[list[int]], num_images: int) -> list[list[int]]:
    """Sorted, without repeats; ``[[1, 1]]`` when the shards cover every image."""
    shards = sorted({(int(k), int(n)) for k, n in shards})
    covered = sum(1 for _ in shard_indices([list(s) for s in shards], num_images))
    return [[1, 1]] if covered == num_images else [list(s) for s in shards]


def read_manifest(out: Path) -> dict:
    """The manifest of a generate output.

    Raises:
        ValueError: ``out`` is not a synthgen generate output or has another manifest format.
    """
    path = out / MANIFEST
    if not path.is_file():
        raise ValueError(f"{out} is not a synthgen generate output (no {MANIFEST})")
    manifest = read_json(path, "run manifest")
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{path}: unknown manifest format (expected format {MANIFEST_FORMAT})")
    return manifest


def manifest_differences(a: dict, b: dict) -> list[str]:
    """Dotted keys of config, inputs and categories that differ between two manifests
    (settings that only one of the configs has: see ``unshared_settings``)."""
    keys = _config_differences(a["config"], b["config"])[0]
    if a["sources_sha256"] != b["sources_sha256"]:
        keys.append("input files (foregrounds, backgrounds or distractors)")
    if a["categories"] != b["categories"]:
        keys.append("categories")
    return keys


def unshared_settings(a: dict, b: dict) -> tuple[list[str], list[str]]:
    """Dotted config keys only ``a``'s manifest has, and those only ``b``'s has.

    Either list non-empty means that the runs were made by different synthgen versions (a
    version that added ``camera`` writes it into every config it resolves); their outputs can
    neither continue nor be merged with each other.
    """
    _, only_a, only_b = _config_differences(a["config"], b["config"])
    return only_a, only_b


def _config_differences(a: dict, b: dict, section: type = GenerateConfig,
                        prefix: str = "") -> tuple[list[str], list[str], list[str]]:
    """``(keys whose values differ, keys only a has, keys only b has)`` of two resolved configs.

    Sections (nested config dataclasses) are compared key by key; any other value, mappings
    such as ``splits.fractions`` included, as a whole.
    """
    kinds = typing.get_type_hints(section)
    changed, only_a, only_b = [], [], []
    for name in list(a) + [k for k in b if k not in a]:
        key = prefix + name
        if name not in b:
            only_a.append(key)
        elif name not in a:
            only_b.append(key)
        elif dataclasses.is_dataclass(kinds.get(name)) and isinstance(a[name], dict) and isinstance(b[name], dict):
            for part, more in zip((changed, only_a, only_b),
                                  _config_differences(a[name], b[name], kinds[name], key + ".")):
                part += more
        elif a[name] != b[name]:
            changed.append(key)
    return changed, only_a, only_b


def write_run_files(out: Path, manifest: dict, calibration: dict | None = None) -> None:
    """The manifest, the resolved ``config.yaml`` and, for ``--stereo``, ``calib.yaml``."""
    write_json_atomic(out / MANIFEST, manifest, indent=1)
    write_yaml_atomic(out / CONFIG_FILE, manifest["config"])
    if calibration is not None:
        write_yaml_atomic(out / CALIB_FILE, calibration)


# --------------------------------------------------------------------------------- records
def record_path(out: Path, index: int, num_images: int) -> Path:
    return out / RECORDS_DIR / f"{image_stem(index, num_images)}.json"


def write_record(out: Path, index: int, num_images: int, image: dict, annotations: list[dict]) -> None:
    """Mark image ``index`` finished: its COCO image entry and annotations."""
    write_json_atomic(record_path(out, index, num_images), {"image": image, "annotations": annotations})


def read_records(out: Path, indices: Iterable[int], num_images: int) -> Iterator[dict]:
    """Records in the order of ``indices``, read one at a time.

    Raises:
        ValueError: a record is missing (the run is incomplete).
    """
    for index in indices:
        path = record_path(out, index, num_images)
        if not path.is_file():
            raise ValueError(f"{out}: image {index} was never finished (no {path.relative_to(out)}): "
                             "complete the run with --resume")
        yield read_json(path, "image record")


# ---------------------------------------------------------------------------- COCO assembly
def write_coco_files(out: Path, records: Iterable[dict], info: dict, categories: list[dict],
                     splits: Iterable[str]) -> dict[str | None, tuple[int, int]]:
    """Stream records into ``annotations.json`` and one ``annotations_<split>.json`` per split.

    Images are written as records arrive, annotations go to a side file appended at the end;
    each output is renamed into place only when complete.

    Returns:
        ``{split or None: (images, annotations)}`` counts per file.
    """
    targets: list[str | None] = [None, *splits]
    counts: dict[str | None, list[int]] = {t: [0, 0] for t in targets}
    with contextlib.ExitStack() as stack:
        files = {}
        for target in targets:
            tmp = stack.enter_context(atomic_path(out / annotations_name(target)))
            main = stack.enter_context(open(tmp, "w", encoding="utf-8"))
            side = stack.enter_context(tempfile.TemporaryFile("w+", encoding="utf-8", dir=out))
            main.write('{"info": ' + json.dumps(info, allow_nan=False) + ', "licenses": [], "images": [')
            files[target] = (main, side)
        for record in records:
            image, annotations = record["image"], record["annotations"]
            for target in (None, image.get("split")) if image.get("split") is not None else (None,):
                main, side = files[target]
                n_images, n_annotations = counts[target]
                main.write((", " if n_images else "") + json.dumps(image, allow_nan=False))
                for ann in annotations:
                    side.write((", " if n_annotations else "") + json.dumps(ann, allow_nan=False))
                    n_annotations += 1
                counts[target] = [n_images + 1, n_annotations]
        for target, (main, side) in files.items():
            main.write('], "annotations": [')
            side.seek(0)
            shutil.copyfileobj(side, main)
            main.write('], "categories": ' + json.dumps(categories) + "}\n")
            main.flush()
            os.fsync(main.fileno())
    return {t: (c[0], c[1]) for t, c in counts.items()}
