"""One ``synthgen cutouts`` run from Python: the options checked together, every set written.

``run_cutouts(CutoutsRequest(images=..., masks=..., out=...))`` is the command without its
command line: it refuses options that do not go together (messages name the flags, as the
request's fields are the flags), then writes the cutouts of ``out`` and the other sets asked
for (``backgrounds_out``, ``occluders_out``, ``context_out``) all or none (each folder locked
and staged, ``synthloc.outputs``), and ``coco_out`` last. The cutting itself is
``synthgen.cutouts`` (masks, COCO), ``crops``/``inpaint`` (backgrounds), ``occluder_cutouts``
and ``context_cutouts``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from synthgen import output
from synthgen.context_cutouts import cutouts_with_context
from synthgen.crops import CropOptions, background_crops
from synthgen.cutouts import CutoutOptions, cutouts_from_coco, cutouts_from_masks, parse_color
from synthgen.inpaint import InpaintOptions, inpainted_backgrounds
from synthgen.occluder_cutouts import MatteOptions, occluder_cutouts
from synthloc import coco, fileio, outputs
from synthloc.progress import progress

RGB = tuple[int, int, int]


@dataclass(frozen=True)
class CutoutsRequest:
    """Every option of one run, named and defaulted as the ``synthgen cutouts`` flags are
    (``mask_color`` is ``--mask-color``; colours are ``R,G,B`` text; pixels for sizes)."""

    images: str
    out: str
    masks: str | None = None
    coco: str | None = None
    mask_mode: str = "auto"
    mask_color: str | None = None
    mask_value: int | None = None
    keep_together: bool = False
    category: list[str] = field(default_factory=list)
    min_area: int = 400
    margin: int = 4
    feather: float = 1.0
    coco_out: str | None = None
    backgrounds_out: str | None = None
    backgrounds_per_photo: int = 2
    background_min_size: int = 128
    backgrounds_mode: str = "crops"
    inpaint_dilate: int = 4
    occluders_out: str | None = None
    occluder_color: list[str] = field(default_factory=list)
    occluder_matte: bool = False
    context_out: str | None = None
    context_color: list[str] = field(default_factory=list)
    context_matte: bool = False
    overwrite: bool = False
    quiet: bool = False


@dataclass(frozen=True)
class CutoutsResult:
    """What a run wrote: ``(flag, folder)`` of each set in writing order, the names written
    into each folder (by flag), and the ``coco_out`` dataset (None without ``coco_out``)."""

    folders: list[tuple[str, Path]]
    written: dict[str, set[str]]
    dataset: dict | None


def run_cutouts(request: CutoutsRequest) -> CutoutsResult:
    """Check the request, write every set it asks for, then ``coco_out``.

    Raises:
        ValueError: options that do not go together, a bad value, or a set that comes out empty.
        FileNotFoundError: a missing input.
        FileExistsError: an output that is not this command's to replace.
    """
    out = Path(request.out)
    backgrounds = Path(request.backgrounds_out) if request.backgrounds_out else None
    occluders = Path(request.occluders_out) if request.occluders_out else None
    folders = [("--out", out)] + ([("--backgrounds-out", backgrounds)] if backgrounds else [])
    folders += [("--occluders-out", occluders)] if occluders else []
    occluder_rgbs = _occluder_options(request, out, backgrounds, occluders)
    contexts = Path(request.context_out) if request.context_out else None
    context_rgbs = _context_options(request, folders, contexts)
    folders += [("--context-out", contexts)] if contexts else []
    fileio.check_outputs_apart(
        [("--images", p) for p in fileio.input_files(request.images)]
        + [("--masks", p) for p in fileio.input_files(request.masks)] + [("--coco", request.coco)],
        outputs=[("--coco-out", request.coco_out)], output_folders=folders)
    crop_options, inpaint_options = _background_options(request, out, backgrounds)
    dataset = _coco_out_dataset(request, out)
    found: list = []  # (name, context) of --context-out, filled as the cutouts are written
    options = CutoutOptions(mode=request.mask_mode,
                            mask_color_rgb=parse_color(request.mask_color) if request.mask_color else None,
                            mask_value=request.mask_value, keep_together=request.keep_together,
                            min_area_px=request.min_area, margin_px=request.margin, feather_px=request.feather)
    items = _object_cutouts(request, options, dataset, context_rgbs, found)
    sets = [("--out", lambda: items, f"no object of at least --min-area {request.min_area} px found in the masks: "
                                     "check --mask-color/--mask-value/--min-area")]
    if backgrounds is not None:
        sets.append(("--backgrounds-out", lambda: (
            background_crops(request.images, request.masks, options, crop_options) if inpaint_options is None
            else inpainted_backgrounds(request.images, request.masks, inpaint_options)),
            f"no object-free part of at least --background-min-size {request.background_min_size} px "
            f"({crop_options.margin_px} px from every object) in any photo: lower --background-min-size"))
    if occluders is not None:
        sets.append(("--occluders-out", lambda: occluder_cutouts(
            request.images, request.masks, occluder_rgbs, options, MatteOptions(enabled=request.occluder_matte)),
            f"no piece of --occluder-color {', '.join(request.occluder_color)} of at least --min-area "
            f"{request.min_area} px in the masks: check the colours (R,G,B) and --min-area"))
    if contexts is not None:  # after --out: its cutouts fill ``found``
        sets.append(("--context-out", lambda: iter(found), None))
    written = _write_cutout_sets(request, folders, sets)
    if dataset is not None:
        fileio.write_json_atomic(request.coco_out, dataset)
    return CutoutsResult(folders, written, dataset)


def _background_options(request: CutoutsRequest, out: Path,
                        backgrounds: Path | None) -> tuple[CropOptions | None, InpaintOptions | None]:
    """The checked crop options of ``backgrounds_out`` and, in inpaint mode, the inpaint options."""
    if backgrounds is None:
        return None, None
    if request.coco:
        raise ValueError("--backgrounds-out goes with --masks: it crops the photos away from their mask pixels")
    _refuse_overlap("--backgrounds-out", backgrounds, [("--out", out)])
    for option, value in (("--backgrounds-per-photo", request.backgrounds_per_photo),
                          ("--background-min-size", request.background_min_size)):
        if value < 1:
            raise ValueError(f"{option} {value}: expected a whole number >= 1")
    crop_options = CropOptions(min_width_px=request.background_min_size, min_height_px=request.background_min_size,
                               max_per_photo=request.backgrounds_per_photo)
    inpaint_options = InpaintOptions(dilate_px=request.inpaint_dilate) if request.backgrounds_mode == "inpaint" else None
    return crop_options, inpaint_options


def _coco_out_dataset(request: CutoutsRequest, out: Path) -> dict | None:
    """The empty dataset that ``coco_out`` will hold, once its file is known to be ours to write."""
    if not request.coco_out:
        return None
    if request.coco:
        raise ValueError("--coco-out goes with --masks: with --coco the photos already have a COCO file")
    if Path(request.coco_out).exists() and not request.overwrite:
        raise FileExistsError(f"--coco-out {request.coco_out} exists: pass --overwrite to replace it")
    if Path(request.coco_out).exists() and not output.written_by_cutouts(request.coco_out):
        raise FileExistsError(f"--overwrite: --coco-out {request.coco_out} was not written by synthgen cutouts (its "
                              "info.description does not say so), so it is not replaced: expected a cutouts "
                              "COCO file or a new name")
    if out.resolve() in Path(request.coco_out).resolve().parents:
        raise ValueError(f"--coco-out {request.coco_out} lies inside --out {out}: expected it outside the cutouts")
    return coco.new_dataset(coco.categories_from_names([out.resolve().name]),
                            info={"description": f"{output.CUTOUTS_COCO} the objects of {request.masks}"})


def _object_cutouts(request: CutoutsRequest, options: CutoutOptions, dataset: dict | None,
                    context_rgbs: list[RGB], found: list) -> Iterator[tuple[str, np.ndarray]]:
    """The (name, BGRA cutout) items of ``out``, from ``coco`` or from ``masks`` (and their contexts)."""
    if request.coco:
        masks_only = [flag for flag, given in (("--mask-mode", request.mask_mode != "auto"),
                                               ("--mask-color", request.mask_color is not None),
                                               ("--mask-value", request.mask_value is not None),
                                               ("--keep-together", request.keep_together)) if given]
        if masks_only:
            raise ValueError(f"{', '.join(masks_only)} applies to --masks only: with --coco, each annotation is one "
                             "object and --category chooses them")
        if not Path(request.images).is_dir():
            raise FileNotFoundError(f"--images folder {request.images} does not exist or is not a folder")
        return cutouts_from_coco(request.coco, request.images, request.category, options)
    if request.category:
        raise ValueError("--category applies to --coco only: with --masks, choose objects with --mask-color "
                         "or --mask-value")
    if Path(request.images).resolve() == Path(request.masks).resolve():
        raise ValueError(f"--images and --masks are the same folder {request.images}: expected the masks in a "
                         "folder of their own (named like the photos)")
    return (cutouts_from_masks(request.images, request.masks, options, dataset) if not request.context_out
            else _with_contexts(request, context_rgbs, options, dataset, found))


def _write_cutout_sets(request: CutoutsRequest, folders: list[tuple[str, Path]],
                       sets: list[tuple[str, Callable[[], Iterable], str | None]]) -> dict[str, set[str]]:
    """Write each set of ``sets`` into its folder; returns the names written, by option.

    ``sets``: ``(option, make, empty)`` in the order they are made: ``make()`` gives the set's
    ``(name, image)`` items, ``empty`` is the error when it gives none (None: none is fine).
    Every folder is locked for the run (synthloc.outputs). All sets or none: staged inside each
    folder, then moved in. --overwrite removes what an earlier run wrote (its record lists it)
    only then, refuses images it did not write, and keeps anything else.
    """
    with contextlib.ExitStack() as stack:
        opened = {option: stack.enter_context(outputs.output_folder(
            folder, "synthgen cutouts", option=option, overwrite=request.overwrite, legacy=output.legacy_cutouts,
            scope=outputs.files_with(fileio.IMAGE_EXTENSIONS)))
            for option, folder in folders}
        new = {}
        for option, make, empty in sets:
            staged = stack.enter_context(outputs.staged_files(opened[option].path))
            new[option] = _write_images(staged, make(), request.quiet or option == "--context-out", option[2:])
            if not new[option] and empty is not None:
                raise ValueError(empty)
        for option, names in new.items():
            opened[option].refuse_foreign(names)
        for option, names in new.items():
            opened[option].remove_earlier()
            opened[option].record(names)
    return new


def _with_contexts(request: CutoutsRequest, colours_rgb: list[RGB], options: CutoutOptions, dataset: dict | None,
                   found: list) -> Iterator[tuple[str, np.ndarray]]:
    """(name, cutout) of ``cutouts_with_context``; each (name, context) is appended to ``found``."""
    matte = MatteOptions(enabled=request.context_matte)
    for name, cut, context in cutouts_with_context(request.images, request.masks, colours_rgb, options, dataset, matte):
        if context is not None:
            found.append((name, context))
        yield name, cut


def _refuse_overlap(option: str, folder: Path, others: list[tuple[str, Path | None]]) -> None:
    """Refuse an output folder that is, holds or lies inside one of the ``others`` (each set has its own)."""
    one = folder.resolve()
    for other_option, other in others:
        if other is None:
            continue
        two = other.resolve()
        if one == two or one in two.parents or two in one.parents:
            raise ValueError(f"{option} {folder} and {other_option} {other} overlap: expected separate folders")


def _context_options(request: CutoutsRequest, others: list[tuple[str, Path]], contexts: Path | None) -> list[RGB]:
    """The checked context colours (RGB) of a run; refuses options that do not go together."""
    if contexts is None:
        if request.context_color or request.context_matte:
            raise ValueError("--context-color and --context-matte go with --context-out DIR")
        return []
    if request.coco:
        raise ValueError("--context-out goes with --masks: it cuts the --context-color classes out of colour masks")
    if not request.context_color:
        raise ValueError("--context-out needs --context-color R,G,B (repeatable): the mask colours of the "
                         "objects' context, e.g. 0,128,0 for the cherry data's branches")
    _refuse_overlap("--context-out", contexts, others)
    return [parse_color(text, option="--context-color") for text in request.context_color]


def _occluder_options(request: CutoutsRequest, out: Path, backgrounds: Path | None,
                      occluders: Path | None) -> list[RGB]:
    """The checked occluder colours (RGB) of a run; refuses options that do not go together."""
    if request.backgrounds_mode != "crops" and backgrounds is None:
        raise ValueError(f"--backgrounds-mode {request.backgrounds_mode} goes with --backgrounds-out DIR")
    if request.inpaint_dilate < 0:
        raise ValueError(f"--inpaint-dilate {request.inpaint_dilate}: expected a number of pixels >= 0")
    if occluders is None:
        if request.occluder_color or request.occluder_matte:
            raise ValueError("--occluder-color and --occluder-matte go with --occluders-out DIR")
        return []
    if request.coco:
        raise ValueError("--occluders-out goes with --masks: it cuts the --occluder-color classes out of them")
    if not request.occluder_color:
        raise ValueError("--occluders-out needs --occluder-color R,G,B (repeatable): the mask colours of the "
                         "occluders, e.g. 0,128,0 for the cherry data's branches")
    _refuse_overlap("--occluders-out", occluders, [("--out", out), ("--backgrounds-out", backgrounds)])
    return [parse_color(text, option="--occluder-color") for text in request.occluder_color]


def _write_images(folder: Path, items: Iterable[tuple[str, np.ndarray]], quiet: bool, what: str) -> set[str]:
    """Write (name, image) items into ``folder``; names must be unique."""
    written: set[str] = set()
    for name, image in progress(items, quiet=quiet, desc=what, unit="img"):
        if name in written:
            raise ValueError(f"two photos give the file name {name}: rename one of them")
        fileio.write_image_atomic(folder / name, image)
        written.add(name)
    return written
