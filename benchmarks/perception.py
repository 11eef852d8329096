"""Does the planned formation track better than a random one, by what log det F predicts?

    .venv/bin/python benchmarks/perception.py [--duration 30] [--draw K] [--seeds 0 1]

The flown analogue of the paper's task-level claim (its Gazebo validation against 100
hemispherically sampled formations with the same sensors). For each seed it flies the whole
demo (mock vehicles, companions, simulated sensors, the ground's EKF) twice, side by side in
one run: in the recommended formation, and in the hemispherical random formation of median
log det F (or draw ``K``). It prints, per flight, log det F, the steady-state sigma the plan
predicts (Riccati), the achieved position RMSE against the truth over the track phase, their
ratio, the mean NEES with its interval, and the ratio of the random formation's RMSE to the
planned one's beside the ratio the predictions give.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

# Run as a file, this folder comes first on sys.path, and benchmarks/protocol.py and
# benchmarks/companion.py would shadow the packages of those names.
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from rich.console import Console

from gcs.demo import DemoSettings
from gcs.demo_run import run_demo
from gcs.missionlog import LogKind, read_log
from gcs.planning import plan_formation
from gcs.planning.planner import draw_plan
from gcs.settings import GroundSettings


def median_draw(uavs: int) -> int:
    """The hemispherical draw of median log det F, for the plan the demo makes."""
    g = GroundSettings()
    s = g.plan.model_copy(update={"allocation": g.plan.allocation.model_copy(
        update={"n_max": max(2, uavs)})})
    result = plan_formation(s)
    ranked = sorted(range(len(result.draws)),
                    key=lambda k: draw_plan(result, k).figures.logdet_f)
    return ranked[len(ranked) // 2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=30.0, help="tracking seconds")
    ap.add_argument("--draw", type=int, default=None, help="hemispherical draw (default: median)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = ap.parse_args()
    draw = median_draw(6) if args.draw is None else args.draw
    quiet = Console(file=open("/dev/null", "w"), width=120)  # noqa: SIM115
    print(f"hemispherical draw {draw}; {args.duration:.0f} s of tracking per flight")
    print(f"{'seed':>4} {'formation':<16} {'log det F':>9} {'pred cm':>8} {'RMSE cm':>8} "
          f"{'ratio':>6} {'NEES':>6} {'interval':>13} {'ok':>3}")
    for seed in args.seeds:
        rows = {}
        for name, extra in (("planned", []), (f"hemispherical{draw}", [f"fly_draw={draw}"])):
            demo = DemoSettings(duration_s=args.duration, seed=seed)
            with tempfile.TemporaryDirectory() as tmp:
                r = run_demo(demo, Path(tmp) / "demo", live=False, console=quiet,
                             overrides=extra)
                logdet = _logdet(Path(tmp) / "demo" / "mission.jsonl")
            assert r.summary is not None
            p = r.summary.perception
            rows[name] = p
            interval = "-" if p.nees_interval is None else \
                f"[{p.nees_interval[0]:.2f}, {p.nees_interval[1]:.2f}]"
            print(f"{seed:>4} {name:<16} {logdet:>9} {_cm(p.predicted_sigma_m):>8} "
                  f"{_cm(p.rmse_m):>8} {_num(p.rmse_over_predicted):>6} "
                  f"{_num(p.nees_mean):>6} {interval:>13} {'yes' if r.ok else 'NO':>3}"
                  + ("" if r.ok else "  " + "; ".join(r.reasons)))
        a, b = rows["planned"], rows[f"hemispherical{draw}"]
        if a.rmse_m and b.rmse_m and a.predicted_sigma_m and b.predicted_sigma_m:
            print(f"     random / planned: RMSE {b.rmse_m / a.rmse_m:.2f}x, predicted "
                  f"{b.predicted_sigma_m / a.predicted_sigma_m:.2f}x")


def _logdet(log: Path) -> str:
    """log det F of the last plan the flight flew."""
    plans = [rec.body["plan"] for rec in read_log(log) if rec.kind is LogKind.PLAN]
    return "-" if not plans else f"{plans[-1]['figures']['logdet_f']:.2f}"


def _cm(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.2f}"


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


if __name__ == "__main__":
    main()
