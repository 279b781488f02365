"""Sub-pixel photometric refinement of surfaces' disparities: one batched Gauss-Newton.

``localize`` calls ``refine_disparities`` with the inlier pixels of every detection of an image:
each surface's disparity is a plane fitted so that the left view matches the right one warped
by it (with a gain and an offset between the views), Huber-weighted, starting from SGBM's own
values. Pure numpy/OpenCV on the rectified grey images.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

MAD_TO_SIGMA = 1.4826  # a normal distribution's standard deviation per median absolute deviation
REFINE_PIXELS = 1024  # pixels a surface's fit uses at most
_SAMPLE_COLUMNS = 1024  # remap's maps fold the samples into rows this wide


def refine_disparities(left: np.ndarray, right: np.ndarray,
                       surfaces: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], *, iterations: int = 10,
                       max_shift_px: float = 1.0, max_pixels: int = REFINE_PIXELS) -> list[np.ndarray | None]:
    """Sub-pixel photometric refinement of surfaces' disparities (batched Gauss-Newton).

    SGBM's sub-pixel interpolation is biased towards whole pixels ("pixel locking"), and on a
    surface of nearly constant disparity that bias does not average out. Here each surface's
    disparity is modelled as a plane d = a + b*u + c*v (u, v about its pixels' centroid) and,
    with a gain and offset between the views, fitted so that left(x, y) matches
    right(x - d, y), starting from a least-squares plane through SGBM's values; Huber weights
    keep stray pixels from pulling it. All surfaces are fitted together (one image lookup per
    step for all of them); each stops on its own once its plane moves less than 1e-3 px, or
    is given up once its offset has run more than ``max_shift_px`` from the start.

    Args:
        left, right: (H, W) float32 grey rectified images.
        surfaces: per surface, (xs, ys, disparity_px): (n,) int pixel coordinates on the left
            image and their (n,) float initial (SGBM) disparities, n >= 1.
        iterations: most Gauss-Newton steps.
        max_shift_px: a refined plane may move at most this far from its initial one.
        max_pixels: a fit uses at most this many (evenly spread) pixels per surface: five
            parameters need no more, and the cost stays flat for large objects.

    Returns:
        Per surface, (n,) float64 refined disparities, or None when the fit does not improve
        the match (the caller keeps SGBM's values).
    """
    k = len(surfaces)
    if k == 0:
        return []
    centres = np.array([(xs.mean(), ys.mean()) for xs, ys, _ in surfaces], np.float64)
    picks = [np.linspace(0, len(xs) - 1, max_pixels).astype(np.int64) if len(xs) > max_pixels else slice(None)
             for xs, _, _ in surfaces]
    xs = np.concatenate([x[p] for (x, _, _), p in zip(surfaces, picks)]).astype(np.float64)
    ys = np.concatenate([y[p] for (_, y, _), p in zip(surfaces, picks)]).astype(np.float64)
    d0 = np.concatenate([d[p] for (_, _, d), p in zip(surfaces, picks)]).astype(np.float64)
    counts = np.array([len(x[p]) for (x, _, _), p in zip(surfaces, picks)])
    ends = np.cumsum(counts)
    bounds = list(zip(ends - counts, ends))
    seg = np.repeat(np.arange(k), counts)
    basis = np.stack([np.ones_like(xs), xs - centres[seg, 0], ys - centres[seg, 1]], axis=1)
    initial = np.stack([np.linalg.lstsq(basis[a:b], d0[a:b], rcond=None)[0] for a, b in bounds])
    params = np.concatenate([initial, np.ones((k, 1)), np.zeros((k, 1))], axis=1)  # plane a, b, c; gain; offset
    target = left[ys.astype(np.int64), xs.astype(np.int64)].astype(np.float64)

    r, warped, x = _residual(right, params, (xs, ys, basis, target, seg))
    scale = np.array([max(1.0, MAD_TO_SIGMA * float(np.median(np.abs(r[a:b])))) for a, b in bounds])
    cost0 = _huber_costs(r, scale, seg, k)
    active, diverged = np.ones(k, bool), np.zeros(k, bool)
    ids = np.arange(k)
    sel = np.arange(len(xs))
    at = (xs, ys, basis, target, seg)
    r_s, warped_s, x_s = r.copy(), warped, x
    for _ in range(iterations):
        if len(ids) != np.count_nonzero(active):  # only surfaces still moving are evaluated
            keep = active[at[4]]
            ids, sel = np.flatnonzero(active), sel[keep]
            at = tuple(a[keep] for a in at)
            r_s, warped_s, x_s = r_s[keep], warped_s[keep], x_s[keep]
        # dR/dx, a central difference over 1 px
        gradient = _sample(right, x_s + 0.5, at[1]) - _sample(right, x_s - 0.5, at[1])
        jac = np.column_stack([(params[at[4], 3] * gradient)[:, None] * at[2], -warped_s, -np.ones_like(warped_s)])
        jw = jac * np.minimum(1.0, 1.345 * scale[at[4]] / np.maximum(np.abs(r_s), 1e-12))[:, None]
        step = _steps(jw, jac, r_s, ids, counts, k)
        params = params + step
        r_s, warped_s, x_s = _residual(right, params, at)
        r[sel] = r_s
        # A plane that ran off further than allowed is rejected: its pixels average that shift.
        diverged |= np.abs(params[:, 0] - initial[:, 0]) > max_shift_px
        active &= (np.abs(step[:, 0]) >= 1e-3) & ~diverged
        if not active.any():
            break
    good = ~diverged & (_huber_costs(r, scale, seg, k) < cost0)
    return _accepted(surfaces, centres, params, initial, good, max_shift_px)


def _steps(jw: np.ndarray, jac: np.ndarray, r: np.ndarray, ids: np.ndarray, counts: np.ndarray,
           k: int) -> np.ndarray:
    """One Gauss-Newton step per surface still moving (``ids``; their pixels in order); NaN where
    the normal equations are singular (rejected by the caller)."""
    step = np.zeros((k, 5))
    start = 0
    for j in ids:
        a, b = start, start + counts[j]
        start = b
        try:
            step[j] = np.linalg.solve(jw[a:b].T @ jac[a:b] + 1e-6 * np.eye(5), -(jw[a:b].T @ r[a:b]))
        except np.linalg.LinAlgError:
            step[j] = np.nan  # rejected below
    return step


def _accepted(surfaces, centres: np.ndarray, params: np.ndarray, initial: np.ndarray, good: np.ndarray,
              max_shift_px: float) -> list[np.ndarray | None]:
    """Each surface's refined disparities, or None unless its fit is ``good`` (not diverged, a
    lower cost), finite, moved at most ``max_shift_px`` and of a plausible gain."""
    out: list[np.ndarray | None] = []
    for j, (sx, sy, _) in enumerate(surfaces):
        u, v = sx - centres[j, 0], sy - centres[j, 1]
        refined = params[j, 0] + params[j, 1] * u + params[j, 2] * v
        moved = np.abs(refined - (initial[j, 0] + initial[j, 1] * u + initial[j, 2] * v))
        ok = (good[j] and np.all(np.isfinite(params[j])) and moved.max() <= max_shift_px
              and 0.5 < params[j, 3] < 2.0)
        out.append(refined if ok else None)
    return out


def _huber_costs(r: np.ndarray, scale: np.ndarray, seg: np.ndarray, k: int) -> np.ndarray:
    a = np.abs(r) / scale[seg]
    return np.bincount(seg, np.where(a <= 1.345, 0.5 * a * a, 1.345 * a - 0.5 * 1.345 ** 2), minlength=k)


def _sample(right: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """right(x, y), bilinear; the points are folded into rows (remap maps stay < 32767 a side)."""
    n = len(x)
    rows = -(-n // _SAMPLE_COLUMNS)
    maps = np.zeros((2, rows * _SAMPLE_COLUMNS), np.float32)
    maps[0, :n], maps[1, :n] = x, y
    maps = maps.reshape(2, rows, _SAMPLE_COLUMNS)
    values = cv2.remap(right, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return values.reshape(-1)[:n].astype(np.float64)


def _residual(right: np.ndarray, p: np.ndarray, at: tuple):
    """Residuals, warped values and right x of the samples ``at`` (their arrays) under ``p``.

    ``at`` is ``(x, y, plane basis, left value, surface index)`` per sample; ``p`` is (k, 5)
    per surface: plane a, b, c, gain, offset.
    """
    x0, y0, base, value, where = at
    x = x0 - np.einsum("ij,ij->i", base, p[where, :3])
    warped = _sample(right, x, y0)
    return value - (p[where, 3] * warped + p[where, 4]), warped, x
