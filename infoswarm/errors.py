"""One exception root for the project.

::

    InfoswarmError
     +-- SettingsError        a setting is missing, malformed or out of range
     +-- PlanningError        the planner cannot produce a plan from its inputs
     +-- ProtocolError        a message cannot be encoded or decoded
     +-- LinkError            a vehicle link (MAVLink) failed

Library errors (pydantic, zenoh, pymavlink) are translated once, at the boundary of the
package that calls them, with ``raise ... from exc``.
"""

from __future__ import annotations

from dataclasses import dataclass


class InfoswarmError(Exception):
    """Root of every error this project raises on purpose."""


@dataclass(frozen=True)
class FieldProblem:
    """One refused setting: where it is, what was given, what is allowed."""

    field: str
    value: object
    allowed: str

    def __str__(self) -> str:
        return f"{self.field} = {self.value!r}: {self.allowed}"


class SettingsError(InfoswarmError):
    """Settings that cannot be used; ``problems`` names every refused field."""

    def __init__(self, problems: list[FieldProblem], source: str | None = None) -> None:
        self.problems = problems
        self.source = source
        where = f" in {source}" if source else ""
        lines = "\n".join(f"  {p}" for p in problems)
        super().__init__(f"invalid settings{where}:\n{lines}")


class PlanningError(InfoswarmError):
    """The planner cannot produce a plan from its inputs."""


class ProtocolError(InfoswarmError):
    """A message cannot be encoded or decoded."""


class LinkError(InfoswarmError):
    """A vehicle link failed."""
