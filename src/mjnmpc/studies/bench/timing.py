"""The summary every bench section gives of a list of times."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["stats"]


def stats(ms: Any) -> dict:
    """Median, 95th percentile, maximum and count of the times ``ms`` [ms]."""
    ms = np.asarray(ms, dtype=float)
    return {
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(ms.max()),
        "n": int(ms.size),
    }
