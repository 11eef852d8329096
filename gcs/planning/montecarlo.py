"""Does log det F mean what it claims? The single-scan Monte Carlo of a formation.

Spec "The perception loop": one measurement from each of a formation's sensors with the
spec's noise, solved by Gauss-Newton from the truth plus a prior draw, with the prior F0;
the empirical error covariance is compared with F^-1, the Cramer-Rao bound.

One scan: the target's truth ``x = 0`` (offsets are relative to the target), a prior mean
``m = x + P0^1/2 n0`` (``P0 = F0^-1``), and ``z_i = h_i(x) + Q_i^1/2 n_i`` from every UAV
facing the target (:mod:`gcs.planning.sensors`: the one sensor model). The estimate is the
maximum a posteriori point, the minimiser of

    c(y) = |F0^1/2 (y - m)|^2 + sum_i |Q_i^-1/2 (z_i - h_i(y))|^2

found by Gauss-Newton from ``y = m`` with a backtracking line search (a step is halved
until ``c`` falls; a camera that would see the point behind it makes ``c`` infinite). It
stops when the Newton decrement ``dy^T N dy`` (``N = F0 + sum_i A_i^T A_i``, so: the squared
step in standard deviations) falls below ``scan_check.tolerance``. In the linear-Gaussian
limit the error ``y - x`` has covariance exactly ``F^-1``; the Monte Carlo measures how far
the real, nonlinear models are from it.

A 5 m prior draw puts ~18% of the starts behind one of the cameras at 6 m (infinite c
there: a camera detects only what is in front of it); those scans, and any that end at a
cost no global minimum has, are solved again from the measurements' own fix (camera rays
and LiDAR points: the sensor model read backwards), and the lower cost wins
(:func:`solve_scans`).

Everything is vectorised over the scans of the formations of one sensor mix (flat
``(n, M, ...)`` arrays, iterations on the live scans only): the report's 108 formations x
1000 scans take 4-5 s on the shared 2-core machine.
Monte Carlo noise is measured by the bootstrap (resampling the scans); rankings are
compared with Spearman's rho and Kendall's tau-b (numpy, ties averaged).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.sensors import (
    CAMERA,
    LIDAR,
    Array,
    camera_depth,
    camera_jacobian,
    camera_measurement,
    camera_noise,
    camera_ray,
    facing_yaw,
    fisher,
    lidar_jacobian,
    lidar_measurement,
    lidar_noise,
    lidar_position,
    logdet,
    prior_information,
    whitened_jacobians,
    wrap_angle,
)
from gcs.planning.settings import PlanSettings, ScanCheckSettings

HALVINGS = 30  # line-search halvings before a scan's step is given up (counted unconverged)
ROUNDING_DECREMENT = 1e-6  # a step this small (in sigma^2) that cannot lower c: converged


@dataclass(frozen=True)
class Subject:
    """A formation to check: offsets from the target ``(M, 3)`` and sensors ``(M,)``."""

    name: str
    r: Array
    sensor: npt.NDArray[np.int8]


@dataclass(frozen=True)
class ScanFigures:
    """The Monte Carlo figures of one formation."""

    name: str
    sensors: str
    logdet_f: float
    """log det F; the bound on the error covariance's log det is its negative"""
    empirical_logdet: float
    """log det of the empirical error covariance (about the truth: bias included)"""
    empirical_logdet_se: float
    crb_rmse_m: float
    """sqrt(trace F^-1)"""
    rmse_m: float
    """sqrt(mean |y - x|^2) over the scans"""
    rmse_se_m: float
    """bootstrap standard error of rmse_m"""
    scans: int
    unconverged: int
    """scans that hit the iteration cap or a line-search failure (still counted)"""
    iterations_mean: float

    @property
    def crb_logdet(self) -> float:
        return -self.logdet_f

    @property
    def rmse_ratio(self) -> float:
        return self.rmse_m / self.crb_rmse_m


def _chol_whitener(q: Array) -> Array:
    """``W`` with ``W^T W = Q^-1`` (``W = L^-1``, ``Q = L L^T``)."""
    out: Array = np.linalg.inv(np.linalg.cholesky(q))
    return out


@dataclass(frozen=True)
class Scans:
    """``n`` single scans, flat: each scan's sensors' positions and yaws, measurements and
    prior mean (cameras ``(n, C, ...)``, LiDARs ``(n, L, ...)``, one sensor mix)."""

    p_cam: Array
    yaw_cam: Array
    z_cam: Array
    p_lid: Array
    yaw_lid: Array
    z_lid: Array
    m: Array

    def take(self, idx: npt.NDArray[np.int64]) -> Scans:
        return Scans(*(getattr(self, k)[idx] for k in
                       ("p_cam", "yaw_cam", "z_cam", "p_lid", "yaw_lid", "z_lid", "m")))


class _Model:
    """The cost, its Gauss-Newton normal equations and the starts, for scans of one mix."""

    def __init__(self, s: PlanSettings) -> None:
        self.cam, self.lid = s.sensors.camera, s.sensors.lidar
        self.w_cam = _chol_whitener(camera_noise(self.cam))
        self.w_lid = _chol_whitener(lidar_noise(self.lid))
        self.f0 = prior_information(s.prior.sigma_m)
        self.w0 = np.linalg.cholesky(self.f0).T  # W0^T W0 = F0

    def residuals(self, y: Array, x: Scans) -> tuple[Array, Array, Array]:
        """Whitened residuals of the prior ``(n, 3)``, cameras ``(n, C, 2)``, LiDARs."""
        t = y[:, None, :]
        e_cam = x.z_cam - camera_measurement(t, x.p_cam, x.yaw_cam, self.cam)
        e_lid = x.z_lid - lidar_measurement(t, x.p_lid, x.yaw_lid)
        e_lid[..., 1] = wrap_angle(e_lid[..., 1])
        return (x.m - y) @ self.w0.T, e_cam @ self.w_cam.T, e_lid @ self.w_lid.T

    def depth(self, y: Array, x: Scans) -> Array:
        """Depth of ``y`` along every camera's optical axis, ``(n, C)``."""
        return camera_depth(y[:, None, :], x.p_cam, x.yaw_cam)

    def cost(self, y: Array, x: Scans) -> Array:
        """c(y), ``(n,)``; infinite where y is behind a camera or within 1 mm of its image
        plane (a camera detects only what is in front of it, and the projection is
        singular on that plane)."""
        e0, e_cam, e_lid = self.residuals(y, x)
        c = np.sum(e0**2, -1) + np.sum(e_cam**2, (-1, -2)) + np.sum(e_lid**2, (-1, -2))
        bad = np.any(self.depth(y, x) <= 1e-3, axis=-1) | ~np.isfinite(c)
        out: Array = np.where(bad, np.inf, c)
        return out

    def step(self, y: Array, x: Scans) -> tuple[Array, Array]:
        """The Gauss-Newton step ``N^-1 g`` and the Newton decrement ``g^T N^-1 g``."""
        e0, e_cam, e_lid = self.residuals(y, x)
        t = y[:, None, :]
        a_cam = self.w_cam @ camera_jacobian(t, x.p_cam, x.yaw_cam, self.cam)
        a_lid = self.w_lid @ lidar_jacobian(t, x.p_lid)
        n = (self.f0 + np.einsum("scki,sckj->sij", a_cam, a_cam)
             + np.einsum("scki,sckj->sij", a_lid, a_lid))
        g = (e0 @ self.w0 + np.einsum("scki,sck->si", a_cam, e_cam)
             + np.einsum("scki,sck->si", a_lid, e_lid))
        dy = np.linalg.solve(n, g[..., None])[..., 0]
        return dy, np.einsum("si,si->s", dy, g)

    def triangulate(self, x: Scans) -> Array:
        """The measurements' own fix, the second start: the least-squares point of the
        cameras' rays and the LiDARs' points (the sensor model read backwards:
        :func:`camera_ray`, :func:`lidar_position`), every ray and point weighted alike."""
        ray = camera_ray(x.z_cam, x.p_cam, x.yaw_cam, self.cam)  # (n, C, 3)
        proj = np.eye(3) - ray[..., :, None] * ray[..., None, :]  # off-ray distance
        pts = lidar_position(x.z_lid, x.p_lid, x.yaw_lid)  # (n, L, 3)
        a = np.sum(proj, axis=1) + (pts.shape[1] + 1e-9) * np.eye(3)
        b = np.einsum("scij,scj->si", proj, x.p_cam) + pts.sum(axis=1)
        out: Array = np.linalg.solve(a, b[..., None])[..., 0]
        return out


Ints = npt.NDArray[np.int64]


def _solve_from(model: _Model, x: Scans, y0: Array,
                c: ScanCheckSettings) -> tuple[Array, Ints, npt.NDArray[np.bool_]]:
    """Gauss-Newton from ``y0``: estimates ``(n, 3)``, iterations, converged ``(n,)``."""
    y = y0.copy()
    cost = model.cost(y, x)
    n = y.shape[0]
    done = np.zeros(n, dtype=bool)
    failed = ~np.isfinite(cost)  # a start behind a camera: the other start serves
    iterations = np.zeros(n, dtype=np.int64)
    last = np.full(n, np.inf)  # the latest Newton decrement of each scan
    for _ in range(c.max_iterations):
        live = np.flatnonzero(~(done | failed))
        if live.size == 0:
            break
        xs = x.take(live)
        dy, decrement = model.step(y[live], xs)
        bad = ~(np.isfinite(decrement) & np.all(np.isfinite(dy), axis=1))
        last[live] = decrement
        failed[live[bad]] = True
        small = ~bad & (decrement < c.tolerance)
        done[live[small]] = True
        iterations[live[~small & ~bad]] += 1
        todo = np.flatnonzero(~small & ~bad)
        alpha = 1.0
        for _ in range(HALVINGS):
            if todo.size == 0:
                break
            idx = live[todo]
            trial = y[idx] + alpha * dy[todo]
            c_new = model.cost(trial, xs.take(todo))
            ok = c_new <= cost[idx]
            y[idx[ok]], cost[idx[ok]] = trial[ok], c_new[ok]
            todo = todo[~ok]
            alpha /= 2
        stuck = live[todo]  # no step lowered c: at a minimum to rounding if the step was tiny
        tiny = decrement[todo] < ROUNDING_DECREMENT
        done[stuck[tiny]] = True
        failed[stuck[~tiny]] = True
    # at the iteration cap a tolerance below the rounding floor counts as met there
    done |= ~failed & (last < ROUNDING_DECREMENT)
    return y, iterations, done & np.isfinite(cost)


def solve_scans(model: _Model, x: Scans,
                c: ScanCheckSettings) -> tuple[Array, Ints, npt.NDArray[np.bool_], int]:
    """The MAP estimate of every scan: Gauss-Newton from the prior mean (the truth plus a
    prior draw). Where that fails, or ends at a cost no global minimum has (above
    ``n + 10 sqrt(2 n) + 30`` for n measured components: c at the MAP is about chi^2(n)),
    Gauss-Newton again from the measurements' own fix, and the lower cost wins: the same
    cost, another start (the global minimum is the estimator; a start only helps to find
    it). Estimates, iterations, converged, and how many scans the second start decided."""
    y, iterations, ok = _solve_from(model, x, x.m, c)
    cost = np.where(ok, model.cost(y, x), np.inf)
    dof = 2 * x.z_cam.shape[1] + 3 * x.z_lid.shape[1]
    again = np.flatnonzero(cost > dof + 10 * math.sqrt(2 * dof) + 30)
    if again.size == 0:
        return y, iterations, ok, 0
    xb = x.take(again)
    y_b, it_b, ok_b = _solve_from(model, xb, model.triangulate(xb), c)
    c_b = model.cost(y_b, xb)  # unconverged but finite iterates compete too
    c_a = np.where(ok[again], cost[again], model.cost(y[again], xb))
    better = np.where(ok_b == ok[again], c_b < c_a, ok_b)  # converged first, then cost
    idx = again[better]
    y[idx], ok[idx] = y_b[better], ok_b[better]
    iterations[again] += it_b
    return y, iterations, ok, int(better.sum())


def _scans(subjects: Sequence[Subject], s: PlanSettings, n_scans: int,
           rng: np.random.Generator) -> Scans:
    """``n_scans`` scans of every subject (all of one sensor mix), subject-major."""
    cam, lid = s.sensors.camera, s.sensors.lidar
    order = [np.argsort(x.sensor, kind="stable") for x in subjects]
    r = np.stack([x.r[o] for x, o in zip(subjects, order, strict=True)])  # (F, M, 3)
    n_cam = int(np.sum(subjects[0].sensor == CAMERA))
    f = r.shape[0]
    p_cam = np.repeat(r[:, :n_cam], n_scans, axis=0)
    p_lid = np.repeat(r[:, n_cam:], n_scans, axis=0)
    yaw_cam, yaw_lid = facing_yaw(p_cam), facing_yaw(p_lid)
    zero = np.zeros((f * n_scans, 1, 3))
    l_cam = np.linalg.cholesky(camera_noise(cam))
    l_lid = np.linalg.cholesky(lidar_noise(lid))
    z_cam = camera_measurement(zero, p_cam, yaw_cam, cam)
    z_cam = z_cam + rng.standard_normal(z_cam.shape) @ l_cam.T
    z_lid = lidar_measurement(zero, p_lid, yaw_lid)
    z_lid = z_lid + rng.standard_normal(z_lid.shape) @ l_lid.T
    z_lid[..., 1] = wrap_angle(z_lid[..., 1])
    l0 = np.linalg.cholesky(np.linalg.inv(prior_information(s.prior.sigma_m)))
    m = rng.standard_normal((f * n_scans, 3)) @ l0.T
    return Scans(p_cam, yaw_cam, z_cam, p_lid, yaw_lid, z_lid, m)


def _bootstrap(err: Array, b: int, rng: np.random.Generator) -> tuple[Array, Array]:
    """Bootstrap standard errors of the RMSE and of the log det of the error covariance,
    for errors ``(F, S, 3)``: ``b`` resamples of the scans (shared by the formations), each
    a multiplicity vector, so that every resampled covariance is one matrix product."""
    f, n, _ = err.shape
    outer = np.einsum("fsi,fsj->sfij", err, err).reshape(n, f * 9)
    counts = np.stack([np.bincount(rng.integers(0, n, n), minlength=n) for _ in range(b)])
    cov = (counts @ outer / n).reshape(b, f, 3, 3)
    se_rmse = np.std(np.sqrt(np.trace(cov, axis1=-2, axis2=-1)), axis=0, ddof=1)
    se_ld = np.std(logdet(cov), axis=0, ddof=1)
    return se_rmse, se_ld


def _sensor_label(sensor: npt.NDArray[np.int8]) -> str:
    return f"{int(np.sum(sensor == LIDAR))}L+{int(np.sum(sensor == CAMERA))}C"


def scan_check(subjects: Sequence[Subject], s: PlanSettings,
               c: ScanCheckSettings | None = None) -> list[ScanFigures]:
    """The Monte Carlo figures of every subject, in the subjects' order."""
    c = c or s.scan_check
    rng = np.random.default_rng([c.seed, 9])
    boot = np.random.default_rng([c.seed, 99])
    f0 = prior_information(s.prior.sigma_m)
    out: dict[int, ScanFigures] = {}
    groups: dict[tuple[int, int], list[int]] = {}
    for i, x in enumerate(subjects):
        groups.setdefault((int(np.sum(x.sensor == CAMERA)), int(np.sum(x.sensor == LIDAR))),
                          []).append(i)
    model = _Model(s)
    for members in groups.values():
        scans = _scans([subjects[i] for i in members], s, c.scans, rng)
        y, iterations, done, _ = solve_scans(model, scans, c)
        shape = (len(members), c.scans)
        y, iterations, done = (y.reshape(*shape, 3), iterations.reshape(shape),
                               done.reshape(shape))
        se_rmse, se_ld = _bootstrap(y, c.bootstrap, boot)
        for k, i in enumerate(members):
            x_i = subjects[i]
            f = f0 + fisher(whitened_jacobians(x_i.r, x_i.sensor, s.sensors.camera,
                                               s.sensors.lidar)).sum(axis=0)
            err = y[k]
            cov = err.T @ err / err.shape[0]
            out[i] = ScanFigures(
                name=x_i.name, sensors=_sensor_label(x_i.sensor), logdet_f=float(logdet(f)),
                empirical_logdet=float(logdet(cov)), empirical_logdet_se=float(se_ld[k]),
                crb_rmse_m=math.sqrt(float(np.trace(np.linalg.inv(f)))),
                rmse_m=math.sqrt(float(np.trace(cov))), rmse_se_m=float(se_rmse[k]),
                scans=c.scans, unconverged=int(np.sum(~done[k])),
                iterations_mean=float(iterations[k].mean()))
    return [out[i] for i in range(len(subjects))]


# --- rankings ---------------------------------------------------------------------------

def ranks(x: Array) -> Array:
    """Ranks 1..n, ties given their average rank."""
    order = np.argsort(x, kind="stable")
    r = np.empty(x.size)
    r[order] = np.arange(1, x.size + 1)
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=r)
    out: Array = (sums / counts)[inverse]
    return out


def spearman(a: Array, b: Array) -> float:
    ra, rb = ranks(a) - (a.size + 1) / 2, ranks(b) - (b.size + 1) / 2
    return float(np.sum(ra * rb) / math.sqrt(np.sum(ra**2) * np.sum(rb**2)))


def kendall(a: Array, b: Array) -> float:
    """Kendall's tau-b."""
    da = np.sign(a[:, None] - a[None, :])
    db = np.sign(b[:, None] - b[None, :])
    iu = np.triu_indices(a.size, 1)
    da, db = da[iu], db[iu]
    denom = math.sqrt(float(np.sum(da != 0)) * float(np.sum(db != 0)))
    return float(np.sum(da * db) / denom) if denom else float("nan")


@dataclass(frozen=True)
class Ranking:
    """Does ranking by log det F rank by achieved error?"""

    spearman_logdet: float
    """rho between log det F and minus the empirical log det"""
    kendall_logdet: float
    spearman_rmse: float
    """rho between log det F and minus the empirical RMSE"""
    kendall_rmse: float
    pairs: int
    discordant: int
    """pairs the empirical log det orders against log det F"""
    discordant_resolved: int
    """of those, pairs whose empirical difference exceeds 2 combined standard errors"""
    discordant_rmse: int
    discordant_rmse_resolved: int


def ranking(rows: Sequence[ScanFigures]) -> Ranking:
    ld = np.array([r.logdet_f for r in rows])
    emp = -np.array([r.empirical_logdet for r in rows])
    se = np.array([r.empirical_logdet_se for r in rows])
    rm = -np.array([r.rmse_m for r in rows])
    se_rm = np.array([r.rmse_se_m for r in rows])
    iu = np.triu_indices(ld.size, 1)

    def discord(v: Array, err: Array) -> tuple[int, int]:
        d_ld = (ld[:, None] - ld[None, :])[iu]
        d_v = (v[:, None] - v[None, :])[iu]
        both = np.sqrt(err[:, None] ** 2 + err[None, :] ** 2)[iu]
        bad = (d_ld * d_v < 0)
        return int(bad.sum()), int(np.sum(bad & (np.abs(d_v) > 2 * both)))

    d1, r1 = discord(emp, se)
    d2, r2 = discord(rm, se_rm)
    return Ranking(spearman(ld, emp), kendall(ld, emp), spearman(ld, rm), kendall(ld, rm),
                   int(iu[0].size), d1, r1, d2, r2)


# --- the paper's task-level claim --------------------------------------------------------

@dataclass(frozen=True)
class Claim:
    """The planned formation's achieved RMSE against the hemispherical draws' (the
    analogue of the paper's "up to 20.2% better than 100 hemispherical formations")."""

    planned: str
    planned_rmse_m: float
    planned_rmse_se_m: float
    draws: int
    mean_rmse_m: float
    median_rmse_m: float
    best_rmse_m: float
    worst_rmse_m: float
    better_than: int
    """draws whose RMSE is larger than the planned formation's"""

    def improvement(self, reference_m: float) -> float:
        """Percent by which the planned RMSE is below ``reference_m``."""
        return 100.0 * (reference_m - self.planned_rmse_m) / reference_m


def claim(planned: ScanFigures, draws: Sequence[ScanFigures]) -> Claim:
    rm = np.array([d.rmse_m for d in draws])
    return Claim(planned.name, planned.rmse_m, planned.rmse_se_m, int(rm.size),
                 float(rm.mean()), float(np.median(rm)), float(rm.min()), float(rm.max()),
                 int(np.sum(rm > planned.rmse_m)))


# --- is it an artefact? -------------------------------------------------------------------

@dataclass(frozen=True)
class Robustness:
    """How much one change (another seed, more scans, a tighter tolerance) moves the
    figures, against their Monte Carlo noise."""

    change: str
    max_rmse_shift_sigma: float
    """max over formations of |delta RMSE| / sqrt(se_a^2 + se_b^2)"""
    within_2_sigma: float
    """fraction of formations whose RMSE moved by less than 2 combined standard errors"""
    max_logdet_shift_sigma: float
    spearman_logdet: float
    improvement_mean_pct: float


def robustness(change: str, base: Sequence[ScanFigures], other: Sequence[ScanFigures],
               planned: str, draws_prefix: str) -> Robustness:
    a = np.array([r.rmse_m for r in base])
    b = np.array([r.rmse_m for r in other])
    sa, sb = np.array([r.rmse_se_m for r in base]), np.array([r.rmse_se_m for r in other])
    la = np.array([r.empirical_logdet for r in base])
    lb = np.array([r.empirical_logdet for r in other])
    ta = np.array([r.empirical_logdet_se for r in base])
    tb = np.array([r.empirical_logdet_se for r in other])
    z = np.abs(a - b) / np.sqrt(sa**2 + sb**2)
    zl = np.abs(la - lb) / np.sqrt(ta**2 + tb**2)
    row = {r.name: r for r in other}
    cl = claim(row[planned], [r for r in other if r.name.startswith(draws_prefix)])
    return Robustness(change, float(z.max()), float(np.mean(z < 2)), float(zl.max()),
                      ranking(other).spearman_logdet, cl.improvement(cl.mean_rmse_m))
