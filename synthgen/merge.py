"""``synthgen merge``: join the shards of one generate run into the dataset a single run gives.

Shards are outputs of the same config and inputs with different ``--shard I/N``; image names
and annotation ids already are those of the full run, so merging is copying (hard links where
the file system allows) and re-streaming the COCO files from the records in index order
(``--stereo`` outputs: with their right views, disparities and ``calib.yaml``).

Merging only some of the shards is refused unless asked for (``partial``): a forgotten shard
would otherwise pass as a complete, smaller dataset. A partial merge is itself a shard set
(its manifest lists the shards it holds), so merging it later with the rest gives the run.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from synthloc.progress import progress
from synthloc.fileio import read_yaml

from . import output

logger = logging.getLogger(__name__)


def _link_or_copy(src: Path, dst: Path) -> None:
    # Outputs are only ever replaced by rename, never rewritten in place, so a hard link is
    # as safe as a copy.
    with contextlib.suppress(FileNotFoundError):
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def merge(inputs: Sequence[str | os.PathLike], out: str | os.PathLike, *, overwrite: bool = False,
          partial: bool = False, quiet: bool = True) -> dict:
    """Merge generate outputs of one run (its shards) into ``out``.

    Args:
        inputs: generate output folders, each complete (every image of its shard finished).
        out: output folder (new or empty, or any with ``overwrite``).
        partial: accept inputs that do not cover every image of the run (a warning names
            the missing shards).
        quiet: no progress bar.

    Returns:
        ``{"images", "annotations", "files"}`` figures.

    Raises:
        ValueError: an input is not a generate output, is incomplete, was made with another
            config, other inputs or another synthgen version, or overlaps another input;
            ``out`` is one of the inputs; without ``partial``, some images of the run are in
            no input.
        FileExistsError: ``out`` is not empty and ``overwrite`` is not given.
    """
    folders, out = [Path(p) for p in inputs], Path(out)
    manifests = _read_shards(folders, out)
    reference = manifests[0]
    num_images = int(reference["config"]["num_images"])
    owners = _owners(folders, manifests, num_images)  # every check before anything is written
    shards = [shard for manifest in manifests for shard in manifest["shards"]]
    _check_coverage(owners, shards, num_images, partial)
    splits = reference["config"]["splits"]["fractions"]
    calibration = None
    if reference["config"]["stereo"]:  # the same config gives the same calib.yaml in every shard
        calibration = read_yaml(folders[0] / output.CALIB_FILE, "calibration of the shard")
    with output.open_output(out, overwrite=overwrite) as folder:  # merge writes a generate output
        output.prepare_output(folder, splits=splits)
        _start_output(out, calibration, reference, shards)
        _copy_images(out, folders, owners, reference, quiet)
        merged = (index for index, owner in enumerate(owners) if owner is not None)
        records = output.read_records(out, merged, num_images)
        counts = output.write_coco_files(out, records, reference["info"], reference["categories"], splits)
    images, annotations = counts[None]
    return {"images": images, "annotations": annotations,
            "files": [str(out / output.annotations_name(s)) for s in counts]}


def _read_shards(folders: list[Path], out: Path) -> list[dict]:
    """The inputs' manifests, checked to be shards of one run and not ``out`` itself."""
    for folder in folders:
        if not folder.is_dir():
            raise FileNotFoundError(f"merge input {folder} does not exist or is not a folder")
        if out.resolve() == folder.resolve():
            raise ValueError(f"--out {out} is also an input: expected a new folder for the merged dataset")
    manifests = [output.read_manifest(folder) for folder in folders]
    reference = manifests[0]
    for folder, manifest in zip(folders[1:], manifests[1:]):
        only_first, only_this = output.unshared_settings(reference, manifest)
        if only_first or only_this:
            raise ValueError(f"merge: {folder} and {folders[0]} were made by different synthgen versions (only one "
                             f"of their configs has {', '.join(only_first + only_this)}): expected shards of one "
                             "generate run")
        differences = output.manifest_differences(reference, manifest)
        if differences:
            raise ValueError(f"merge: {folder} and {folders[0]} come from different runs "
                             f"({', '.join(differences)}): expected shards of one generate run")
    return manifests


def _owners(folders: list[Path], manifests: list[dict], num_images: int) -> list[int | None]:
    """Per image index, the input holding it (None: no input); checks that only one claims it
    and has it."""
    owners: list[int | None] = []
    for index in range(num_images):
        claims = [k for k, m in enumerate(manifests) if any(index % n == i - 1 for i, n in m["shards"])]
        if len(claims) > 1:
            raise ValueError(f"merge: image {index} is in both {folders[claims[0]]} and {folders[claims[1]]}: "
                             "expected disjoint shards")
        if claims and not output.record_path(folders[claims[0]], index, num_images).is_file():
            raise ValueError(f"merge: {folders[claims[0]]} is incomplete (image {index} missing): finish it "
                             "with synthgen generate ... --resume")
        owners.append(claims[0] if claims else None)
    return owners


def _check_coverage(owners: list[int | None], shards: list[list[int]], num_images: int, partial: bool) -> None:
    """Refuse (or, with ``partial``, warn about) images of the run that no input holds."""
    missing = [index for index, owner in enumerate(owners) if owner is None]
    if not missing:
        return
    what = (f"{num_images - len(missing)} of the run's {num_images} images are in the inputs; "
            f"{_missing_shards(shards, missing, num_images)}")
    if not partial:
        raise ValueError(f"merge: {what}: expected every shard of the run (or --partial to merge these alone)")
    logger.warning("merge --partial: %s", what)


def _start_output(out: Path, calibration: dict | None, reference: dict, shards: list[list[int]]) -> None:
    """The merged output folder's run files (manifest, config, calib.yaml) and subfolders."""
    num_images = int(reference["config"]["num_images"])
    output.write_run_files(out, dict(reference, shards=output.normalise_shards(shards, num_images)), calibration)
    for sub in (*_image_folders(reference), output.RECORDS_DIR):
        (out / sub).mkdir(parents=True, exist_ok=True)


def _image_folders(reference: dict) -> tuple[str, ...]:
    return output.image_folders(bool(reference["config"]["save_masks"]), bool(reference["config"]["stereo"]))


def _copy_images(out: Path, folders: list[Path], owners: list[int | None], reference: dict, quiet: bool) -> None:
    """Link (or copy) each image's files and record from the input that holds it."""
    num_images = int(reference["config"]["num_images"])
    folders_per_image = _image_folders(reference)
    jobs = [(index, folders[owner]) for index, owner in enumerate(owners) if owner is not None]
    for index, folder in progress(jobs, quiet=quiet, total=len(jobs), desc="merge", unit="img"):
        stem = output.image_stem(index, num_images)
        for sub in folders_per_image:
            name = stem + (".pfm" if sub == output.DISPARITY_DIR else ".png")
            _link_or_copy(folder / sub / name, out / sub / name)
        _link_or_copy(output.record_path(folder, index, num_images), output.record_path(out, index, num_images))


def _missing_shards(shards: list[list[int]], missing: list[int], num_images: int) -> str:
    """Which shards (or, with shards of different N, which images) no input holds."""
    denominators = {n for _, n in shards}
    if len(denominators) == 1:
        n = denominators.pop()
        absent = [f"{k}/{n}" for k in range(1, min(n, num_images) + 1) if [k, n] not in shards]
        return f"missing: shard{'s' if len(absent) > 1 else ''} {', '.join(absent)}"
    shown = ", ".join(str(i) for i in missing[:5]) + (", ..." if len(missing) > 5 else "")
    return f"missing: images {shown} (0-based indices)"
