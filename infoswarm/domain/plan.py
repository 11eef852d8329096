"""The plan: the formation that the ground service flies and the companions follow.

One type, three uses: the planner returns it, ``infoswarm plan`` saves it as JSON, and the
ground service publishes it to the companions (``<prefix>/plan``, also as a queryable).

Frame: every position is ENU (x east, y north, z up) in metres; a slot's ``offset`` is its
position relative to the target, ``r_i = p_i - p_t``. The yaw rule says how the UAV turns:
``face_target`` is ``yaw_i = atan2(-r_y, -r_x)`` (spec "Frames and units").
"""

from __future__ import annotations

import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Literal, Self

import numpy as np
import numpy.typing as npt
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

PLAN_SCHEMA_VERSION: Literal[1] = 1


def _finite3(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if not all(math.isfinite(c) for c in v):
        raise ValueError("every component must be finite")
    return v


Vec3 = Annotated[tuple[float, float, float], AfterValidator(_finite3)]
"""Three finite floats, metres (ENU)."""


class Sensor(StrEnum):
    CAMERA = "camera"
    LIDAR = "lidar"


class YawRule(StrEnum):
    FACE_TARGET = "face_target"


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Slot(_Frozen):
    """One place in the formation."""

    index: int = Field(ge=0, description="position of the slot in Plan.slots")
    sensor: Sensor
    offset: Vec3 = Field(description="position relative to the target, ENU, metres")
    yaw_rule: YawRule = YawRule.FACE_TARGET
    uav_id: int | None = Field(
        default=None, ge=0, description="the UAV assigned to this slot (ground service)"
    )


class PlanFigures(_Frozen):
    """The plan's figures of merit (spec "UAV-sensor allocation", "FOV-oriented formation").

    Every figure is finite (JSON has no infinity); a formation of one UAV has no radio link,
    and its SINR figures are ``None``."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    logdet_f: float = Field(description="log det F(U), F in m^-2 units")
    objective_j: float = Field(description="J(U) = log det F - w1 sum E_comm - w2 sum C_sensor")
    gamma: float = Field(ge=0.0, description="FOV coverage Gamma")
    sinr_mean_db: float | None = Field(
        description="mean over UAVs of each UAV's minimum link SINR, dB (None: no link)"
    )
    sinr_min_db: float | None = Field(
        description="minimum link SINR over the graph, dB (None: no link)"
    )
    sinr_floor_met: bool = Field(description="every UAV's SINR is at or above the floor")
    predicted_sigma_m: float | None = Field(
        default=None, ge=0.0, description="the tracker's steady-state position error "
        "sqrt(trace P_pos) that this formation, its sensors' rates and the motion model "
        "predict (discrete Riccati; None: not computed)",
    )


class Plan(_Frozen):
    """A formation about a target, with its communication graph and leader."""

    schema_version: Literal[1] = PLAN_SCHEMA_VERSION
    plan_id: str = Field(min_length=1, max_length=64)
    created_unix: float = Field(ge=0.0, description="when the plan was made, UNIX seconds")
    variant: str = Field(min_length=1, description="which formation, e.g. 'refined'")
    ground: bool = Field(default=False, description="ground target: no UAV below its plane")
    target: Vec3 = Field(description="target position the plan was made about, ENU, metres")
    anchored: bool = Field(
        default=False,
        description="the slots are about `target` itself, a fixed point, not about the target "
        "estimate: flown without one (the landing formation, gcs.landing)",
    )
    slots: tuple[Slot, ...] = Field(min_length=1)
    edges: tuple[tuple[int, int], ...] = Field(
        description="undirected communication graph, each edge (i, j) with i < j"
    )
    leader: int = Field(ge=0, description="index of the leader slot")
    figures: PlanFigures

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        m = len(self.slots)
        if [s.index for s in self.slots] != list(range(m)):
            raise ValueError("slots must be numbered 0..M-1 in order")
        if self.leader >= m:
            raise ValueError(f"leader {self.leader} is not a slot (0..{m - 1})")
        seen: set[tuple[int, int]] = set()
        for i, j in self.edges:
            if not (0 <= i < j < m):
                raise ValueError(f"edge ({i}, {j}) must satisfy 0 <= i < j < {m}")
            if (i, j) in seen:
                raise ValueError(f"edge ({i}, {j}) is listed twice")
            seen.add((i, j))
        if m > 1 and not _connected(m, self.edges):
            raise ValueError("the communication graph must be connected")
        ids = [s.uav_id for s in self.slots if s.uav_id is not None]
        if len(ids) != len(set(ids)):
            raise ValueError("a UAV is assigned to two slots")
        return self

    # ---- views -------------------------------------------------------------------------

    @property
    def size(self) -> int:
        return len(self.slots)

    def offsets(self) -> npt.NDArray[np.float64]:
        """Slot offsets from the target, shape (M, 3), ENU metres."""
        return np.array([s.offset for s in self.slots], dtype=np.float64)

    def neighbours(self, index: int) -> tuple[int, ...]:
        """Slots joined to ``index`` in the communication graph, ascending."""
        out = [j if i == index else i for i, j in self.edges if index in (i, j)]
        return tuple(sorted(out))

    def slot_of_uav(self, uav_id: int) -> Slot | None:
        for s in self.slots:
            if s.uav_id == uav_id:
                return s
        return None

    # ---- persistence -------------------------------------------------------------------

    def to_json(self) -> str:
        return self.model_dump_json(indent=2)

    @classmethod
    def from_json(cls, text: str | bytes) -> Plan:
        return cls.model_validate_json(text)

    def save(self, path: Path) -> None:
        path.write_text(self.to_json() + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: Path) -> Plan:
        return cls.from_json(path.read_bytes())


def _connected(m: int, edges: tuple[tuple[int, int], ...]) -> bool:
    adj: list[list[int]] = [[] for _ in range(m)]
    for i, j in edges:
        adj[i].append(j)
        adj[j].append(i)
    seen = {0}
    stack = [0]
    while stack:
        for n in adj[stack.pop()]:
            if n not in seen:
                seen.add(n)
                stack.append(n)
    return len(seen) == m
