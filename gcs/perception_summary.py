"""How well the swarm's own sensors tracked the target, from the mission log alone (pure).

The ground service logs every detection it fused (``detection``), its track at the publish
rate with the position covariance (``track``) and, in simulation, the target's truth
(``truth``). Over the ``track`` phase (spec "The perception loop", "Figures"):

- position RMSE ``sqrt(mean |p_est - p_true|^2)`` (3D, m), the truth interpolated linearly to
  each estimate's stamp;
- NEES ``e^T P^-1 e`` on the position, averaged over time, with its 95% interval. The
  estimates come at 20 Hz and their errors are correlated over the filter's memory, so the
  interval is that of a chi-square mean over the *effective* number of independent samples,
  ``n_eff = n / tau`` with ``tau`` the integrated autocorrelation time of the NEES series
  (summed over lags until the autocorrelation first falls below zero); with independent
  samples ``tau = 1`` and this is the textbook interval;
- per UAV: the fraction of the phase in which it saw the target (the share of
  ``SEEN_BIN_S`` bins holding at least one of its detections) and its detections per second;
- the track's losses (a ``track`` record whose status is ``lost``);
- what became of the detections (the ``fusion`` records, the fusion's counts once a second,
  differenced over the phase, so to within a second at its ends): fused, outside the gate,
  and dropped as *late*, stamped before a detection already committed (one that reached the
  ground more than the reorder window after its exposure, behind later ones); and the
  latency of the fused ones, from exposure to the ground (the record's time).
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.missionlog import LogKind, LogRecord
from gcs.tracking.nees import nees_interval

Array = npt.NDArray[np.float64]
VERDICT_PROBABILITY = 0.999
"""The verdict calls the filter inconsistent outside this interval, not the 95% one that the
summary reports (issue 9's target): a verdict that fails one good run in twenty says
nothing; one in a thousand, and a mean NEES 20% off on a minute of tracking, does."""
SEEN_BIN_S = 0.2
"""A UAV saw the target in a bin of this length if one of its detections falls in it (the
LiDAR's 10 Hz period twice: a UAV that sees at its rate fills every bin)."""


@dataclass
class UavPerception:
    seen_fraction: float
    detections_per_s: float
    detections: int


@dataclass
class PerceptionFigures:
    track_records: int = 0  # the log's track records (0: the swarm's sensors did not track)
    estimates: int = 0  # of them, those inside the track phase that were tracking
    rmse_m: float | None = None
    predicted_sigma_m: float | None = None
    rmse_over_predicted: float | None = None
    nees_mean: float | None = None
    nees_interval: tuple[float, float] | None = None
    nees_n_eff: float | None = None
    nees_consistent: bool | None = None  # inside the 95% interval (issue 9's target)
    nees_interval_verdict: tuple[float, float] | None = None  # the 99.9% one the verdict uses
    track_losses: int = 0
    uavs: dict[int, UavPerception] = field(default_factory=dict)
    fusion: dict[str, int] | None = None  # the fusion's counts over the phase (None: no record)
    late_share: float | None = None  # late / (late + committed) over the phase
    reorder_window_s: float | None = None
    latency_p50_ms: float | None = None  # the fused detections', exposure to the ground
    latency_p99_ms: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def integrated_autocorrelation(x: Array) -> float:
    """``1 + 2 sum_k rho_k`` over lags until ``rho_k`` first drops below zero (>= 1)."""
    n = x.size
    if n < 4:
        return 1.0
    d = x - x.mean()
    var = float(d @ d)
    if var <= 0.0:
        return 1.0
    spec = np.fft.rfft(d, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[:n] / var
    tau = 1.0
    for k in range(1, n):
        if acf[k] < 0.0:
            break
        tau += 2.0 * float(acf[k])
    return max(1.0, tau)


def interp_truth(
    truth: list[tuple[float, Array]], t: Array
) -> tuple[Array, npt.NDArray[np.bool_]]:
    """Truth at times ``t`` (linear), and a mask of the times inside the truth's span."""
    ts = np.array([x[0] for x in truth])
    ps = np.array([x[1] for x in truth])
    inside = (t >= ts[0]) & (t <= ts[-1])
    out = np.stack([np.interp(t, ts, ps[:, k]) for k in range(3)], axis=-1)
    return out, inside


def perception_figures(records: Iterable[LogRecord]) -> PerceptionFigures:
    tracks: list[tuple[float, Array, Array, str]] = []
    changes: list[tuple[float, str]] = []  # the track's status changes
    truth: list[tuple[float, Array]] = []
    detections: dict[int, list[float]] = defaultdict(list)
    latencies: list[tuple[float, float]] = []  # (received, received - exposure)
    fusion: list[tuple[float, dict[str, Any]]] = []
    phases: list[tuple[float, str]] = []
    predicted: float | None = None
    for rec in records:
        b = rec.body
        if rec.kind is LogKind.TRACK and "position" not in b:
            changes.append((float(b["stamp"]), str(b["status"])))
        elif rec.kind is LogKind.TRACK:
            tracks.append((float(b["stamp"]), np.asarray(b["position"], dtype=float),
                           np.asarray(b["position_covariance"], dtype=float), str(b["status"])))
        elif rec.kind is LogKind.TRUTH:
            truth.append((float(b["stamp"]), np.asarray(b["position"], dtype=float)))
        elif rec.kind is LogKind.DETECTION:
            detections[int(b["uav_id"])].append(float(b["exposure_unix"]))
            latencies.append((rec.t, rec.t - float(b["exposure_unix"])))
        elif rec.kind is LogKind.FUSION:
            fusion.append((rec.t, b))
        elif rec.kind is LogKind.EVENT:
            phases.append((rec.t, str(b["phase"])))
        elif rec.kind is LogKind.PLAN:
            figs = b.get("plan", b).get("figures", {})
            predicted = figs.get("predicted_sigma_m", predicted)
    windows = phase_windows(phases, "track")
    out = PerceptionFigures(predicted_sigma_m=predicted, track_records=len(tracks))

    def tracking(t: float) -> bool:
        return any(a <= t < b for a, b in windows)

    out.track_losses = sum(1 for t, status in changes if status == "lost" and tracking(t))
    if not windows:
        return out
    last = max((x[0] for x in tracks), default=windows[0][0])
    _per_uav(out, detections, [(a, min(b, last)) for a, b in windows if a < last])
    _fusion(out, fusion, windows)
    fused_latency = [dt for t, dt in latencies if tracking(t)]
    if fused_latency:
        p50, p99 = np.percentile(fused_latency, [50.0, 99.0])
        out.latency_p50_ms, out.latency_p99_ms = 1e3 * float(p50), 1e3 * float(p99)
    est = [x for x in tracks if tracking(x[0]) and x[3] == "tracking"]
    if not est or len(truth) < 2:
        return out
    truth.sort(key=lambda x: x[0])
    stamps = np.array([x[0] for x in est])
    p_true, inside = interp_truth(truth, stamps)
    if not inside.any():
        return out
    e = np.array([x[1] for x in est])[inside] - p_true[inside]
    covs = np.array([x[2] for x in est])[inside]
    out.estimates = int(inside.sum())
    out.rmse_m = float(math.sqrt(np.mean(np.sum(e**2, axis=1))))
    nees = np.einsum("ni,ni->n", e, np.linalg.solve(covs, e[..., None])[..., 0])
    out.nees_mean = float(nees.mean())
    out.nees_n_eff = max(1.0, float(nees.size / integrated_autocorrelation(nees)))
    out.nees_interval = nees_interval(out.nees_n_eff)
    out.nees_consistent = out.nees_interval[0] <= out.nees_mean <= out.nees_interval[1]
    out.nees_interval_verdict = nees_interval(out.nees_n_eff, probability=VERDICT_PROBABILITY)
    if predicted:
        out.rmse_over_predicted = out.rmse_m / predicted
    return out


def phase_windows(phases: list[tuple[float, str]], name: str) -> list[tuple[float, float]]:
    """Every stretch of the phase ``name`` (a re-plan sends the swarm back to formation)."""
    return [(t, phases[k + 1][0] if k + 1 < len(phases) else math.inf)
            for k, (t, phase) in enumerate(phases) if phase == name]


FUSED = ("accepted", "started")  # the fusion's outcomes that put a detection into the track
COMMITTED = (*FUSED, "gated", "unusable", "held")  # every outcome of a detection not late


def _fusion(out: PerceptionFigures, records: list[tuple[float, dict[str, Any]]],
            windows: list[tuple[float, float]]) -> None:
    """The fusion's counts over ``windows``: each the last record at its end less the last
    at its start (none before: zero)."""
    if not records:
        return
    records.sort(key=lambda r: r[0])

    def at(t: float) -> dict[str, Any]:
        before = [b for u, b in records if u <= t]
        return before[-1] if before else {}

    counts: Counter[str] = Counter()
    for a, b in windows:
        counts.update(counts_between(at(a), at(b)))
    out.fusion = {n: counts[n] for n in (*COMMITTED, "late", "reordered")}
    out.reorder_window_s = records[-1][1].get("reorder_window_s")
    out.late_share = late_share(counts)


def counts_between(start: Mapping[str, Any], end: Mapping[str, Any]) -> dict[str, int]:
    """The fusion's counts from ``start`` to ``end`` (two of its records; ``start`` may be
    empty: from zero), every integer count of ``end``."""
    return {k: v - int(start.get(k, 0)) for k, v in end.items()
            if isinstance(v, int) and not isinstance(v, bool)}


def late_share(counts: Mapping[str, int]) -> float | None:
    """Of the detections in the fusion's ``counts`` (differences over a span), the share
    dropped as late; None without any."""
    offered = counts.get("late", 0) + sum(counts.get(n, 0) for n in COMMITTED)
    return counts.get("late", 0) / offered if offered else None


def _per_uav(out: PerceptionFigures, detections: dict[int, list[float]],
             windows: list[tuple[float, float]]) -> None:
    span = sum(b - a for a, b in windows)
    if span <= 0:
        return
    for uid, stamps in sorted(detections.items()):
        filled: set[tuple[int, int]] = set()
        count, bins = 0, 0
        for w, (t0, t1) in enumerate(windows):
            n = max(1, math.floor((t1 - t0) / SEEN_BIN_S))
            bins += n
            inside = [t for t in stamps if t0 <= t < t0 + n * SEEN_BIN_S]
            count += len(inside)
            filled |= {(w, math.floor((t - t0) / SEEN_BIN_S)) for t in inside}
        out.uavs[uid] = UavPerception(seen_fraction=len(filled) / bins,
                                      detections_per_s=count / span, detections=count)


def perception_verdict(f: PerceptionFigures, rmse_factor: float = 1.5) -> list[str]:
    """What an operator would call a failure of the perception loop (issue 9's targets):
    no track, a track lost, an RMSE above ``rmse_factor`` times the plan's prediction, an
    overconfident filter (mean NEES above its 99.9% bound, :data:`VERDICT_PROBABILITY`: its
    covariance, the planner's prior and the gate's, claims more than it has). A conservative
    filter (NEES below 3: the white-acceleration q is sized for the target's turns, and the
    demo's target turns slowly) is reported by the summary, not failed. Nothing when the
    log holds no track (another target source)."""
    if f.track_records == 0:
        return []
    if f.estimates == 0:
        return ["the swarm's sensors never tracked the target during the track phase"]
    out = []
    if f.track_losses:
        out.append(f"the track was lost {f.track_losses} time(s) while tracking")
    predicted = f.predicted_sigma_m
    if f.rmse_m is not None and predicted and f.rmse_m > rmse_factor * predicted:
        out.append(f"target RMSE {f.rmse_m * 100:.1f} cm is over {rmse_factor}x the plan's "
                   f"predicted {predicted * 100:.1f} cm" + _late_words(f))
    if f.nees_interval_verdict is not None and f.nees_mean is not None:
        hi = f.nees_interval_verdict[1]
        if f.nees_mean > hi:
            out.append(f"the filter is overconfident: mean NEES {f.nees_mean:.2f} above "
                       f"its 99.9% bound {hi:.2f}")
    return out


LATE_TOLD = 0.01
"""From this share of detections too late to be fused on, a verdict on the RMSE says so (the
plan's prediction counts every one of them), and the live view's track line shows it."""


def _late_words(f: PerceptionFigures) -> str:
    if f.late_share is None or f.late_share < LATE_TOLD:
        return ""
    window = "" if f.reorder_window_s is None else f" {f.reorder_window_s:g} s"
    latency = ("" if f.latency_p50_ms is None else
               f"; the fused ones took {f.latency_p50_ms:.0f} ms from exposure to the ground "
               "(median)")
    return (f" ({100 * f.late_share:.0f}% of the detections came later than the fusion's"
            f"{window} reorder window and were dropped{latency})")


SEEN_TOLD = 0.9
"""In a swarm summarised by sensor (:func:`perception_rows`), a UAV that saw the target
less than this share of the track phase gets a row of its own: the plan keeps the target
inside every field of view, 5 deg in (96-100 % at 48 UAVs, 2026-12-24)."""
RATE_TOLD = 0.5
"""... and one that sent less than this share of its sensor kind's median detections a
second (its detector or its link dropped them)."""


def perception_rows(f: PerceptionFigures, sensors: Mapping[int, str] | None = None,
                    per_uav_up_to: int | None = None) -> list[tuple[str, str]]:
    """The summary table's rows for the perception loop (none without a track).

    Each UAV's sight of the target has a row; with more UAVs than ``per_uav_up_to``, a row
    per sensor kind (``sensors``: uav -> kind) with the spread over its UAVs, and a row for
    each UAV the operator should look at (under :data:`SEEN_TOLD` of the time, or under
    :data:`RATE_TOLD` of its kind's median rate), the worst first, at most
    ``per_uav_up_to``."""
    if f.track_records == 0:
        return []

    def cm(x: float | None) -> str:
        return "-" if x is None else f"{x * 100:.2f} cm"

    nees = "-"
    if f.nees_mean is not None and f.nees_interval is not None:
        lo, hi = f.nees_interval
        nees = f"{f.nees_mean:.2f} in [{lo:.2f}, {hi:.2f}]" + ("" if f.nees_consistent
                                                               else " (outside)")
    rows = [
        ("target RMSE while tracking / predicted sigma",
         f"{cm(f.rmse_m)} / {cm(f.predicted_sigma_m)}"
         + ("" if f.rmse_over_predicted is None else f" ({f.rmse_over_predicted:.2f}x)")),
        ("mean position NEES (95% interval)", nees),
        ("track lost while tracking", str(f.track_losses)),
    ]
    if f.fusion is not None:
        c = f.fusion
        late = "" if f.late_share is None else f" ({100 * f.late_share:.1f}%)"
        rows.append(("detections while tracking: fused / late / outside the gate",
                     f"{sum(c[n] for n in FUSED)} / {c['late']}{late} / {c['gated']}"))
    if f.latency_p50_ms is not None and f.latency_p99_ms is not None:
        rows.append(("fused detections' latency, exposure to the ground: p50 / p99",
                     f"{f.latency_p50_ms:.0f} / {f.latency_p99_ms:.0f} ms"))
    if per_uav_up_to is None or len(f.uavs) <= per_uav_up_to:
        return rows + [_sight_row(u, p) for u, p in f.uavs.items()]
    return rows + _sight_by_kind(f.uavs, sensors or {}, per_uav_up_to)


def _sight_row(uav: int, p: UavPerception) -> tuple[str, str]:
    return (f"UAV {uav} saw the target", f"{100 * p.seen_fraction:.0f}% of the time, "
            f"{p.detections_per_s:.1f} detections/s")


def _sight_by_kind(uavs: Mapping[int, UavPerception], sensors: Mapping[int, str],
                   most: int) -> list[tuple[str, str]]:
    """A row per sensor kind (``40 camera UAVs saw the target``: the range and median of
    their shares of the time and of their rates), then the UAVs to look at."""
    kinds: dict[str, list[int]] = defaultdict(list)
    for u in uavs:
        kinds[sensors.get(u, "unknown sensor")].append(u)
    rows, told = [], []
    for kind in sorted(kinds):
        seen = np.array([uavs[u].seen_fraction for u in kinds[kind]]) * 100
        rate = np.array([uavs[u].detections_per_s for u in kinds[kind]])
        median_rate = float(np.median(rate))
        rows.append((f"{len(seen)} {kind} UAVs saw the target",
                     f"{seen.min():.0f}-{seen.max():.0f}% of the time (median "
                     f"{np.median(seen):.0f}%), {rate.min():.1f}-{rate.max():.1f} "
                     f"detections/s (median {median_rate:.1f})"))
        told += [u for u in kinds[kind] if uavs[u].seen_fraction < SEEN_TOLD
                 or uavs[u].detections_per_s < RATE_TOLD * median_rate]
    told.sort(key=lambda u: (uavs[u].seen_fraction, uavs[u].detections_per_s))
    rows += [_sight_row(u, uavs[u]) for u in told[:most]]
    if len(told) > most:
        rows.append(("more UAVs that saw the target little",
                     ", ".join(str(u) for u in sorted(told[most:]))))
    return rows
