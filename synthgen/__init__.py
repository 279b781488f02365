"""synthgen: RGBA cutouts + background photos -> a COCO instance-segmentation dataset, and with
``--stereo`` physically consistent stereo pairs with exact disparity and 3D per object.

Public API (importing the package reads no file): ``synthgen.generate.generate(config, ...)``
is ``synthgen generate``; ``synthgen.merge.merge(inputs, out)``, ``synthgen.validate``,
``synthgen.stats``, ``synthgen.preview``, ``synthgen.cutouts_run`` (``run_cutouts``, over
``synthgen.cutouts``), ``synthgen.labelme`` and ``synthgen.assets`` are the other commands.
Images are drawn first, as frozen recipes, and rendered afterwards by pure functions (docs/architecture.md:
sample first, then apply).

Modules, bottom to top (each imports only those above it in this list, never ``cli``):

- ``recipe``: the frozen per-image recipe types (``ImageRecipe``, ``ItemRecipe``, ...).
- ``camera``: the virtual ``Rig`` (pixel size from depth, the ground plane's rows); its disparity,
  back-projection and calib.yaml are ``synthloc.stereo_geometry``'s, the ones stereo measures with.
- ``config``: ``GenerateConfig`` and its sections (YAML keys = field names),
  ``rig_from_config``; ``splits``: train/val/test by image index and by input file.
- ``footprint``: where a layer lies on the image (``paste_window``, extent, base point).
- ``compose``: a recipe's layers and their premultiplied compositing (pure numpy/OpenCV).
- ``placement``: ground band, perspective, truncation and occlusion bounds (``place``).
- ``sources``: reading and checking the cutouts, backgrounds and distractors.
- ``draws``: the random draws both placement modes share; ``sample_mono`` (ground and uniform
  modes) and ``sample_camera`` (camera mode, ``--stereo``) draw an image's items;
  ``sampling.sample_recipe`` draws a whole image from ``default_rng([seed, index])``.
- ``unrectified``: the raw, distorted rig of ``camera.rectified: false`` and its maps.
- ``annotate``: COCO annotations from what is visible; ``stereo_render``: the right view and
  the ground-truth disparity.
- ``output``: the output folder, run manifest and per-image records; ``generate``: a run
  (workers, shards, resume); ``merge``: shards into one dataset.
- The tools: ``assets`` (the embedded procedural assets; a package: ``trunks``, ``forest``,
  ``distractors`` over ``texture``), ``validate``, ``stats``, ``preview``,
  ``cutouts`` (and ``cutouts_run``, one whole run), ``crops`` (object-free rectangles of labelled photos, as backgrounds),
  ``labelme``; ``cli`` is the command line over all of them.
"""
