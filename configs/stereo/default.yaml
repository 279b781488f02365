# stereo disparity / stereo localize configuration: every key with its default.
# Use with --config FILE; command-line flags override the file, the file overrides the preset.
preset: accurate          # fast | accurate: fills the disparity section below
max_disparity_px: null    # largest disparity searched (px); null: from min_depth_m and the calibration
min_depth_m: 1.0          # nearest depth to resolve (m) when max_disparity_px is null

rectify:
  alpha: 0.0              # stereoRectify scaling: 0 crop to valid pixels .. 1 keep all; -1 OpenCV default

disparity:                # the accurate preset's values; any key given here overrides the preset
  scale: 1.0              # matching resolution (fast: 0.5)
  mode: 3way              # sgbm | hh | 3way | hh4
  grayscale: true
  block_size: 3           # odd, 1..11
  p1_factor: 8            # P1 = p1_factor * channels * block_size^2
  p2_factor: 32           # P2 = p2_factor * channels * block_size^2
  uniqueness_ratio: 10
  speckle_window_size: 100
  speckle_range: 2
  disp12_max_diff: 1      # SGBM's own left-right check (px), -1 off
  pre_filter_cap: 15
  min_disparity: 0
  pad_left: true          # pad by the search range so the left border gets estimates
  lr_check: true          # match the right view too; keep matches both views agree on
  lr_tolerance_px: 1.0
  complete: true          # fill every pixel from slanted planes per superpixel (false: matches only)
  completion:
    segment_px: 12        # superpixel size (px)
    max_pixels: 700000    # larger images are completed on a grid this large (matches kept as they are)
    max_segments: 4000    # at most this many superpixels (larger images: larger superpixels)
    max_segment_pixels: 300000  # superpixels are computed on a copy at most this large
    support_fraction: 0.3 # a superpixel's own plane needs inliers on this share of its area
    min_support_px: 12
    inlier_px: 1.0        # a match within this of a plane is its inlier
    occlusion_step_px: 1.0  # a hole is occluded when the match on its right is this much nearer
    max_fit_points: 100000  # plane fits use at most about this many matches

localize:
  erosion_fraction: 0.15  # erode masks by this share of their width (at most max_erosion_px)
  max_erosion_px: 6
  min_confidence: 0.2     # disparity confidence (0..1) a pixel needs at least
  min_confident_share: 0.25  # measure on the most confident pixels covering this share of the mask
  auto_min_confidence: 0.75  # with depth auto: stereo uses matches only (else the fallback sources)
  min_pixels: 15          # fewest inlier pixels for a measurement
  outlier_mad: 3.0        # inliers lie within this many robust sigmas of the median depth
  base_band_fraction: 0.1 # lowest share of mask rows that estimates the ground contact
  breast_height_m: 1.3    # where the diameter is measured, above the base
  min_depth_m: 0.1        # depths outside [min_depth_m, max_depth_m] are "out_of_range"
  max_depth_m: 500.0
  box_inner_fraction: [0.5, 0.8]  # box-only detections: sampled share of width and height
  refine: true            # photometric sub-pixel refinement of each detection's disparity
  refine_iterations: 10
  depth: stereo           # --depth: stereo | mono (a depth head's depth_mono_m) | ground (the ground plane) |
                          # auto (stereo; where it finds no depth, the first of fallback_order that has one)
  fallback_order: [ground, mono]

ground:                   # the ground-plane fit (stereo ground; --depth ground/auto without --ground)
  lower_fraction: 0.5     # share of the image rows, from the bottom, whose points may be ground
  max_points: 6000        # the lower part is sampled on a grid of about this many pixels
  max_depth_m: 30.0       # farther points are left out
  inlier_m: 0.03          # inlier within inlier_m + inlier_rel * Z of the plane
  inlier_rel: 0.005
  iterations: 256         # RANSAC hypotheses
  max_tilt_deg: 30.0      # the plane's normal lies within this of the camera's down axis
  min_inliers: 200        # fewest inliers of an accepted plane
  min_inlier_fraction: 0.15  # and share of the sampled points
  seed: 0                 # RANSAC's random generator
