"""The failure-aware quantile of the law table and the comparison.

A run that fails (its time is ``inf`` or NaN) counts as *never*: it sorts after every finite time,
so a quantile that touches a failure is ``inf``. Between two finite order statistics the quantile
interpolates linearly (numpy's default ``"linear"`` method).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["failure_quantile"]


def failure_quantile(values, q: float) -> float:
    """The ``q``-quantile of ``values`` with every non-finite value a failure (``inf``).

    ``inf`` when the quantile touches a failure (more than ``1 - q`` of the runs failed, up to the
    interpolation), NaN for no values.
    """
    x = np.sort(np.where(np.isfinite(values), values, np.inf))
    if x.size == 0:
        return math.nan
    k = q * (x.size - 1)
    lo, hi = int(math.floor(k)), int(math.ceil(k))
    if not np.isfinite(x[hi]):
        return math.inf
    return float(x[lo] + (x[hi] - x[lo]) * (k - lo))
