"""Drawing instances on images: the one place that renders masks, boxes and labels.

Used by ``synthgen preview``, ``detect predict --overlays`` and ``stereo localize --overlay``, so
every overlay in the project looks the same. Pure numpy/OpenCV on BGR uint8 arrays; no file IO.

Colours are deterministic: ``palette_bgr(keys)`` maps any integer key (an instance index or a
category id) onto a well-spread hue by the golden-ratio sequence, so neighbouring keys get
clearly different colours and the same key always gets the same colour. ``colormap_bgr``
colours scalar maps (a disparity: near = red, far = blue, unknown = black).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

_GOLDEN = 0.6180339887498949
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def palette_bgr(keys: Sequence[int] | np.ndarray) -> np.ndarray:
    """Distinct, deterministic BGR colours for integer keys.

    Args:
        keys: N integers (instance indices, category ids, ...); equal keys get equal colours.

    Returns:
        (N, 3) uint8 array of BGR colours, bright and saturated enough to read on photos.
    """
    keys = np.asarray(keys, dtype=np.int64).reshape(-1)
    if keys.size == 0:  # cv2.cvtColor refuses an empty image
        return np.zeros((0, 3), np.uint8)
    hue = np.mod(keys * _GOLDEN + 0.1, 1.0)
    # Alternate value/saturation a little so hues that end up close still differ.
    sat = np.where(keys % 2 == 0, 0.85, 0.65)
    val = np.where(keys % 3 == 0, 1.0, 0.88)
    hsv = np.stack([hue * 180.0, sat * 255.0, val * 255.0], axis=1)
    hsv = np.round(hsv).clip(0, [179, 255, 255]).astype(np.uint8).reshape(-1, 1, 3)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR).reshape(-1, 3)


def _as_bgr(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"image of dtype {image.dtype}: expected uint8")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim == 3 and image.shape[2] == 3:
        return image.copy()
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    raise ValueError(f"image of shape {image.shape}: expected (H, W), (H, W, 3) BGR or (H, W, 4) BGRA")


def _count(name: str, value, n: int | None) -> int | None:
    if value is None:
        return n
    if n is not None and len(value) != n:
        raise ValueError(f"{name} has {len(value)} entries but another argument has {n}")
    return len(value)


def _text_colour(colour_bgr: np.ndarray) -> tuple[int, int, int]:
    b, g, r = (float(c) for c in colour_bgr)
    return (0, 0, 0) if 0.114 * b + 0.587 * g + 0.299 * r > 140 else (255, 255, 255)


def draw_label(image_bgr: np.ndarray, text: str, anchor_xy: tuple[int, int],
               colour_bgr: Sequence[int], *, font_scale: float | None = None) -> None:
    """Draw ``text`` on a filled box of ``colour_bgr`` just above ``anchor_xy`` (in place).

    The box is moved inside the image when the anchor is near an edge (below the anchor when
    there is no room above), and the text is black or white, whichever reads better on it.

    Args:
        image_bgr: (H, W, 3) uint8 image, modified in place.
        text: the label.
        anchor_xy: (x, y) pixel where the box's bottom-left corner should go.
        colour_bgr: box colour.
        font_scale: OpenCV font scale; by default from the image size.
    """
    h, w = image_bgr.shape[:2]
    scale = font_scale if font_scale is not None else max(0.4, min(h, w) / 900.0)
    thick = max(1, int(round(scale * 1.6)))
    (tw, th), base = cv2.getTextSize(text, _FONT, scale, thick)
    pad = max(2, int(round(3 * scale)))
    box_w, box_h = tw + 2 * pad, th + base + 2 * pad
    x = int(np.clip(anchor_xy[0], 0, max(0, w - box_w)))
    y_top = int(anchor_xy[1]) - box_h
    if y_top < 0:
        y_top = int(anchor_xy[1])
    y_top = int(np.clip(y_top, 0, max(0, h - box_h)))
    colour = np.asarray(colour_bgr, dtype=np.uint8)
    cv2.rectangle(image_bgr, (x, y_top), (x + box_w - 1, y_top + box_h - 1),
                  tuple(int(c) for c in colour), thickness=cv2.FILLED)
    cv2.putText(image_bgr, text, (x + pad, y_top + pad + th), _FONT, scale, _text_colour(colour),
                thick, cv2.LINE_AA)


def draw_instances(
    image_bgr: np.ndarray,
    *,
    masks: np.ndarray | Sequence[np.ndarray] | None = None,
    boxes_xyxy: np.ndarray | None = None,
    labels: Sequence[str] | None = None,
    colors: np.ndarray | Sequence[Sequence[int]] | None = None,
    alpha: float = 0.45,
    thickness: int | None = None,
    font_scale: float | None = None,
) -> np.ndarray:
    """Draw N instances (mask fill and contour, box, label) on a copy of an image.

    Any of masks, boxes and labels may be left out; the ones given must have N entries. A label
    goes at the top-left corner of the instance's box, or of its mask's box when no boxes are
    given. Boxes may reach outside the image; they are clipped when drawn.

    Args:
        image_bgr: (H, W, 3) uint8 BGR image ((H, W) gray and (H, W, 4) BGRA are converted).
        masks: (N, H, W) bool (or 0/1 uint8) masks on the image's pixel grid.
        boxes_xyxy: (N, 4) float boxes ``x0, y0, x1, y1`` in pixels.
        labels: N strings, e.g. ``"trunk 0.93"``.
        colors: (N, 3) BGR colours; by default ``palette_bgr(range(N))`` (one per instance).
            Pass ``palette_bgr(category_ids)`` for one colour per category.
        alpha: opacity of the mask fill, 0..1.
        thickness: line width in pixels; by default from the image size.
        font_scale: label font scale; by default from the image size.

    Returns:
        A new (H, W, 3) uint8 BGR image; the input is not modified.

    Raises:
        ValueError: shapes or counts disagree, or alpha is outside 0..1.
    """
    out = _as_bgr(image_bgr)
    h, w = out.shape[:2]
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha {alpha}: expected a value in 0..1")
    if masks is not None:
        masks = np.asarray(masks).astype(bool, copy=False)
        if masks.ndim == 2:
            masks = masks[None]
        if masks.ndim != 3 or masks.shape[1:] != (h, w):
            raise ValueError(f"masks of shape {masks.shape}: expected (N, {h}, {w}) for an image of {w}x{h}")
    if boxes_xyxy is not None:
        boxes_xyxy = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    n = _count("masks", masks, None)
    n = _count("boxes_xyxy", boxes_xyxy, n)
    n = _count("labels", labels, n)
    if n is None or n == 0:
        return out
    colours = palette_bgr(np.arange(n)) if colors is None else np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
    _count("colors", colours, n)
    line = thickness if thickness is not None else max(1, int(round(min(h, w) / 320.0)))

    if masks is not None:
        # One blend for all fills, so overlapping instances do not darken each other.
        fill = out.astype(np.float32)
        for mask, colour in zip(masks, colours):
            fill[mask] = (1.0 - alpha) * fill[mask] + alpha * colour.astype(np.float32)
        out = np.round(fill).astype(np.uint8)
        for mask, colour in zip(masks, colours):
            contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(out, contours, -1, tuple(int(c) for c in colour), line, cv2.LINE_AA)

    anchors: list[tuple[int, int] | None] = [None] * n
    if boxes_xyxy is not None:
        for i, (box, colour) in enumerate(zip(boxes_xyxy, colours)):
            if not np.all(np.isfinite(box)):
                continue
            x0, y0, x1, y1 = (int(round(v)) for v in box)
            cv2.rectangle(out, (x0, y0), (x1 - 1, y1 - 1), tuple(int(c) for c in colour), line, cv2.LINE_AA)
            anchors[i] = (x0, y0)
    elif masks is not None:
        for i, mask in enumerate(masks):
            ys, xs = np.nonzero(mask)
            if ys.size:
                anchors[i] = (int(xs.min()), int(ys.min()))
    if labels is not None:
        for anchor, text, colour in zip(anchors, labels, colours):
            if text:
                draw_label(out, str(text), anchor or (0, 0), colour, font_scale=font_scale)
    return out


def colormap_bgr(values: np.ndarray, max_value: float | None = None) -> tuple[np.ndarray, float]:
    """A TURBO colour map of a scalar image (0 = blue, ``max_value`` and above = red; NaN = black).

    Args:
        values: (H, W) float array, e.g. a disparity in pixels (large = near = red); NaN and
            inf mark unknown pixels.
        max_value: value mapped to the top colour; by default the 99th percentile of the finite
            values (1 when there are none).

    Returns:
        ((H, W, 3) uint8 BGR image, the ``max_value`` used).

    Raises:
        ValueError: ``values`` is not two-dimensional.
    """
    data = np.asarray(values, np.float32)
    if data.ndim != 2:
        raise ValueError(f"values of shape {data.shape}: expected an (H, W) array")
    known = np.isfinite(data)
    if max_value is None:
        max_value = float(np.percentile(data[known], 99)) if known.any() else 1.0
    top = max(float(max_value), 1e-6)
    levels = np.clip(np.where(known, data, 0.0) / top * 255.0, 0, 255).astype(np.uint8)
    colour = cv2.applyColorMap(levels, cv2.COLORMAP_TURBO)
    colour[~known] = 0
    return colour, top


def image_grid(
    images: Sequence[np.ndarray],
    cols: int,
    cell_size: tuple[int, int],
    *,
    captions: Sequence[str] | None = None,
    gap_px: int = 4,
    background_bgr: tuple[int, int, int] = (40, 40, 40),
) -> np.ndarray:
    """Tile images into a grid, each scaled to fit its cell with its aspect ratio kept.

    Args:
        images: BGR uint8 images of any sizes ((H, W) gray and BGRA are converted).
        cols: number of columns (>= 1); the grid has ceil(len(images) / cols) rows.
        cell_size: (width, height) of a cell in pixels.
        captions: optional text per image, drawn at the cell's top-left corner.
        gap_px: pixels between cells and around the grid.
        background_bgr: colour of the gaps and of the letterbox bars.

    Returns:
        (rows * (h + gap) + gap, cols * (w + gap) + gap, 3) uint8 BGR grid.

    Raises:
        ValueError: no images, ``cols < 1``, a non-positive cell size, or a caption count that
            differs from the image count.
    """
    if not images:
        raise ValueError("image_grid needs at least one image")
    if cols < 1:
        raise ValueError(f"cols {cols}: expected >= 1")
    cell_w, cell_h = (int(v) for v in cell_size)
    if cell_w <= 0 or cell_h <= 0:
        raise ValueError(f"cell size {cell_size}: expected positive (width, height)")
    if captions is not None and len(captions) != len(images):
        raise ValueError(f"{len(captions)} captions for {len(images)} images")
    cols = min(cols, len(images))
    rows = -(-len(images) // cols)
    grid = np.empty((rows * (cell_h + gap_px) + gap_px, cols * (cell_w + gap_px) + gap_px, 3), np.uint8)
    grid[:] = background_bgr
    for k, image in enumerate(images):
        image = _as_bgr(image)
        h, w = image.shape[:2]
        scale = min(cell_w / w, cell_h / h)
        new_w, new_h = max(1, int(round(w * scale))), max(1, int(round(h * scale)))
        interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        small = cv2.resize(image, (new_w, new_h), interpolation=interp)
        r, c = divmod(k, cols)
        y = gap_px + r * (cell_h + gap_px) + (cell_h - new_h) // 2
        x = gap_px + c * (cell_w + gap_px) + (cell_w - new_w) // 2
        grid[y : y + new_h, x : x + new_w] = small
        if captions is not None and captions[k]:
            cell = grid[gap_px + r * (cell_h + gap_px): gap_px + r * (cell_h + gap_px) + cell_h,
                        gap_px + c * (cell_w + gap_px): gap_px + c * (cell_w + gap_px) + cell_w]
            draw_label(cell, str(captions[k]), (0, 0), background_bgr,
                       font_scale=max(0.35, min(cell_w, cell_h) / 700.0))
    return grid
