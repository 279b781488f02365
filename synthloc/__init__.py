"""Conventions and plumbing shared by synthgen, detect and stereo.

``coco`` owns the COCO conventions, ``fileio`` atomic writes and checked reads (images, PFM,
JSON, YAML), ``config`` the frozen-dataclass config loader, ``cli`` exit codes and progress bars.
It imports none of the three packages, and none of them imports torch through it.
"""
