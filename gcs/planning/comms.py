"""Communication graph and SINR (paper Sec. III-C, spec "Communication graph").

Everything is batched over formations: positions ``(B, M, 3)``, adjacency ``(B, M, M)``,
so the exact flip search (:mod:`gcs.planning.formation`) evaluates thousands of patterns
in one call.

Graph: each UAV joined to its 2 nearest UAVs, made undirected; when that graph is not
connected, the edges of the Euclidean minimum spanning tree are added (all of them).

SINR on the link j -> i (i receives from its neighbour j): the interferers are all UAVs
other than i and j, each on air with activity factor a:
``SINR_ji = p_ji / (a sum_{k != i, j} p_ki + noise)``. A UAV's SINR is the minimum over its
incoming links. Received power ``p = P_tx rho0 d^-alpha |h|^2``, ``rho0 = (c / 4 pi f_c)^2``;
``|h|^2 = 1`` when planning, Rician with log-normal shadowing in :func:`fading_sinr`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planning.sensors import Array
from gcs.planning.settings import CommsSettings

Bools = npt.NDArray[np.bool_]
SPEED_OF_LIGHT = 299_792_458.0
NEAREST = 2  # spec: each UAV joined to its 2 nearest


def squared_distances(pos: Array) -> Array:
    """Pairwise squared distances, ``(..., M, M)``, from the Gram matrix (a batched matmul,
    several times faster than differences for large batches); exact zeros on the diagonal."""
    gram = pos @ np.swapaxes(pos, -1, -2)
    norm = np.einsum("...ii->...i", gram)
    out: Array = np.maximum(norm[..., :, None] + norm[..., None, :] - 2 * gram, 0.0)
    m = pos.shape[-2]
    out[..., np.arange(m), np.arange(m)] = 0.0
    return out


def _connected(adj: Bools) -> Bools:
    """Which graphs of a batch ``(B, M, M)`` are connected: reachability by repeated
    squaring of ``A + I`` (ceil(log2 M) batched products)."""
    m = adj.shape[-1]
    reach = (adj | np.eye(m, dtype=bool)).astype(np.float32)
    for _ in range(max(1, math.ceil(math.log2(m)))):
        reach = np.minimum(reach @ reach, 1.0)
    out: Bools = np.all(reach[:, 0, :] > 0, axis=-1)
    return out


def _spanning_tree(d2: Array) -> Bools:
    """Minimum spanning trees of a batch of complete graphs (vectorised Prim), as adjacency."""
    b, m, _ = d2.shape
    rows = np.arange(b)
    tree = np.zeros((b, m, m), dtype=bool)
    inside = np.zeros((b, m), dtype=bool)
    inside[:, 0] = True
    best = d2[:, 0, :].copy()
    parent = np.zeros((b, m), dtype=np.int64)
    for _ in range(m - 1):
        v = np.argmin(np.where(inside, np.inf, best), axis=1)
        p = parent[rows, v]
        tree[rows, v, p] = tree[rows, p, v] = True
        inside[rows, v] = True
        closer = d2[rows, v, :] < best
        best = np.where(closer, d2[rows, v, :], best)
        parent = np.where(closer, v[:, None], parent)
    return tree


def adjacency(pos: Array, d2: Array | None = None) -> Bools:
    """The communication graph of each formation in a batch ``(B, M, 3)`` -> ``(B, M, M)``;
    ``d2`` is their squared distances when the caller has them already."""
    b, m, _ = pos.shape
    if d2 is None:
        d2 = squared_distances(pos)
    adj = np.zeros((b, m, m), dtype=bool)
    if m < 2:
        return adj
    masked = d2 + np.where(np.eye(m, dtype=bool), np.inf, 0.0)
    rows = np.arange(b)[:, None]
    cols = np.arange(m)[None, :]
    for _ in range(min(NEAREST, m - 1)):
        nn = np.argmin(masked, axis=-1)  # (B, M)
        adj[rows, cols, nn] = True
        masked[rows, cols, nn] = np.inf
    adj |= np.swapaxes(adj, -1, -2)
    apart = ~_connected(adj)
    if apart.any():
        adj[apart] |= _spanning_tree(d2[apart])
    return adj


def edges_of(adj: Bools) -> tuple[tuple[int, int], ...]:
    """Undirected edges ``(i, j)``, ``i < j``, of one adjacency matrix."""
    i, j = np.nonzero(np.triu(adj, 1))
    return tuple((int(a), int(b)) for a, b in zip(i, j, strict=True))


def reference_gain(comms: CommsSettings) -> float:
    """P_tx rho0 in watts at 1 m."""
    rho0 = (SPEED_OF_LIGHT / (4 * math.pi * comms.carrier_hz)) ** 2
    return 10 ** ((comms.p_tx_dbm - 30) / 10) * rho0


def received_power(d2: Array, comms: CommsSettings) -> Array:
    """p = P_tx rho0 d^-alpha, watts; zero on the diagonal."""
    m = d2.shape[-1]
    safe = np.where(np.eye(m, dtype=bool), 1.0, np.maximum(d2, 1e-12))  # coincident: huge
    alpha = comms.path_loss_exponent
    p = reference_gain(comms) * (1.0 / safe if alpha == 2.0 else safe ** (-alpha / 2))
    return np.where(np.eye(m, dtype=bool), 0.0, p)


def link_sinr(power: Array, comms: CommsSettings) -> Array:
    """The SINR (linear) of every link j -> i, ``[..., j, i]``; ``power[..., j, i]`` is what
    i receives from j, the others' power at i interferes with their activity factor."""
    noise = 10 ** ((comms.noise_dbm - 30) / 10)
    total = power.sum(axis=-2, keepdims=True)  # at each receiver i, over senders
    out: Array = power / (comms.activity * (total - power) + noise)
    return out


def uav_sinr_db(power: Array, adj: Bools, comms: CommsSettings) -> Array:
    """Each UAV's SINR in dB, the minimum over its incoming links; ``power[..., j, i]`` is
    what i receives from j. Shapes ``(..., M, M)`` -> ``(..., M)``."""
    sinr = np.where(adj, link_sinr(power, comms), np.inf)
    out: Array = 10 * np.log10(sinr.min(axis=-2))
    return out


@dataclass(frozen=True)
class LinkFigures:
    mean_db: float
    min_db: float
    floor_met: bool
    per_uav_db: tuple[float, ...]


def plan_sinr(pos: Array, adj: Bools, comms: CommsSettings) -> LinkFigures:
    """SINR of one formation ``(M, 3)`` with ``|h|^2 = 1``."""
    per = uav_sinr_db(received_power(squared_distances(pos), comms), adj, comms)
    return LinkFigures(float(per.mean()), float(per.min()),
                       bool(per.min() >= comms.sinr_min_db - 1e-9),
                       tuple(float(x) for x in per))


@dataclass(frozen=True)
class FadingFigures:
    mean_db: float
    """mean over draws of the mean UAV SINR, dB"""
    min_db: float
    """mean over draws of the minimum UAV SINR, dB"""
    outage: float
    """fraction of draws in which some UAV is below the floor"""


def fading_sinr(pos: Array, adj: Bools, comms: CommsSettings,
                rng: np.random.Generator) -> FadingFigures:
    """Monte Carlo over Rician (K) fading with log-normal shadowing on every link."""
    m = pos.shape[0]
    n = comms.fading_draws
    k = 10 ** (comms.rician_k_db / 10)
    los = math.sqrt(k / (k + 1))
    scatter = math.sqrt(1 / (2 * (k + 1)))
    h = los + scatter * (rng.standard_normal((n, m, m)) + 1j * rng.standard_normal((n, m, m)))
    shadow = 10 ** (rng.normal(0.0, comms.shadowing_db, (n, m, m)) / 10)
    power = received_power(squared_distances(pos), comms)[None] * np.abs(h) ** 2 * shadow
    per = uav_sinr_db(power, np.broadcast_to(adj, power.shape), comms)
    worst = per.min(axis=-1)
    return FadingFigures(float(per.mean()), float(worst.mean()),
                         float(np.mean(worst < comms.sinr_min_db)))
