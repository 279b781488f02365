"""Ground-plane files: ``stereo ground``'s output, a height and pitch, or synthgen's config.yaml."""

from __future__ import annotations

import os
from collections.abc import Mapping

from synthloc.fileio import read_yaml
from synthloc.json_values import is_number

from ..calib import StereoCalibration
from ..ground import GroundPlane


def read_ground(path: str | os.PathLike, calibration: StereoCalibration | None = None) -> GroundPlane:
    """The ground plane of a rig, in its raw left camera frame (x right, y down, z forward).

    Accepted YAML/JSON mappings: ``{normal: [nx, ny, nz], height_m: h}`` (the plane
    {P : n . P = h}, n pointing from the camera down to the ground, as ``stereo ground`` writes
    it); ``{height_m: h, pitch_deg: p}`` (a camera h metres above level ground, pitched down by
    p degrees, no roll); or synthgen's ``OUT/config.yaml``, whose ``camera`` section holds
    ``height_m`` and ``pitch_deg``. Those two are of the *rectified* left camera (synthgen renders
    on the rectified grid, ``synthgen.unrectified``): for an unrectified set (``camera.rectified:
    false``) the plane is turned into the raw frame with the rectification rotation R1 of
    ``calibration`` (the set's ``calib.yaml``), which the pipeline then turns back.

    Raises:
        FileNotFoundError, ValueError: unreadable file or values (the message names the file), or
            an unrectified synthgen config without a calibration.
    """
    data = read_yaml(path, what="ground file")
    if isinstance(data, Mapping) and isinstance(data.get("camera"), Mapping) and "normal" not in data:
        plane = _plane(path, data["camera"])  # synthgen's resolved config
        if data["camera"].get("rectified", True) is not False:
            return plane
        if calibration is None:
            raise ValueError(f"ground file {path}: a synthgen config of an unrectified set (camera.rectified: false) "
                             "needs the rig's calibration (its calib.yaml) to be read")
        from ..rectify import rectification

        return plane.rotated(rectification(calibration).R1.T)
    return _plane(path, data)


def _plane(path: str | os.PathLike, data) -> GroundPlane:
    """The plane of a ground mapping (``read_ground``'s two forms)."""
    if not isinstance(data, Mapping) or "height_m" not in data:
        raise ValueError(f"ground file {path}: expected {{normal: [nx, ny, nz], height_m: h}}, {{height_m: h, "
                         "pitch_deg: p} or a synthgen OUT/config.yaml (its camera section)")
    try:
        if data.get("normal") is not None:
            normal = data["normal"]
            if not (isinstance(normal, list) and len(normal) == 3 and all(map(is_number, normal))):
                raise ValueError(f"normal {normal!r}: expected [nx, ny, nz]")
            height = data["height_m"]
            if not is_number(height):
                raise ValueError(f"height_m {height!r}: expected metres")
            return GroundPlane(tuple(float(v) for v in normal), float(height))
        height, pitch = data["height_m"], data.get("pitch_deg", 0.0)
        if not (is_number(height) and is_number(pitch) and -90 < pitch < 90):
            raise ValueError(f"height_m {height!r} and pitch_deg {pitch!r}: expected metres and degrees in (-90, 90)")
        return GroundPlane.from_height_pitch(float(height), float(pitch))
    except ValueError as e:
        raise ValueError(f"ground file {path}: {e}") from None
