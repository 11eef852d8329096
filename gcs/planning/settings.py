"""Planner settings: one pydantic model, nested by topic, every default from the spec.

``PlanSettings`` is loaded with ``infoswarm.config.load_settings(PlanSettings, path,
overrides, section="plan")``. Units: metres, degrees (people type degrees; the planner
converts), dBm / dB, Hz. "spec" below means ``shared/spec/model.md``; "paper" its source,
Tab. "Key Simulation Parameters" unless said otherwise.

Single fields carry their ranges; the checks that need two fields (``el_min <= el_max``,
``d_min <= d_max``, a grid with at least one candidate) live in
:meth:`PlanSettings._cross_checks`, which raises :class:`~infoswarm.errors.SettingsError`
naming the field, the value and the allowed range.
"""

from __future__ import annotations

import math
from typing import Literal, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

from infoswarm.errors import FieldProblem, SettingsError

Variant = Literal["alg1", "alg2_sector", "alg2_exact", "ground", "uniform", "refined"]


class _Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CameraSettings(_Settings):
    """Pinhole camera (spec "Sensors"): 1280x720 px, HFOV 50 deg, VFOV 40 deg."""

    width_px: int = Field(default=1280, gt=0, description="image width, pixels (spec)")
    height_px: int = Field(default=720, gt=0, description="image height, pixels (spec)")
    hfov_deg: float = Field(default=50.0, gt=0.0, lt=180.0, description="horizontal FOV (paper)")
    vfov_deg: float = Field(default=40.0, gt=0.0, lt=180.0, description="vertical FOV (paper)")
    range_max_m: float = Field(default=15.0, gt=0.0, description="effective range d_max (spec)")
    noise_u_px2: float = Field(default=6.0, gt=0.0, description="Q_cam[0,0], px^2 (paper)")
    noise_v_px2: float = Field(default=6.0, gt=0.0, description="Q_cam[1,1], px^2 (paper)")
    comm_cost: float = Field(default=1.0, ge=0.0, description="E_comm, relative units (spec)")
    hardware_cost: float = Field(default=1.0, ge=0.0, description="C_sensor, relative (spec)")
    fleet_max: int | None = Field(
        default=None, ge=0, description="camera UAVs available; None: no cap (beyond paper)"
    )

    @property
    def fx(self) -> float:
        """Focal length in pixels along x: (width / 2) / tan(HFOV / 2)."""
        return (self.width_px / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def fy(self) -> float:
        """Focal length in pixels along y: (height / 2) / tan(VFOV / 2)."""
        return (self.height_px / 2) / math.tan(math.radians(self.vfov_deg) / 2)


class LidarSettings(_Settings):
    """Range / azimuth / elevation LiDAR (spec "Sensors")."""

    hfov_deg: float = Field(default=50.0, gt=0.0, lt=180.0, description="horizontal FOV (paper)")
    vfov_deg: float = Field(default=40.0, gt=0.0, lt=180.0, description="vertical FOV (paper)")
    range_max_m: float = Field(default=15.0, gt=0.0, description="effective range d_max (spec)")
    noise_range_m2: float = Field(default=0.1, gt=0.0, description="Q_lidar range, m^2 (paper)")
    noise_azimuth_deg2: float = Field(
        default=0.02, gt=0.0, description="Q_lidar azimuth, deg^2 (spec reads the paper so)"
    )
    noise_elevation_deg2: float = Field(
        default=0.015, gt=0.0, description="Q_lidar elevation, deg^2 (spec reads the paper so)"
    )
    comm_cost: float = Field(default=4.0, ge=0.0, description="E_comm, relative units (spec)")
    hardware_cost: float = Field(default=5.0, ge=0.0, description="C_sensor, relative (spec)")
    fleet_max: int | None = Field(
        default=None, ge=0, description="LiDAR UAVs available; None: no cap (beyond paper)"
    )


class SensorSettings(_Settings):
    camera: CameraSettings = CameraSettings()
    lidar: LidarSettings = LidarSettings()


class GridSettings(_Settings):
    """Candidate grid V about the target (spec "UAV-sensor allocation")."""

    d_min_m: float = Field(default=6.0, gt=0.0, description="nearest range (spec)")
    d_max_m: float = Field(default=14.0, gt=0.0, description="farthest range (spec)")
    d_step_m: float = Field(default=2.0, gt=0.0, description="range step (spec)")
    az_step_deg: float = Field(default=10.0, gt=0.0, le=360.0, description="azimuth step (spec)")
    el_min_deg: float = Field(default=-20.0, gt=-90.0, lt=90.0, description="lowest el (spec)")
    el_max_deg: float = Field(default=20.0, gt=-90.0, lt=90.0, description="highest el (spec)")
    el_step_deg: float = Field(default=10.0, gt=0.0, description="elevation step (spec)")
    fov_margin_deg: float = Field(
        default=0.0, ge=0.0, lt=45.0,
        description="a candidate keeps the target at least this far inside its sensor's "
        "vertical field of view, deg (spec: 0, the edge counts; a flown formation needs a "
        "margin, since at pitch 0 a UAV at |el| = VFOV/2 loses the target with any altitude "
        "error: the ground service flies with 5)",
    )


class AllocationSettings(_Settings):
    """Greedy allocation, Alg. 1, and its baselines."""

    w_comm: float = Field(default=0.18, ge=0.0, description="w1 (paper)")
    w_sensor: float = Field(default=0.20, ge=0.0, description="w2 (paper)")
    threshold: float = Field(default=0.17, description="rho: stop when max gain <= rho (paper)")
    n_max: int = Field(default=10, ge=2, le=64, description="N_max, most UAVs (paper M_max)")
    d_sep_m: float = Field(default=2.0, ge=0.0, description="least UAV separation (spec)")
    monte_carlo_trials: int = Field(default=50, ge=1, description="MC trials (paper)")
    monte_carlo_samples: int = Field(
        default=200, ge=1, description="random allocations per MC trial (paper leaves open)"
    )
    pso_particles: int = Field(default=30, ge=2, description="particle swarm size (paper)")
    pso_iterations: int = Field(default=50, ge=1, description="particle swarm iterations (paper)")
    seed: int = Field(default=0, ge=0, description="seed of the randomised baselines")


class PriorSettings(_Settings):
    """Prior information F0 = P(t|t-1)^-1 (spec: isotropic, 5 m standard deviation)."""

    sigma_m: float = Field(default=5.0, gt=0.0, description="predicted position std dev, m")


class CoverageSettings(_Settings):
    """FOV coverage Gamma (spec "FOV-oriented formation")."""

    directions: int = Field(default=36, ge=4, le=360, description="N azimuth directions (paper)")
    fine_directions: int = Field(
        default=3600, ge=36, le=36000,
        description="N_fine directions (cell centres) of the resolution-independent Gamma "
        "(spec, The perception loop)")
    optimise_on: Literal["fine", "paper"] = Field(
        default="fine", description="direction set Alg. 2, the refinement and the "
        "recommendation maximise Gamma on: the fine one (spec) or the paper's N (to "
        "reproduce its grid artefacts)")
    sigma_deg: float = Field(default=25.0, gt=0.0, description="sigma_gamma (paper)")
    d_ref_m: float = Field(default=10.0, gt=0.0, description="reference distance (paper)")


class CommsSettings(_Settings):
    """Air-to-air link model (paper Sec. III-C, spec "Communication model")."""

    p_tx_dbm: float = Field(default=20.0, description="transmit power (paper)")
    carrier_hz: float = Field(default=2.4e9, gt=0.0, description="f_c (paper)")
    path_loss_exponent: float = Field(default=2.0, gt=0.0, description="alpha (spec)")
    noise_dbm: float = Field(default=-110.0, description="noise power (paper)")
    activity: float = Field(default=0.01, ge=0.0, le=1.0, description="interferer on-air (spec)")
    sinr_min_db: float = Field(default=10.0, description="SINR floor of P2 (paper)")
    rician_k_db: float = Field(default=10.0, description="Rician K of the fading draws (spec)")
    shadowing_db: float = Field(default=4.0, ge=0.0, description="log-normal shadowing (spec)")
    fading_draws: int = Field(default=1000, ge=1, description="Monte Carlo channel draws")
    seed: int = Field(default=0, ge=0, description="seed of the fading draws")


class FormationSettings(_Settings):
    """Flip formation (Alg. 2), its baselines and the refinement beyond the paper."""

    sectors: int = Field(default=8, ge=1, le=360, description="K azimuth sectors (paper)")
    exact_max_uavs: int = Field(
        default=20, ge=1, le=24, description="largest M searched exactly over 2^M patterns"
    )
    hemispherical_draws: int = Field(default=100, ge=1, description="random baselines (paper)")
    seed: int = Field(default=0, ge=0, description="seed of the hemispherical draws")
    refine_logdet_tolerance: float = Field(
        default=0.001, ge=0.0, lt=1.0, description="refinement keeps log det F within this "
        "relative loss of Alg. 1's (issue: 0.1%)",
    )
    refine_max_moves: int = Field(default=50, ge=0, description="refinement move budget")
    refine_az_step_deg: float = Field(
        default=5.0, gt=0.0, le=360.0,
        description="azimuth step of the refinement's pool (half the direction spacing)")
    refine_starts: int = Field(
        default=3, ge=0, description="turned uniform enclosures climbed besides the flips")


class ScanCheckSettings(_Settings):
    """Single-scan Monte Carlo of every formation (spec "The perception loop"; issue 9)."""

    scans: int = Field(default=1000, ge=10, le=100_000,
                       description="single scans per formation (issue 9: 1000)")
    seed: int = Field(default=0, ge=0, description="seed of the measurement and prior draws")
    tolerance: float = Field(
        default=1e-10, gt=0.0, lt=1.0,
        description="Gauss-Newton stops when the Newton decrement dx^T N dx (squared step "
        "in standard deviations) falls below this")
    max_iterations: int = Field(default=50, ge=1, le=1000,
                                description="Gauss-Newton iteration cap per scan")
    bootstrap: int = Field(default=200, ge=10, le=10_000,
                           description="bootstrap resamples for the Monte Carlo noise")


class PlanSettings(_Settings):
    """Everything the planner needs; ``plan_formation(settings)`` is a function of it alone."""

    target_enu_m: tuple[float, float, float] = Field(
        default=(0.0, 0.0, 0.0), description="predicted target position, ENU (spec scenario)"
    )
    ground: bool = Field(
        default=False, description="ground target: recommend a plan with no UAV below it"
    )
    recommended: Variant = Field(default="refined", description="the variant result.plan is")
    sensors: SensorSettings = SensorSettings()
    grid: GridSettings = GridSettings()
    exhaustive_grid: GridSettings = Field(
        default=GridSettings(d_min_m=6.0, d_max_m=6.0, az_step_deg=60.0, el_step_deg=40.0),
        description="small grid (12 points, 24 candidates) where exhaustive search fits; "
        "greedy is compared with the optimum there (beyond the paper)",
    )
    allocation: AllocationSettings = AllocationSettings()
    prior: PriorSettings = PriorSettings()
    coverage: CoverageSettings = CoverageSettings()
    comms: CommsSettings = CommsSettings()
    formation: FormationSettings = FormationSettings()
    scan_check: ScanCheckSettings = ScanCheckSettings()

    @model_validator(mode="after")
    def _cross_checks(self) -> Self:
        problems = cross_field_problems(self)
        if problems:
            raise SettingsError(problems)
        return self


def cross_field_problems(s: PlanSettings) -> list[FieldProblem]:
    """Checks that need more than one field; each names the field, value and allowed range."""
    out: list[FieldProblem] = []
    for name, grid in (("grid", s.grid), ("exhaustive_grid", s.exhaustive_grid)):
        if grid.el_min_deg > grid.el_max_deg:
            out.append(FieldProblem(f"{name}.el_min_deg", grid.el_min_deg,
                                    f"must be <= {name}.el_max_deg ({grid.el_max_deg})"))
        if grid.d_min_m > grid.d_max_m:
            out.append(FieldProblem(f"{name}.d_min_m", grid.d_min_m,
                                    f"must be <= {name}.d_max_m ({grid.d_max_m})"))
    if out:
        return out
    g = s.grid
    cam, lid = s.sensors.camera, s.sensors.lidar
    reach = max(cam.range_max_m, lid.range_max_m)
    if g.d_min_m > reach:
        out.append(FieldProblem("grid.d_min_m", g.d_min_m,
                                f"must be <= the longest sensor range ({reach} m): "
                                "otherwise the grid is empty"))
    half_v = max(cam.vfov_deg, lid.vfov_deg) / 2
    if g.el_min_deg > half_v or g.el_max_deg < -half_v:
        out.append(FieldProblem("grid.el_min_deg..el_max_deg",
                                (g.el_min_deg, g.el_max_deg),
                                f"must meet [-{half_v}, {half_v}] deg (half the widest VFOV): "
                                "otherwise the grid is empty"))
    if cam.fleet_max == 0 and lid.fleet_max == 0:
        out.append(FieldProblem("sensors.camera.fleet_max", 0,
                                "must be >= 1 when sensors.lidar.fleet_max is 0"))
    if g.el_max_deg < 0:
        out.append(FieldProblem("grid.el_max_deg", g.el_max_deg,
                                "must be >= 0: the ground variant needs points above the target"))
    return out
