"""``synthgen merge``: join the shards of one generate run into the dataset a single run gives.

Shards are outputs of the same config and inputs with different ``--shard I/N``; image names
and annotation ids already are those of the full run, so merging is copying (hard links where
the file system allows) and re-streaming the COCO files from the records in index order
(``--stereo`` outputs: with their right views, disparities and ``calib.yaml``).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from synthloc import cli
from synthloc.fileio import read_yaml

from . import output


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
          quiet: bool = True) -> dict:
    """Merge generate outputs of one run (its shards) into ``out``.

    Args:
        inputs: generate output folders, each complete (every image of its shard finished).
        out: output folder (new or empty, or any with ``overwrite``).
        quiet: no progress bar.

    Returns:
        ``{"images", "annotations", "files"}`` figures.

    Raises:
        ValueError: an input is not a generate output, is incomplete, was made with another
            config or other inputs, or overlaps another input; ``out`` is one of the inputs.
        FileExistsError: ``out`` is not empty and ``overwrite`` is not given.
    """
    folders = [Path(p) for p in inputs]
    out = Path(out)
    for folder in folders:
        if not folder.is_dir():
            raise FileNotFoundError(f"merge input {folder} does not exist or is not a folder")
        if out.resolve() == folder.resolve():
            raise ValueError(f"--out {out} is also an input: expected a new folder for the merged dataset")
    manifests = [output.read_manifest(folder) for folder in folders]
    reference = manifests[0]
    for folder, manifest in zip(folders[1:], manifests[1:]):
        differences = output.manifest_differences(reference, manifest)
        if differences:
            raise ValueError(f"merge: {folder} and {folders[0]} come from different runs "
                             f"({', '.join(differences)}): expected shards of one generate run")
    num_images = int(reference["config"]["num_images"])

    def owner(index: int) -> int | None:
        """The input holding image ``index``; checks that only one claims it and has it."""
        claims = [k for k, m in enumerate(manifests) if any(index % n == i - 1 for i, n in m["shards"])]
        if len(claims) > 1:
            raise ValueError(f"merge: image {index} is in both {folders[claims[0]]} and {folders[claims[1]]}: "
                             "expected disjoint shards")
        if claims and not output.record_path(folders[claims[0]], index, num_images).is_file():
            raise ValueError(f"merge: {folders[claims[0]]} is incomplete (image {index} missing): finish it "
                             "with synthgen generate ... --resume")
        return claims[0] if claims else None

    total = sum(1 for index in range(num_images) if owner(index) is not None)  # checks before writing
    stereo = bool(reference["config"]["stereo"])
    calibration = None
    if stereo:  # the same config gives the same calib.yaml in every shard
        calibration = read_yaml(folders[0] / output.CALIB_FILE, "calibration of the shard")
    output.prepare_output(out, overwrite=overwrite, resume=False)
    shards = [shard for manifest in manifests for shard in manifest["shards"]]
    output.write_run_files(out, dict(reference, shards=output.normalise_shards(shards, num_images)), calibration)
    folders_per_image = output.image_folders(bool(reference["config"]["save_masks"]), stereo)
    for sub in (*folders_per_image, output.RECORDS_DIR):
        (out / sub).mkdir(parents=True, exist_ok=True)
    jobs = ((index, folders[k]) for index in range(num_images) if (k := owner(index)) is not None)
    for index, folder in cli.progress(jobs, quiet=quiet, total=total, desc="merge", unit="img"):
        stem = output.image_stem(index, num_images)
        for sub in folders_per_image:
            name = stem + (".pfm" if sub == output.DISPARITY_DIR else ".png")
            _link_or_copy(folder / sub / name, out / sub / name)
        _link_or_copy(output.record_path(folder, index, num_images), output.record_path(out, index, num_images))
    merged = (index for index in range(num_images) if owner(index) is not None)
    records = output.read_records(out, merged, num_images)
    splits = reference["config"]["splits"]["fractions"]
    counts = output.write_coco_files(out, records, reference["info"], reference["categories"], splits)
    images, annotations = counts[None]
    return {"images": images, "annotations": annotations,
            "files": [str(out / output.annotations_name(s)) for s in counts]}
