"""Ground-truth definitions of the vision issue on hand-made masks."""

import numpy as np

from forkpilot.vision.truth import verge_truth, window_truth


def _mask():
    m = np.zeros((240, 320), np.uint8)
    m[120:, 100:250] = 255  # ego road
    m[120:130, 0:40] = 255  # a smaller road piece (not ego)
    return m


def test_left_and_right_boundaries_are_half_a_pixel_outside():
    rows, x = verge_truth(_mask(), "left")
    assert len(rows) == 120 and np.all(x == 99.5)
    rows, x = verge_truth(_mask(), "right")
    assert len(rows) == 120 and np.all(x == 249.5)


def test_rows_touching_border_or_ignore_are_skipped():
    m = _mask()
    m[200:210, 0:100] = 255  # road reaches the left border in these rows
    m[150:155, 99] = 128  # ignore pixel beside the left verge
    rows, x = verge_truth(m, "left")
    assert not np.isin(np.arange(200, 210), rows).any()
    assert not np.isin(np.arange(150, 155), rows).any()
    assert len(rows) == 120 - 10 - 5


def test_window_truth_majority_and_ignore():
    m = np.zeros((240, 320), np.uint8)
    m[120:130, 0:5] = 255  # window (0, 0): half road -> road (>= 50 %)
    m[120:130, 10:14] = 255  # window (0, 1): 40 % road -> non-road
    m[120:130, 20:26] = 128  # window (0, 2): 60 % ignore -> skipped
    m[120:130, 30:34] = 128  # window (0, 3): 40 % ignore, 6 non-ignore of which 3 road -> road
    m[120:130, 34:37] = 255
    w = window_truth(m)
    assert w[0, 0] == 1 and w[0, 1] == 0 and w[0, 2] == -1 and w[0, 3] == 1 and w[1, 0] == 0
