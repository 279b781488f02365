"""Complete a filtered disparity map guided by the image: slanted planes per superpixel.

The matcher's confident matches are missing where the scene is occluded (seen by the left camera
only), outside the right image (the left border), without texture, or at depth edges. This
module fills those pixels from the matches that remain, in the manner of the segment-based
methods (SPS-St, Yamaguchi et al. ECCV 2014): the left image is cut into superpixels that follow
colour edges (``cv2.ximgproc`` SEEDS), a slanted plane d = a + b (x - cx) + c (y - cy) is fitted
robustly to each superpixel's matches, and every pixel without a match takes a plane:

1. its own superpixel's, when enough of the superpixel's area holds matches that agree with it
   (a *supported* plane);
2. otherwise the plane of the nearest supported superpixel, nearest along paths through
   similar colours (``hand_on_planes``), carried on with its slope (a road or a wall keeps its
   slant into the left border);
3. pixels that look occluded along their row (the next match to the right is nearer than the
   surface of the next match to the left, carried on with its slope: a background strip left
   of a foreground edge, seen by the left camera only) never take more than the background's
   disparity, the nearest match on their left. Occluded regions are background by
   construction; a foreground plane there is the classic failure of smoothing fills, which
   fatten objects (and, the other way round, pull thin ones to the background).

Kept matches stay as they are (finer than any plane). The per-pixel ``confidence`` (0..1) says
which of these produced a value (``CONFIDENCE``); localisation and users can threshold it.

All arrays are on one grid. The cost is bounded on large images: planes and fills are computed
on a grid of at most ``max_pixels`` pixels, the superpixels on one of ``max_segment_pixels``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .config import CompletionConfig

# Confidence of each kind of value (``complete``): a match confirmed by its superpixel's plane,
# any other consistent match, a fill from the pixel's own supported plane, a fill from a plane
# handed on from a neighbour or from the occlusion rule.
CONFIDENCE = {"match_on_plane": 1.0, "match": 0.75, "own_plane": 0.5, "neighbour_plane": 0.25}
_HOP_COST = 2.0  # Lab units per superpixel step when handing planes on (about a just noticeable difference)
_MAX_SLOPE = 1.0  # |dd/dx|, |dd/dy| px per px: steeper planes are edge artefacts, not surfaces


@dataclass(frozen=True, eq=False)
class Superpixels:
    """Superpixels of an image, computed on a grid at most ``max_segment_pixels`` large.

    Attributes:
        labels: (h, w) int32 labels 0..K-1 on the segmentation grid, every label used.
        factor: segmentation grid size / image size (<= 1).
        image_size: (W, H) of the image the superpixels belong to.
    """

    labels: np.ndarray
    factor: float
    image_size: tuple[int, int]

    @property
    def count(self) -> int:
        return int(self.labels.max()) + 1

    def full_labels(self) -> np.ndarray:
        """(H, W) int32 labels on the image grid (nearest neighbour)."""
        if self.factor >= 1.0:
            return self.labels
        return cv2.resize(self.labels, self.image_size, interpolation=cv2.INTER_NEAREST)

    def at(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Labels of image pixels (x, y) (int arrays)."""
        if self.factor >= 1.0:
            return self.labels[ys, xs]
        h, w = self.labels.shape
        return self.labels[np.minimum((ys * self.factor).astype(np.int64), h - 1),
                           np.minimum((xs * self.factor).astype(np.int64), w - 1)]

    def means(self, values: np.ndarray) -> np.ndarray:
        """(K, C) mean of (h, w, C) values on the segmentation grid per superpixel."""
        flat = self.labels.ravel()
        count = np.maximum(np.bincount(flat, minlength=self.count), 1)
        values = values.reshape(len(flat), -1).astype(np.float64)
        return np.stack([np.bincount(flat, values[:, i], self.count) for i in range(values.shape[1])], 1) / count[:, None]


@dataclass(frozen=True, eq=False)
class SegmentPlanes:
    """One plane per superpixel: d = a + b (x - cx) + c (y - cy), image pixels.

    Attributes:
        params: (K, 3) float64 a, b, c.
        centre_xy: (K, 2) float64 superpixel centroids (image pixels).
        area: (K,) float64 pixel count of each superpixel (on the fitting grid).
        inliers: (K,) float64 matches within ``inlier_px`` of the plane (on the fitting grid).
        supported: (K,) bool, planes that enough of their superpixel's matches agree with.
    """

    params: np.ndarray
    centre_xy: np.ndarray
    area: np.ndarray
    inliers: np.ndarray
    supported: np.ndarray

    def evaluate(self, labels: np.ndarray) -> np.ndarray:
        """(H, W) float32 disparity of each pixel's superpixel plane (``labels`` on the image grid)."""
        h, w = labels.shape
        a, b, c = self.params.T
        offset = (a - b * self.centre_xy[:, 0] - c * self.centre_xy[:, 1]).astype(np.float32)
        xs = np.arange(w, dtype=np.float32)[None, :]
        ys = np.arange(h, dtype=np.float32)[:, None]
        out = np.take(b.astype(np.float32), labels) * xs
        out += np.take(c.astype(np.float32), labels) * ys
        out += np.take(offset, labels)
        return out


def superpixels(image_bgr: np.ndarray, segment_px: int, max_pixels: int = 300_000,
                max_segments: int | None = None) -> Superpixels:
    """SEEDS superpixels of a colour image (labels follow colour edges).

    Args:
        image_bgr: (H, W, 3) BGR or (H, W) grey uint8 image.
        segment_px: side of an average superpixel, pixels of the input.
        max_pixels: segment a resized copy of at most this many pixels.
        max_segments: at most this many superpixels (None: no limit).
    """
    if image_bgr.ndim == 2:
        image_bgr = cv2.cvtColor(image_bgr, cv2.COLOR_GRAY2BGR)
    h, w = image_bgr.shape[:2]
    factor = min(1.0, float(np.sqrt(max_pixels / (h * w))))
    small = image_bgr
    if factor < 1.0:
        small = cv2.resize(image_bgr, (max(1, round(w * factor)), max(1, round(h * factor))), interpolation=cv2.INTER_AREA)
        factor = small.shape[1] / w
    sh, sw = small.shape[:2]
    count = max(4, int(round(sh * sw / (segment_px * factor) ** 2)))
    if max_segments is not None:
        count = min(count, max_segments)
    # num_levels 4, prior 2, 5 histogram bins, 4 iterations: OpenCV's sample values.
    seeds = cv2.ximgproc.createSuperpixelSEEDS(sw, sh, 3, count, 4, 2, 5)
    seeds.iterate(cv2.cvtColor(small, cv2.COLOR_BGR2HSV), 4)
    labels = seeds.getLabels()
    used = np.bincount(labels.ravel()) > 0
    if not used.all():  # SEEDS can leave a label unused: renumber so that every label is used
        labels = (np.cumsum(used) - 1)[labels]
    return Superpixels(labels.astype(np.int32), factor, (w, h))


def fit_planes(segments: Superpixels, disparity_px: np.ndarray, valid: np.ndarray, config: CompletionConfig,
               iterations: int = 5) -> SegmentPlanes:
    """Robust slanted plane of each superpixel's valid matches (Cauchy-weighted least squares).

    Starts fronto-parallel at the superpixel's median match, so that when a superpixel straddles
    two surfaces the plane settles on the one most of its matches belong to.

    Args:
        segments: the image's superpixels.
        disparity_px: (H, W) float32 disparity, pixels.
        valid: (H, W) bool, the matches to fit.
        config: ``inlier_px``, ``support_fraction``, ``min_support_px``, ``max_fit_points``.
    """
    h, w = valid.shape
    k = segments.count
    # Centroids on the segmentation grid, in image pixels.
    sh, sw = segments.labels.shape
    grid = np.stack(np.meshgrid((np.arange(sw) + 0.5) / segments.factor - 0.5,
                                (np.arange(sh) + 0.5) / segments.factor - 0.5), -1)
    centre = segments.means(grid)
    # The fit and the support use an even subsample of the image on a strided grid.
    step = max(1, int(np.ceil(np.sqrt(h * w / config.max_fit_points))))
    gy, gx = np.mgrid[0:h:step, 0:w:step]
    area = np.bincount(segments.at(gx.ravel(), gy.ravel()), minlength=k).astype(np.float64)
    ys, xs = np.nonzero(valid[::step, ::step])
    ys, xs = ys * step, xs * step
    seg = segments.at(xs, ys)
    d = disparity_px[ys, xs].astype(np.float64)
    u, v = xs - centre[seg, 0], ys - centre[seg, 1]
    n = np.bincount(seg, minlength=k)
    params = np.zeros((k, 3))
    if d.size:
        low = d.min()
        order = np.argsort(seg * (d.max() - low + 1.0) + (d - low))  # by superpixel, then by disparity
        first = np.concatenate([[0], np.cumsum(n)[:-1]])
        has = n > 0
        params[has, 0] = d[order][first[has] + n[has] // 2]
        basis = np.stack([np.ones_like(u), u, v], 1)
        for _ in range(iterations):
            r = d - np.einsum("ij,ij->i", basis, params[seg])
            weight = 1.0 / (1.0 + (r / config.inlier_px) ** 2)
            normal = np.zeros((k, 3, 3))
            rhs = np.zeros((k, 3))
            for i in range(3):
                rhs[:, i] = np.bincount(seg, weight * basis[:, i] * d, k)
                for j in range(i, 3):
                    normal[:, i, j] = normal[:, j, i] = np.bincount(seg, weight * basis[:, i] * basis[:, j], k)
            # A small ridge on the slopes keeps superpixels whose matches lie on a line solvable.
            ridge = 1e-2 * np.maximum(normal[:, 0, 0], 1.0)
            normal[:, 1, 1] += ridge
            normal[:, 2, 2] += ridge
            normal[:, 0, 0] += 1e-9
            solved = np.linalg.solve(normal, rhs[..., None])[..., 0]
            params = np.where(has[:, None], solved, params)
            params[:, 1:] = np.clip(params[:, 1:], -_MAX_SLOPE, _MAX_SLOPE)
        r = d - np.einsum("ij,ij->i", basis, params[seg])
        inliers = np.bincount(seg, np.abs(r) <= config.inlier_px, k)
    else:
        inliers = np.zeros(k)
    supported = inliers >= np.maximum(config.min_support_px / step ** 2, config.support_fraction * area)
    return SegmentPlanes(params, centre, area, inliers, supported)


def _neighbour_pairs(labels: np.ndarray) -> np.ndarray:
    """(E, 2) int64 unordered pairs of 4-adjacent superpixels, each once."""
    k = int(labels.max()) + 1
    a = np.concatenate([labels[:, 1:].ravel(), labels[1:, :].ravel()]).astype(np.int64)
    b = np.concatenate([labels[:, :-1].ravel(), labels[:-1, :].ravel()]).astype(np.int64)
    differ = a != b
    lo, hi = np.minimum(a[differ], b[differ]), np.maximum(a[differ], b[differ])
    key = np.unique(lo * k + hi)
    return np.stack([key // k, key % k], 1)


def hand_on_planes(planes: SegmentPlanes, segments: Superpixels, image_bgr: np.ndarray,
                   hop_cost: float = _HOP_COST) -> tuple[SegmentPlanes, np.ndarray]:
    """Give every superpixel without a supported plane the plane of the nearest supported one.

    "Nearest" is geodesic in colour: the path cost between adjacent superpixels is the distance
    of their mean Lab colours plus ``hop_cost``, so a plane spreads through the region of its
    own colour before it crosses an edge (a shortest-path relaxation over the adjacency graph,
    vectorised over its edges). The plane moves to the new centroid with its slope kept: a road
    or a wall keeps its slant.

    Args:
        planes: the fitted planes.
        segments: the superpixels they belong to.
        image_bgr: (H, W, 3) BGR or (H, W) grey uint8 image the superpixels were computed on.
        hop_cost: cost of one step between superpixels, Lab units.

    Returns:
        The planes (unsupported ones replaced where a supported one is reachable) and (K,) int
        source: the superpixel whose plane each one uses (itself when supported), -1 for none
        (no supported plane in its connected part of the image).
    """
    if image_bgr.ndim == 2:
        image_bgr = cv2.cvtColor(image_bgr, cv2.COLOR_GRAY2BGR)
    sh, sw = segments.labels.shape
    if image_bgr.shape[:2] != (sh, sw):
        image_bgr = cv2.resize(image_bgr, (sw, sh), interpolation=cv2.INTER_AREA)
    colour = segments.means(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2Lab))
    pairs = _neighbour_pairs(segments.labels)
    edges = np.concatenate([pairs, pairs[:, ::-1]])
    cost = np.linalg.norm(colour[edges[:, 0]] - colour[edges[:, 1]], axis=1) + hop_cost
    k = len(planes.area)
    distance = np.where(planes.supported, 0.0, np.inf)
    source = np.where(planes.supported, np.arange(k), -1)
    for _ in range(k):
        candidate = distance[edges[:, 0]] + cost
        better = candidate < distance[edges[:, 1]]
        if not better.any():
            break
        improving = edges[better]
        order = np.lexsort((candidate[better], improving[:, 1]))  # the best offer per target
        improving, offer = improving[order], candidate[better][order]
        first = np.r_[True, improving[1:, 1] != improving[:-1, 1]]
        dst, src = improving[first, 1], improving[first, 0]
        distance[dst] = offer[first]
        source[dst] = source[src]
    params, centre = planes.params.copy(), planes.centre_xy
    moved = np.flatnonzero((source >= 0) & ~planes.supported)
    origin = source[moved]
    shift = centre[moved] - centre[origin]
    params[moved] = planes.params[origin]
    params[moved, 0] += planes.params[origin, 1] * shift[:, 0] + planes.params[origin, 2] * shift[:, 1]
    return SegmentPlanes(params, centre, planes.area, planes.inliers, planes.supported), source


def _nearest_valid_along_rows(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column of the nearest valid pixel at or left of each pixel (-1: none) and at or right (W: none)."""
    h, w = valid.shape
    cols = np.arange(w, dtype=np.int32)[None, :]
    left = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)
    right = np.minimum.accumulate(np.where(valid, cols, w)[:, ::-1], axis=1)[:, ::-1]
    return left, right


def _fill(image_bgr: np.ndarray, disparity_px: np.ndarray, valid: np.ndarray,
          config: CompletionConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plane fill of every pixel (what a hole takes), and which pixels' superpixel plane is
    supported and which holes are occluded: (H, W) float32, bool, bool on the input grid."""
    h, w = valid.shape
    segments = superpixels(image_bgr, config.segment_px, config.max_segment_pixels, config.max_segments)
    planes, source = hand_on_planes(fit_planes(segments, disparity_px, valid, config), segments, image_bgr)
    labels = segments.full_labels()
    fill = planes.evaluate(labels)  # supported superpixels keep their own plane
    if (source < 0).any():
        fill[source[labels] < 0] = np.nan

    # Occlusions (a hole whose next match to the right is nearer than the surface on its left)
    # take at most the background's disparity.
    left, right = _nearest_valid_along_rows(valid)
    d_left = np.take_along_axis(disparity_px, np.maximum(left, 0), axis=1)
    d_left[left < 0] = np.nan
    d_right = np.take_along_axis(disparity_px, np.minimum(right, w - 1), axis=1)
    d_right[right >= w] = np.nan
    # The left match's surface carried on with its slope to the right match: a slanted surface
    # (a wall seen at an angle) is not an occlusion however wide its hole.
    slope = np.take(planes.params[:, 1].astype(np.float32), np.take_along_axis(labels, np.maximum(left, 0), axis=1))
    with np.errstate(invalid="ignore"):
        occluded = ~valid & (d_right > d_left + slope * (right - left).astype(np.float32) + config.occlusion_step_px)
        fill = np.where(occluded & ~(fill <= d_left), d_left, fill)
    # Nothing to hand on from (a part of the image without any match): the nearest match of the
    # row, else the background of the whole image.
    missing = ~np.isfinite(fill)
    if missing.any():
        nearest = np.where(np.isfinite(d_left), d_left, d_right)
        nearest[~np.isfinite(nearest)] = np.percentile(disparity_px[valid], 5)
        fill[missing] = nearest[missing]
    return fill.astype(np.float32), planes.supported[labels], occluded


def complete(image_bgr: np.ndarray, disparity_px: np.ndarray, valid: np.ndarray,
             config: CompletionConfig = CompletionConfig(),
             range_px: tuple[float, float] = (0.0, np.inf)) -> tuple[np.ndarray, np.ndarray]:
    """Fill every pixel of a filtered disparity map from slanted planes (see the module docstring).

    On an image larger than ``config.max_pixels`` the planes and fills are computed on an evenly
    subsampled grid of the matches and resized back; the matches themselves keep their values.

    Args:
        image_bgr: (H, W, 3) BGR or (H, W) grey uint8 left image (guides the superpixels).
        disparity_px: (H, W) float32 disparity, pixels (read only where ``valid``).
        valid: (H, W) bool, the confident matches to keep and to fit.
        config: completion parameters.
        range_px: (low, high) the searched disparity range: filled values are clipped to it.

    Returns:
        ``(disparity, confidence)``: (H, W) float32 dense disparity (NaN only when the image has
        no valid match at all) and (H, W) float32 confidence in 0..1 (``CONFIDENCE``).
    """
    h, w = valid.shape
    if not valid.any():
        return np.full((h, w), np.nan, np.float32), np.zeros((h, w), np.float32)
    factor = min(1.0, float(np.sqrt(config.max_pixels / (h * w))))
    if factor < 1.0:
        sw, sh = max(16, round(w * factor)), max(16, round(h * factor))
        cols = np.minimum(((np.arange(sw) + 0.5) * w / sw).astype(np.int64), w - 1)
        rows = np.minimum(((np.arange(sh) + 0.5) * h / sh).astype(np.int64), h - 1)
        scale = np.float32(sw / w)  # disparities scale with the grid
        small = _fill(cv2.resize(image_bgr, (sw, sh), interpolation=cv2.INTER_AREA),
                      disparity_px[rows][:, cols] * scale, valid[rows][:, cols], config)
        fill = cv2.resize(small[0], (w, h), interpolation=cv2.INTER_LINEAR) / scale
        supported, occluded = (cv2.resize(m.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool)
                               for m in small[1:])
        occluded &= ~valid
    else:
        fill, supported, occluded = _fill(image_bgr, disparity_px, valid, config)
    dense = np.where(valid, disparity_px, np.clip(fill, *range_px)).astype(np.float32)
    with np.errstate(invalid="ignore"):
        on_plane = valid & supported & (np.abs(disparity_px - fill) <= config.inlier_px)
    level = np.float32
    confidence = np.where(valid, np.where(on_plane, level(CONFIDENCE["match_on_plane"]), level(CONFIDENCE["match"])),
                          np.where(supported & ~occluded, level(CONFIDENCE["own_plane"]),
                                   level(CONFIDENCE["neighbour_plane"])))
    return dense, confidence
