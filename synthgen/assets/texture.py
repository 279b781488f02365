"""Drawing primitives of the embedded assets: fractal value noise, colours, cylinder shading, BGRA."""

from __future__ import annotations

import math

import cv2
import numpy as np


def noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: tuple[float, float],
           octaves: int = 4, persistence: float = 0.5) -> np.ndarray:
    """Fractal value noise, zero mean and unit std, float32 (H, W).

    ``cell_px`` is the (y, x) feature size of the coarsest octave in pixels; each further octave
    halves it and weighs ``persistence`` times less. Anisotropic cells stretch the texture.
    """
    h, w = shape
    out = np.zeros((h, w), np.float32)
    amp = 1.0
    for k in range(octaves):
        cy, cx = max(1.0, cell_px[0] / 2 ** k), max(1.0, cell_px[1] / 2 ** k)
        gh, gw = int(math.ceil(h / cy)) + 3, int(math.ceil(w / cx)) + 3
        grid = rng.standard_normal((gh, gw)).astype(np.float32)
        up = cv2.resize(grid, (int(round(gw * cx)), int(round(gh * cy))), interpolation=cv2.INTER_CUBIC)
        oy, ox = int(cy), int(cx)  # skip the border cells where cubic interpolation is clamped
        out += amp * up[oy:oy + h, ox:ox + w]
        amp *= persistence
    std = float(out.std())
    return (out - float(out.mean())) / (std if std > 0 else 1.0)


def noise_1d(rng: np.random.Generator, n: int, cell_px: float, octaves: int = 3) -> np.ndarray:
    return noise(rng, (1, n), (1.0, cell_px), octaves)[0]


def smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def hsv(h_deg: float, s: float, v: float) -> tuple[float, float, float]:
    """An HSV colour (hue in degrees, s and v in 0..1) as a BGR tuple in 0..1."""
    pixel = np.array([[[h_deg / 2.0, s * 255.0, v * 255.0]]], np.float32).clip(0, [180, 255, 255])
    bgr = cv2.cvtColor(pixel.astype(np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return tuple(float(c) / 255.0 for c in bgr)


def to_uint8(image: np.ndarray) -> np.ndarray:
    return np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


def bgra(colour: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Stack a float BGR image (0..1) and alpha (0..1), crop to the alpha's box, uint8 BGRA."""
    alpha8 = to_uint8(alpha)
    rows = np.flatnonzero(alpha8.any(axis=1))
    cols = np.flatnonzero(alpha8.any(axis=0))
    out = np.dstack([to_uint8(colour), alpha8])
    out[alpha8 == 0, :3] = 0  # no stray colour under alpha 0 (keeps the PNGs small and clean)
    return out[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]


def cylinder_shading(u: np.ndarray, light_angle: float, ambient: float) -> np.ndarray:
    """Lambert shading of a vertical cylinder at horizontal position u in -1..1 across it.

    The surface normal at u points at angle asin(u) from the viewer; the light comes from
    ``light_angle`` radians to the right of the viewer and a little from above.
    """
    nx, nz = u, np.sqrt(np.clip(1.0 - u * u, 0.0, 1.0))
    lx, lz = math.sin(light_angle) * 0.95, math.cos(light_angle) * 0.95
    diffuse = np.clip(nx * lx + nz * lz, 0.0, 1.0)
    return ambient + (1.0 - ambient) * diffuse
