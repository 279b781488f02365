"""Procedural trunk cutouts: ``sample_trunk`` draws a ``TrunkRecipe``, ``render_trunk`` draws it.

(H, W, 4) uint8 BGRA, upright, base on the bottom row, alpha 0 outside and anti-aliased at the
edge. A tapered, slightly leaning and curved cylinder with root flare, lit from the side, wrapped
in one of four barks (furrowed, smooth with horizontal lenticels like cherry, plated like pine,
birch), knots, moss, and a ragged (broken), clean (sawn) or forked top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .texture import bgra, cylinder_shading, hsv, noise, noise_1d, smoothstep

BARK_KINDS = ("furrowed", "smooth", "plated", "birch")
BARK_WEIGHTS = (0.38, 0.3, 0.2, 0.12)
TOP_KINDS = ("ragged", "clean", "fork")


@dataclass(frozen=True)
class TrunkRecipe:
    """Every random choice of one trunk cutout (pixels, radians, BGR colours in 0..1)."""

    height_px: int
    radius_px: float            # at the base, before root flare
    taper: float                # fraction of the radius lost from base to top
    flare: float                # extra radius at the very base, as a fraction
    flare_len_px: float         # how far up the flare reaches (e-folding length)
    lean: float                 # horizontal px per px of height (+ leans right going up)
    bow_px: float               # amplitude of the one-bend curvature
    wobble_px: float            # amplitude of small irregular bends
    edge_rough_px: float        # silhouette roughness from the bark
    bark: str                   # one of BARK_KINDS
    colour: tuple[float, float, float]
    furrow_colour: tuple[float, float, float]
    furrow_px: float            # bark feature spacing
    light_angle: float
    ambient: float
    moss: float                 # 0 = none
    knots: tuple[tuple[float, float, float], ...]  # (height 0..1 from base, u -1..1, size px)
    top: str                    # one of TOP_KINDS
    top_depth_px: float         # ragged splinter depth, fork notch depth, or cut arc height
    view_tilt: float            # ellipse flattening of the base arc (view from slightly above)
    texture_seed: int


def sample_trunk(rng: np.random.Generator) -> TrunkRecipe:
    """Draw a natural-looking variety of trunks: thin young stems to thick old ones."""
    height = int(rng.integers(520, 900))
    radius = float(rng.uniform(0.035, 0.11) * height)
    bark = str(rng.choice(BARK_KINDS, p=BARK_WEIGHTS))
    if bark == "birch":
        colour = hsv(rng.uniform(30, 50), rng.uniform(0.02, 0.08), rng.uniform(0.78, 0.9))
        furrow = hsv(rng.uniform(10, 30), rng.uniform(0.1, 0.3), rng.uniform(0.08, 0.18))
    elif bark == "smooth":  # cherry-like: reddish or grey-brown, glossy bands
        colour = hsv(rng.uniform(0, 25), rng.uniform(0.2, 0.45), rng.uniform(0.3, 0.5))
        furrow = hsv(rng.uniform(0, 25), rng.uniform(0.2, 0.4), rng.uniform(0.15, 0.25))
    elif bark == "plated":  # pine-like: orange-brown plates, dark cracks
        colour = hsv(rng.uniform(12, 30), rng.uniform(0.35, 0.6), rng.uniform(0.38, 0.58))
        furrow = hsv(rng.uniform(10, 25), rng.uniform(0.3, 0.5), rng.uniform(0.08, 0.16))
    else:  # furrowed, oak/ash-like: grey to dark brown ridges
        colour = hsv(rng.uniform(15, 40), rng.uniform(0.08, 0.35), rng.uniform(0.32, 0.55))
        furrow = hsv(rng.uniform(15, 35), rng.uniform(0.15, 0.35), rng.uniform(0.07, 0.16))
    n_knots = int(rng.integers(0, 5))
    knots = tuple((float(rng.uniform(0.15, 0.92)), float(rng.uniform(-0.8, 0.8)),
                   float(rng.uniform(0.15, 0.45) * radius)) for _ in range(n_knots))
    top = str(rng.choice(TOP_KINDS, p=(0.45, 0.3, 0.25)))
    top_depth = {"ragged": rng.uniform(0.4, 1.4), "clean": rng.uniform(0.08, 0.25),
                 "fork": rng.uniform(0.8, 2.0)}[top] * radius
    return TrunkRecipe(
        height_px=height, radius_px=radius, taper=float(rng.uniform(0.05, 0.4)),
        flare=float(rng.uniform(0.0, 0.6) if rng.random() < 0.8 else 0.0),
        flare_len_px=float(rng.uniform(0.4, 1.2) * radius),
        lean=float(rng.normal(0.0, 0.04)), bow_px=float(rng.normal(0.0, 0.03) * height),
        wobble_px=float(rng.uniform(0.0, 0.12) * radius),
        edge_rough_px=float(rng.uniform(1.0, 3.0) * (1.5 if bark in ("furrowed", "plated") else 0.5)),
        bark=bark, colour=colour, furrow_colour=furrow,
        furrow_px=float(rng.uniform(0.12, 0.3) * radius + 3.0),
        light_angle=float(rng.uniform(-1.1, 1.1)), ambient=float(rng.uniform(0.3, 0.55)),
        moss=float(rng.uniform(0.2, 0.7) if rng.random() < 0.35 else 0.0),
        knots=knots, top=top, top_depth_px=float(top_depth),
        view_tilt=float(rng.uniform(0.06, 0.2)), texture_seed=int(rng.integers(2 ** 31)),
    )


def _bark_texture(recipe: TrunkRecipe, rng: np.random.Generator, shape: tuple[int, int]):
    """Albedo (H, W, 3) and height map (H, W) in 0..1 of the bark, unrolled (arc length, height)."""
    h, w = shape
    s = recipe.furrow_px
    base = np.asarray(recipe.colour, np.float32)
    dark = np.asarray(recipe.furrow_colour, np.float32)
    mottle = noise(rng, shape, (s * 8, s * 4), 3)
    fine = noise(rng, shape, (3.0, 2.0), 2)
    if recipe.bark == "furrowed":
        # Zero crossings of vertically stretched noise wander like bark fissures.
        n = noise(rng, shape, (s * 6, s * 1.2), 3, 0.45)
        height = smoothstep(0.05, 0.9, np.abs(n)) * (0.92 + 0.08 * fine)
        breaks = smoothstep(1.6, 2.4, noise(rng, shape, (s * 0.5, s * 2.0), 2))
        height = height * (1.0 - 0.7 * breaks)
    elif recipe.bark == "plated":
        height = _plates(rng, shape, s * 1.6)
        height = height * (0.8 + 0.2 * smoothstep(-1.5, 1.5, fine))
    elif recipe.bark == "birch":
        height = 0.85 + 0.1 * smoothstep(-2, 2, fine)
        height = height - 0.75 * _dashes(rng, shape, s, (0.8, 3.0), (0.4, 1.6), density=0.5)
    else:  # smooth, cherry-like: horizontal lenticels and faint peeling bands
        bands = noise(rng, (h, 1), (s * 1.5, 1.0), 3)[:, :1] * np.ones((1, w), np.float32)
        height = 0.75 + 0.08 * bands + 0.05 * fine
        height = height - 0.45 * _dashes(rng, shape, s * 0.8, (0.5, 1.6), (0.15, 0.4), density=1.2)
    height = np.clip(height, 0.0, 1.0).astype(np.float32)
    tone = 1.0 + 0.12 * mottle
    albedo = dark + (base - dark) * height[..., None]
    if recipe.bark == "birch":  # dark blotches around branch scars
        blot = smoothstep(1.3, 1.8, noise(rng, shape, (s * 3, s * 4), 3))
        albedo = albedo * (1.0 - 0.8 * blot[..., None])
    albedo = albedo * tone[..., None]
    for (v, u, size) in recipe.knots:
        _draw_knot(albedo, height, (u + 1.0) / 2.0 * (w - 1), (1.0 - v) * (h - 1), size, dark, rng)
    if recipe.moss > 0:
        moss_colour = np.asarray(hsv(rng.uniform(70, 100), rng.uniform(0.35, 0.6), rng.uniform(0.3, 0.5)),
                                 np.float32)
        side = np.linspace(-1, 1, w, dtype=np.float32)[None, :] * (1 if rng.random() < 0.5 else -1)
        lower = np.linspace(-0.6, 0.6, h, dtype=np.float32)[:, None]
        cover = smoothstep(0.2, 1.2, noise(rng, shape, (s * 3, s * 3), 3) + side + lower) * recipe.moss
        albedo = albedo + (moss_colour - albedo) * cover[..., None]
    return np.clip(albedo, 0.0, 1.0), height


def _plates(rng: np.random.Generator, shape: tuple[int, int], spacing: float) -> np.ndarray:
    """Height map of bark plates: vertically stretched Voronoi cells parted by dark cracks.

    Each plate gets its own brightness and a flaky inner texture; cracks vary in width.
    """
    h, w = shape
    stretch = 3.2
    hh = max(2, int(h / stretch))
    n_seeds = max(4, int(hh * w / spacing ** 2))
    seeds = np.full((hh, w), 255, np.uint8)
    seeds[rng.integers(0, hh, n_seeds), rng.integers(0, w, n_seeds)] = 0
    _, labels = cv2.distanceTransformWithLabels(seeds, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    edge = np.zeros((hh, w), np.uint8)
    edge[:, 1:] |= (labels[:, 1:] != labels[:, :-1]).astype(np.uint8)
    edge[1:, :] |= (labels[1:, :] != labels[:-1, :]).astype(np.uint8)
    dist = cv2.distanceTransform(1 - edge, cv2.DIST_L2, 3)
    dist = cv2.resize(dist, (w, h), interpolation=cv2.INTER_LINEAR)
    labels = cv2.resize(labels.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST).astype(np.int64)
    shade = rng.uniform(0.7, 1.0, labels.max() + 1).astype(np.float32)[labels]
    crack_px = 1.0 + spacing * 0.06 * (1.0 + 0.8 * noise(rng, shape, (spacing * 2, spacing), 2))
    flakes = noise(rng, shape, (spacing * 0.5, spacing * 0.25), 2)
    return smoothstep(0.0, 1.0, dist / np.maximum(crack_px, 0.5) - 0.3) * shade * (0.9 + 0.1 * flakes)


def _dashes(rng: np.random.Generator, shape: tuple[int, int], spacing: float,
            length: tuple[float, float], thick: tuple[float, float], density: float) -> np.ndarray:
    """Horizontal lenticel dashes (0..1 coverage), as on cherry and birch bark."""
    h, w = shape
    layer = np.zeros((h, w), np.uint8)
    count = int(density * h * w / (spacing * spacing * 4))
    xs, ys = rng.uniform(0, w, count), rng.uniform(0, h, count)
    lens = rng.uniform(*length, count) * spacing
    ths = rng.uniform(*thick, count) * max(1.0, spacing / 6)
    vals = rng.integers(120, 256, count)
    for x, y, ln, th, val in zip(xs, ys, lens, ths, vals):
        cv2.ellipse(layer, (int(x), int(y)), (max(1, int(ln / 2)), max(1, int(round(th)))), 0, 0, 360,
                    int(val), -1, cv2.LINE_AA)
    return cv2.GaussianBlur(layer, (0, 0), 0.6).astype(np.float32) / 255.0


def _draw_knot(albedo: np.ndarray, height: np.ndarray, cx: float, cy: float, size: float,
               dark: np.ndarray, rng: np.random.Generator) -> None:
    """A knot (healed branch scar) in place: a dark eye with rings of callus around it."""
    h, w = height.shape
    r = int(math.ceil(size * 2.5))
    x0, x1, y0, y1 = max(0, int(cx) - r), min(w, int(cx) + r + 1), max(0, int(cy) - r), min(h, int(cy) + r + 1)
    if x0 >= x1 or y0 >= y1:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    aspect = rng.uniform(0.6, 1.4)
    d = np.sqrt(((xx - cx) / (size * aspect)) ** 2 + ((yy - cy) / (size / aspect * 1.3)) ** 2)
    eye = smoothstep(1.0, 0.6, d)
    ring = np.clip(1.0 - np.abs(d - 1.5) / 0.5, 0.0, 1.0) * 0.5 * (0.5 + 0.5 * np.cos(d * 9.0))
    a = albedo[y0:y1, x0:x1]
    a[:] = a * (1.0 - 0.75 * eye[..., None]) + dark * 0.75 * eye[..., None]
    a[:] = a * (1.0 - 0.25 * ring[..., None])
    hmap = height[y0:y1, x0:x1]
    hmap[:] = np.clip(hmap * (1.0 - eye) + 0.15 * eye + 0.3 * ring, 0.0, 1.0)


def render_trunk(recipe: TrunkRecipe) -> np.ndarray:
    """Render one trunk cutout.

    Args:
        recipe: from ``sample_trunk``.

    Returns:
        (H, W, 4) uint8 BGRA, cropped to the object; the base touches the bottom row, alpha is
        0 outside the trunk and ramps over about one pixel at its edge.
    """
    rng = np.random.default_rng(recipe.texture_seed)
    h = recipe.height_px
    y = np.arange(h, dtype=np.float32)
    t = (h - 1 - y) / (h - 1)  # 0 at the base, 1 at the top
    radius = recipe.radius_px * (1.0 - recipe.taper * t)
    flare = recipe.flare * np.exp(-(h - 1 - y) / recipe.flare_len_px)
    if recipe.top == "fork":  # the trunk widens where it splits into two limbs
        flare = flare + 0.25 * np.exp(-y / (recipe.radius_px * 1.5))
    radius = radius * (1.0 + flare)
    wobble = recipe.wobble_px * noise_1d(rng, h, h / 6.0, 2)
    centre = recipe.lean * (h - 1 - y) + recipe.bow_px * np.sin(np.pi * t) + wobble
    half_smooth = radius[:, None]

    # Bark, unrolled: texture column = arc length around the trunk, so furrows crowd at the
    # edges as on a real cylinder. The smooth outline maps the texture; the rough one (ridges
    # stand out, furrows cut in) only shapes the silhouette.
    tex_w = int(np.ceil(np.pi * radius.max())) + 8
    albedo_tex, height_tex = _bark_texture(recipe, rng, (h, tex_w))
    rows = np.arange(h)
    edge_cols = np.pi / 2.0 * radius
    rough_l = recipe.edge_rough_px * (height_tex[rows, np.clip((tex_w / 2.0 - edge_cols).astype(int), 0, tex_w - 1)] - 0.6)
    rough_r = recipe.edge_rough_px * (height_tex[rows, np.clip((tex_w / 2.0 + edge_cols).astype(int), 0, tex_w - 1)] - 0.6)
    left, right = centre - radius - rough_l, centre + radius + rough_r
    margin = 3
    x_min = float(np.floor(left.min())) - margin
    width = int(np.ceil(right.max() - x_min)) + margin
    xs = np.arange(width, dtype=np.float32)[None, :] + x_min
    left_c, right_c = left[:, None], right[:, None]
    u = np.clip((xs - centre[:, None]) / half_smooth, -1.0, 1.0)

    # Silhouette: sides, the base arc (seen from a little above) and the top.
    base_arc = recipe.view_tilt * half_smooth * (1.0 - np.sqrt(1.0 - u * u))
    d_side = np.minimum(xs - left_c, right_c - xs)
    d_base = (h - 1 - y[:, None]) - base_arc + 1.0
    top_edge = _top_edge(recipe, rng, u, half_smooth)
    d_top = y[:, None] - top_edge
    dist = np.minimum(np.minimum(d_side, d_base), d_top)
    alpha = np.clip(dist / 1.2 + 0.5, 0.0, 1.0)

    arc = (np.arcsin(u) * half_smooth + tex_w / 2.0).astype(np.float32)
    map_y = np.broadcast_to(y[:, None], arc.shape).astype(np.float32)
    albedo = cv2.remap(albedo_tex, arc, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    height = cv2.remap(height_tex, arc, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)

    shade = cylinder_shading(u, recipe.light_angle, recipe.ambient)
    bump = np.gradient(height, axis=1) * math.sin(recipe.light_angle) * 3.0
    occlusion = 0.55 + 0.45 * height  # furrows are in shadow
    ground_ao = 1.0 - 0.25 * np.exp(-(h - 1 - y[:, None]) / (recipe.radius_px * 0.8))
    light = np.clip(shade * occlusion + bump, 0.05, 1.3) * ground_ao
    colour = albedo * light[..., None]
    colour = _top_detail(recipe, colour, y, top_edge)
    return bgra(colour, alpha)


def _top_edge(recipe: TrunkRecipe, rng: np.random.Generator, u: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Per pixel, the image row where the trunk starts (its top edge), (H, W) float32."""
    depth = recipe.top_depth_px
    top_half = float(half[0, 0])
    y0 = depth + 2.0
    if recipe.top == "clean":  # a saw cut above eye height: the front arc of the cut bulges up
        slant = rng.uniform(-0.15, 0.15) * u * top_half
        edge = y0 - depth * np.sqrt(np.clip(1.0 - u * u, 0.0, 1.0)) + slant
    elif recipe.top == "fork":  # a V notch between two limbs
        centre = rng.uniform(-0.3, 0.3)
        notch = np.clip(1.0 - np.abs(u - centre) / rng.uniform(0.35, 0.6), 0.0, 1.0)
        edge = 2.0 + depth * notch ** 1.5
    else:  # broken: splinters of varying depth
        n = u.shape[1]
        spikes = np.abs(noise_1d(rng, n, max(3.0, n / rng.uniform(4, 10)), 3))
        edge = 2.0 + depth * np.clip(spikes / 2.2, 0.0, 1.0)[None, :] * np.ones_like(u)
    return edge.astype(np.float32)


def _top_detail(recipe: TrunkRecipe, colour: np.ndarray, y: np.ndarray, top_edge: np.ndarray) -> np.ndarray:
    """Pale splintered wood along a broken top; the other tops keep their bark colour."""
    if recipe.top != "ragged":
        return colour
    below = y[:, None] - top_edge
    wood = np.asarray(hsv(30, 0.35, 0.7), np.float32)
    fresh = smoothstep(recipe.top_depth_px * 0.4 + 3.0, 0.0, below)[..., None] * 0.8
    return colour * (1.0 - fresh) + wood * fresh * np.clip(colour.mean(-1, keepdims=True) * 2.2, 0.4, 1.0)
