"""The embedded default asset set, made procedurally: trunk cutouts, forest backgrounds, distractors.

Nothing is downloaded: every asset is drawn here from a seed, so ``synthgen assets --seed S``
writes byte-identical files on every run. Each asset follows STYLE's split: a ``sample_*``
function draws every random choice into a frozen recipe, and a ``render_*`` function turns the
recipe into an array deterministically (noise fields come from the recipe's ``texture_seed``).

- Trunks (``render_trunk``): (H, W, 4) uint8 BGRA, upright, base on the bottom row, alpha 0
  outside and anti-aliased at the edge. A tapered, slightly leaning and curved cylinder with
  root flare, lit from the side, wrapped in one of four barks (furrowed, smooth with
  horizontal lenticels like cherry, plated like pine, birch), knots, moss, and a ragged
  (broken), clean (sawn) or forked top.
- Backgrounds (``render_forest``): (H, W, 3) uint8 BGR forest scenes of varied sizes: sky,
  hazy tree line, distant blurred trunks, overhead canopy, grass/leaf-litter ground with
  perspective, dappled shadows, lighting and colour variation.
- Distractors (``render_distractor``): BGRA trunk-like objects that must not be annotated:
  tanks/barrels, wooden posts, metal poles, wood piles, rocks and bushes. Posts, poles and
  brown tanks are deliberately vertical and brownish, so that a detector has to learn bark,
  not "a vertical brown thing".
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

BARK_KINDS = ("furrowed", "smooth", "plated", "birch")
BARK_WEIGHTS = (0.38, 0.3, 0.2, 0.12)
TOP_KINDS = ("ragged", "clean", "fork")
DISTRACTOR_KINDS = ("tank", "post", "woodpile", "rock", "bush", "pole")
BACKGROUND_SIZES = ((1024, 768), (1024, 1024), (1280, 720), (960, 720), (1152, 864),
                    (768, 1024), (1200, 800), (1024, 576))
DEFAULT_COUNTS = {"trunks": 24, "backgrounds": 12, "distractors": 10}
FOLDERS = {"trunks": "foregrounds/trunk", "backgrounds": "backgrounds", "distractors": "distractors"}

# Streams of the seed sequence, so that trunk k is the same whatever the other counts are.
_STREAM = {"trunk": 1, "background": 2, "distractor": 3}


def asset_rng(seed: int, kind: str, index: int) -> np.random.Generator:
    """The generator of one asset, derived from ``(seed, kind, index)`` alone."""
    return np.random.default_rng([int(seed), _STREAM[kind], int(index)])


# ------------------------------------------------------------------------------ primitives
def _noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: tuple[float, float],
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


def _noise_1d(rng: np.random.Generator, n: int, cell_px: float, octaves: int = 3) -> np.ndarray:
    return _noise(rng, (1, n), (1.0, cell_px), octaves)[0]


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _hsv(h_deg: float, s: float, v: float) -> tuple[float, float, float]:
    """An HSV colour (hue in degrees, s and v in 0..1) as a BGR tuple in 0..1."""
    pixel = np.array([[[h_deg / 2.0, s * 255.0, v * 255.0]]], np.float32).clip(0, [180, 255, 255])
    bgr = cv2.cvtColor(pixel.astype(np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return tuple(float(c) / 255.0 for c in bgr)


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


def _bgra(colour: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Stack a float BGR image (0..1) and alpha (0..1), crop to the alpha's box, uint8 BGRA."""
    alpha8 = _to_uint8(alpha)
    rows = np.flatnonzero(alpha8.any(axis=1))
    cols = np.flatnonzero(alpha8.any(axis=0))
    out = np.dstack([_to_uint8(colour), alpha8])
    out[alpha8 == 0, :3] = 0  # no stray colour under alpha 0 (keeps the PNGs small and clean)
    return out[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]


def _cylinder_shading(u: np.ndarray, light_angle: float, ambient: float) -> np.ndarray:
    """Lambert shading of a vertical cylinder at horizontal position u in -1..1 across it.

    The surface normal at u points at angle asin(u) from the viewer; the light comes from
    ``light_angle`` radians to the right of the viewer and a little from above.
    """
    nx, nz = u, np.sqrt(np.clip(1.0 - u * u, 0.0, 1.0))
    lx, lz = math.sin(light_angle) * 0.95, math.cos(light_angle) * 0.95
    diffuse = np.clip(nx * lx + nz * lz, 0.0, 1.0)
    return ambient + (1.0 - ambient) * diffuse


# ----------------------------------------------------------------------------------- trunks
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
        colour = _hsv(rng.uniform(30, 50), rng.uniform(0.02, 0.08), rng.uniform(0.78, 0.9))
        furrow = _hsv(rng.uniform(10, 30), rng.uniform(0.1, 0.3), rng.uniform(0.08, 0.18))
    elif bark == "smooth":  # cherry-like: reddish or grey-brown, glossy bands
        colour = _hsv(rng.uniform(0, 25), rng.uniform(0.2, 0.45), rng.uniform(0.3, 0.5))
        furrow = _hsv(rng.uniform(0, 25), rng.uniform(0.2, 0.4), rng.uniform(0.15, 0.25))
    elif bark == "plated":  # pine-like: orange-brown plates, dark cracks
        colour = _hsv(rng.uniform(12, 30), rng.uniform(0.35, 0.6), rng.uniform(0.38, 0.58))
        furrow = _hsv(rng.uniform(10, 25), rng.uniform(0.3, 0.5), rng.uniform(0.08, 0.16))
    else:  # furrowed, oak/ash-like: grey to dark brown ridges
        colour = _hsv(rng.uniform(15, 40), rng.uniform(0.08, 0.35), rng.uniform(0.32, 0.55))
        furrow = _hsv(rng.uniform(15, 35), rng.uniform(0.15, 0.35), rng.uniform(0.07, 0.16))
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
    mottle = _noise(rng, shape, (s * 8, s * 4), 3)
    fine = _noise(rng, shape, (3.0, 2.0), 2)
    if recipe.bark == "furrowed":
        # Zero crossings of vertically stretched noise wander like bark fissures.
        n = _noise(rng, shape, (s * 6, s * 1.2), 3, 0.45)
        height = _smoothstep(0.05, 0.9, np.abs(n)) * (0.92 + 0.08 * fine)
        breaks = _smoothstep(1.6, 2.4, _noise(rng, shape, (s * 0.5, s * 2.0), 2))
        height = height * (1.0 - 0.7 * breaks)
    elif recipe.bark == "plated":
        height = _plates(rng, shape, s * 1.6)
        height = height * (0.8 + 0.2 * _smoothstep(-1.5, 1.5, fine))
    elif recipe.bark == "birch":
        height = 0.85 + 0.1 * _smoothstep(-2, 2, fine)
        height = height - 0.75 * _dashes(rng, shape, s, (0.8, 3.0), (0.4, 1.6), density=0.5)
    else:  # smooth, cherry-like: horizontal lenticels and faint peeling bands
        bands = _noise(rng, (h, 1), (s * 1.5, 1.0), 3)[:, :1] * np.ones((1, w), np.float32)
        height = 0.75 + 0.08 * bands + 0.05 * fine
        height = height - 0.45 * _dashes(rng, shape, s * 0.8, (0.5, 1.6), (0.15, 0.4), density=1.2)
    height = np.clip(height, 0.0, 1.0).astype(np.float32)
    tone = 1.0 + 0.12 * mottle
    albedo = dark + (base - dark) * height[..., None]
    if recipe.bark == "birch":  # dark blotches around branch scars
        blot = _smoothstep(1.3, 1.8, _noise(rng, shape, (s * 3, s * 4), 3))
        albedo = albedo * (1.0 - 0.8 * blot[..., None])
    albedo = albedo * tone[..., None]
    for (v, u, size) in recipe.knots:
        _draw_knot(albedo, height, (u + 1.0) / 2.0 * (w - 1), (1.0 - v) * (h - 1), size, dark, rng)
    if recipe.moss > 0:
        moss_colour = np.asarray(_hsv(rng.uniform(70, 100), rng.uniform(0.35, 0.6), rng.uniform(0.3, 0.5)),
                                 np.float32)
        side = np.linspace(-1, 1, w, dtype=np.float32)[None, :] * (1 if rng.random() < 0.5 else -1)
        lower = np.linspace(-0.6, 0.6, h, dtype=np.float32)[:, None]
        cover = _smoothstep(0.2, 1.2, _noise(rng, shape, (s * 3, s * 3), 3) + side + lower) * recipe.moss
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
    crack_px = 1.0 + spacing * 0.06 * (1.0 + 0.8 * _noise(rng, shape, (spacing * 2, spacing), 2))
    flakes = _noise(rng, shape, (spacing * 0.5, spacing * 0.25), 2)
    return _smoothstep(0.0, 1.0, dist / np.maximum(crack_px, 0.5) - 0.3) * shade * (0.9 + 0.1 * flakes)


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
    eye = _smoothstep(1.0, 0.6, d)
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
    wobble = recipe.wobble_px * _noise_1d(rng, h, h / 6.0, 2)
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

    shade = _cylinder_shading(u, recipe.light_angle, recipe.ambient)
    bump = np.gradient(height, axis=1) * math.sin(recipe.light_angle) * 3.0
    occlusion = 0.55 + 0.45 * height  # furrows are in shadow
    ground_ao = 1.0 - 0.25 * np.exp(-(h - 1 - y[:, None]) / (recipe.radius_px * 0.8))
    light = np.clip(shade * occlusion + bump, 0.05, 1.3) * ground_ao
    colour = albedo * light[..., None]
    colour = _top_detail(recipe, colour, y, top_edge)
    return _bgra(colour, alpha)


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
        spikes = np.abs(_noise_1d(rng, n, max(3.0, n / rng.uniform(4, 10)), 3))
        edge = 2.0 + depth * np.clip(spikes / 2.2, 0.0, 1.0)[None, :] * np.ones_like(u)
    return edge.astype(np.float32)


def _top_detail(recipe: TrunkRecipe, colour: np.ndarray, y: np.ndarray, top_edge: np.ndarray) -> np.ndarray:
    """Pale splintered wood along a broken top; the other tops keep their bark colour."""
    if recipe.top != "ragged":
        return colour
    below = y[:, None] - top_edge
    wood = np.asarray(_hsv(30, 0.35, 0.7), np.float32)
    fresh = _smoothstep(recipe.top_depth_px * 0.4 + 3.0, 0.0, below)[..., None] * 0.8
    return colour * (1.0 - fresh) + wood * fresh * np.clip(colour.mean(-1, keepdims=True) * 2.2, 0.4, 1.0)


# ------------------------------------------------------------------------------ backgrounds
@dataclass(frozen=True)
class ForestRecipe:
    """Every random choice of one forest background (pixels, BGR colours in 0..1)."""

    width: int
    height: int
    horizon: float                  # fraction of the height
    sky_top: tuple[float, float, float]
    sky_horizon: tuple[float, float, float]
    cloud_cover: float
    treeline_colour: tuple[float, float, float]
    treeline_height: float          # fraction of the height above the horizon
    haze: float
    n_far_trunks: int
    canopy_colour: tuple[float, float, float]
    canopy_cover: float             # how far down the overhead canopy reaches, fraction
    grass_colour: tuple[float, float, float]
    soil_colour: tuple[float, float, float]
    soil_fraction: float
    shadow_strength: float
    gain: float
    warmth: float                   # > 0 warm (evening), < 0 cool
    vignette: float
    texture_seed: int


def sample_forest(rng: np.random.Generator) -> ForestRecipe:
    """Draw a forest/orchard scene: clear to overcast, summer to autumn, noon to evening."""
    width, height = BACKGROUND_SIZES[int(rng.integers(len(BACKGROUND_SIZES)))]
    overcast = rng.random() < 0.4
    if overcast:
        grey = rng.uniform(0.65, 0.85)
        sky_top, sky_horizon = _hsv(210, 0.08, grey), _hsv(210, 0.04, min(1.0, grey + 0.1))
    else:
        sky_top = _hsv(rng.uniform(200, 225), rng.uniform(0.35, 0.6), rng.uniform(0.75, 0.95))
        sky_horizon = _hsv(rng.uniform(195, 215), rng.uniform(0.08, 0.2), rng.uniform(0.88, 0.98))
    autumn = rng.random() < 0.3
    leaf_hue = rng.uniform(35, 60) if autumn else rng.uniform(75, 120)
    return ForestRecipe(
        width=width, height=height, horizon=float(rng.uniform(0.28, 0.6)),
        sky_top=sky_top, sky_horizon=sky_horizon, cloud_cover=float(rng.uniform(0.0, 0.7) if not overcast else 0.0),
        treeline_colour=_hsv(leaf_hue + rng.uniform(-10, 10), rng.uniform(0.3, 0.6), rng.uniform(0.2, 0.4)),
        treeline_height=float(rng.uniform(0.08, 0.3)), haze=float(rng.uniform(0.15, 0.5)),
        n_far_trunks=int(rng.integers(4, 30)),
        canopy_colour=_hsv(leaf_hue, rng.uniform(0.45, 0.75), rng.uniform(0.18, 0.4)),
        canopy_cover=float(rng.uniform(0.08, 0.4) if rng.random() < 0.6 else 0.0),
        grass_colour=_hsv(rng.uniform(60, 100) if not autumn else rng.uniform(40, 70),
                          rng.uniform(0.35, 0.65), rng.uniform(0.3, 0.55)),
        soil_colour=_hsv(rng.uniform(20, 35), rng.uniform(0.3, 0.55), rng.uniform(0.22, 0.4)),
        soil_fraction=float(rng.uniform(0.1, 0.8)), shadow_strength=float(rng.uniform(0.0, 0.45)),
        gain=float(rng.uniform(0.75, 1.15)), warmth=float(rng.uniform(-0.06, 0.1)),
        vignette=float(rng.uniform(0.0, 0.35)), texture_seed=int(rng.integers(2 ** 31)),
    )


def render_forest(recipe: ForestRecipe) -> np.ndarray:
    """Render one background.

    Args:
        recipe: from ``sample_forest``.

    Returns:
        (height, width, 3) uint8 BGR image.
    """
    rng = np.random.default_rng(recipe.texture_seed)
    h, w = recipe.height, recipe.width
    yy = np.linspace(0.0, 1.0, h, dtype=np.float32)[:, None]
    rows = np.arange(h, dtype=np.float32)[:, None]
    horizon_px = recipe.horizon * h
    haze_colour = np.asarray(recipe.sky_horizon, np.float32)

    # Sky: gradient and clouds.
    frac = np.clip(yy / max(recipe.horizon, 1e-3), 0.0, 1.0)[..., None]
    image = np.asarray(recipe.sky_top, np.float32) * (1 - frac) + haze_colour * frac
    image = np.broadcast_to(image, (h, w, 3)).copy()
    if recipe.cloud_cover > 0:
        clouds = _smoothstep(1.0 - recipe.cloud_cover * 1.5, 1.8, _noise(rng, (h, w), (h / 4, w / 3), 5))
        image = image + (0.97 - image) * clouds[..., None] * 0.85

    # Two rows of tree crowns, the far one hazier, and distant trunks under the near one.
    near_profile = None
    for layer, (height_scale, haze) in enumerate(((0.7, recipe.haze * 1.6), (1.0, recipe.haze))):
        profile = _crown_profile(rng, w, horizon_px + 2, recipe.treeline_height * h * height_scale)
        mask = np.clip(rows - profile[None, :], 0.0, 1.0)
        foliage = _noise(rng, (h, w), (14, 14), 3)
        colour = np.asarray(recipe.treeline_colour, np.float32) * (0.8 + 0.2 * layer + 0.22 * foliage[..., None])
        colour = colour + (haze_colour - colour) * min(0.9, haze)
        image = image * (1 - mask[..., None]) + colour * mask[..., None]
        image = cv2.GaussianBlur(image, (0, 0), 1.2 - 0.5 * layer)
        near_profile = profile
    # The understory under the near crowns lies in shade.
    under = _smoothstep(0.0, 1.0, (rows - near_profile[None, :]) / np.maximum(horizon_px - near_profile[None, :], 1.0))
    image = image * (1.0 - 0.35 * under * (rows <= horizon_px + 2))[..., None]
    trunks = np.zeros((h, w), np.float32)
    for _ in range(recipe.n_far_trunks):
        x = float(rng.uniform(0, w))
        base = horizon_px + rng.uniform(0.0, 0.06) * h
        thick = max(2, int(rng.uniform(0.003, 0.01) * w * (1.0 + 8.0 * (base - horizon_px) / h)))
        crown = near_profile[int(np.clip(x, 0, w - 1))]
        top = crown + rng.uniform(0.15, 0.5) * (base - crown)
        cv2.line(trunks, (int(x), int(top)), (int(x + rng.normal(0, 3)), int(base)), float(rng.uniform(0.45, 0.85)),
                 thick, cv2.LINE_AA)
    trunks = cv2.GaussianBlur(trunks, (0, 0), float(rng.uniform(1.2, 2.5)))
    trunk_col = np.asarray(_hsv(rng.uniform(15, 35), 0.25, 0.12), np.float32)
    trunk_col = trunk_col + (haze_colour - trunk_col) * recipe.haze * 0.45

    # Ground in perspective: patches of grass and leaf litter and the dappled shadows live on
    # the ground plane, so they flatten towards the horizon; blade detail grows near the camera.
    depth = np.clip((rows - horizon_px) / max(1.0, h - horizon_px), 0.0, 1.0)  # 0 far, 1 near
    plane_u, plane_v = _ground_plane_maps(w, h, horizon_px)
    plane = (512, 512)
    # Texture far away averages out (it would alias into streaks): fade it towards the horizon.
    fade = _smoothstep(0.0, 0.12, depth)
    patches = _remap(_noise(rng, plane, (110, 110), 4), plane_u, plane_v) * fade
    mix = _smoothstep(-0.9, 0.9, patches + (recipe.soil_fraction - 0.5) * 2.5)
    ground = (np.asarray(recipe.grass_colour, np.float32) * (1 - mix[..., None])
              + np.asarray(recipe.soil_colour, np.float32) * mix[..., None])
    ground = ground * (1.0 + 0.1 * fade * _remap(_noise(rng, plane, (30, 30), 3), plane_u, plane_v))[..., None]
    near_detail = _noise(rng, (h, w), (9, 2.5), 3)   # grass blades, vertical-ish
    far_detail = _noise(rng, (h, w), (1.5, 3), 2)
    detail = far_detail * (1 - depth) + near_detail * depth
    ground = ground * (1.0 + (0.08 + 0.2 * depth[..., None]) * detail[..., None])
    if recipe.shadow_strength > 0:
        dapple = _smoothstep(-0.3, 0.6, _remap(_noise(rng, plane, (70, 70), 4), plane_u, plane_v)) * fade
        ground = ground * (1.0 - recipe.shadow_strength * dapple)[..., None]
    ground = ground + (haze_colour - ground) * (recipe.haze * 0.5 * (1 - depth[..., None]) ** 4)
    ground_mask = np.clip((rows - horizon_px) / 1.5, 0.0, 1.0)
    image = image * (1 - ground_mask[..., None]) + ground * ground_mask[..., None]
    image = image * (1 - trunks[..., None]) + trunk_col * trunks[..., None]  # they stand on the ground

    # Overhead canopy hanging in from the top of the frame.
    if recipe.canopy_cover > 0.05:
        reach = 1.0 - yy / recipe.canopy_cover
        leaves = _noise(rng, (h, w), (40, 40), 5, 0.6) + 2.5 * reach - 0.6
        cover = cv2.GaussianBlur(_smoothstep(0.0, 0.5, leaves), (0, 0), 1.0)
        leaf_tone = 1.0 + 0.3 * _noise(rng, (h, w), (5, 5), 2) + 0.25 * np.clip(leaves - 1.0, -1.0, 1.0)
        leaf_col = np.asarray(recipe.canopy_colour, np.float32) * leaf_tone[..., None]
        image = image * (1 - cover[..., None]) + leaf_col * cover[..., None]

    # Lighting: exposure, colour temperature, vignette and sensor noise.
    xx = np.linspace(-1.0, 1.0, w, dtype=np.float32)[None, :]
    vignette = recipe.gain * (1.0 - recipe.vignette * 0.5 * (xx ** 2 + ((yy - 0.5) * 2.0) ** 2))
    tint = np.asarray([1.0 - recipe.warmth, 1.0, 1.0 + recipe.warmth], np.float32)
    image = image * vignette[..., None] * tint
    image += 0.008 * rng.standard_normal(image.shape, dtype=np.float32)
    return _to_uint8(cv2.GaussianBlur(image.astype(np.float32), (0, 0), 0.5))


def _crown_profile(rng: np.random.Generator, width: int, base_px: float, height_px: float) -> np.ndarray:
    """Top edge (image row per column) of a row of tree crowns standing on ``base_px``."""
    xs = np.arange(width, dtype=np.float32)
    top = np.zeros(width, np.float32)
    x = float(rng.uniform(-40, 0))
    while x < width + 40:
        radius = float(rng.uniform(0.04, 0.12) * width)
        crown = rng.uniform(0.45, 1.0) * height_px * np.sqrt(np.clip(1.0 - ((xs - x) / radius) ** 2, 0.0, 1.0))
        top = np.maximum(top, crown)
        x += radius * rng.uniform(0.6, 1.3)
    leafy = 0.04 * height_px * _noise_1d(rng, width, 5.0, 3)
    return base_px - top - leafy


def _ground_plane_maps(width: int, height: int, horizon_px: float, plane: int = 512):
    """Remap coordinates into a ``plane`` x ``plane`` texture lying on the ground.

    Row y below the horizon sees the ground at distance proportional to 1/(y - horizon); the
    texture repeats (reflected) beyond its extent, and rows above the horizon map to the far end.
    """
    rows = np.arange(height, dtype=np.float32)[:, None]
    cols = np.arange(width, dtype=np.float32)[None, :]
    below = np.maximum(rows - horizon_px, 0.5)
    dist = (height - horizon_px) / below  # 1 at the bottom row, large near the horizon
    dist = np.minimum(dist, 60.0)
    u = (cols - width / 2.0) / width * dist * plane * 0.6 + plane / 2.0
    v = plane - dist * plane * 0.25
    return u.astype(np.float32), np.broadcast_to(v, u.shape).astype(np.float32)


def _remap(texture: np.ndarray, map_u: np.ndarray, map_v: np.ndarray) -> np.ndarray:
    return cv2.remap(texture, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)


# ------------------------------------------------------------------------------ distractors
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
        colour = _hsv(hue, rng.uniform(0.05, 0.6), rng.uniform(0.3, 0.8))
        colour2 = _hsv(25, 0.6, 0.35)  # rust/dirt
        count = int(rng.integers(0, 7))
    elif kind == "post":  # wooden fence post: straight, smooth grain, sawn top
        height = int(rng.integers(400, 850))
        width = int(height * rng.uniform(0.06, 0.16))
        colour = _hsv(rng.uniform(20, 40), rng.uniform(0.15, 0.5), rng.uniform(0.3, 0.6))
        colour2 = _hsv(25, 0.3, 0.2)
        count = int(rng.integers(0, 3))  # painted bands
    elif kind == "pole":  # metal or concrete pole
        height = int(rng.integers(600, 1000))
        width = int(height * rng.uniform(0.03, 0.07))
        colour = _hsv(float(rng.choice([0.0, 120.0, 30.0])), rng.uniform(0.0, 0.35), rng.uniform(0.35, 0.8))
        colour2 = _hsv(0, 0.0, 0.9)
        count = int(rng.integers(0, 3))
    elif kind == "woodpile":  # logs seen end-on, stacked
        height = int(rng.integers(200, 420))
        width = int(height * rng.uniform(1.2, 2.2))
        colour = _hsv(rng.uniform(25, 40), rng.uniform(0.3, 0.5), rng.uniform(0.55, 0.75))
        colour2 = _hsv(rng.uniform(15, 30), rng.uniform(0.2, 0.4), rng.uniform(0.2, 0.35))
        count = int(rng.integers(3, 6))  # rows
    elif kind == "rock":
        height = int(rng.integers(150, 400))
        width = int(height * rng.uniform(1.0, 2.0))
        colour = _hsv(rng.uniform(20, 60), rng.uniform(0.0, 0.15), rng.uniform(0.35, 0.65))
        colour2 = _hsv(90, 0.4, 0.3)  # lichen
        count = int(rng.integers(5, 12))
    else:  # bush
        height = int(rng.integers(200, 500))
        width = int(height * rng.uniform(0.9, 1.8))
        colour = _hsv(rng.uniform(75, 130), rng.uniform(0.4, 0.75), rng.uniform(0.2, 0.45))
        colour2 = _hsv(rng.uniform(60, 100), rng.uniform(0.4, 0.7), rng.uniform(0.45, 0.65))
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
    return _bgra(colour, alpha)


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
    shade = _cylinder_shading(u, recipe.light_angle, recipe.ambient)
    nz = np.sqrt(np.clip(1 - u * u, 0, 1))
    spec = np.clip(u * math.sin(recipe.light_angle * 0.5) + nz * math.cos(recipe.light_angle * 0.5), 0, 1) ** 30
    ribs = np.zeros_like(yy)
    for k in range(recipe.count):  # corrugation ribs / barrel hoops
        y_rib = (k + 1) / (recipe.count + 1) * yy.shape[0]
        ribs += np.exp(-((yy - y_rib - recipe.view_tilt * w / 2 * nz) / 3.0) ** 2)
    dirt = _smoothstep(0.5, 2.0, _noise(rng, yy.shape, (40, 25), 4)) * 0.5
    dirt = dirt + 0.4 * np.exp(-(yy.shape[0] - yy) / (h * 0.12))
    albedo = base + (np.asarray(recipe.colour2, np.float32) - base) * np.clip(dirt, 0, 0.8)[..., None]
    colour = albedo * (shade * (1.0 - 0.3 * ribs))[..., None] + 0.5 * spec[..., None]
    lid_col = base * (recipe.ambient + 0.45)
    colour = colour * (1 - lid[..., None]) + lid_col * lid[..., None]
    return colour, alpha


def _render_post(recipe, rng):
    h, w = recipe.height_px, recipe.width_px
    u, yy, alpha, lid = _cylinder_frame(h, w, recipe.view_tilt * 0.6, top_visible=True)
    grain = _noise(rng, yy.shape, (60, 1.5), 3)
    cracks = _smoothstep(2.0, 2.8, np.abs(_noise(rng, yy.shape, (150, 2), 2)))
    base = np.asarray(recipe.colour, np.float32)
    albedo = base * (1.0 + 0.08 * grain[..., None]) * (1.0 - 0.5 * cracks[..., None])
    for _ in range(recipe.count):  # a painted band
        y0 = rng.uniform(0.1, 0.5) * h
        band = (np.abs(yy - y0) < rng.uniform(8, 25)).astype(np.float32)
        albedo = albedo * (1 - band[..., None]) + np.asarray(_hsv(rng.uniform(0, 360), 0.7, 0.8), np.float32) * band[..., None]
    weather = 0.25 * np.exp(-(yy.shape[0] - yy) / (h * 0.15))  # damp, darker near the ground
    colour = albedo * (_cylinder_shading(u, recipe.light_angle, recipe.ambient) * (1 - weather))[..., None]
    end_grain = base * 1.25 * (0.9 + 0.1 * np.cos(np.sqrt(u ** 2 + 0.0) * 20))[..., None]
    colour = colour * (1 - lid[..., None]) + end_grain * lid[..., None]
    return colour, alpha


def _render_pole(recipe, rng):
    h, w = recipe.height_px, recipe.width_px
    u, yy, alpha, _ = _cylinder_frame(h, w, recipe.view_tilt * 0.3, top_visible=False)
    base = np.asarray(recipe.colour, np.float32)
    shade = _cylinder_shading(u, recipe.light_angle, recipe.ambient)
    nz = np.sqrt(np.clip(1 - u * u, 0, 1))
    spec = np.clip(u * math.sin(recipe.light_angle * 0.5) + nz * math.cos(recipe.light_angle * 0.5), 0, 1) ** 20
    stains = 1.0 + 0.06 * _noise(rng, yy.shape, (30, 30), 3)
    albedo = base * stains[..., None]
    for k in range(recipe.count):  # reflective stripes
        y0 = (0.3 + 0.15 * k) * h
        band = _smoothstep(0.5, -0.5, np.abs(yy - y0) - 12)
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
            bark_rim = _smoothstep(0.82, 0.92, rel)[..., None]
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
    colour = colour * (1.0 + 0.08 * _noise(rng, (h, w), (6, 6), 2))[..., None]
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
    radius = radius / radius.max() * (1.0 + roughness * _noise(rng, (h, w), (8, 8), 2))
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
    grain = _noise(rng, (h, w), (12, 12), 4)
    cracks = _smoothstep(0.08, 0.0, np.abs(_noise(rng, (h, w), (40, 40), 3))) * 0.5
    lichen = _smoothstep(1.0, 1.8, _noise(rng, (h, w), (20, 20), 3))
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
    edge_holes = _smoothstep(0.75, 1.0, rho) * (leaves < 0.35)
    alpha = alpha * (1 - edge_holes)
    depth = np.clip(rho, 0, 1)
    light = recipe.ambient + (1 - recipe.ambient) * np.clip(0.5 + 0.5 * ey + 0.3 * ex * math.sin(recipe.light_angle), 0, 1)
    base, lit = np.asarray(recipe.colour, np.float32), np.asarray(recipe.colour2, np.float32)
    albedo = base + (lit - base) * (leaves * (0.4 + 0.6 * depth))[..., None]
    return albedo * light[..., None], alpha


# ---------------------------------------------------------------------------------- the set
def asset_set(seed: int = 0, trunks: int = DEFAULT_COUNTS["trunks"],
              backgrounds: int = DEFAULT_COUNTS["backgrounds"],
              distractors: int = DEFAULT_COUNTS["distractors"]) -> Iterator[tuple[str, np.ndarray]]:
    """Every asset of the default set as (relative path, image array), in a fixed order.

    Paths: ``foregrounds/trunk/trunk_NNN.png`` (BGRA), ``backgrounds/forest_NNN.jpg`` (BGR),
    ``distractors/<kind>_NNN.png`` (BGRA), in the ``FOLDERS`` of their kind. Asset k of a kind
    depends only on ``(seed, k)``.

    Raises:
        ValueError: a negative seed or count.
    """
    if int(seed) < 0:
        raise ValueError(f"seed {seed}: expected an integer >= 0")
    for name, n in (("trunks", trunks), ("backgrounds", backgrounds), ("distractors", distractors)):
        if n < 0:
            raise ValueError(f"number of {name} {n}: expected >= 0")
    return _render_set(seed, trunks, backgrounds, distractors)


def _render_set(seed: int, trunks: int, backgrounds: int, distractors: int) -> Iterator[tuple[str, np.ndarray]]:
    for k in range(trunks):
        yield f"foregrounds/trunk/trunk_{k:03d}.png", render_trunk(sample_trunk(asset_rng(seed, "trunk", k)))
    for k in range(backgrounds):
        recipe = sample_forest(asset_rng(seed, "background", k))
        yield f"backgrounds/forest_{k:03d}.jpg", render_forest(recipe)
    for k in range(distractors):
        kind = DISTRACTOR_KINDS[k % len(DISTRACTOR_KINDS)]
        recipe = sample_distractor(asset_rng(seed, "distractor", k), kind)
        yield f"distractors/{kind}_{k:03d}.png", render_distractor(recipe)
