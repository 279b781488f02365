"""Procedural distractors: ``sample_distractor`` draws a ``DistractorRecipe``, ``render_distractor`` draws it.

BGRA trunk-like objects that must not be annotated: tanks/barrels, wooden posts, metal poles,
wood piles, rocks and bushes. Posts, poles and brown tanks are deliberately vertical and
brownish, so that a detector has to learn bark, not "a vertical brown thing".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .texture import bgra, cylinder_shading, hsv, noise, smoothstep

DISTRACTOR_KINDS = ("tank", "post", "woodpile", "rock", "bush", "pole")


@dataclass(frozen=True)
class DistractorRecipe:
    """Every random choice of one distractor object (pixels, BGR colours in 0..1)."""

    kind: str                   # one of DISTRACTOR_KINDS
    height_px: int
    width_px: int
    colour: tuple[float, float, float]
    colour2: tuple[float, float, float]
    light_angle: float
    ambient: float
    count: int                  # ribs of a tank, logs of a pile, lobes of a rock or bush
    view_tilt: float
    texture_seed: int


def sample_distractor(rng: np.random.Generator, kind: str) -> DistractorRecipe:
    """Draw one distractor of ``kind`` (one of DISTRACTOR_KINDS)."""
    if kind not in DISTRACTOR_KINDS:
        raise ValueError(f"distractor kind {kind!r}: expected one of {', '.join(DISTRACTOR_KINDS)}")
    if kind == "tank":  # water tank or barrel: plastic/metal, some painted brown or green
        height = int(rng.integers(300, 700))
        width = int(height * rng.uniform(0.45, 1.1))
        hue = float(rng.choice([25.0, 100.0, 210.0, 0.0, 30.0]))
        colour = hsv(hue, rng.uniform(0.05, 0.6), rng.uniform(0.3, 0.8))
        colour2 = hsv(25, 0.6, 0.35)  # rust/dirt
        count = int(rng.integers(0, 7))
    elif kind == "post":  # wooden fence post: straight, smooth grain, sawn top
        height = int(rng.integers(400, 850))
        width = int(height * rng.uniform(0.06, 0.16))
        colour = hsv(rng.uniform(20, 40), rng.uniform(0.15, 0.5), rng.uniform(0.3, 0.6))
        colour2 = hsv(25, 0.3, 0.2)
        count = int(rng.integers(0, 3))  # painted bands
    elif kind == "pole":  # metal or concrete pole
        height = int(rng.integers(600, 1000))
        width = int(height * rng.uniform(0.03, 0.07))
        colour = hsv(float(rng.choice([0.0, 120.0, 30.0])), rng.uniform(0.0, 0.35), rng.uniform(0.35, 0.8))
        colour2 = hsv(0, 0.0, 0.9)
        count = int(rng.integers(0, 3))
    elif kind == "woodpile":  # logs seen end-on, stacked
        height = int(rng.integers(200, 420))
        width = int(height * rng.uniform(1.2, 2.2))
        colour = hsv(rng.uniform(25, 40), rng.uniform(0.3, 0.5), rng.uniform(0.55, 0.75))
        colour2 = hsv(rng.uniform(15, 30), rng.uniform(0.2, 0.4), rng.uniform(0.2, 0.35))
        count = int(rng.integers(3, 6))  # rows
    elif kind == "rock":
        height = int(rng.integers(150, 400))
        width = int(height * rng.uniform(1.0, 2.0))
        colour = hsv(rng.uniform(20, 60), rng.uniform(0.0, 0.15), rng.uniform(0.35, 0.65))
        colour2 = hsv(90, 0.4, 0.3)  # lichen
        count = int(rng.integers(5, 12))
    else:  # bush
        height = int(rng.integers(200, 500))
        width = int(height * rng.uniform(0.9, 1.8))
        colour = hsv(rng.uniform(75, 130), rng.uniform(0.4, 0.75), rng.uniform(0.2, 0.45))
        colour2 = hsv(rng.uniform(60, 100), rng.uniform(0.4, 0.7), rng.uniform(0.45, 0.65))
        count = int(rng.integers(25, 60))
    return DistractorRecipe(kind=kind, height_px=height, width_px=max(12, width), colour=colour, colour2=colour2,
                            light_angle=float(rng.uniform(-1.0, 1.0)), ambient=float(rng.uniform(0.3, 0.55)),
                            count=count, view_tilt=float(rng.uniform(0.08, 0.22)),
                            texture_seed=int(rng.integers(2 ** 31)))


def render_distractor(recipe: DistractorRecipe) -> np.ndarray:
    """Render one distractor.

    Args:
        recipe: from ``sample_distractor``.

    Returns:
        (H, W, 4) uint8 BGRA, cropped to the object, resting on the bottom row.
    """
    rng = np.random.default_rng(recipe.texture_seed)
    render = {"tank": _render_tank, "post": _render_post, "pole": _render_pole,
              "woodpile": _render_woodpile, "rock": _render_blob, "bush": _render_bush}[recipe.kind]
    colour, alpha = render(recipe, rng)
    return bgra(colour, alpha)


def _cylinder_frame(height: int, width: int, tilt: float, top_visible: bool):
    """Coordinates of an upright cylinder of constant width: u across, alpha, lid mask, shape."""
    half = width / 2.0
    cap = tilt * half
    h_img, w_img = height + int(math.ceil(cap)) + 2, width + 4
    yy, xx = np.mgrid[0:h_img, 0:w_img].astype(np.float32)
    u = np.clip((xx - w_img / 2.0) / half, -1.0, 1.0)
    arc = np.sqrt(np.clip(1.0 - u * u, 0.0, 1.0))
    bottom = h_img - 1 - cap * (1.0 - arc)
    top_centre = cap + 1.0
    d_side = half - np.abs(xx - w_img / 2.0)
    if top_visible:
        top = top_centre - cap * arc  # the whole lid ellipse is seen from above
        lid = np.clip((top_centre + cap * arc) - yy + 0.5, 0.0, 1.0) * (cap > 0.5)
    else:
        top = top_centre - cap * arc
        lid = np.zeros_like(yy)
    dist = np.minimum(np.minimum(d_side, bottom - yy + 0.5), yy - top)
    alpha = np.clip(dist + 0.5, 0.0, 1.0)
    return u, yy, alpha, lid


def _render_tank(recipe, rng):
    h, w = recipe.height_px, recipe.width_px
    u, yy, alpha, lid = _cylinder_frame(h, w, recipe.view_tilt, top_visible=True)
    base = np.asarray(recipe.colour, np.float32)
    shade = cylinder_shading(u, recipe.light_angle, recipe.ambient)
    nz = np.sqrt(np.clip(1 - u * u, 0, 1))
    spec = np.clip(u * math.sin(recipe.light_angle * 0.5) + nz * math.cos(recipe.light_angle * 0.5), 0, 1) ** 30
    ribs = np.zeros_like(yy)
    for k in range(recipe.count):  # corrugation ribs / barrel hoops
        y_rib = (k + 1) / (recipe.count + 1) * yy.shape[0]
        ribs += np.exp(-((yy - y_rib - recipe.view_tilt * w / 2 * nz) / 3.0) ** 2)
    dirt = smoothstep(0.5, 2.0, noise(rng, yy.shape, (40, 25), 4)) * 0.5
    dirt = dirt + 0.4 * np.exp(-(yy.shape[0] - yy) / (h * 0.12))
    albedo = base + (np.asarray(recipe.colour2, np.float32) - base) * np.clip(dirt, 0, 0.8)[..., None]
    colour = albedo * (shade * (1.0 - 0.3 * ribs))[..., None] + 0.5 * spec[..., None]
    lid_col = base * (recipe.ambient + 0.45)
    colour = colour * (1 - lid[..., None]) + lid_col * lid[..., None]
    return colour, alpha


def _render_post(recipe, rng):
    h, w = recipe.height_px, recipe.width_px
    u, yy, alpha, lid = _cylinder_frame(h, w, recipe.view_tilt * 0.6, top_visible=True)
    grain = noise(rng, yy.shape, (60, 1.5), 3)
    cracks = smoothstep(2.0, 2.8, np.abs(noise(rng, yy.shape, (150, 2), 2)))
    base = np.asarray(recipe.colour, np.float32)
    albedo = base * (1.0 + 0.08 * grain[..., None]) * (1.0 - 0.5 * cracks[..., None])
    for _ in range(recipe.count):  # a painted band
        y0 = rng.uniform(0.1, 0.5) * h
        band = (np.abs(yy - y0) < rng.uniform(8, 25)).astype(np.float32)
        albedo = albedo * (1 - band[..., None]) + np.asarray(hsv(rng.uniform(0, 360), 0.7, 0.8), np.float32) * band[..., None]
    weather = 0.25 * np.exp(-(yy.shape[0] - yy) / (h * 0.15))  # damp, darker near the ground
    colour = albedo * (cylinder_shading(u, recipe.light_angle, recipe.ambient) * (1 - weather))[..., None]
    end_grain = base * 1.25 * (0.9 + 0.1 * np.cos(np.sqrt(u ** 2 + 0.0) * 20))[..., None]
    colour = colour * (1 - lid[..., None]) + end_grain * lid[..., None]
    return colour, alpha


def _render_pole(recipe, rng):
    h, w = recipe.height_px, recipe.width_px
    u, yy, alpha, _ = _cylinder_frame(h, w, recipe.view_tilt * 0.3, top_visible=False)
    base = np.asarray(recipe.colour, np.float32)
    shade = cylinder_shading(u, recipe.light_angle, recipe.ambient)
    nz = np.sqrt(np.clip(1 - u * u, 0, 1))
    spec = np.clip(u * math.sin(recipe.light_angle * 0.5) + nz * math.cos(recipe.light_angle * 0.5), 0, 1) ** 20
    stains = 1.0 + 0.06 * noise(rng, yy.shape, (30, 30), 3)
    albedo = base * stains[..., None]
    for k in range(recipe.count):  # reflective stripes
        y0 = (0.3 + 0.15 * k) * h
        band = smoothstep(0.5, -0.5, np.abs(yy - y0) - 12)
        albedo = albedo * (1 - band[..., None]) + np.asarray(recipe.colour2, np.float32) * band[..., None]
    return albedo * shade[..., None] + 0.35 * spec[..., None], alpha


def _render_woodpile(recipe, rng):
    h, w = recipe.height_px, recipe.width_px
    colour = np.zeros((h, w, 3), np.float32)
    alpha = np.zeros((h, w), np.float32)
    rows = recipe.count
    r_mean = h / (2.0 * rows) * 1.05
    for row in range(rows):
        cy = h - r_mean * (1 + 1.75 * row)
        n = max(1, int((w - 2 * r_mean * row) / (2 * r_mean)))
        x_start = (w - n * 2 * r_mean) / 2 + r_mean
        for k in range(n):
            r = r_mean * rng.uniform(0.86, 1.02)
            cx = x_start + k * 2 * r_mean + rng.normal(0, r_mean * 0.08)
            cyk = min(h - r - 1, cy + rng.normal(0, r_mean * 0.05))
            x0, x1 = max(0, int(cx - r - 2)), min(w, int(cx + r + 3))
            y0, y1 = max(0, int(cyk - r - 2)), min(h, int(cyk + r + 3))
            if x0 >= x1 or y0 >= y1:
                continue
            yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
            d = np.sqrt((xx - cx) ** 2 + ((yy - cyk) * 1.05) ** 2)
            a = np.clip(r - d + 0.5, 0.0, 1.0)[..., None]
            rel = d / r
            rings = 0.5 + 0.5 * np.cos(rel * rng.uniform(25, 45) + rng.uniform(0, 6))
            wood = np.asarray(recipe.colour, np.float32) * ((0.85 + 0.15 * rings) * (1 - 0.3 * rel))[..., None]
            bark_rim = smoothstep(0.82, 0.92, rel)[..., None]
            log = wood * (1 - bark_rim) + np.asarray(recipe.colour2, np.float32) * bark_rim
            colour[y0:y1, x0:x1] = colour[y0:y1, x0:x1] * (1 - a) + log * a
            alpha[y0:y1, x0:x1] = np.maximum(alpha[y0:y1, x0:x1], a[..., 0])
    # The logs' shaded sides fill the gaps between the end faces.
    size = max(3, int(r_mean * 0.35)) | 1
    back = cv2.GaussianBlur(cv2.dilate(alpha, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))), (0, 0), 0.7)
    back[-1] = np.maximum(back[-1], alpha[-1])
    gap = np.clip(back - alpha, 0.0, 1.0)[..., None]
    colour = colour + np.asarray(recipe.colour2, np.float32) * 0.45 * gap
    alpha = np.maximum(alpha, back)
    colour = colour * (1.0 + 0.08 * noise(rng, (h, w), (6, 6), 2))[..., None]
    return colour, alpha


def _lobed_outline(rng, h, w, lobes, roughness):
    """Alpha and a distance-to-edge field of a blob resting on its flat bottom."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    cx, cy = w / 2.0, h - 1.0
    ang = np.arctan2(cy - yy, xx - cx)
    radius = np.ones_like(ang)
    for _ in range(lobes):
        a0, amp, width = rng.uniform(0, np.pi), rng.uniform(0.05, 0.2), rng.uniform(0.2, 0.6)
        radius += amp * np.exp(-((ang - a0) / width) ** 2)
    radius = radius / radius.max() * (1.0 + roughness * noise(rng, (h, w), (8, 8), 2))
    ex, ey = (xx - cx) / (w / 2.0 - 2), (cy - yy) / (h - 3.0)
    rho = np.sqrt(ex ** 2 + ey ** 2) / radius
    edge_px = (1.0 - rho) * min(w / 2.0, h)
    alpha = np.clip(edge_px + 0.5, 0.0, 1.0) * (yy <= cy)
    return alpha, ex, ey, rho


def _render_blob(recipe, rng):  # rock
    h, w = recipe.height_px, recipe.width_px
    alpha, ex, ey, rho = _lobed_outline(rng, h, w, recipe.count, 0.02)
    nz = np.sqrt(np.clip(1 - np.clip(rho, 0, 1) ** 2, 0, 1))
    light = recipe.ambient + (1 - recipe.ambient) * np.clip(ex * math.sin(recipe.light_angle) + ey * 0.6 + nz * 0.6, 0, 1)
    grain = noise(rng, (h, w), (12, 12), 4)
    cracks = smoothstep(0.08, 0.0, np.abs(noise(rng, (h, w), (40, 40), 3))) * 0.5
    lichen = smoothstep(1.0, 1.8, noise(rng, (h, w), (20, 20), 3))
    base = np.asarray(recipe.colour, np.float32) * (1 + 0.15 * grain[..., None])
    albedo = base + (np.asarray(recipe.colour2, np.float32) - base) * lichen[..., None] * 0.7
    return albedo * (light * (1 - cracks))[..., None], alpha


def _render_bush(recipe, rng):
    h, w = recipe.height_px, recipe.width_px
    alpha, ex, ey, rho = _lobed_outline(rng, h, w, 8, 0.06)
    leaves = np.zeros((h, w), np.float32)
    for _ in range(recipe.count * 12):  # leaf clusters within the outline
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        cv2.ellipse(leaves, (int(x), int(y)), (int(rng.uniform(3, 9)), int(rng.uniform(2, 5))),
                    float(rng.uniform(0, 180)), 0, 360, float(rng.uniform(0.3, 1.0)), -1, cv2.LINE_AA)
    leaves = cv2.GaussianBlur(leaves, (0, 0), 0.8)
    edge_holes = smoothstep(0.75, 1.0, rho) * (leaves < 0.35)
    alpha = alpha * (1 - edge_holes)
    depth = np.clip(rho, 0, 1)
    light = recipe.ambient + (1 - recipe.ambient) * np.clip(0.5 + 0.5 * ey + 0.3 * ex * math.sin(recipe.light_angle), 0, 1)
    base, lit = np.asarray(recipe.colour, np.float32), np.asarray(recipe.colour2, np.float32)
    albedo = base + (lit - base) * (leaves * (0.4 + 0.6 * depth))[..., None]
    return albedo * light[..., None], alpha
