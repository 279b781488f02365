"""Files of the stereo package, one module per kind of file:

- ``calibration``: calibrations in any supported format (``read_calibration``), calib.yaml out.
- ``pairs``: left/right pairs from files or folders (paired by name) and reading them.
- ``detections``: ``detect predict`` results lists, as ``synthloc.detections.Detections``.
- ``results``: results.json (``stereo localize``'s output) and eval-localization's ground truth.
- ``maps``: disparity maps (PFM, scaled PNG, NPY/NPZ), evaluation masks, PLY point clouds.
- ``ground``: ground-plane files.

Every reader validates what it reads and raises ``FileNotFoundError``/``ValueError`` naming the
file (and entry) and what would be accepted; every writer is atomic (``synthloc.fileio``). The
names below are the package's API (``from stereo import io as stereo_io``).
"""

from .calibration import CALIBRATION_FORMATS, read_calibration, write_calibration
from .detections import (detections_by_image, detections_from_entries, name_categories, read_category_names,
                         read_detections)
from .ground import read_ground
from .maps import read_disparity, read_eval_mask, write_disparity, write_ply
from .pairs import pair_by_name, pair_size, read_pair, stereo_pairs
from .results import image_results, read_localization_gt, read_results, write_results

__all__ = ["CALIBRATION_FORMATS", "detections_by_image", "detections_from_entries", "image_results", "name_categories",
           "pair_by_name", "pair_size", "read_calibration", "read_category_names", "read_detections",
           "read_disparity", "read_eval_mask", "read_ground", "read_localization_gt", "read_pair", "read_results",
           "stereo_pairs", "write_calibration", "write_disparity", "write_ply", "write_results"]
