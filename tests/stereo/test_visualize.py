"""Overlay labels and the disparity colour map."""

import numpy as np

from stereo.visualize import colorize_disparity, label_3d


def test_labels_keep_the_name_apart_from_the_numbers():
    assert label_3d((1.234, -0.4, 5.61), 0.31, "ok", "trunk") == "trunk: 1.23 -0.40 5.61 m, D 31 cm"
    assert label_3d((1.234, -0.4, 5.61), np.nan, "ok", "1") == "1: 1.23 -0.40 5.61 m"  # cut: no diameter
    assert label_3d((np.nan,) * 3, np.nan, "no_valid_depth", "trunk") == "trunk: no_valid_depth"
    assert label_3d((0.0, 0.0, 2.0), 0.2, "ok") == "0.00 0.00 2.00 m, D 20 cm"


def test_colour_map_is_black_where_there_is_no_estimate_and_has_a_legend():
    d = np.array([[np.nan, 10.0], [20.0, 40.0]], np.float32)
    picture = colorize_disparity(d, 40.0)
    assert picture.shape[0] == 2 and picture.shape[1] > 2 and picture.dtype == np.uint8
    assert (picture[0, 0] == 0).all() and picture[1, 1].any()
