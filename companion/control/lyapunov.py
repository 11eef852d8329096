"""The closed loop's Lyapunov function, with constants consistent with the law.

For the log law (``phi(e) = e / (1 + |e|^2 / l^2)``, potential ``l^2 ln(1 + |e|^2 / l^2)``,
whose gradient is ``2 phi(e)``), each undirected edge of the graph counted once::

    V = (k1 / 2) sum_edges l^2 ln(1 + |e_ij|^2 / l^2)
      + (m / 2) sum_i |w_i|^2
      + (kp / 2) |p_L - p_L_des|^2,        w_i = v_i - v_ref

and, for a target at constant velocity (stationary included) with ``v_ref`` its velocity
(or 0 for a stationary target), no limits and no separation keeping,
``dV/dt = -k2 sum_i |w_i|^2 <= 0`` (``m w' = u``). The quadratic law uses ``|e|^2`` as
the potential. The derivation, and why the paper's ``k1 = 4, k3 = kp`` does not close, is in
``docs/control.md``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from companion.control.batched import FormationArrays
from companion.control.settings import Law
from companion.control.types import ControlParams

Array = npt.NDArray[np.float64]


def lyapunov(
    p: Array,
    v: Array,
    formation: FormationArrays,
    target_p: Array,
    target_v: Array,
    params: ControlParams,
) -> float:
    """``V`` at one state (``p``, ``v`` of shape ``(M, 3)``); log and quadratic laws only."""
    if params.law is Law.APF:
        raise ValueError("the Lyapunov function here is for the log and quadratic laws")
    q = p - formation.offsets
    once = formation.src < formation.dst
    e = q[formation.src[once]] - q[formation.dst[once]]
    e2 = np.einsum("ij,ij->i", e, e)
    if params.law is Law.LOG:
        l2 = 1.0 / params.inv_l2
        potential = float(np.sum(l2 * np.log1p(e2 * params.inv_l2)))
    else:
        potential = float(np.sum(e2))
    w = v - target_v if params.damp_target else v
    lead = q[formation.leader] - target_p
    return (
        0.5 * params.k1 * potential
        + 0.5 / params.inv_mass * float(np.einsum("ij,ij->", w, w))
        + 0.5 * params.kp * float(lead @ lead)
    )
