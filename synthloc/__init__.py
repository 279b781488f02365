"""Conventions and plumbing shared by synthgen, detect and stereo.

``coco`` owns the COCO datasets (ids, categories, annotations from masks, image paths), ``boxes``
the box formats and their conversions, ``masks`` the segmentation codecs (polygons, RLE),
``coco_schema`` the one COCO validator, ``json_values`` what a JSON integer and number are,
``stereo_geometry`` the stereo camera model (Q, depth <-> disparity, back-projection, sigma_Z,
calib.yaml's layout, the rectification call, pixel centres),
``detections`` the ``Detections`` arrays detect produces and stereo consumes, ``fileio`` atomic
writes and checked reads (images, PFM, JSON, YAML), ``config`` the frozen-dataclass config loader,
``draw`` overlays, ``progress`` progress bars for library loops, ``cli`` exit codes.
It imports none of the three packages, and none of them imports torch through it.
"""
