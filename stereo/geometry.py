"""Transitional: the stereo camera model lives in ``synthloc.stereo_geometry`` (the one contract
of all three packages). This name goes once the last importer (``stereo.localize``) moves."""

from synthloc.stereo_geometry import StereoGeometry

__all__ = ["StereoGeometry"]
