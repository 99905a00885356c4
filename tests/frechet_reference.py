"""A fast NumPy reference for the discrete Fréchet distance, for tests that check many long drawings.

``similaritymeasures.frechet_dist`` fills the Eiter–Mannila table one cell at a time in Python
(about 2 s for two 1000-point curves). Here a row of the table is computed at once: the row
recurrence ``C[i, j] = max(d[i, j], min(a[j], C[i, j-1]))`` with ``a[j] = min(C[i-1, j], C[i-1, j-1])``
applies to ``C[i, j-1]`` the clamp ``x -> clip(x, d[i, j], max(a[j], d[i, j]))``; clamps compose
into clamps, so every prefix of the row is one clamp, found by a doubling scan (log2 m steps),
and ``C[i, j]`` is that clamp's upper end. A different algorithm from both ``esl_mjx.data.metrics``
(a JAX anti-diagonal wavefront) and similaritymeasures; ``tests/test_metrics.py`` checks it against
similaritymeasures on random curves.
"""

from __future__ import annotations

import numpy as np

__all__ = ["frechet_reference"]


def frechet_reference(p, q) -> float:
    """Discrete Fréchet distance between curves ``p`` (n, d) and ``q`` (m, d) (Euclidean point distance)."""
    p, q = np.asarray(p, np.float64), np.asarray(q, np.float64)
    d = np.sqrt(((p[:, None, :] - q[None, :, :]) ** 2).sum(-1))  # (n, m)
    prev = np.maximum.accumulate(d[0])  # row 0: C[0, j] = max(d[0, :j + 1])
    for row in d[1:]:
        a = np.minimum(prev, np.concatenate([[np.inf], prev[:-1]]))  # min(C[i-1, j], C[i-1, j-1]); j = 0: C[i-1, 0]
        a[0] = prev[0]
        lo, hi = row.copy(), np.maximum(a, row)  # the clamp of cell j
        k = 1
        while k < len(row):  # prefix compositions: (clamp j) after (clamp of the k cells before)
            lo[k:], hi[k:] = np.clip(lo[:-k], lo[k:], hi[k:]), np.clip(hi[:-k], lo[k:], hi[k:])
            k *= 2
        prev = hi  # C[i, j] = the prefix clamp applied to +inf
    return float(prev[-1])
