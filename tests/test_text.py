from rrr_drake.text import counted


def test_counted_uses_the_singular_for_one_only():
    assert counted(1, "trajectory", "trajectories") == "1 trajectory"
    assert counted(2, "trajectory", "trajectories") == "2 trajectories"
    assert counted(0, "row") == "0 rows"
    assert counted(1, "row") == "1 row"
