"""``synthgen`` command line: thin argparse layer over the synthgen modules.

Each handler parses its options into plain values, calls the io/core functions and prints where
the results are. Modules are imported inside the handlers so that one command's start-up does
not pay for another's imports.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from synthloc import cli
from synthloc.config import add_set_option

EXAMPLES = {
    "assets": "synthgen assets --out assets --seed 0",
    "generate": ("synthgen generate --foregrounds assets/foregrounds --backgrounds assets/backgrounds "
                 "--distractors assets/distractors --out data/train --num-images 200 --size 640x480 "
                 "--split train=0.8,val=0.1,test=0.1 --workers 2"),
    "merge": "synthgen merge run_shard1 run_shard2 --out run",
    "validate": "synthgen validate data/train/annotations.json",
    "preview": "synthgen preview data/train --num 16 --out grid.png",
    "stats": "synthgen stats data/train",
    "cutouts": "synthgen cutouts --images photos/ --masks photo_masks/ --out my_foregrounds/trunk",
    "cutouts-scene": ("synthgen cutouts --images photos/ --masks masks/ --mask-color 128,0,0 --keep-together "
                      "--out fg/trunk --backgrounds-out scenes/ --backgrounds-mode inpaint --occluders-out branches/ "
                      "--occluder-color 0,128,0 --occluder-color 0,0,128"),
    "generate-occluders": ("synthgen generate --foregrounds fg --backgrounds scenes/ --occluders branches/ "
                           "--out data/train --num-images 200 --size 192x432"),
    "labelme2coco": "synthgen labelme2coco --labelme labelled_photos/ --out real_test.json",
    "fit": "synthgen fit --coco photos/annotations.json --config base.yaml --out fitted.yaml",
    "stats_compare": ("synthgen stats data/train --compare photos/annotations.json --plot layout.png "
                      "--json layout.json"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = cli.new_parser(
        "synthgen",
        "Paste RGBA cutouts onto backgrounds and write an exact COCO instance-segmentation dataset.",
        epilog="example:\n  " + EXAMPLES["generate"],
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = cli.add_command(sub, "assets", "write the embedded default assets (trunks, backgrounds, distractors)",
                        EXAMPLES["assets"])
    p.add_argument("--out", required=True, help="folder to write foregrounds/, backgrounds/, distractors/ into")
    p.add_argument("--seed", type=int, default=0, help="seed of the procedural assets, >= 0 (default 0)")
    p.add_argument("--num-trunks", type=int, help="trunk cutouts to draw (default 24; 0: leave the folder as it is)")
    p.add_argument("--num-backgrounds", type=int, help="backgrounds to draw (default 12; 0: leave the folder as it is)")
    p.add_argument("--num-distractors", type=int, help="distractors to draw (default 10; 0: leave the folder as it is)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace what an earlier assets run wrote in DIR/foregrounds/trunk, DIR/backgrounds and "
                        "DIR/distractors; images it did not write there (your own photos) are refused, never removed")

    p = cli.add_command(sub, "generate", "composite a COCO dataset (optionally stereo)", EXAMPLES["generate"])
    p.add_argument("--foregrounds", required=True, help="folder of <category>/*.png RGBA cutouts")
    p.add_argument("--backgrounds", required=True, help="folder of background photos (jpg/png)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--distractors", help="folder of RGBA objects pasted but never annotated")
    p.add_argument("--occluders", help="folder of RGBA cutouts (e.g. branches) pasted across annotated objects, "
                                       "never annotated (config section occluders:; ground and uniform placement)")
    p.add_argument("--foreground-context", metavar="DIR",
                   help="folder of each cutout's context, <category>/<name>.png (cutouts --context-out): pasted "
                        "with its object's transform just in front of it, never annotated (ground and uniform placement)")
    p.add_argument("--config", help="YAML config (see configs/synthgen/default.yaml); flags override it")
    add_set_option(p, "placement.max_occlusion=0.3")
    p.add_argument("--num-images", type=int, help="number of images (at most 1000000 per run)")
    p.add_argument("--size", help="image size WxH, e.g. 640x480")
    p.add_argument("--max-objects", type=int, help="most annotated objects per image")
    p.add_argument("--seed", type=int, help="random seed; same seed and config give identical output")
    p.add_argument("--workers", type=cli.integer_at_least(1), default=1,
                   help="parallel worker processes, at most the CPUs available (output is identical)")
    p.add_argument("--mask-format", choices=["polygon", "rle"], help="segmentation format (default polygon)")
    p.add_argument("--save-masks", action="store_true", default=None,
                   help="also write masks/<name>.png (uint16 annotation ids); as image i owns ids i*K+1..i*K+K "
                        "(K = --max-objects), a run may have at most 65535 // K images (8191 with the default 8)")
    p.add_argument("--stereo", action="store_true", default=None,
                   help="render a stereo pair: right/, disparity/*.pfm, calib.yaml, 3D fields")
    p.add_argument("--split", help="train=0.8,val=0.1,test=0.1: also write annotations_<split>.json")
    p.add_argument("--resume", action="store_true", help="continue a killed run in OUT")
    p.add_argument("--overwrite", action="store_true",
                   help="replace what an earlier generate (or merge) wrote in OUT; other files there are kept, and "
                        "OUT's images/, annotations*.json etc. that no generate run wrote are refused")
    p.add_argument("--shard", help="I/N: generate only images whose index i has i mod N = I - 1")

    p = cli.add_command(sub, "merge", "merge generate outputs (shards) into one dataset", EXAMPLES["merge"])
    p.add_argument("inputs", nargs="+", help="generate output folders (every shard of one run)")
    p.add_argument("--out", required=True, help="merged output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="replace what an earlier generate or merge wrote in OUT (other files there are kept)")
    p.add_argument("--partial", action="store_true",
                   help="merge although some shards of the run are missing (a warning names them); the result "
                        "can later be merged with the rest")

    p = cli.add_command(sub, "validate", "check a COCO file against the COCO conventions", EXAMPLES["validate"])
    p.add_argument("annotations", help="COCO annotations JSON")
    p.add_argument("--images", help="images folder (default: images/ beside the JSON, else its folder)")
    p.add_argument("--tolerance", type=float, default=0.0, metavar="PX",
                   help="accepted bbox deviation from the mask's tight box in pixels (default 0: exact, as "
                        "synthgen writes; about 1 for files whose boxes come from float polygons)")
    p.add_argument("--skip-images", action="store_true", help="do not open the image files")
    p.add_argument("--max-problems", type=int, default=20, help="problem lines to print (default 20)")

    p = cli.add_command(sub, "preview", "draw masks, boxes and names of some images into a grid",
                        EXAMPLES["preview"])
    p.add_argument("dataset", help="generate output folder (or a COCO JSON)")
    p.add_argument("--num", type=int, default=16, help="number of images in the grid (default 16)")
    p.add_argument("--out", help="grid PNG (default OUT/preview.png)")
    p.add_argument("--seed", type=int, default=0, help="which images to pick")
    p.add_argument("--images", help="images folder (default: images/ beside the JSON, else its folder)")
    p.add_argument("--stereo", action="store_true",
                   help="a row per image: annotated left view, right view, disparity (a generate --stereo dataset)")

    p = cli.add_command(sub, "stats", "counts per category, objects per image, size and visibility",
                        EXAMPLES["stats"])
    p.add_argument("dataset", help="generate output folder (or a COCO JSON)")
    p.add_argument("--json", help="also write the statistics as JSON")
    p.add_argument("--compare", metavar="PHOTOS.json",
                   help="also compare the layout (objects per image, height/width fractions, x centre, base line, "
                        "aspect: quantiles and KS statistic) with a COCO set of labelled photos")
    p.add_argument("--plot", metavar="FILE.png", help="with --compare: histograms of both sets side by side")
    p.epilog += "\n  " + EXAMPLES["stats_compare"]

    p = cli.add_command(sub, "cutouts", "make RGBA cutouts from photos and masks or a COCO file",
                        EXAMPLES["cutouts"])
    p.add_argument("--images", required=True, help="folder of photos")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--masks", help="folder of masks named like the photos (binary, colour or instance ids)")
    group.add_argument("--coco", help="COCO file with the photos' instance masks")
    p.add_argument("--out", required=True, help="output folder of RGBA PNG cutouts")
    p.add_argument("--mask-mode", choices=["auto", "binary", "color", "instance"], default="auto",
                   help="how to read mask images (default auto: 0/1 or 0/255 gray = binary, other gray = "
                        "instance ids, colour = colour classes)")
    p.add_argument("--mask-color", metavar="R,G,B",
                   help="take only pixels of this colour (RGB or #RRGGBB) of a colour-coded mask, e.g. "
                        "128,0,0 for the trunk of the cherry data (BGR (0,0,128) as OpenCV reads it)")
    p.add_argument("--mask-value", type=int, help="take only pixels of this value of a gray/instance mask")
    p.add_argument("--keep-together", action="store_true",
                   help="one cutout per colour/value, not one per connected piece")
    p.add_argument("--category", action="append", default=[], metavar="NAME",
                   help="with --coco: cut out this category (repeatable; needed when the file has several)")
    p.add_argument("--min-area", type=int, default=400, metavar="PX", help="skip pieces under PX pixels (default 400)")
    p.add_argument("--margin", type=int, default=4, metavar="PX", help="transparent margin around the box (default 4)")
    p.add_argument("--feather", type=float, default=1.0, metavar="PX",
                   help="alpha ramp inside the mask edge in pixels (default 1; 0 = hard edge)")
    p.add_argument("--coco-out", metavar="FILE",
                   help="with --masks: also write the photos and their objects as a COCO file (category: the "
                        "--out folder's name), a real test set for detect eval --images")
    p.add_argument("--backgrounds-out", metavar="DIR",
                   help="with --masks: also write the object-free parts of the photos (the largest rectangles "
                        "8 px or more from every object pixel) as a background folder for generate: the place "
                        "the detector will work in, without the objects")
    p.add_argument("--backgrounds-per-photo", type=int, default=2, metavar="N",
                   help="with --backgrounds-out: most crops per photo, largest first (default 2)")
    p.add_argument("--background-min-size", type=int, default=128, metavar="PX",
                   help="with --backgrounds-out: smallest crop width and height (default 128)")
    p.add_argument("--backgrounds-mode", choices=["crops", "inpaint"], default="crops",
                   help="with --backgrounds-out: crops (default) = object-free rectangles; inpaint = each whole "
                        "photo with every labelled pixel of its mask (all classes, grown by --inpaint-dilate) "
                        "inpainted away, at the photo's own scale")
    p.add_argument("--inpaint-dilate", type=int, default=4, metavar="PX",
                   help="with --backgrounds-mode inpaint: grow the removed pixels by PX (default 4)")
    p.add_argument("--occluders-out", metavar="DIR",
                   help="with --masks: also write RGBA cutouts of the --occluder-color classes (one per connected "
                        "piece of at least --min-area px) for generate --occluders")
    p.add_argument("--occluder-color", action="append", default=[], metavar="R,G,B",
                   help="with --occluders-out: a mask colour (RGB) of occluders, e.g. 0,128,0 (repeatable)")
    p.add_argument("--occluder-matte", action="store_true",
                   help="with --occluders-out: keep only the pixels of each labelled piece that differ from the "
                        "photo's inpainted background (for labels drawn wider than the branches)")
    p.add_argument("--context-out", metavar="DIR",
                   help="with --masks: also write each cutout's context (the --context-color pixels connected to "
                        "it), same name and canvas as its cutout, for generate --foreground-context (e.g. --out "
                        "fg/trunk --context-out ctx/trunk, then --foreground-context ctx)")
    p.add_argument("--context-color", action="append", default=[], metavar="R,G,B",
                   help="with --context-out: a mask colour (RGB) of the objects' context, e.g. 0,128,0 (repeatable)")
    p.add_argument("--context-matte", action="store_true",
                   help="with --context-out: keep only the context pixels that differ from the photo's inpainted "
                        "background (as --occluder-matte: for branch labels drawn wider than the branches)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace what an earlier cutouts run wrote in --out, --backgrounds-out and --coco-out; images "
                        "it did not write there and a --coco-out file it did not write are refused, never removed")
    p.epilog = (
        "masks: images named like the photos (cherry_1.jpg <-> cherry_1.png). Binary masks (0/255 or 0/1):\n"
        "every non-zero pixel is object. Colour-coded masks: --mask-color picks the object's colour; a mask\n"
        "with several colours and no --mask-color is refused (the message lists its colours). Instance-id\n"
        "PNGs (uint8/uint16): one cutout per non-zero id (--mask-value picks one class id instead).\n"
        "--mask-color needs colour masks and --mask-value one-channel ones: a mismatch is an error.\n"
        "Binary and colour masks are split into connected pieces, one cutout each (--keep-together keeps\n"
        "them whole). Photos and masks are read upright (EXIF orientation applied), so a mask must match\n"
        "the photo as a viewer shows it. Outputs: OUT/<photo>_<k>.png, k = 0 for the largest object.\n\n"
        + p.epilog + "\nwhole-scene backgrounds and branch occluders from labelled photos:\n  "
        + EXAMPLES["cutouts-scene"] + "\nthen:\n  " + EXAMPLES["generate-occluders"])

    p = cli.add_command(sub, "labelme2coco", "convert LabelMe JSON annotations to one COCO file",
                        EXAMPLES["labelme2coco"])
    p.add_argument("--labelme", required=True, help="folder of LabelMe .json files (and their images)")
    p.add_argument("--out", required=True, help="COCO annotations JSON to write")
    p.add_argument("--categories", metavar="A,B",
                   help="category names (ids 1..K sorted), e.g. trunk, to share ids with a synthetic set; "
                        "a label outside the list is an error (default: the labels found)")
    p.add_argument("--images-root", metavar="DIR",
                   help="folder that file_name values are relative to (default: the deepest folder holding "
                        "every image); pass it as --images to validate/detect eval")
    p.add_argument("--mask-format", choices=["polygon", "rle"], default="polygon",
                   help="segmentation format (default polygon; masks with holes are RLE anyway)")
    _add_fit(sub)
    return parser


def _add_fit(sub) -> None:
    p = cli.add_command(sub, "fit", "write a generate config whose object layout follows labelled photos",
                        EXAMPLES["fit"])
    p.add_argument("--coco", required=True, help="COCO file of labelled photos (as synthgen cutouts --coco-out writes)")
    p.add_argument("--out", required=True, help="config YAML to write (for synthgen generate --config)")
    p.add_argument("--config", help="base config YAML whose other keys the fitted one keeps (default: the defaults)")
    p.add_argument("--category", action="append", default=[], metavar="NAME",
                   help="fit the objects of this category (repeatable; default all)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.epilog = ("writes layout.mode empirical with every photo's object count and every object's [height_frac,\n"
                "aspect, x_center_frac, base_frac] (see docs/synthgen.md), a suggested size of the photos'\n"
                "aspect, and objects.max_count raised to the largest count; layout.mode: ranges in the\n"
                "file turns the fitted layout off again.\n\n" + p.epilog)


def _fit(args: argparse.Namespace) -> int:
    from synthgen.fit import fit_file

    config = fit_file(args.coco, args.out, args.config, args.category, overwrite=args.overwrite)
    print(f"wrote {args.out}: {len(config.layout.objects)} objects of {len(config.layout.counts)} photos, size "
          f"{config.width}x{config.height} (synthgen generate --config {args.out})")
    return 0


def _assets(args: argparse.Namespace) -> int:
    from pathlib import Path

    from synthgen.assets import FOLDERS
    from synthgen.assets.write import write_assets

    counts = write_assets(args.out, args.seed, args.num_trunks, args.num_backgrounds, args.num_distractors,
                          overwrite=args.overwrite, quiet=args.quiet)
    print("wrote " + ", ".join(f"{counts[kind]} {kind} to {Path(args.out) / FOLDERS[kind]}" for kind in counts
                               if counts[kind] > 0))
    return 0


def generate_config(args: argparse.Namespace):
    """The resolved ``GenerateConfig`` of a ``synthgen generate`` call: defaults < YAML < flags (``--set`` last)."""
    from synthgen.config import GenerateConfig
    from synthgen.splits import parse_split
    from synthloc.config import load_config

    overrides = {
        "num_images": args.num_images, "size": cli.parse_size(args.size) if args.size else None,
        "objects.max_count": args.max_objects, "seed": args.seed, "mask_format": args.mask_format,
        "save_masks": args.save_masks, "stereo": args.stereo,
        "splits.fractions": parse_split(args.split) if args.split else None,
    }
    flags = {"num_images": "--num-images", "size": "--size", "objects.max_count": "--max-objects", "seed": "--seed",
             "splits.fractions": "--split"}
    return load_config(GenerateConfig, args.config, overrides, sets=args.set, flags=flags)


def _generate(args: argparse.Namespace) -> int:
    from synthgen.generate import generate, parse_shard
    from pathlib import Path

    from synthgen import output
    from synthloc import fileio

    if args.resume and args.overwrite:
        raise ValueError("--resume and --overwrite: expected at most one of them")
    # What generate writes or (--overwrite) removes; --resume rewrites neither config.yaml nor
    # calib.yaml, so `--config OUT/config.yaml --resume` is the run's own config.
    out = Path(args.out)
    kept = (out / output.CONFIG_FILE, out / output.CALIB_FILE) if args.resume else ()
    fileio.check_outputs_apart(
        [("--foregrounds", args.foregrounds), ("--backgrounds", args.backgrounds),
         ("--distractors", args.distractors), ("--occluders", args.occluders),
         ("--foreground-context", args.foreground_context), ("--config", args.config)],
        output_folders=[("--out", p) for p in output.owned_outputs(out) if p not in kept])
    config = generate_config(args)
    shard = parse_shard(args.shard) if args.shard else (1, 1)
    summary = generate(config, args.foregrounds, args.backgrounds, args.out, args.distractors,
                       occluders=args.occluders, foreground_context=args.foreground_context, workers=args.workers, shard=shard, resume=args.resume, overwrite=args.overwrite,
                       quiet=args.quiet)
    print(f"{summary['images']} images ({summary['made']} made now), {summary['annotations']} annotations: "
          + ", ".join(summary["files"]))
    return 0


def _merge(args: argparse.Namespace) -> int:
    from pathlib import Path

    from synthgen import output
    from synthgen.merge import merge
    from synthloc import fileio

    fileio.check_outputs_apart([("folder", folder) for folder in args.inputs],
                               output_folders=[("--out", p) for p in output.owned_outputs(Path(args.out))])
    summary = merge(args.inputs, args.out, overwrite=args.overwrite, partial=args.partial, quiet=args.quiet)
    print(f"merged {len(args.inputs)} outputs: {summary['images']} images, {summary['annotations']} "
          "annotations: " + ", ".join(summary["files"]))
    return 0


def _validate(args: argparse.Namespace) -> int:
    from synthgen.validate import summary, validate_file

    if not 0 <= args.tolerance < float("inf"):  # NaN would pass every comparison
        raise ValueError(f"--tolerance {args.tolerance}: expected a finite number of pixels >= 0")
    dataset, problems = validate_file(
        args.annotations, args.images, args.tolerance, check_images=not args.skip_images,
        progress=lambda it: cli.progress(it, quiet=args.quiet, desc="images", unit="img"))
    for line in problems[:max(0, args.max_problems)]:
        print(line)
    if len(problems) > max(0, args.max_problems):
        print(f"... and {len(problems) - max(0, args.max_problems)} more")
    if problems:  # exit 2 with the one-line summary on stderr
        raise ValueError(f"{args.annotations}: {summary(dataset, problems)}")
    print(f"{args.annotations}: {summary(dataset, problems)}")
    return 0


def _preview(args: argparse.Namespace) -> int:
    from pathlib import Path

    from synthgen.preview import preview_grid
    from synthloc import coco, fileio

    path = coco.annotations_file(args.dataset)
    out = Path(args.out) if args.out else path.parent / "preview.png"
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise ValueError(f"--out {out}: expected a .png or .jpg file name")
    dataset = coco.load_dataset(path)
    fileio.check_outputs_apart([("dataset", path)] + [("image", p) for p in _dataset_files(dataset, path, args.images)],
                               outputs=[("--out", out)])
    grid = preview_grid(dataset, path, num=args.num, seed=args.seed, images_dir=args.images,
                        stereo=args.stereo,
                        progress=lambda it: cli.progress(it, quiet=args.quiet, desc="preview", unit="img"))
    fileio.write_image_atomic(out, grid)
    print(f"wrote {out} ({grid.shape[1]}x{grid.shape[0]})")
    return 0


def _dataset_files(dataset: dict, path, images_dir) -> list:
    """The image files (and stereo right views and disparity maps) of a dataset that exist."""
    import contextlib

    from synthgen.validate import STEREO_FOLDERS, resolve_stereo_path
    from synthloc import coco

    files = []
    for image in dataset["images"]:
        with contextlib.suppress(ValueError, FileNotFoundError):
            files.append(coco.resolve_image_path(path, image["file_name"], images_dir))
        for key in STEREO_FOLDERS:
            if isinstance(image.get(key), str):
                with contextlib.suppress(ValueError, FileNotFoundError):
                    files.append(resolve_stereo_path(path, key, image[key], images_dir))
    return files


def _stats(args: argparse.Namespace) -> int:
    from synthgen.stats import dataset_stats, format_stats
    from synthloc import coco, fileio

    path = coco.annotations_file(args.dataset)
    if args.plot and not args.compare:
        raise ValueError(f"--plot {args.plot}: needs --compare PHOTOS.json (the set to plot against)")
    if args.plot and not str(args.plot).lower().endswith(".png"):
        raise ValueError(f"--plot {args.plot}: expected a .png file name")
    fileio.check_outputs_apart([("dataset", path), ("--compare", args.compare)],
                               outputs=[("--json", args.json), ("--plot", args.plot)])
    dataset = coco.load_dataset(path)
    stats = dataset_stats(dataset)
    print(format_stats(stats, title=str(path)))
    if args.compare:
        from synthgen.compare import compare_with_photos

        stats["compare"], text = compare_with_photos(dataset, args.compare, args.plot)
        print("\n" + text + (f"\nwrote {args.plot}" if args.plot else ""))
    if args.json:
        fileio.write_json_atomic(args.json, stats, indent=2)
        print(f"wrote {args.json}")
    return 0


def _cutouts(args: argparse.Namespace) -> int:
    import dataclasses

    from synthgen.cutouts_run import CutoutsRequest, run_cutouts

    request = CutoutsRequest(**{f.name: getattr(args, f.name) for f in dataclasses.fields(CutoutsRequest)})
    result = run_cutouts(request)
    uses = {"--out": ("cutouts", ""), "--backgrounds-out": ("backgrounds", "--backgrounds {}"),
            "--occluders-out": ("occluders", "--occluders {}"), "--context-out": ("contexts", "--foreground-context {}")}
    for option, folder in result.folders:
        noun, use = uses[option]
        hint = f" (synthgen generate {use.format(folder.parent if option == '--context-out' else folder)})" if use else ""
        print(f"wrote {len(result.written[option])} {noun} to {folder}{hint}")
    if result.dataset is not None:
        dataset = result.dataset
        print(f"wrote {args.coco_out}: {len(dataset['images'])} photos, {len(dataset['annotations'])} objects of "
              f"category {dataset['categories'][0]['name']!r} (detect eval --data {args.coco_out} --images "
              f"{args.images})")
    return 0


def _labelme2coco(args: argparse.Namespace) -> int:
    from pathlib import Path

    from synthgen.labelme import convert_folder
    from synthloc import fileio

    out = Path(args.out)
    if out.suffix.lower() != ".json" or out.is_dir():
        raise ValueError(f"--out {out}: expected a .json file name")
    categories = [c.strip() for c in args.categories.split(",") if c.strip()] if args.categories else None
    if args.categories is not None and not categories:
        raise ValueError(f"--categories {args.categories!r}: expected comma-separated names, e.g. trunk")
    # convert_folder skips --out among the folder's JSON files, as an earlier output of this
    # command; any other file there (a LabelMe file above all) is an input.
    inputs = [p for p in fileio.input_files(args.labelme) if p.suffix.lower() == ".json"]
    fileio.check_outputs_apart([("--labelme", p) for p in inputs if p.resolve() != out.resolve() or not _is_coco(p)],
                               outputs=[("--out", out)])
    dataset, root = convert_folder(args.labelme, out, categories, args.images_root, args.mask_format)
    fileio.write_json_atomic(out, dataset)
    negatives = len(dataset["images"]) - len({a["image_id"] for a in dataset["annotations"]})
    print(f"wrote {out}: {len(dataset['images'])} images ({negatives} without annotations), "
          f"{len(dataset['annotations'])} annotations, categories "
          + ", ".join(f"{c['id']}={c['name']}" for c in dataset["categories"]))
    defaults = [out.resolve().parent / "images", out.resolve().parent]
    if root not in defaults:
        print(f"file names are relative to {root}: pass --images {root} to synthgen validate and detect eval")
    return 0


def _is_coco(path) -> bool:
    """Whether a JSON file is a COCO dataset (one that labelme2coco may replace)."""
    from synthloc import fileio

    try:
        data = fileio.read_json(path)
    except (ValueError, OSError, RecursionError):
        return False
    return isinstance(data, dict) and all(isinstance(data.get(k), list) for k in ("images", "annotations"))


HANDLERS = {
    "assets": _assets, "generate": _generate, "merge": _merge, "validate": _validate,
    "preview": _preview, "stats": _stats, "cutouts": _cutouts, "labelme2coco": _labelme2coco,
}
HANDLERS["fit"] = _fit


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``synthgen`` console script; returns the exit code."""
    return cli.run(build_parser(), argv, lambda args: HANDLERS[args.command](args))
