"""A ``synthgen generate`` run: check inputs, render images in workers, assemble the COCO files.

Image ``i`` is a pure function of ``(config, inputs, i)`` (``sampling.sample_recipe`` draws from
``(seed, i)``), so the output is byte-identical for any number of workers and any shard split.
With ``--stereo`` an image is a pair: ``stereo_render`` draws the right view and the left
ground-truth disparity, ``unrectified`` turns them into a raw pair when asked, and the run
writes ``calib.yaml`` once at the start.
Workers write each image, its mask and then its record as soon as it is done; the parent only
counts. ``--resume`` skips images whose record exists and ends identical to an uninterrupted
run; the COCO files are streamed from the records at the end, atomically.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from synthloc import outputs
from synthloc.progress import progress
from synthloc.coco import categories_from_names
from synthloc.fileio import write_image_atomic, write_pfm

from . import output
from .annotate import annotate
from .camera import Rig
from .colour_match import match_layers
from .compose import Layer, jpeg_round_trip, render_background, render_image
from .config import GenerateConfig, rig_from_config
from .draws import category_probabilities, check_category_sizes
from .magnify import usable_backgrounds
from .foreground_context import check_contexts
from .occluders import check_occluders
from .recipe import ImageRecipe
from .sampling import sample_recipe
from .sources import BackgroundCache, Sources, load_sources
from .splits import Pool, make_pools
from .stereo_render import background_columns, camera_differences, render_views
from .unrectified import RawPair, raw_pair

UINT16_MAX = 65535
WRITE_AHEAD_BYTES = 16 << 20

logger = logging.getLogger(__name__)


def parse_shard(text: str) -> tuple[int, int]:
    """Parse ``--shard I/N`` (1 <= I <= N).

    Raises:
        ValueError: not two integers ``I/N`` with 1 <= I <= N.
    """
    try:
        k, n = (int(p) for p in text.split("/"))
    except ValueError:
        raise ValueError(f"--shard {text!r}: expected I/N with integers 1 <= I <= N, e.g. 1/4") from None
    return check_shard((k, n))


def check_shard(shard: tuple[int, int]) -> tuple[int, int]:
    """``(I, N)`` unchanged when 1 <= I <= N; ValueError otherwise."""
    k, n = shard
    if not 1 <= k <= n:
        raise ValueError(f"--shard '{k}/{n}': expected I/N with 1 <= I <= N, e.g. 1/4")
    return k, n


@dataclass
class Context:
    """What a worker needs to make images: everything except the image index.

    ``rig`` is the camera of the grid recipes are sampled on (camera mode and ``--stereo``),
    ``raw`` the unrectified pair whose canvas that grid is (``camera.rectified: false``).
    """

    config: GenerateConfig
    sources: Sources
    pools: dict[str | None, Pool]
    category_p: np.ndarray
    out: Path
    rig: Rig | None = None
    raw: RawPair | None = None
    cache: BackgroundCache | None = None

    def backgrounds(self) -> BackgroundCache:
        if self.cache is None:
            zoom = self.config.background.zoom_range[1]
            width, height = self.config.size if self.rig is None else (self.rig.width, self.rig.height)
            if self.config.stereo:  # the left background is rendered wider, for the right view
                width = background_columns(self.rig, self.config.scene.far_depth_range_m[0], self.config.scene.ground)
            self.cache = BackgroundCache(self.sources.backgrounds, (width * zoom, height * zoom))
        return self.cache

    def calibration(self) -> dict | None:
        """calib.yaml's mapping (``--stereo``), else None."""
        if not self.config.stereo:
            return None
        return self.raw.calibration if self.raw is not None else self.rig.calibration()


@dataclass(frozen=True)
class RenderedImage:
    """One drawn image before it is annotated and written (``--stereo``: with its right view
    and left ground-truth disparity, as written)."""

    recipe: ImageRecipe
    layers: list[Layer]
    image_bgr: np.ndarray
    right_bgr: np.ndarray | None = None
    disparity_px: np.ndarray | None = None


def make_context(config: GenerateConfig, foregrounds: str | os.PathLike, backgrounds: str | os.PathLike,
                 distractors: str | os.PathLike | None, out: Path,
                 occluders: str | os.PathLike | None = None,
                 foreground_context: str | os.PathLike | None = None) -> Context:
    """Load and check the inputs and derive what every image needs (nothing is written).

    Raises:
        FileNotFoundError, ValueError: bad input folders or files, or a config they contradict.
    """
    side = max(config.size) * 2  # cutouts are never drawn larger than the image
    if config.objects.height_mode == "pixels":
        side = max(side, int(2 * config.objects.height_range[1]))
    sources = load_sources(foregrounds, backgrounds, distractors, max_side_px=side, occluders=occluders,
                           contexts=foreground_context)
    check_occluders(config, sources)
    check_contexts(config, any(c is not None for c in sources.contexts))
    category_p = category_probabilities(sources, config)
    check_category_sizes(sources, config)
    rig, raw = None, None
    if config.uses_camera:
        if config.camera.rectified:
            rig = rig_from_config(config.camera, config.size)
        else:
            raw = raw_pair(config)
            rig = raw.canvas
    grid = config.size if rig is None else (rig.width, rig.height)
    sources = usable_backgrounds(sources, config, *grid, folder=f"--backgrounds {backgrounds}")
    pools = make_pools([sources.category_id(c) for c in sources.cutouts], sources.categories,
                       len(sources.backgrounds), len(sources.distractors), config.splits, config.seed)
    return Context(config, sources, pools, category_p, out, rig, raw)


def render(index: int, context: Context) -> RenderedImage:
    """Sample and draw image ``index`` (with ``--stereo`` both views and the disparity)."""
    config = context.config
    recipe, layers = sample_recipe(index, config, context.sources, context.pools, context.category_p, context.rig)
    photo = context.backgrounds().get(recipe.background.source)
    if not config.stereo:
        background = render_background(photo, recipe.background, recipe.width, recipe.height)
        pasted = match_layers(background, layers, recipe.items, config.colour_match.context)
        image = render_image(background, pasted, [(item.x_px, item.y_px) for item in recipe.items])
        return RenderedImage(recipe, layers, jpeg_round_trip(image, recipe.jpeg_quality))
    rig, ground = context.rig, config.scene.ground
    columns = background_columns(rig, recipe.stereo.far_depth_m, ground)
    background = render_background(photo, recipe.background, columns, recipe.height)
    # Colour only (the alphas, hence masks and disparities, are the sampled layers' own).
    pasted = match_layers(background[:, :recipe.width], layers, recipe.items, config.colour_match.context)
    views = render_views(background, pasted, recipe, rig, ground)
    left, right, disparity = views.left_bgr, views.right_bgr, views.disparity_px
    if context.raw is not None:
        left, right = context.raw.to_raw(left), context.raw.to_raw(right, right=True)
        disparity = context.raw.rectified_window(disparity)
    left, right = camera_differences(left, right, recipe.stereo)
    left, right = jpeg_round_trip(left, recipe.jpeg_quality), jpeg_round_trip(right, recipe.jpeg_quality)
    return RenderedImage(recipe, layers, left, right, disparity)


def annotate_and_write(rendered: RenderedImage, context: Context) -> int:
    """Annotate a drawn image, then write it, its mask, its right view and disparity, and last
    its record (which marks it finished); returns its number of annotations."""
    config, out, recipe = context.config, context.out, rendered.recipe
    id_mask = np.zeros((config.height, config.width), np.uint16) if config.save_masks else None
    annotations = annotate(recipe, rendered.layers, config, id_mask, context.rig, context.raw)
    stem = output.image_stem(recipe.index, config.num_images)
    name = stem + ".png"
    write_image_atomic(out / output.IMAGES_DIR / name, rendered.image_bgr)
    if id_mask is not None:
        write_image_atomic(out / output.MASKS_DIR / name, id_mask)
    entry = {"id": recipe.index + 1, "file_name": name, "width": config.width, "height": config.height}
    if rendered.right_bgr is not None:
        write_image_atomic(out / output.RIGHT_DIR / name, rendered.right_bgr)
        write_pfm(out / output.DISPARITY_DIR / f"{stem}.pfm", rendered.disparity_px)
        entry.update(right_file_name=name, disparity_file_name=f"{stem}.pfm")
    if recipe.split is not None:
        entry["split"] = recipe.split
    output.write_record(out, recipe.index, config.num_images, entry, annotations)
    return len(annotations)


def make_image(index: int, context: Context) -> int:
    """Render, annotate and write image ``index``; returns its number of annotations."""
    return annotate_and_write(render(index, context), context)


_WORKER: Context | None = None


def _init_worker(context: Context) -> None:
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool
    _WORKER = context


def _work(index: int) -> int:
    assert _WORKER is not None
    return make_image(index, _WORKER)


def generate(config: GenerateConfig, foregrounds: str | os.PathLike, backgrounds: str | os.PathLike,
             out: str | os.PathLike, distractors: str | os.PathLike | None = None, *,
             occluders: str | os.PathLike | None = None, foreground_context: str | os.PathLike | None = None,
             workers: int = 1,
             shard: tuple[int, int] = (1, 1), resume: bool = False, overwrite: bool = False,
             quiet: bool = True) -> dict:
    """Run generate; returns ``{"images", "annotations", "made", "files"}`` figures.

    Args:
        config: resolved config.
        foregrounds, backgrounds, distractors, occluders: input folders (see ``sources.load_sources``).
        foreground_context: the cutouts' contexts (``synthgen.foreground_context``), or None.
        out: output folder.
        workers: processes rendering images, at most ``available_cpus()`` (the output does not depend on it).
        shard: ``(I, N)``: only images with ``index mod N == I - 1``.
        resume: continue the run in ``out``; overwrite: replace ``out``'s earlier output.
        quiet: no progress bar.

    Raises:
        ValueError, FileNotFoundError, FileExistsError: bad input (nothing is written then).
    """
    if workers < 1:
        raise ValueError(f"--workers {workers}: expected an integer >= 1")
    cpus = available_cpus()
    if workers > cpus:  # more processes than CPUs only add memory and switching
        logger.warning("--workers %d: %d CPU(s) available, using %d worker(s)", workers, cpus, cpus)
        workers = cpus
    shard = check_shard(shard)
    if config.save_masks and config.num_images * config.objects.max_count > UINT16_MAX:
        raise ValueError(
            f"--save-masks stores annotation ids in uint16 PNGs, but num_images ({config.num_images}) x "
            f"max objects ({config.objects.max_count}) ids exceed {UINT16_MAX}: expected at most "
            f"{UINT16_MAX // config.objects.max_count} images per run with --max-objects {config.objects.max_count} "
            "(or a lower --max-objects, or no --save-masks)")
    out = Path(out)
    context = make_context(config, foregrounds, backgrounds, distractors, out, occluders, foreground_context)
    categories = categories_from_names(list(context.sources.categories))
    manifest = output.new_manifest(config, context.sources.fingerprint, categories, [list(shard)])

    with output.open_output(out, overwrite=overwrite, resume=resume) as folder:
        todo, counts = _write_output(folder, context, manifest, categories, resume, workers, quiet)
    images, annotations = counts[None]
    return {"images": images, "annotations": annotations, "made": todo,
            "files": [str(out / output.annotations_name(s)) for s in counts]}


def _write_output(folder: outputs.OutputFolder, context: Context, manifest: dict, categories: list[dict],
                  resume: bool, workers: int, quiet: bool) -> tuple[int, dict]:
    """Check a resumed run against its manifest (or start one), make the missing images and
    stream the COCO files; returns (images made now, counts per COCO file)."""
    out, config = folder.path, context.config
    resuming = output.prepare_output(folder, resume, config.splits.fractions)
    if resuming:
        earlier = output.read_manifest(out)
        extra, lacking = output.unshared_settings(earlier, manifest)
        if extra or lacking:
            what = "; ".join(([f"its config has no {', '.join(lacking)}"] if lacking else [])
                             + ([f"it has {', '.join(extra)}, unknown to this version"] if extra else []))
            raise ValueError(f"--resume: {out} was made by another synthgen version ({what}): it cannot be "
                             "continued; expected an output of this version, or pass --overwrite to start afresh")
        differences = output.manifest_differences(earlier, manifest)
        if earlier["shards"] != manifest["shards"]:
            differences.append("--shard")
        if differences:
            raise ValueError(f"--resume: {out} was generated with other settings ({', '.join(differences)}): "
                             "expected the same inputs, config and options, or pass --overwrite")
        output.remove_partial_files(out)
    else:
        output.write_run_files(out, manifest, context.calibration())

    shards = manifest["shards"]
    todo = sum(1 for i in output.shard_indices(shards, config.num_images)
               if not output.record_path(out, i, config.num_images).is_file())
    pending = (i for i in output.shard_indices(shards, config.num_images)
               if not output.record_path(out, i, config.num_images).is_file())
    if todo:
        for name in output.image_folders(config.save_masks, config.stereo):
            (out / name).mkdir(exist_ok=True)
        (out / output.RECORDS_DIR).mkdir(parents=True, exist_ok=True)
        for _ in progress(_run(pending, context, min(workers, todo)), quiet=quiet, total=todo,
                              desc="generate", unit="img"):
            pass
    records = output.read_records(out, output.shard_indices(shards, config.num_images), config.num_images)
    counts = output.write_coco_files(out, records, manifest["info"], categories, config.splits.fractions)
    return todo, counts


def write_ahead(config: GenerateConfig) -> int:
    """How many drawn images may wait for the writer thread (one worker): a few, so that an image
    slow to draw (Poisson clones) and one slow to finish (many annotations) even out instead of
    stalling each other, within ``WRITE_AHEAD_BYTES`` of views and disparity."""
    per_image = config.width * config.height * (3 + 7 * config.stereo)  # left (+ right, float32 disparity)
    return int(np.clip(WRITE_AHEAD_BYTES // per_image, 1, 4))


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the system has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _run(indices: Iterator[int], context: Context, workers: int) -> Iterator[int]:
    """Make the images, in this process or in a pool; yields per finished image."""
    if workers <= 1:
        # Annotating, PNG encoding (cv2 releases the GIL) and writing image k overlap the
        # drawing of the next images in one writer thread. Pool workers do everything in turn:
        # there every core is busy anyway.
        ahead = write_ahead(context.config)
        with ThreadPoolExecutor(1, thread_name_prefix="synthgen-writer") as writer:
            pending: deque = deque()
            for index in indices:
                pending.append(writer.submit(annotate_and_write, render(index, context), context))
                while len(pending) > ahead:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        return
    # fork shares the loaded cutouts with the workers. OpenCV must be single-threaded before
    # the fork: a child that reconfigures an inherited OpenCV thread pool can hang.
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        with multiprocessing.get_context(method).Pool(workers, _init_worker, (context,)) as pool:
            yield from pool.imap_unordered(_work, indices, chunksize=2)
    finally:
        cv2.setNumThreads(threads)
