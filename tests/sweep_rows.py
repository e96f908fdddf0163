"""Row comparison shared by the sweep tests: exact equality, NaN equal to NaN."""

from __future__ import annotations

import math


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def assert_same_rows(got: list[dict], want: list[dict]) -> None:
    """The same rows in the same order, every value identical (NaN matching NaN)."""
    assert len(got) == len(want), (len(got), len(want))
    for k, (g, w) in enumerate(zip(got, want)):
        assert list(g) == list(w), (k, list(g), list(w))
        bad = [c for c in g if not _same(g[c], w[c])]
        assert not bad, (k, {c: (g[c], w[c]) for c in bad})
    keys = [(r["design"], r["trajectory"]) for r in got]
    assert len(set(keys)) == len(keys), "duplicate rows"
