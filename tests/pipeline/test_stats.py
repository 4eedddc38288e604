"""The Wilson score interval against published values (Newcombe 1998, Table I; Wilson 1927)."""

from __future__ import annotations

import pytest

from pipeline.stats import wilson_interval


@pytest.mark.parametrize("k, n, lo, hi", [
    (81, 263, 0.2553, 0.3662),  # Newcombe's example 1
    (15, 148, 0.0624, 0.1605),  # example 2
    (0, 20, 0.0, 0.1611),  # example 3
    (1, 29, 0.0061, 0.1718),  # example 4
    (9, 10, 0.5958, 0.9821),
    (20, 20, 0.8389, 1.0),
])
def test_wilson_matches_published_intervals(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-4)


def test_wilson_is_symmetric_and_contains_the_rate():
    for n in (1, 7, 20):
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0
            assert wilson_interval(n - k, n) == pytest.approx((1 - hi, 1 - lo))
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)
    with pytest.raises(ValueError, match="n must be"):
        wilson_interval(0, 0)
