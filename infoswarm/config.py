"""Loading settings: a pydantic model, a TOML file, and ``--set key=value`` overrides.

Every settings model in the project is a pydantic v2 model with ``extra="forbid"`` and
ranges in its fields. This module is the one place that turns a file and command-line
overrides into such a model, and pydantic's errors into a :class:`SettingsError` that names
the field, the value given and the allowed range.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from infoswarm.errors import FieldProblem, SettingsError

M = TypeVar("M", bound=BaseModel)


def _allowed(err: Mapping[str, Any]) -> str:
    """Say what the field allows, in words an operator reads."""
    ctx = err.get("ctx") or {}
    kind = err.get("type", "")
    bounds = {
        "greater_than": "must be > {gt}",
        "greater_than_equal": "must be >= {ge}",
        "less_than": "must be < {lt}",
        "less_than_equal": "must be <= {le}",
    }
    if kind in bounds:
        return bounds[kind].format(**ctx)
    if kind == "extra_forbidden":
        return "unknown setting (check the spelling)"
    if kind == "missing":
        return "required"
    msg = str(err.get("msg", "invalid"))
    return msg.removeprefix("Value error, ")


def problems_from(exc: ValidationError, prefix: str = "") -> list[FieldProblem]:
    """Translate a pydantic ValidationError into named field problems."""
    out: list[FieldProblem] = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        field = f"{prefix}{loc}" if loc else prefix.rstrip(".") or "<settings>"
        out.append(FieldProblem(field=field, value=err.get("input"), allowed=_allowed(err)))
    return out


def _parse_value(text: str) -> Any:
    """A command-line value: TOML scalar or array syntax, else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``over``'s keys put in, tables merged key by key (copies)."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Apply ``a.b.c=value`` overrides to a nested dict (a copy is returned)."""
    result: dict[str, Any] = json.loads(json.dumps(data))
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise SettingsError(
                [FieldProblem(field=item, value=item, allowed="expected KEY=VALUE")]
            )
        node = result
        parts = [p.strip() for p in key.split(".")]
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise SettingsError(
                    [FieldProblem(field=key, value=raw, allowed=f"{part} is not a section")]
                )
            node = child
        node[parts[-1]] = _parse_value(raw.strip())
    return result


def read_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise SettingsError(
            [FieldProblem(field="--config", value=str(path), allowed="file not found")]
        ) from exc
    except tomllib.TOMLDecodeError as exc:
        raise SettingsError(
            [FieldProblem(field="--config", value=str(path), allowed=f"not TOML: {exc}")]
        ) from exc


def load_settings(
    model: type[M],
    path: Path | None = None,
    overrides: Iterable[str] = (),
    section: str | None = None,
) -> M:
    """Build ``model`` from defaults, an optional TOML file and ``key=value`` overrides.

    ``section`` selects a table of the file (e.g. ``"plan"``); overrides are relative to it.
    """
    data: dict[str, Any] = {}
    source = str(path) if path else None
    if path is not None:
        raw = read_toml(path)
        if section is not None:
            sub = raw.get(section, {})
            if not isinstance(sub, dict):
                raise SettingsError(
                    [FieldProblem(field=section, value=sub, allowed="must be a table")], source
                )
            raw = sub
        data = raw
    data = apply_overrides(data, overrides)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise SettingsError(problems_from(exc), source) from exc
