"""Separation keeping when the loops run late: the closest approach with and without the
late loop's wider zone (``companion.control.late``), side by side on the same draws.

    .venv/bin/python benchmarks/late_separation.py [--seeds 4] [--sizes 8,16]
        [--profiles ontime,stalls,late150,late360] [--physics-dt 0.005] [--spacing 1.2]

A ring of ``m`` UAVs (radius ``1.2 m`` per UAV, one altitude) flies to the antipodal ring
through the middle at once, each UAV its own loop ticking at its own times
(``sim_bridge.simulator.crossing``), with the companion's settings
(``companion.settings.COMPANION_CONTROL``: vehicle lag 0.3 s, reaction 0.6 s, buffer 0.5 m)
and vehicles with tau 0.3 s stepped at 5 ms. The gap between two ticks of a UAV is drawn per
profile:

- ``ontime``: 20 ms +-10 % (a loop on time; the widening must change nothing);
- ``stalls``: 12 % of the gaps 0.36 s, the rest 20-60 ms (a fleet host at 48 UAVs on two
  cores, docs/scale.md "A pair closer than d_sep at 48");
- ``late150``, ``late360``: 0.15 s or 0.36 s +-50 % every gap (a host that never keeps up).

Both arms draw the same gaps (one generator per UAV and seed). Printed per size and
profile: the closest approach of any pair (m) for each seed, off and on, their medians,
how many pairs came closer than d_sep (2 m), and how far from its slot the worst UAV
ended (the crossing was flown). Pure: no processes, no clock; the same
law and the same ``LateReaction`` the daemon runs.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

# Run as a file, this folder comes first on sys.path, and benchmarks/companion.py would
# shadow the package of that name.
if sys.path and Path(sys.path[0] or ".").resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)

from companion.settings import COMPANION_CONTROL
from sim_bridge.simulator.crossing import Crossing, Gaps, fly_crossing

PROFILES: dict[str, Gaps] = {
    "ontime": lambda rng: 0.02 * rng.uniform(0.9, 1.1),
    "stalls": lambda rng: 0.36 if rng.random() < 0.12 else rng.uniform(0.02, 0.06),
    "late150": lambda rng: 0.15 * rng.uniform(0.5, 1.5),
    "late360": lambda rng: 0.36 * rng.uniform(0.5, 1.5),
}


def fly(m: int, gaps: Gaps, seed: int, late: bool, physics_dt: float, spacing: float
        ) -> Crossing:
    control = COMPANION_CONTROL.model_copy(
        update={"separation_late_window_s": 1.0 if late else 0.0})
    return fly_crossing(m, control, gaps, seed, physics_dt=physics_dt, spacing_m=spacing)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4, help="seeds per size and profile")
    ap.add_argument("--sizes", default="8,16", help="ring sizes, comma-separated")
    ap.add_argument("--profiles", default=",".join(PROFILES),
                    help=f"gap profiles, comma-separated, of {sorted(PROFILES)}")
    ap.add_argument("--physics-dt", type=float, default=0.005,
                    help="the vehicles' step, s (a tick falls on the first step at or after it)")
    ap.add_argument("--spacing", type=float, default=1.2,
                    help="ring radius per UAV, m")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    profiles = args.profiles.split(",")
    unknown = sorted(set(profiles) - set(PROFILES))
    if unknown:
        ap.error(f"unknown --profiles {unknown}; known: {sorted(PROFILES)}")
    print(f"closest approach of any pair, m (d_sep {COMPANION_CONTROL.d_sep_m} m); "
          "pairs below d_sep in brackets; off = zone as set, on = widened by late ticks")
    for m in sizes:
        for name in profiles:
            rows = {arm: [fly(m, PROFILES[name], seed, arm == "on", args.physics_dt, args.spacing)
                          for seed in range(args.seeds)] for arm in ("off", "on")}
            for arm, runs in rows.items():
                seeds = " ".join(f"{r.closest_m:5.2f} ({r.close_pairs})" for r in runs)
                median = statistics.median(r.closest_m for r in runs)
                off_slot = max(r.off_slot_m for r in runs)
                print(f"{m:3d} UAVs {name:8s} {arm:3s} median {median:5.2f}   {seeds}"
                      f"   end <= {off_slot:.2f} m from slot", flush=True)


if __name__ == "__main__":
    main()
