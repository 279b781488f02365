"""Ray-cast stereo scenes with exact geometry, for tests and benchmarks of the stereo pipeline.

A scene is a few textured primitives in the world frame (x right, y down, z forward, metres):
planes (the ground, a far wall, flat "billboard" trunks like synthgen's pasted cutouts) and
vertical cylinders (round trunks). ``render_view`` casts one ray per pixel of a pinhole camera
with optional lens distortion, so a pair rendered from two cameras is geometrically exact: on a
rectified rig the left view's disparity is f * B / Z everywhere, and a distorted, rotated rig
gives raw images whose calibration is known exactly.

This is not synthgen (which composites photographs); it is a measuring instrument for stereo:
what depth error does a rig of this focal length and baseline give with a preset, at 2-15 m?

    rig = synthetic.rectified_rig((1982, 1218), focal_px=991.0, baseline_m=0.12)  # or raw_rig(...)
    scene = synthetic.forest_scene(np.random.default_rng(0), focal_px=991.0, depth_range_m=(2.0, 15.0))
    left, right = synthetic.render_pair(scene, rig)
    # left.image, right.image: the BGR pair; rig.calibration: its calibration; left.depth_m: exact
    # depth per pixel; left.object_id == trunk.object_index: each trunk's visible mask.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from synthloc.stereo_geometry import StereoGeometry, rectified_calib_yaml

from .calib import StereoCalibration, from_mapping

TEXTURE_SIZE = 256


@dataclass(frozen=True)
class Plane:
    """A textured plane, optionally bounded to a rectangle in its own (u, v) coordinates.

    Attributes:
        point: (3,) a point on the plane (the origin of u, v), metres.
        normal: (3,) plane normal.
        u_axis: (3,) first texture axis (in the plane); v = normal x u.
        texel_m: size of one texel in metres.
        bounds_uv: (u0, u1, v0, v1) in metres, or None for an infinite plane.
        texture_seed: seed of the object's procedural texture.
        contrast: texture contrast about its mean (1 = full; a road's asphalt is about 0.2).
    """

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    u_axis: tuple[float, float, float]
    texel_m: float
    bounds_uv: tuple[float, float, float, float] | None = None
    texture_seed: int = 0
    contrast: float = 1.0


@dataclass(frozen=True)
class Cylinder:
    """A vertical textured cylinder (a round trunk) standing between two heights.

    Attributes:
        centre_xz: (x, z) of the axis, metres.
        radius_m: radius in metres.
        y_top, y_bottom: vertical extent (y down, so y_top < y_bottom), metres.
        texel_m: texel size in metres.
        texture_seed: seed of the texture.
        contrast: texture contrast about its mean (1 = full).
    """

    centre_xz: tuple[float, float]
    radius_m: float
    y_top: float
    y_bottom: float
    texel_m: float
    texture_seed: int = 0
    contrast: float = 1.0


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with OpenCV distortion: x_cam = R @ (X_world - centre).

    Attributes:
        K: (3, 3) camera matrix; D: distortion coefficients; R: (3, 3) world -> camera rotation;
        centre: (3,) optical centre in the world frame; size: (width, height) in pixels.
    """

    K: np.ndarray
    D: np.ndarray
    R: np.ndarray
    centre: np.ndarray
    size: tuple[int, int]


@dataclass(frozen=True, eq=False)
class View:
    """A rendered view: (H, W, 3) uint8 BGR ``image``, (H, W) float64 ``depth_m`` (camera z,
    inf where no object), (H, W) int32 ``object_id`` (index into the scene's objects, -1 none)."""

    image: np.ndarray
    depth_m: np.ndarray
    object_id: np.ndarray


@functools.lru_cache(maxsize=64)
def texture(seed: int, size: int = TEXTURE_SIZE) -> np.ndarray:
    """A periodic multi-octave colour noise texture, (size, size, 3) float32 in 0..255."""
    rng = np.random.default_rng(seed)
    out = np.zeros((size, size), np.float32)
    for octave, weight in ((4, 1.0), (16, 0.6), (64, 0.4), (size, 0.25)):
        noise = rng.random((octave, octave)).astype(np.float32)
        tiled = np.tile(noise, (3, 3))  # resize a 3x3 tiling and keep the middle: seamless wrap
        big = cv2.resize(tiled, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)[size:2 * size, size:2 * size]
        out += weight * big
    out = (out - out.min()) / max(1e-6, float(np.ptp(out)))
    tint = 0.5 + 0.5 * rng.random(3).astype(np.float32)
    return np.clip(out[..., None] * 255.0 * tint + 20.0 * rng.random(3).astype(np.float32), 0, 255)


def camera_rays(camera: Camera) -> np.ndarray:
    """(H, W, 3) world-frame ray directions (not normalised) of every pixel centre."""
    w, h = camera.size
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pixels = np.stack([xs, ys], -1).reshape(-1, 1, 2)
    normalised = cv2.undistortPoints(pixels, np.asarray(camera.K, np.float64), np.asarray(camera.D, np.float64))
    rays_cam = np.concatenate([normalised.reshape(-1, 2), np.ones((w * h, 1))], 1)
    return (rays_cam @ np.asarray(camera.R, np.float64)).reshape(h, w, 3)  # R^T applied to row vectors


def _hit_plane(plane: Plane, origin: np.ndarray, rays: np.ndarray):
    n = np.asarray(plane.normal, np.float64)
    p0 = np.asarray(plane.point, np.float64)
    u_axis = np.asarray(plane.u_axis, np.float64)
    v_axis = np.cross(n, u_axis)
    denom = rays @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((p0 - origin) @ n) / denom
    t = np.where(np.abs(denom) > 1e-12, t, np.inf)
    with np.errstate(invalid="ignore"):  # inf * 0 where a ray misses: NaN, then not "ok" below
        hit = origin + t[..., None] * rays
    u, v = (hit - p0) @ u_axis, (hit - p0) @ v_axis
    ok = t > 1e-6
    if plane.bounds_uv is not None:
        u0, u1, v0, v1 = plane.bounds_uv
        ok &= (u >= u0) & (u <= u1) & (v >= v0) & (v <= v1)
    return np.where(ok, t, np.inf), u, v


def _hit_cylinder(cyl: Cylinder, origin: np.ndarray, rays: np.ndarray):
    cx, cz = cyl.centre_xz
    ox, oz = origin[0] - cx, origin[2] - cz
    dx, dz = rays[..., 0], rays[..., 2]
    a = dx * dx + dz * dz
    b = 2.0 * (ox * dx + oz * dz)
    c = ox * ox + oz * oz - cyl.radius_m ** 2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)  # the near side: the camera is outside the cylinder
    y = origin[1] + t * rays[..., 1]
    ok = (disc >= 0) & (t > 1e-6) & (y >= cyl.y_top) & (y <= cyl.y_bottom)
    px, pz = ox + t * dx, oz + t * dz
    u = cyl.radius_m * np.arctan2(px, -pz)
    return np.where(ok, t, np.inf), u, y


def _corners(obj) -> np.ndarray | None:
    """(8, 3) world corners bounding a finite object, None for an infinite plane."""
    if isinstance(obj, Cylinder):
        (cx, cz), r = obj.centre_xz, obj.radius_m
        return np.array([[x, y, z] for x in (cx - r, cx + r) for y in (obj.y_top, obj.y_bottom) for z in (cz - r, cz + r)])
    if obj.bounds_uv is None:
        return None
    n, u_axis = np.asarray(obj.normal, np.float64), np.asarray(obj.u_axis, np.float64)
    v_axis = np.cross(n, u_axis)
    u0, u1, v0, v1 = obj.bounds_uv
    return np.array([np.asarray(obj.point) + u * u_axis + v * v_axis for u in (u0, u1) for v in (v0, v1)])


def _window(obj, camera: Camera) -> tuple[slice, slice]:
    """The pixel rows and columns an object can cover (the whole image when unsure)."""
    w, h = camera.size
    whole = (slice(0, h), slice(0, w))
    corners = _corners(obj)
    if corners is None:
        return whole
    cam = (corners - np.asarray(camera.centre)) @ np.asarray(camera.R, np.float64).T
    if np.any(cam[:, 2] <= 0.05):
        return whole
    pix = cam[:, :2] / cam[:, 2:] @ np.asarray(camera.K)[:2, :2].T + np.asarray(camera.K)[:2, 2]
    margin = 3 + (0.06 * max(w, h) if np.any(np.asarray(camera.D) != 0) else 0)  # room for lens distortion
    x0, y0 = np.floor(pix.min(0) - margin).astype(int)
    x1, y1 = np.ceil(pix.max(0) + margin).astype(int)
    return slice(max(0, y0), max(0, min(h, y1))), slice(max(0, x0), max(0, min(w, x1)))


def render_view(objects: tuple, camera: Camera) -> View:
    """Ray-cast the scene from one camera (nearest surface wins).

    Args:
        objects: Plane and Cylinder instances.
        camera: the camera.

    Returns:
        The rendered view; pixels that hit nothing are mid-grey with depth inf.
    """
    w, h = camera.size
    all_rays = camera_rays(camera)
    origin = np.asarray(camera.centre, np.float64)
    best_t = np.full((h, w), np.inf)
    object_id = np.full((h, w), -1, np.int32)
    image = np.full((h, w, 3), 128.0, np.float32)
    for index, obj in enumerate(objects):
        window = _window(obj, camera)
        rays = all_rays[window]
        if rays.size == 0:
            continue
        t, u, v = (_hit_plane if isinstance(obj, Plane) else _hit_cylinder)(obj, origin, rays)
        nearer = t < best_t[window]
        if not nearer.any():
            continue
        best_t[window] = np.where(nearer, t, best_t[window])
        object_id[window][nearer] = index
        map_x = (np.where(nearer, u, 0.0) / obj.texel_m).astype(np.float32)
        map_y = (np.where(nearer, v, 0.0) / obj.texel_m).astype(np.float32)
        tex = texture(obj.texture_seed)
        if obj.contrast != 1.0:
            mean = tex.reshape(-1, 3).mean(0)
            tex = mean + np.float32(obj.contrast) * (tex - mean)
        sampled = cv2.remap(tex, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        image[window][nearer] = sampled[nearer]
    with np.errstate(invalid="ignore"):  # rays that hit nothing: inf * 0, replaced by inf
        hit = origin + best_t[..., None] * all_rays
        depth = np.where(np.isfinite(best_t), (hit - origin) @ np.asarray(camera.R, np.float64)[2], np.inf)
    return View(np.clip(np.round(image), 0, 255).astype(np.uint8), depth, object_id)


@dataclass(frozen=True, eq=False)
class CameraPair:
    """Two cameras and the calibration that describes them (left camera frame = world frame
    when the left camera sits at the origin unrotated)."""

    left: Camera
    right: Camera
    calibration: StereoCalibration


def rectified_rig(size: tuple[int, int], focal_px: float, baseline_m: float) -> CameraPair:
    """An ideal rectified rig: both cameras K = [[f, 0, (w-1)/2], [0, f, (h-1)/2], [0, 0, 1]], no distortion."""
    w, h = size
    geometry = StereoGeometry(focal_px=focal_px, cx_px=(w - 1) / 2.0, cy_px=(h - 1) / 2.0, baseline_m=baseline_m)
    calib = from_mapping(rectified_calib_yaml(size, geometry), source="synthetic rectified rig")
    left = Camera(calib.k1, np.zeros(5), np.eye(3), np.zeros(3), size)
    right = Camera(calib.k2, np.zeros(5), np.eye(3), np.array([baseline_m, 0.0, 0.0]), size)
    return CameraPair(left, right, calib)


def raw_rig(size: tuple[int, int], focal_px: float, baseline_m: float, *, distortion=(-0.12, 0.03, 0.0005, -0.0004, 0.0),
            rotation_deg: tuple[float, float, float] = (0.6, -1.2, 0.8)) -> CameraPair:
    """An unrectified rig: lens distortion on both cameras and a small rotation of the right one.

    Args:
        rotation_deg: Rodrigues rotation (degrees about x, y, z) of the right camera.
    """
    w, h = size
    K1 = np.array([[focal_px, 0, w / 2.0 + 3.5], [0, focal_px * 1.002, h / 2.0 - 2.0], [0, 0, 1.0]])
    K2 = np.array([[focal_px * 0.995, 0, w / 2.0 - 4.0], [0, focal_px * 0.997, h / 2.0 + 1.5], [0, 0, 1.0]])
    D1 = np.asarray(distortion, np.float64)
    D2 = D1 * np.array([0.9, 1.1, -1.0, 1.0, 1.0])
    R_right, _ = cv2.Rodrigues(np.deg2rad(np.asarray(rotation_deg, np.float64)))
    centre_right = np.array([baseline_m, 0.0, 0.0])
    left = Camera(K1, D1, np.eye(3), np.zeros(3), size)
    right = Camera(K2, D2, R_right, centre_right, size)
    T = R_right @ (np.zeros(3) - centre_right)
    calib = StereoCalibration(image_size=size, K1=K1, D1=D1, K2=K2, D2=D2, R=R_right, T=T, rectified=False,
                              source="synthetic raw rig")
    return CameraPair(left, right, calib)


@dataclass(frozen=True, eq=False)
class Trunk:
    """Ground truth of one trunk in a forest scene (world = left camera frame, metres)."""

    object_index: int
    depth_m: float
    base_3d: tuple[float, float, float]
    width_m: float
    round: bool


@dataclass(frozen=True, eq=False)
class Scene:
    """Primitives plus the trunks' ground truth."""

    objects: tuple
    trunks: tuple[Trunk, ...] = field(default_factory=tuple)


def forest_scene(rng: np.random.Generator, *, n_trunks: int = 5, depth_range_m: tuple[float, float] = (3.0, 12.0),
                 camera_height_m: float = 1.6, far_m: float = 40.0, round_trunks: bool = False,
                 focal_px: float = 800.0, lateral_spread: float = 0.35) -> Scene:
    """Ground plane, a far textured wall and ``n_trunks`` trunks standing on the ground.

    Trunks are flat, camera-facing textured rectangles (like synthgen's pasted cutouts: the
    object lies at one depth) or, with ``round_trunks``, vertical cylinders. Texel sizes follow
    each surface's depth so that textures are sampled without aliasing at ``focal_px``; a trunk
    at depth z stands at x in +-``lateral_spread * z``.
    """
    texel = lambda z: 1.6 * z / focal_px  # noqa: E731 - about 1.6 px per texel at depth z
    objects: list = [
        Plane((0, camera_height_m, 0), (0, -1, 0), (1, 0, 0), texel(depth_range_m[0]), texture_seed=int(rng.integers(1 << 30))),
        Plane((0, 0, far_m), (0, 0, -1), (1, 0, 0), texel(far_m), texture_seed=int(rng.integers(1 << 30))),
    ]
    trunks = []
    depths = np.sort(rng.uniform(*depth_range_m, size=n_trunks))[::-1]  # far to near: no full occlusion
    for z in depths:
        width = float(rng.uniform(0.15, 0.45))
        height = float(rng.uniform(2.0, 3.5))
        x = float(rng.uniform(-lateral_spread, lateral_spread) * z)
        top = camera_height_m - height
        seed = int(rng.integers(1 << 30))
        if round_trunks:
            obj = Cylinder((x, float(z)), width / 2, top, camera_height_m, texel(z) * 0.5, seed)
        else:
            # Facing the camera, v = normal x u = -y: the rectangle spans v in [-height, 0].
            obj = Plane((x - width / 2, top, float(z)), (0, 0, -1), (1, 0, 0), texel(z) * 0.5,
                        bounds_uv=(0.0, width, -height, 0.0), texture_seed=seed)
        objects.append(obj)
        trunks.append(Trunk(len(objects) - 1, float(z), (x, camera_height_m, float(z)), width, round_trunks))
    return Scene(tuple(objects), tuple(trunks))


def driving_scene(rng: np.random.Generator, *, focal_px: float = 721.0, camera_height_m: float = 1.65,
                  n_cars: int = 5, far_m: float = 60.0) -> Scene:
    """A street seen from a car (KITTI-like): road, facades, parked and driving cars, poles.

    The road is a weakly textured plane (contrast 0.2: asphalt), strongly slanted in disparity;
    facades line both sides at 5-9 m along the driving direction (slanted surfaces seen at
    grazing angles); cars are boxes (rear face and the side facing the camera) at 5-40 m;
    nothing above the horizon beyond the facades: the sky (see ``add_sky``) has no depth, as
    in KITTI's ground truth. ``Scene.trunks`` is empty.
    """
    texel = lambda z: 1.6 * z / focal_px  # noqa: E731 - about 1.6 px per texel at depth z
    seed = lambda: int(rng.integers(1 << 30))  # noqa: E731
    ground = camera_height_m
    objects: list = [Plane((0, ground, 0), (0, -1, 0), (1, 0, 0), texel(4.0) * 0.6, texture_seed=seed(), contrast=0.2)]
    for side in (-1.0, 1.0):
        x = side * float(rng.uniform(5.0, 9.0))
        z = 2.0
        while z < far_m:  # facades of varying depth, height and texture, one after the other
            length = float(rng.uniform(8.0, 20.0))
            height = float(rng.uniform(4.0, 12.0))
            offset = x + side * float(rng.uniform(0.0, 2.0))
            normal, u_axis = ((1, 0, 0), (0, 0, 1)) if side < 0 else ((-1, 0, 0), (0, 0, 1))
            # v = normal x u: -y (up) for the left facades, +y (down) for the right ones.
            bounds = (0.0, length, 0.0, height) if side < 0 else (0.0, length, -height, 0.0)
            objects.append(Plane((offset, ground, z), normal, u_axis, texel(8.0), bounds_uv=bounds,
                                 texture_seed=seed(), contrast=float(rng.uniform(0.4, 0.9))))
            z += length + float(rng.uniform(0.0, 3.0))
    cars = []
    for _ in range(n_cars):
        lane = float(rng.choice([-3.5, 0.0, 3.5]))
        cars.append((lane + float(rng.uniform(-0.6, 0.6)), float(rng.uniform(5.0, 40.0))))
    for xc, zc in sorted(cars, key=lambda c: -c[1]):  # far to near
        width, height, length = float(rng.uniform(1.6, 1.9)), float(rng.uniform(1.4, 1.7)), float(rng.uniform(3.8, 4.6))
        top = ground - height
        s_rear, s_side = seed(), seed()
        objects.append(Plane((xc - width / 2, top, zc), (0, 0, -1), (1, 0, 0), texel(zc) * 0.5,
                             bounds_uv=(0.0, width, -height, 0.0), texture_seed=s_rear))
        if xc > 0.3:  # its left side faces the camera: v = +y
            objects.append(Plane((xc - width / 2, top, zc), (-1, 0, 0), (0, 0, 1), texel(zc) * 0.5,
                                 bounds_uv=(0.0, length, 0.0, height), texture_seed=s_side))
        elif xc < -0.3:  # its right side: v = -y
            objects.append(Plane((xc + width / 2, ground, zc), (1, 0, 0), (0, 0, 1), texel(zc) * 0.5,
                                 bounds_uv=(0.0, length, 0.0, height), texture_seed=s_side))
    for _ in range(int(rng.integers(2, 6))):  # poles and thin trunks along the kerbs
        side = float(rng.choice([-1.0, 1.0]))
        z = float(rng.uniform(6.0, 40.0))
        objects.append(Cylinder((side * float(rng.uniform(4.0, 5.0)), z), float(rng.uniform(0.06, 0.2)),
                                ground - float(rng.uniform(3.0, 6.0)), ground, texel(z) * 0.5, seed()))
    return Scene(tuple(objects))


def add_sky(view: View, rng: np.random.Generator, noise_sigma: float = 2.0, gain: float = 1.0) -> View:
    """A photographic finish: a smooth sky where nothing was hit, sensor noise, a camera gain.

    Args:
        view: a rendered view (its ``depth_m`` is inf where the sky shows).
        rng: the noise's generator (give each view its own draw).
        noise_sigma: Gaussian sensor noise, grey levels.
        gain: multiplies the image (the two cameras of a rig differ a little).
    """
    h, w = view.depth_m.shape
    rows = np.linspace(0.0, 1.0, h, dtype=np.float32)[:, None, None]
    sky = np.array([235.0, 200.0, 165.0], np.float32) * (1 - 0.25 * rows) + 30.0 * rows  # BGR, pale towards the horizon
    image = np.where(np.isinf(view.depth_m)[..., None], np.broadcast_to(sky, (h, w, 3)), view.image.astype(np.float32))
    image = gain * image + rng.normal(0.0, noise_sigma, image.shape).astype(np.float32)
    return View(np.clip(np.round(image), 0, 255).astype(np.uint8), view.depth_m, view.object_id)


def render_pair(scene: Scene, rig: CameraPair) -> tuple[View, View]:
    """Left and right views of a scene."""
    return render_view(scene.objects, rig.left), render_view(scene.objects, rig.right)
