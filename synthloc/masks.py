"""COCO segmentation codecs: masks to polygons or compressed RLE and back (this module owns them).

- ``segmentation`` is a list of polygons traced along pixel corners (pixel ``(x, y)`` covers
  ``[x, x+1] x [y, y+1]``), which pycocotools rasterises back onto exactly the same pixels;
  a mask with holes, or any mask whose polygons would not reproduce it exactly, is written as
  compressed RLE (``counts`` as str) instead. ``mask_format="rle"`` writes RLE for every mask.
- Every segmentation is checked before pycocotools decodes it (``segmentation_problem``):
  pycocotools itself decodes malformed RLE from uninitialised memory without a word.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np
from pycocotools import mask as mask_utils

from synthloc.boxes import mask_bbox_xywh
from synthloc.json_values import is_int

MASK_FORMATS = ("polygon", "rle")

# Each pixel becomes a block of this many pixels a side before contour tracing, so that the
# traced contour runs through block corners that map exactly onto pixel corners.
_TRACE_UPSAMPLE = 3


# ----------------------------------------------------------------------------------------- RLE
def encode_rle(mask: np.ndarray) -> dict:
    """Compressed COCO RLE of a binary mask, ``counts`` as str (JSON-ready).

    Args:
        mask: (H, W) bool or uint8 array.

    Returns:
        ``{"size": [H, W], "counts": str}``.
    """
    rle = mask_utils.encode(np.asfortranarray(np.asarray(mask, dtype=np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])], "counts": rle["counts"].decode("ascii")}


def decode_segmentation(segmentation: Any, height: int, width: int) -> np.ndarray:
    """Rasterise any COCO segmentation (polygons, compressed or uncompressed RLE).

    Args:
        segmentation: list of polygons ``[[x0, y0, x1, y1, ...], ...]`` or an RLE dict whose
            ``counts`` is a str/bytes (compressed) or a list of ints (uncompressed).
        height: image height in pixels.
        width: image width in pixels.

    Returns:
        (H, W) bool mask.

    Raises:
        ValueError: the segmentation has none of the accepted forms, or its size disagrees.
    """
    rles = segmentation_to_rles(segmentation, height, width)
    if not rles:
        return np.zeros((height, width), dtype=bool)
    return mask_utils.decode(mask_utils.merge(rles)).astype(bool)


def segmentation_to_rles(segmentation: Any, height: int, width: int) -> list[dict]:
    """pycocotools RLE objects (``counts`` as bytes) for a COCO segmentation; see decode.

    Raises:
        ValueError: ``segmentation_problem`` finds one (pycocotools itself would decode an RLE
            whose runs do not cover the image from uninitialised memory, without a word).
    """
    problem = segmentation_problem(segmentation, height, width)
    if problem:
        raise ValueError(problem)
    if isinstance(segmentation, Mapping):
        counts = segmentation["counts"]
        if isinstance(counts, list):
            return [mask_utils.frPyObjects({"size": [height, width], "counts": counts}, height, width)]
        return [{"size": [height, width], "counts": counts.encode("ascii") if isinstance(counts, str) else counts}]
    # pycocotools walks every upsampled pixel between vertices: a stray 1e9 would take all
    # memory. Clipping to a band around the image keeps the rasterised pixels unchanged.
    limit = 2.0 * max(height, width) + 2.0
    polygons = [np.clip(np.asarray(p, dtype=np.float64), -limit, limit).tolist() for p in segmentation]
    return mask_utils.frPyObjects(polygons, height, width) if polygons else []


def rle_run_lengths(counts: str | bytes) -> np.ndarray:
    """Run lengths of a compressed COCO RLE string (pycocotools' ``rleFrString``).

    pycocotools decodes a corrupt string into garbage without complaint, so the checks read the
    runs themselves. Each run is a little-endian group of 5-bit chunks (``char - 48``, bit 0x20:
    another chunk follows, bit 0x10 of the last: negative); runs from the fourth on are stored
    as the difference to the run two before. Short strings (most masks) are read in a plain
    loop, long ones vectorised: each is the faster there.

    Returns:
        (N,) int64 run lengths, alternately background and object, starting with background.

    Raises:
        ValueError: a character outside the RLE alphabet, a truncated or overlong run, or a
            negative run.
    """
    if isinstance(counts, str):
        if not counts.isascii():
            raise ValueError("RLE counts hold a non-ASCII character, outside the RLE alphabet '0'..'o'")
        counts = counts.encode("ascii")
    data = bytes(counts)
    runs = _runs_loop(data) if len(data) < 1024 else _runs_vectorised(data)
    bad = np.flatnonzero(runs < 0)
    if bad.size:
        raise ValueError(f"RLE run {bad[0]} is negative ({runs[bad[0]]})")
    return runs


def _runs_loop(data: bytes) -> np.ndarray:
    runs: list[int] = []
    value = shift = 0
    for byte in data:
        chunk = byte - 48
        if not 0 <= chunk < 64:
            raise ValueError(f"RLE counts hold {chr(byte)!r}, outside the RLE alphabet '0'..'o'")
        value |= (chunk & 0x1F) << shift
        shift += 5
        if chunk & 0x20:
            if shift >= 60:
                raise ValueError("RLE counts hold a run of more than 12 characters")
            continue
        if chunk & 0x10:
            value -= 1 << shift
        if len(runs) > 2:
            value += runs[-2]
        runs.append(value)
        value = shift = 0
    if shift:
        raise ValueError("truncated RLE counts")
    return np.asarray(runs, dtype=np.int64)


def _runs_vectorised(data: bytes) -> np.ndarray:
    chunks = np.frombuffer(data, dtype=np.uint8).astype(np.int64) - 48
    outside = np.flatnonzero((chunks < 0) | (chunks >= 64))
    if outside.size:
        raise ValueError(f"RLE counts hold {chr(data[outside[0]])!r}, outside the RLE alphabet '0'..'o'")
    more = (chunks & 0x20) != 0
    if more[-1]:
        raise ValueError("truncated RLE counts")
    ends = np.flatnonzero(~more)
    starts = np.concatenate([[0], ends[:-1] + 1])
    lengths = ends - starts + 1
    if lengths.max() > 12:  # 60 bits: far beyond any image, and what int64 shifts can hold
        raise ValueError("RLE counts hold a run of more than 12 characters")
    position = np.arange(chunks.size) - np.repeat(starts, lengths)
    values = np.add.reduceat((chunks & 0x1F) << (5 * position), starts)
    values = np.where((chunks[ends] & 0x10) != 0, values - (np.int64(1) << (5 * lengths)), values)
    runs = values.copy()
    runs[3::2] = np.cumsum(values[1::2])[1:]
    runs[4::2] = np.cumsum(values[2::2])[1:]
    return runs


# ------------------------------------------------------------------------------------ polygons
def mask_to_polygons(mask: np.ndarray) -> list[list[float]] | None:
    """Polygons traced along pixel corners that rasterise back onto exactly this mask.

    Every connected piece of the mask gets its own polygon. A mask with holes has no exact
    polygon form in COCO (holes would be filled), so None is returned for it, as for any mask
    whose polygons pycocotools would not rasterise back exactly.

    Args:
        mask: (H, W) bool or uint8 array.

    Returns:
        List of flat ``[x0, y0, x1, y1, ...]`` polygons in pixel-corner coordinates, ``[]`` for
        an empty mask, or None when the mask must be written as RLE.
    """
    mask = np.asarray(mask, dtype=bool)
    x0, y0, w, h = mask_bbox_xywh(mask)
    if w == 0:
        return []
    crop = mask[y0 : y0 + h, x0 : x0 + w]
    up = _TRACE_UPSAMPLE
    big = cv2.resize(crop.astype(np.uint8), None, fx=up, fy=up, interpolation=cv2.INTER_NEAREST)
    contours, hierarchy = cv2.findContours(big, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is not None and (hierarchy[0][:, 3] >= 0).any():
        return None  # a hole
    polygons = []
    for contour in contours:
        block, within = np.divmod(contour.reshape(-1, 2).astype(np.int64), up)
        # Block-corner pixels of the upsampled contour sit on pixel corners of the original.
        corner = block + np.where(within == up - 1, 1.0, np.where(within == 0, 0.0, 0.5))
        corner = corner[np.any(corner != np.roll(corner, 1, axis=0), axis=1)]
        if len(corner) >= 3:
            polygons.append(corner)
    h, w = crop.shape
    if not polygons or not np.array_equal(
            decode_segmentation([p.ravel().tolist() for p in polygons], h, w), crop):
        return None
    polygons = [(p + (x0, y0)).ravel().tolist() for p in polygons]
    return polygons


def mask_to_segmentation(mask: np.ndarray, mask_format: str = "polygon") -> list | dict:
    """COCO segmentation of a binary mask: polygons when exact, otherwise compressed RLE.

    Args:
        mask: (H, W) bool or uint8 array.
        mask_format: ``"polygon"`` (RLE only where polygons cannot be exact) or ``"rle"``.

    Returns:
        A list of polygons or an RLE dict with ``counts`` as str.
    """
    if mask_format not in MASK_FORMATS:
        raise ValueError(f"mask format {mask_format!r}: expected one of {', '.join(MASK_FORMATS)}")
    if mask_format == "polygon":
        polygons = mask_to_polygons(mask)
        if polygons:
            return polygons
    return encode_rle(mask)


# ------------------------------------------------------------------------------------- checks
def _finite_numbers(values: Sequence) -> bool:
    """``all(map(is_number, values))``, fast enough for every polygon of a large file (a sum
    of finite numbers is finite, unless beyond 1e308, where no coordinate is meant anyway)."""
    return all(isinstance(v, (int, float)) and v is not True and v is not False for v in values) \
        and math.isfinite(sum(values))


def rle_problem(segmentation: Mapping, height: int, width: int) -> str | None:
    """Why an RLE segmentation (compressed or not) is malformed for an image of height x width, or None."""
    size = segmentation.get("size")
    counts = segmentation.get("counts")
    if not (isinstance(size, Sequence) and len(size) == 2 and all(is_int(v) for v in size)):
        return f"RLE 'size' {size!r}: expected [height, width]"
    if list(size) != [height, width]:
        return f"RLE size {list(size)} does not match the image's [height, width] [{height}, {width}]"
    if isinstance(counts, list):
        if not all(is_int(c) and c >= 0 for c in counts):
            return "uncompressed RLE 'counts' must be non-negative integers"
        total = sum(counts)
    elif isinstance(counts, (str, bytes)):
        try:
            total = int(rle_run_lengths(counts).sum())
        except ValueError as e:
            return f"RLE counts are corrupt: {e}"
    else:
        return f"RLE 'counts' of type {type(counts).__name__}: expected a str or a list of ints"
    if total != height * width:
        return f"RLE runs cover {total} pixels, the image has {height} x {width} = {height * width}"
    return None


def segmentation_problem(segmentation: Any, height: int, width: int, tolerance_px: float | None = None) -> str | None:
    """Why a segmentation cannot be rasterised on an image of height x width, or None.

    Polygons need an even number >= 6 of finite coordinates; RLE (``rle_problem``) the image's
    size and runs that cover it exactly. ``tolerance_px`` given, polygon points must also lie
    within that many pixels of the image (``synthgen validate``; readers let pycocotools clip).
    An empty polygon list is no problem here: it is an empty mask.
    """
    if isinstance(segmentation, Mapping):
        return rle_problem(segmentation, height, width)
    if not isinstance(segmentation, Sequence) or isinstance(segmentation, (str, bytes)):
        return f"segmentation of type {type(segmentation).__name__}: expected polygons or RLE"
    for k, polygon in enumerate(segmentation):
        if not isinstance(polygon, Sequence) or isinstance(polygon, (str, bytes)):
            return f"polygon {k} is not a list of coordinates"
        if len(polygon) < 6 or len(polygon) % 2:
            return f"polygon {k} has {len(polygon)} coordinates: expected an even number >= 6"
        if not _finite_numbers(polygon):
            return f"polygon {k} holds a non-numeric or non-finite coordinate"
        if tolerance_px is not None:
            xs, ys = np.asarray(polygon[0::2], float), np.asarray(polygon[1::2], float)
            t = tolerance_px
            if xs.min() < -t or ys.min() < -t or xs.max() > width + t or ys.max() > height + t:
                return (f"polygon {k} reaches outside the {width}x{height} image "
                        f"(x {xs.min():g}..{xs.max():g}, y {ys.min():g}..{ys.max():g})")
    return None
