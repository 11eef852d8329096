"""Separation keeping when the loops run late: the closest approach with and without the
late loop's wider zone (``companion.control.late``), side by side on the same draws.

    .venv/bin/python benchmarks/late_separation.py [--seeds 4] [--sizes 8,16]
        [--profiles ontime,sporadic,stalls,late150,late360] [--allowances 0.1]
        [--physics-dt 0.005] [--spacing 1.2]

A ring of ``m`` UAVs (radius ``1.2 m`` per UAV, one altitude) flies to the antipodal ring
through the middle at once, each UAV its own loop ticking at its own times
(``sim_bridge.simulator.crossing``), with the companion's settings
(``companion.settings.COMPANION_CONTROL``: vehicle lag 0.3 s, reaction 0.6 s, buffer 0.5 m)
and vehicles with tau 0.3 s stepped at 5 ms. The gap between two ticks of a UAV is drawn per
profile:

- ``ontime``: 20 ms +-10 % (a loop on time; the widening must change nothing);
- ``sporadic``: 3 % of the gaps 30-80 ms, the rest on time (a host at 24 UAVs: 1-3 % of
  the intervals late, ``benchmarks/demo.py``);
- ``stalls``: 12 % of the gaps 0.36 s, the rest 20-60 ms (a fleet host at 48 UAVs on two
  cores, docs/scale.md "A pair closer than d_sep at 48");
- ``late150``, ``late360``: 0.15 s or 0.36 s +-50 % every gap (a host that never keeps up).

Every arm (the zone as set, and widened with each allowance of ``--allowances``) draws the
same gaps (one generator per UAV and seed). Printed per size and profile: the closest
approach of any pair (m) for each seed and their median, how many pairs came closer than
d_sep (2 m), when the ring had crossed (every UAV within 0.5 m of its slot), and how far
from its slot the worst UAV ended. Pure: no processes, no clock; the same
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
from sim_bridge.simulator.crossing import GAP_PROFILES, Crossing, Gaps, fly_crossing


def fly(m: int, gaps: Gaps, seed: int, allowance: float | None, physics_dt: float,
        spacing: float) -> Crossing:
    """One crossing with the companion's settings; ``allowance`` None: the zone as set."""
    update: dict[str, float] = {"separation_late_window_s": 0.0}
    if allowance is not None:
        update = {"separation_late_allowance_s": allowance}
    control = COMPANION_CONTROL.model_copy(update=update)
    return fly_crossing(m, control, gaps, seed, physics_dt=physics_dt, spacing_m=spacing)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4, help="seeds per size and profile")
    ap.add_argument("--sizes", default="8,16", help="ring sizes, comma-separated")
    ap.add_argument("--profiles", default=",".join(GAP_PROFILES),
                    help=f"gap profiles, comma-separated, of {sorted(GAP_PROFILES)}")
    ap.add_argument("--physics-dt", type=float, default=0.005,
                    help="the vehicles' step, s (a tick falls on the first step at or after it)")
    ap.add_argument("--spacing", type=float, default=1.2,
                    help="ring radius per UAV, m")
    default = COMPANION_CONTROL.separation_late_allowance_s
    ap.add_argument("--allowances", default=str(default),
                    help=f"separation_late_allowance_s values to fly beside the zone as set, "
                    f"s, comma-separated (default: the setting's, {default})")
    args = ap.parse_args()
    arms: dict[str, float | None] = {"off": None}
    arms.update({f"on {a}": float(a) for a in args.allowances.split(",")})
    sizes = [int(s) for s in args.sizes.split(",")]
    profiles = args.profiles.split(",")
    unknown = sorted(set(profiles) - set(GAP_PROFILES))
    if unknown:
        ap.error(f"unknown --profiles {unknown}; known: {sorted(GAP_PROFILES)}")
    print(f"closest approach of any pair, m (d_sep {COMPANION_CONTROL.d_sep_m} m), pairs "
          "below d_sep in brackets; off: the zone as set, on A: widened by the gaps beyond "
          "an allowance of A s; converged: median time every UAV was within 0.5 m of its "
          "slot (of the seeds that did in 25 s)")
    for m in sizes:
        for name in profiles:
            for arm, allowance in arms.items():
                runs = [fly(m, GAP_PROFILES[name], seed, allowance, args.physics_dt, args.spacing)
                        for seed in range(args.seeds)]
                seeds = " ".join(f"{r.closest_m:5.2f} ({r.close_pairs})" for r in runs)
                median = statistics.median(r.closest_m for r in runs)
                off_slot = max(r.off_slot_m for r in runs)
                done = [r.converged_s for r in runs if r.converged_s is not None]
                converged = f"{statistics.median(done):4.1f} s" if done else "   - "
                print(f"{m:3d} UAVs {name:8s} {arm:8s} median {median:5.2f}   {seeds}"
                      f"   converged {converged} ({len(done)})"
                      f"   end <= {off_slot:.2f} m from slot", flush=True)


if __name__ == "__main__":
    main()
