"""Procedural forest backgrounds: ``sample_forest`` draws a ``ForestRecipe``, ``render_forest`` draws it.

(H, W, 3) uint8 BGR forest scenes of varied sizes: sky, hazy tree line, distant blurred trunks,
overhead canopy, grass/leaf-litter ground with perspective, dappled shadows, lighting and colour
variation.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .texture import hsv, noise, noise_1d, smoothstep, to_uint8

BACKGROUND_SIZES = ((1024, 768), (1024, 1024), (1280, 720), (960, 720), (1152, 864),
                    (768, 1024), (1200, 800), (1024, 576))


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
        sky_top, sky_horizon = hsv(210, 0.08, grey), hsv(210, 0.04, min(1.0, grey + 0.1))
    else:
        sky_top = hsv(rng.uniform(200, 225), rng.uniform(0.35, 0.6), rng.uniform(0.75, 0.95))
        sky_horizon = hsv(rng.uniform(195, 215), rng.uniform(0.08, 0.2), rng.uniform(0.88, 0.98))
    autumn = rng.random() < 0.3
    leaf_hue = rng.uniform(35, 60) if autumn else rng.uniform(75, 120)
    return ForestRecipe(
        width=width, height=height, horizon=float(rng.uniform(0.28, 0.6)),
        sky_top=sky_top, sky_horizon=sky_horizon, cloud_cover=float(rng.uniform(0.0, 0.7) if not overcast else 0.0),
        treeline_colour=hsv(leaf_hue + rng.uniform(-10, 10), rng.uniform(0.3, 0.6), rng.uniform(0.2, 0.4)),
        treeline_height=float(rng.uniform(0.08, 0.3)), haze=float(rng.uniform(0.15, 0.5)),
        n_far_trunks=int(rng.integers(4, 30)),
        canopy_colour=hsv(leaf_hue, rng.uniform(0.45, 0.75), rng.uniform(0.18, 0.4)),
        canopy_cover=float(rng.uniform(0.08, 0.4) if rng.random() < 0.6 else 0.0),
        grass_colour=hsv(rng.uniform(60, 100) if not autumn else rng.uniform(40, 70),
                          rng.uniform(0.35, 0.65), rng.uniform(0.3, 0.55)),
        soil_colour=hsv(rng.uniform(20, 35), rng.uniform(0.3, 0.55), rng.uniform(0.22, 0.4)),
        soil_fraction=float(rng.uniform(0.1, 0.8)), shadow_strength=float(rng.uniform(0.0, 0.45)),
        gain=float(rng.uniform(0.75, 1.15)), warmth=float(rng.uniform(-0.06, 0.1)),
        vignette=float(rng.uniform(0.0, 0.35)), texture_seed=int(rng.integers(2 ** 31)),
    )


def render_forest(recipe: ForestRecipe) -> np.ndarray:
    """Render one background: sky, tree line, distant trunks, ground, canopy, then the lighting.

    Args:
        recipe: from ``sample_forest``.

    Returns:
        (height, width, 3) uint8 BGR image.
    """
    rng = np.random.default_rng(recipe.texture_seed)  # drawn from in the order of the layers
    h = recipe.height
    rows = np.arange(h, dtype=np.float32)[:, None]
    horizon_px = recipe.horizon * h
    haze_colour = np.asarray(recipe.sky_horizon, np.float32)
    image = _sky(recipe, rng, haze_colour)
    image, near_profile = _tree_line(recipe, rng, image, rows, horizon_px, haze_colour)
    trunks, trunk_col = _far_trunks(recipe, rng, near_profile, horizon_px, haze_colour)
    ground = _ground(recipe, rng, rows, horizon_px, haze_colour)
    ground_mask = np.clip((rows - horizon_px) / 1.5, 0.0, 1.0)
    image = image * (1 - ground_mask[..., None]) + ground * ground_mask[..., None]
    image = image * (1 - trunks[..., None]) + trunk_col * trunks[..., None]  # they stand on the ground
    image = _canopy(recipe, rng, image)
    return _lighting(recipe, rng, image)


def _sky(recipe: ForestRecipe, rng: np.random.Generator, haze_colour: np.ndarray) -> np.ndarray:
    """Sky: gradient and clouds, (H, W, 3) float BGR."""
    h, w = recipe.height, recipe.width
    yy = np.linspace(0.0, 1.0, h, dtype=np.float32)[:, None]
    frac = np.clip(yy / max(recipe.horizon, 1e-3), 0.0, 1.0)[..., None]
    image = np.asarray(recipe.sky_top, np.float32) * (1 - frac) + haze_colour * frac
    image = np.broadcast_to(image, (h, w, 3)).copy()
    if recipe.cloud_cover > 0:
        clouds = smoothstep(1.0 - recipe.cloud_cover * 1.5, 1.8, noise(rng, (h, w), (h / 4, w / 3), 5))
        image = image + (0.97 - image) * clouds[..., None] * 0.85
    return image


def _tree_line(recipe: ForestRecipe, rng: np.random.Generator, image: np.ndarray, rows: np.ndarray,
               horizon_px: float, haze_colour: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two rows of tree crowns, the far one hazier, and the shaded understory under the near one.

    Returns:
        The image and the near crowns' top edge (image row per column).
    """
    h, w = recipe.height, recipe.width
    near_profile = None
    for layer, (height_scale, haze) in enumerate(((0.7, recipe.haze * 1.6), (1.0, recipe.haze))):
        profile = _crown_profile(rng, w, horizon_px + 2, recipe.treeline_height * h * height_scale)
        mask = np.clip(rows - profile[None, :], 0.0, 1.0)
        foliage = noise(rng, (h, w), (14, 14), 3)
        colour = np.asarray(recipe.treeline_colour, np.float32) * (0.8 + 0.2 * layer + 0.22 * foliage[..., None])
        colour = colour + (haze_colour - colour) * min(0.9, haze)
        image = image * (1 - mask[..., None]) + colour * mask[..., None]
        image = cv2.GaussianBlur(image, (0, 0), 1.2 - 0.5 * layer)
        near_profile = profile
    under = smoothstep(0.0, 1.0, (rows - near_profile[None, :]) / np.maximum(horizon_px - near_profile[None, :], 1.0))
    image = image * (1.0 - 0.35 * under * (rows <= horizon_px + 2))[..., None]
    return image, near_profile


def _far_trunks(recipe: ForestRecipe, rng: np.random.Generator, near_profile: np.ndarray, horizon_px: float,
                haze_colour: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distant trunks under the near crowns: (H, W) float coverage and their hazy BGR colour."""
    h, w = recipe.height, recipe.width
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
    trunk_col = np.asarray(hsv(rng.uniform(15, 35), 0.25, 0.12), np.float32)
    trunk_col = trunk_col + (haze_colour - trunk_col) * recipe.haze * 0.45
    return trunks, trunk_col


def _ground(recipe: ForestRecipe, rng: np.random.Generator, rows: np.ndarray, horizon_px: float,
            haze_colour: np.ndarray) -> np.ndarray:
    """The ground in perspective, (H, W, 3) float BGR (meant for the rows below the horizon).

    Patches of grass and leaf litter and the dappled shadows live on the ground plane, so they
    flatten towards the horizon; blade detail grows near the camera.
    """
    h, w = recipe.height, recipe.width
    depth = np.clip((rows - horizon_px) / max(1.0, h - horizon_px), 0.0, 1.0)  # 0 far, 1 near
    plane_u, plane_v = _ground_plane_maps(w, h, horizon_px)
    plane = (512, 512)
    # Texture far away averages out (it would alias into streaks): fade it towards the horizon.
    fade = smoothstep(0.0, 0.12, depth)
    patches = _remap(noise(rng, plane, (110, 110), 4), plane_u, plane_v) * fade
    mix = smoothstep(-0.9, 0.9, patches + (recipe.soil_fraction - 0.5) * 2.5)
    ground = (np.asarray(recipe.grass_colour, np.float32) * (1 - mix[..., None])
              + np.asarray(recipe.soil_colour, np.float32) * mix[..., None])
    ground = ground * (1.0 + 0.1 * fade * _remap(noise(rng, plane, (30, 30), 3), plane_u, plane_v))[..., None]
    near_detail = noise(rng, (h, w), (9, 2.5), 3)   # grass blades, vertical-ish
    far_detail = noise(rng, (h, w), (1.5, 3), 2)
    detail = far_detail * (1 - depth) + near_detail * depth
    ground = ground * (1.0 + (0.08 + 0.2 * depth[..., None]) * detail[..., None])
    if recipe.shadow_strength > 0:
        dapple = smoothstep(-0.3, 0.6, _remap(noise(rng, plane, (70, 70), 4), plane_u, plane_v)) * fade
        ground = ground * (1.0 - recipe.shadow_strength * dapple)[..., None]
    return ground + (haze_colour - ground) * (recipe.haze * 0.5 * (1 - depth[..., None]) ** 4)


def _canopy(recipe: ForestRecipe, rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """Overhead canopy hanging in from the top of the frame (none below ``canopy_cover`` 0.05)."""
    if recipe.canopy_cover <= 0.05:
        return image
    h, w = recipe.height, recipe.width
    yy = np.linspace(0.0, 1.0, h, dtype=np.float32)[:, None]
    reach = 1.0 - yy / recipe.canopy_cover
    leaves = noise(rng, (h, w), (40, 40), 5, 0.6) + 2.5 * reach - 0.6
    cover = cv2.GaussianBlur(smoothstep(0.0, 0.5, leaves), (0, 0), 1.0)
    leaf_tone = 1.0 + 0.3 * noise(rng, (h, w), (5, 5), 2) + 0.25 * np.clip(leaves - 1.0, -1.0, 1.0)
    leaf_col = np.asarray(recipe.canopy_colour, np.float32) * leaf_tone[..., None]
    return image * (1 - cover[..., None]) + leaf_col * cover[..., None]


def _lighting(recipe: ForestRecipe, rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """Exposure, colour temperature, vignette and sensor noise; the uint8 BGR image."""
    h, w = recipe.height, recipe.width
    yy = np.linspace(0.0, 1.0, h, dtype=np.float32)[:, None]
    xx = np.linspace(-1.0, 1.0, w, dtype=np.float32)[None, :]
    vignette = recipe.gain * (1.0 - recipe.vignette * 0.5 * (xx ** 2 + ((yy - 0.5) * 2.0) ** 2))
    tint = np.asarray([1.0 - recipe.warmth, 1.0, 1.0 + recipe.warmth], np.float32)
    image = image * vignette[..., None] * tint
    image += 0.008 * rng.standard_normal(image.shape, dtype=np.float32)
    return to_uint8(cv2.GaussianBlur(image.astype(np.float32), (0, 0), 0.5))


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
    leafy = 0.04 * height_px * noise_1d(rng, width, 5.0, 3)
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
