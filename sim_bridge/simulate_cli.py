"""``infoswarm simulate``: fly a planned formation offline and compare the control laws.

Prints the paper's "Performance of different flight control" table with the paper's
numbers beside ours, for each preset asked; writes per run the 3D trajectories and the
X/Y/Z position-error evolution (PNG) and all metrics (``metrics.json``) under ``--out``.

Settings: a TOML file (``--config``) with ``[control]`` and ``[scenario]`` tables, and
``--set control.k1=3 --set scenario.duration_s=30``; the preset is the base they change.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from infoswarm.domain.plan import Plan
    from sim_bridge.simulator.scenario import SimulateSettings

LAWS = ("log", "quadratic", "apf")  # companion.control.Law, spelled out: keeps --help fast
PRESET_NAMES = ("default", "paper")  # companion.control.PRESETS

PAPER_TABLE: dict[str, dict[str, float]] = {
    # paper Tab. "Performance of different flight control"
    "log": {"path": 15.62, "verr_mean": 0.678, "verr_max": 7.666, "final": 0.056, "e": 437.7},
    "quadratic": {
        "path": 29.60, "verr_mean": 1.736, "verr_max": 8.907, "final": 0.085, "e": 2858.8,
    },
    "apf": {"path": 19.40, "verr_mean": 0.883, "verr_max": 10.865, "final": 0.107, "e": 1043.5},
}  # fmt: skip
COLUMNS = [  # header, key in PAPER_TABLE ("" if the paper has none), key in FlightMetrics
    ("dist m", "path", "path_length_m"),
    ("v err m/s", "verr_mean", "velocity_error_mean_mps"),
    ("v err max", "verr_max", "velocity_error_max_mps"),
    ("final err m", "final", "final_position_error_m"),
    ("E_total", "e", "e_total"),  # applied acceleration
    ("E_cmd", "", "e_total_commanded"),
    ("min sep m", "", "min_separation_m"),
    ("conv s", "", "time_to_converge_s"),  # every UAV within 0.5 m of its slot from then on
]
LAW_TITLE = {"log": "Logarithmic", "quadratic": "Quadratic", "apf": "Classical APF"}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plan", type=Path, help="plan JSON (default: the planner's Alg. 2)")
    parser.add_argument(
        "--controller",
        choices=[*LAWS, "all"],
        default="all",
        help="law(s) to fly (sets control.law)",
    )
    parser.add_argument(
        "--preset", choices=[*PRESET_NAMES, "both"], default="both", help="base control settings"
    )
    parser.add_argument("--config", type=Path, help="TOML with [control] and [scenario]")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change one setting, e.g. control.k1=3 or scenario.duration_s=30 (repeatable)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out/simulate"), help="directory for PNGs and JSON"
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNGs")


def load(preset_name: str, config: Path | None, overrides: list[str]) -> SimulateSettings:
    """The preset, then the file, then ``--set``. Errors name the field and its range."""
    from pydantic import ValidationError

    from companion.control.settings import PRESETS
    from infoswarm.config import apply_overrides, problems_from, read_toml
    from infoswarm.errors import SettingsError
    from sim_bridge.simulator.scenario import SimulateSettings

    data: dict[str, Any] = {"control": dict(PRESETS[preset_name])}
    if config is not None:
        for section, table in read_toml(config).items():
            if isinstance(table, dict) and isinstance(data.get(section), dict):
                data[section] = {**data[section], **table}
            else:
                data[section] = table
    data = apply_overrides(data, overrides)
    try:
        return SimulateSettings.model_validate(data)
    except ValidationError as exc:
        raise SettingsError(problems_from(exc), str(config) if config else None) from exc


def _plan(path: Path | None) -> Plan:
    from pydantic import ValidationError

    from infoswarm.domain.plan import Plan

    if path is not None:
        from infoswarm.errors import FieldProblem, SettingsError

        try:
            return Plan.load(path)
        except (OSError, ValidationError) as exc:
            raise SettingsError([FieldProblem("--plan", str(path), f"unusable: {exc}")]) from exc
    from gcs.planning import PlanSettings, plan_formation

    return plan_formation(PlanSettings()).variants["alg2_sector"]


def _fmt(x: float) -> str:
    return f"{x:.1f}" if abs(x) >= 100 else f"{x:.3f}"


def _table(preset_name: str, results: dict[str, dict[str, float]]) -> Any:
    from rich import box
    from rich.table import Table

    table = Table(
        box=box.SIMPLE_HEAD,
        title=f"Performance of different flight control (preset '{preset_name}')",
        caption="E_total: sum_i int |u_i|^2 dt of the applied acceleration, m^2/s^3; "
        "E_cmd: of the commanded one",
    )
    table.add_column("law")
    for header, _, _ in COLUMNS:
        table.add_column(header, justify="right")
    for law, metrics in results.items():
        paper = PAPER_TABLE[law]
        table.add_row(
            f"{law} (paper)", *[_fmt(paper[k]) if k else "" for _, k, _ in COLUMNS], style="dim"
        )
        table.add_row(f"{law} (ours)", *[_fmt(metrics[k]) for _, _, k in COLUMNS])
    return table


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from companion.control.settings import Law
    from sim_bridge.simulator import flight_metrics, simulate

    console = Console()
    console.width = max(console.width, 100)  # the table's width, also when piped
    plan = _plan(args.plan)
    laws = list(LAWS) if args.controller == "all" else [args.controller]
    presets = list(PRESET_NAMES) if args.preset == "both" else [args.preset]
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"plan_id": plan.plan_id, "variant": plan.variant, "runs": {}}
    report["paper"] = PAPER_TABLE
    for name in presets:
        settings = load(name, args.config, args.overrides)
        results: dict[str, dict[str, float]] = {}
        for law in laws:
            control = settings.control.model_copy(update={"law": Law(law)})
            run_ = simulate(plan, control, settings.scenario)
            metrics = flight_metrics(run_).as_dict()
            results[law] = metrics
            report["runs"][f"{name}/{law}"] = {
                "metrics": metrics,
                "control": control.model_dump(mode="json"),
                "scenario": settings.scenario.model_dump(mode="json"),
            }
            if not args.no_figures:
                from sim_bridge.simulator.figures import errors_png, trajectories_png

                title = f"{LAW_TITLE[law]} — preset '{name}'"
                trajectories_png(run_, title, out / f"trajectories_{name}_{law}.png")
                errors_png(run_, title, out / f"errors_{name}_{law}.png")
        console.print(_table(name, results))
    (out / "metrics.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    console.print(f"wrote {out}/metrics.json" + ("" if args.no_figures else " and the PNGs"))
    return 0
