"""Small statistics for reported rates, and the names of the rows they are reported under."""

from __future__ import annotations

import math

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate ``successes / n`` (95 % by default).

    Unlike the normal approximation p +- z sqrt(p (1 - p) / n) it stays inside [0, 1] and is
    not empty at 0 or n successes, which matters at the 10-20 trials a closed-loop table has."""
    if n < 1:
        raise ValueError(f"wilson_interval: n must be >= 1, got {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"wilson_interval: successes must be in 0..{n}, got {successes}")
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def split_row(name: str) -> tuple[str, str | None]:
    """An evaluated row's variant and online depth: ``ours`` -> (ours, None: params depth.backend),
    ``ours@sensor`` -> (ours, sensor): the same frozen policy, perceiving with another depth.
    The evaluate stage names its rows so, and the paper's reference refers to them so."""
    variant, _, depth = name.partition("@")
    return variant, depth or None
