"""stereo: calibrated stereo pairs -> dense disparity -> a robust 3D position per detection.

Modules (core on numpy arrays, ``io`` for files, ``cli`` for the command line):

- ``calib``: ``StereoCalibration`` (validated, frozen) and the parsers of every supported format;
  ``io.read_calibration(path)`` finds the format of a file.
- ``io``: one module per kind of file (``calibration``, ``pairs``, ``detections``, ``results``,
  ``maps``, ``ground``); ``stereo.io`` gathers their readers and writers.
- ``synthloc.stereo_geometry`` (shared with synthgen): ``StereoGeometry`` (f, cx, cy, B, doffs;
  disparity <-> depth, back-projection, sigma_Z, Q), calib.yaml's layout, the stereoRectify call.
- ``config``: every config class (``StereoConfig`` and its sections ``rectify``, ``disparity``,
  ``localize``, ``ground``), the presets ``PRESETS`` (fast, accurate) and ``load_stereo_config``.
- ``rectify``: cached ``rectification(calibration, alpha)``; pairs, points, boxes, masks.
- ``disparity``: ``compute_disparity`` (SGBM matches, left-right
  filter, completion; the only /16) and ``tuned_sgbm``, the baseline every figure is compared with.
- ``completion``: slanted planes per superpixel fill the filtered map; the per-pixel confidence.
- ``regions``: where a detection lies on a grid (``MaskCrop``, ``crop_mask``, ``box_extent``).
- ``localize``: ``localize(disparity, geometry, boxes_xyxy, masks=...)`` -> ``Localization``;
  ``refine``: the sub-pixel photometric refinement it applies (one batched Gauss-Newton).
- ``pipeline``: ``process_pair(left, right, calibration, config, detections)``, the whole chain
  for one raw pair (what a caller with its own detector uses); detections are
  ``synthloc.detections.Detections``, the class ``detect``'s predictor returns.
- ``evaluate``: disparity, depth and localisation figures. ``calibrate``: chessboards.
- ``ply``, ``visualize``: point clouds, colour maps, overlays.
- ``synthetic``: ray-cast stereo scenes with exact geometry (textured planes and cylinders seen by
  a rectified or a distorted rig of your focal length and baseline), to check what a rig and a
  preset can measure before going to the field; the tests and benchmarks use it.
"""
