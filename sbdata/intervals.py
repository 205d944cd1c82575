"""Mean and 95% confidence interval of a handful of measurements (seeds, days)."""

from __future__ import annotations

import numpy as np
from scipy import stats


def interval(values: list[float | None]) -> dict | None:
    """{"mean", "ci95" (Student-t half-width; None for one value), "n"}; None when any value is None."""
    if any(v is None for v in values):
        return None
    a = np.asarray(values, np.float64)
    n = len(a)
    mean = float(a.mean())
    if n < 2:
        return {"mean": mean, "ci95": None, "n": n}
    half = float(stats.t.ppf(0.975, n - 1) * a.std(ddof=1) / np.sqrt(n))
    return {"mean": mean, "ci95": half, "n": n}
