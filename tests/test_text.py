from rrr_drake.text import counted, listed


def test_counted_uses_the_singular_for_one_only():
    assert counted(1, "trajectory", "trajectories") == "1 trajectory"
    assert counted(2, "trajectory", "trajectories") == "2 trajectories"
    assert counted(0, "row") == "0 rows"
    assert counted(1, "row") == "1 row"


def test_listed_writes_numbers_without_brackets_or_reprs():
    import numpy as np

    assert listed(np.array([0, 0, 0, 0])) == "0, 0, 0, 0"
    assert listed(np.round(np.array([1.5, 4.5]), 3), last=" and ") == "1.5 and 4.5"
    assert listed([3.0], last=" and ") == "3"
    assert listed([1, 2, 3], last=" and ") == "1, 2 and 3"
    assert listed([]) == "none"
