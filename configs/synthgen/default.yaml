# synthgen generate: the default config, for tree trunks standing on the ground.
#
# Every key is optional (a missing key keeps the value shown here); an unknown key or a value
# of the wrong type is an error naming it. Command-line flags override this file:
#   --num-images, --size WxH, --max-objects (objects.max_count), --seed, --mask-format,
#   --save-masks, --stereo, --split (splits.fractions).
# The resolved config is written to OUT/config.yaml and into annotations.json's info block.
# Sizes are in pixels, fractions in 0..1, angles in degrees; names ending in _m are metres.
# The camera model (placement.mode camera, and always with --stereo) uses the sections camera
# and scene and the size_m keys; the other modes ignore them.

seed: 0                    # same seed, config and inputs -> byte-identical output
num_images: 100
size: [640, 480]           # [width, height] of every image
mask_format: polygon       # polygon (RLE where a mask has holes) | rle (RLE for every mask)
save_masks: false          # also write masks/<name>.png: uint16 annotation id per pixel
                           # (at most 65535 // objects.max_count images per run: 8191 with max_count 8)
stereo: false              # --stereo: right/ views, disparity/*.pfm, calib.yaml, 3D fields (camera placement)

objects:                   # annotated cutouts, foregrounds/<category>/*.png
  min_count: 1             # objects per image, uniform in [min_count, max_count]
  max_count: 8             # --max-objects; also the size of each image's block of annotation ids
  negative_fraction: 0.05  # images with no annotated object (kept, with zero annotations)
  category_weights: {}     # e.g. {trunk: 3, post: 1}; categories not named weigh 1
  height_mode: fraction    # fraction: height_range is a fraction of the image height; pixels: in px
  height_range: [0.35, 0.95]
  aspect_jitter: 0.15      # width x factor in [1/(1+j), 1+j] (log-uniform), on top of the cutout's own
  rotation_deg: 4.0        # uniform in [-r, r]; trunks stand nearly upright
  flip_probability: 0.5    # mirror left-right
  size_m:                  # camera model: real size; pixels = focal_px * size / depth (replaces height_*)
    width_range_m: [0.15, 0.6]   # true width (trunk diameter): the cutout's median row width is scaled to it;
                                 # null: the width follows the cutout's aspect (x aspect_jitter factor)
    height_range_m: [1.5, 3.5]   # height of the cutout, base to top
  category_size_m: {}      # per category, e.g. {post: {width_range_m: [0.08, 0.15], height_range_m: [1.0, 1.6]}}

distractors:               # --distractors: pasted like objects (occluding them), never annotated
  min_count: 0
  max_count: 3
  height_mode: fraction
  height_range: [0.2, 0.7]
  aspect_jitter: 0.15
  rotation_deg: 4.0
  flip_probability: 0.5
  size_m:                  # camera model (tanks, rocks, posts...): keep each cutout's aspect
    width_range_m: null
    height_range_m: [0.4, 2.0]

appearance:                # per object, applied to the cutout's colour before blending
  brightness: 0.25         # factor in [1 - v, 1 + v]
  contrast: 0.2            # factor in [1 - v, 1 + v], about the object's mean colour
  saturation: 0.2          # factor in [1 - v, 1 + v]
  hue_deg: 6.0             # shift in [-v, v]
  blur_probability: 0.25   # Gaussian blur of the colour (not the outline)
  blur_sigma_range: [0.5, 1.5]
  noise_probability: 0.25  # additive Gaussian noise, std in 8-bit levels
  noise_sigma_range: [2.0, 6.0]

blending:                  # one mode per object, drawn with these relative weights
  hard: 0.3                # alpha thresholded at 0.5: a sharp edge
  gaussian: 0.35           # alpha feathered by a Gaussian of sigma in feather_sigma_range
  poisson: 0.1             # cv2.seamlessClone under the thresholded alpha (the costly one)
  motion: 0.25             # colour and alpha smeared along a line of motion_length_range px
  feather_sigma_range: [0.6, 2.0]
  motion_length_range: [3, 9]

placement:
  mode: ground             # ground: the object's base lands in ground_band; uniform: anywhere;
                           # camera: depth, real size and the ground plane of the camera section decide
                           # (--stereo: ground becomes camera, uniform is refused)
  ground_band: [0.6, 1.0]  # rows of the base as fractions of the height (> 1: base below the frame)
  perspective: true        # ground mode: objects lower in the frame are larger ...
  perspective_scale: [0.55, 1.0]  # ... by this factor at the band's top and bottom
  max_occlusion: 0.6       # at most this fraction of an earlier object hidden by later ones
  max_truncation: 0.4      # at most this fraction of an object outside the image (clipped, not rejected)
  max_tries: 20            # positions tried before an object that breaks max_occlusion is left out

camera:                    # the virtual rig of the camera model and of --stereo (OUT/calib.yaml)
  focal_px: null           # focal length in pixels; null: from hfov_deg and the image width
  hfov_deg: 90.0           # horizontal field of view (when focal_px is null)
  principal_point: null    # [cx, cy] in pixels, pixel centres at integers; null: the image centre
  baseline_m: 0.12         # the right camera's distance to the right of the left one
  height_m: 1.6            # above the (flat) ground
  pitch_deg: 0.0           # optical axis below the horizontal (negative: looking up)
  rectified: true          # false (--stereo): write the raw pair (lens distortion, relative rotation) and
                           # its raw calibration; disparity/ stays on the rectified grid
  distortion_left: [-0.12, 0.03, 0.0005, -0.0004, 0.0]     # rectified false: k1 k2 p1 p2 k3 of each camera
  distortion_right: [-0.108, 0.033, -0.0005, -0.0004, 0.0]
  rotation_deg: [0.6, -1.2, 0.8]  # rectified false: rotation of the right camera (Rodrigues vector)
  gain_range: [0.97, 1.03]        # --stereo: right view brightness factor
  blur_sigma_range: [0.0, 0.0]    # --stereo: right view Gaussian blur sigma in px (0 = none)
  noise_sigma_range: [0.0, 1.0]   # --stereo: sensor noise std (8-bit levels), drawn for each view

scene:                     # depths of the camera model
  depth_range_m: [2.0, 20.0]      # depth Z of every object and distractor, uniform
  far_depth_range_m: [40.0, 80.0] # the background above the horizon: a far plane at a depth drawn per image
  ground: true                    # the background below the horizon is the ground plane (false: far plane)

background:                # scaled to cover the image (never stretched), then cropped at random
  zoom_range: [1.0, 1.5]   # extra zoom into the background
  flip_probability: 0.5
  max_magnification: null  # most output px per background px (each way); smaller backgrounds are left out,
                           # zoom capped (null: no bound)

occluders:                 # with generate --occluders DIR: RGBA cutouts (branches...) pasted across objects
  probability: 0.5         # chance that an annotated object is crossed
  count_range: [1, 3]      # occluders crossing it
  size_range: [0.7, 1.3]   # scale factor on the object's own (cutout file -> image) scale
  rotation_deg: 180.0      # turned by an angle in [-rotation_deg, rotation_deg]
  flip_probability: 0.5

jpeg:                      # the finished image (both views with --stereo) through a JPEG round trip, as a
  probability: 0.0         # camera's own compression: block artefacts, soft chroma, ringing at pasted edges
  quality_range: [50, 95]  # JPEG quality drawn per image; files stay PNG, annotations are unchanged

annotation:                # an object is visible where its share of the pixel colour is > 0.5
  min_visible_px: 64       # objects with fewer visible pixels get no annotation
  min_visible_fraction: 0.15  # ... or with a smaller visible fraction of the whole object

splits:
  fractions: {}            # --split train=0.8,val=0.1,test=0.1 -> annotations_<split>.json
  disjoint_sources: false  # true: each split uses its own cutouts, backgrounds and distractors

layout:                    # empirical layout fitted to labelled photos (synthgen fit writes it)
  mode: ranges             # ranges (objects/placement decide) | empirical: drawn from the rows below
  counts: []               # objects per photo (0 = none; objects.negative_fraction adds negatives on top)
  objects: []              # [height_frac, aspect (box w/h px), x_center_frac, base_frac] per labelled object
  size_jitter: 0.05        # height x factor in [1/(1+j), 1+j] (log-uniform)
  position_jitter: 0.01    # centre and base moved up to this fraction of the width / height
  width: cutout            # cutout: the cutout's own aspect; observed: stretched to the row's aspect

colour_match:              # pull each pasted item's LAB mean/std toward the background around it
  probability: 0.0         # share of items matched (0 = off)
  strength_range: [0.2, 0.6]  # fraction of the way to the background's statistics
  context: 0.5             # the background ring: the item's box grown by this times its size
