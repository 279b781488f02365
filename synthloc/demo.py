"""``make demo``: the whole synthloc flow on the embedded default assets, printed as it runs.

Each step is the real command a user would type (shown before it runs), so the demo is also a
worked example. Usage: ``python -m synthloc.demo --out demo_out``.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
import time
from pathlib import Path


def step(title: str, argv: list[str]) -> None:
    """Run one synthloc command in a subprocess, echoing it; stop the demo if it fails."""
    shown = " ".join(shlex.quote(a) for a in argv)
    print(f"\n== {title}\n$ {shown}", flush=True)
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", *argv])
    if result.returncode != 0:
        raise SystemExit(f"demo: step '{title}' failed with exit code {result.returncode}")
    print(f"   ({time.perf_counter() - start:.1f} s)", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="demo_out", help="folder for everything the demo writes")
    parser.add_argument("--num-images", type=int, default=120, help="synthetic training images")
    args = parser.parse_args(argv)
    out = Path(args.out)
    assets, train = out / "assets", out / "train"
    started = time.perf_counter()

    step("write the embedded default assets", ["synthgen", "assets", "--out", str(assets), "--seed", "0", "--overwrite"])
    step("generate a synthetic training set with a validation split", [
        "synthgen", "generate", "--foregrounds", str(assets / "foregrounds"),
        "--backgrounds", str(assets / "backgrounds"), "--distractors", str(assets / "distractors"),
        "--out", str(train), "--num-images", str(args.num_images), "--size", "320x240",
        "--split", "train=0.85,val=0.15", "--workers", "2", "--seed", "0", "--overwrite"])
    step("check it against the COCO conventions", ["synthgen", "validate", str(train / "annotations.json")])
    step("draw a preview grid", ["synthgen", "preview", str(train), "--num", "16",
                                 "--out", str(train / "preview.png")])

    print(f"\ndemo finished in {time.perf_counter() - started:.0f} s")
    print(f"  dataset:  {train / 'annotations.json'} (+ annotations_train.json, annotations_val.json)")
    print(f"  preview:  {train / 'preview.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
