"""Percentiles of the loop's latency window, for the status (pure, no numpy).

``numpy.percentile`` costs far more than the sort on 500 values: the daemon asks for two
percentiles at ``status_hz`` from its control loop, where numpy's machinery runs cold
(docs/companion.md, "Benchmarks"). Same method as numpy's default ("linear").
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence


def percentiles(values: Iterable[float], qs: Sequence[float]) -> list[float]:
    """The ``qs`` percentiles (0..100) of ``values``, linearly interpolated between the
    closest ranks, as ``numpy.percentile(values, qs)`` computes them; ``values`` not empty."""
    ordered = sorted(values)
    if not ordered:
        raise ValueError("no values")
    last = len(ordered) - 1
    out = []
    for q in qs:
        if not 0.0 <= q <= 100.0:
            raise ValueError(f"percentile {q} outside 0..100")
        rank = q / 100.0 * last
        lo = int(rank)
        if lo >= last:
            out.append(ordered[last])
            continue
        below, above = ordered[lo], ordered[lo + 1]
        out.append(below + (above - below) * (rank - lo))
    return out
