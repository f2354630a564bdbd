"""The sweep specification: a base scenario, parameter axes, the outputs to tabulate; its points.

Axes are a grid (every combination, the last axis varying fastest) or a list (the i-th values of every
axis form point i). Every point is a scenario document validated before anything runs.
"""
from __future__ import annotations

import copy
import itertools
import math
import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from drawbar.consists.scenario import ScenarioError, _pydantic_problems, validate

from .sweep_paths import lookup, parse_path, set_path

DEFAULT_OUTPUTS = ("status", "peak_compression_N", "peak_tension_N", "max_gear_travel_m", "energy.dissipated_J",
                   "energy.balance_error_J")

#: outputs aggregated over every connection of a run
AGGREGATES = {
    "peak_compression_N": ("max_compression_N", max),
    "peak_tension_N": ("max_tension_N", max),
    "max_gear_travel_m": ("max_gear_travel_m", max),
    "total_dissipated_J": ("dissipated_J", sum),
}


class SweepError(ScenarioError):
    """Invalid sweep (same ``(path, message)`` problems as a scenario error)."""


def get_path(doc, path: str):
    """The value at ``path`` of a summary document, an aggregate output, or None if absent."""
    if path in AGGREGATES:
        key, agg = AGGREGATES[path]
        vals = [c[key] for c in doc.get("connections", []) if c.get(key) is not None]
        return agg(vals) if vals else None
    return lookup(doc, path)


Scalar = float | int | str | bool


class Axis(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    path: str = Field(description="field of the scenario, e.g. consists[1].speed_kmh", max_length=200)
    values: list[Scalar] | None = Field(None, min_length=1, max_length=100_000)
    start: float | None = None
    stop: float | None = None
    num: int | None = Field(None, ge=1, le=100_000, description="evenly spaced values start..stop (inclusive)")

    @model_validator(mode="after")
    def _one_form(self):
        parse_path(self.path)
        ranged = (self.start, self.stop, self.num)
        if self.values is None and None in ranged:
            raise ValueError("give values = [...] or start, stop and num")
        if self.values is not None and any(v is not None for v in ranged):
            raise ValueError("give either values or start/stop/num, not both")
        if self.values is None and not (math.isfinite(self.start) and math.isfinite(self.stop)):
            raise ValueError("start and stop must be finite")
        return self

    def points(self) -> list:
        if self.values is not None:
            return list(self.values)
        if self.num == 1:
            return [self.start]
        return [self.start + (self.stop - self.start) * i / (self.num - 1) for i in range(self.num)]


class SweepSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field("sweep", max_length=200)
    base: dict[str, Any] = Field(description="the base scenario (same structure as a scenario file)")
    axes: list[Axis] = Field(min_length=1, max_length=16)
    mode: Literal["grid", "list"] = "grid"
    outputs: list[str] = Field(list(DEFAULT_OUTPUTS), min_length=1, max_length=64)

    @model_validator(mode="after")
    def _check(self):
        for o in self.outputs:
            if o not in AGGREGATES:
                parse_path(o)
        if self.mode == "list":
            lens = {len(a.points()) for a in self.axes}
            if len(lens) > 1:
                raise ValueError(f"mode 'list' needs axes of equal length, got {sorted(lens)}")
        return self

    def n_points(self) -> int:
        sizes = [len(a.points()) for a in self.axes]
        return math.prod(sizes) if self.mode == "grid" else sizes[0]


def parse_spec(data: dict) -> SweepSpec:
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise SweepError(_pydantic_problems(exc)) from None


def points(spec: SweepSpec) -> list[tuple]:
    vals = [a.points() for a in spec.axes]
    return list(itertools.product(*vals)) if spec.mode == "grid" else list(zip(*vals))


def point_docs(spec: SweepSpec, max_points: int | None = None, check=None) -> list[tuple[tuple, dict]]:
    """Every point as (axis values, scenario dict); validates each point (``check(sc)`` may add problems)."""
    n = spec.n_points()
    if max_points is not None and n > max_points:
        raise SweepError([("axes", f"{n} points exceed the limit of {max_points} points per sweep")])
    out, problems = [], []
    parsed = [parse_path(a.path) for a in spec.axes]
    for i, pt in enumerate(points(spec)):
        doc = copy.deepcopy(spec.base)
        for k, (parts, v) in enumerate(zip(parsed, pt)):
            try:
                set_path(doc, parts, v)
            except KeyError:
                problems.append((f"axes[{k}].path", f"{spec.axes[k].path!r} does not exist in the base scenario"))
        if problems:
            raise SweepError(problems)
        try:
            sc = validate(doc)
            if check is not None:
                for p, m in check(sc):
                    problems.append((f"points[{i}].{p}", m))
        except ScenarioError as exc:
            problems.extend((f"points[{i}]" + (f".{p}" if p else ""), m) for p, m in exc.problems)
        if problems:
            raise SweepError(problems[:50])
        out.append((pt, doc))
    return out


def load_spec_file(path: str | os.PathLike) -> SweepSpec:
    """A sweep spec from TOML/JSON; for the command line only, ``base`` may name a scenario file
    (relative to the spec file)."""
    from drawbar.consists.scenario import parse_text

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SweepError([("", f"cannot read sweep file {str(p)!r}: {exc.strerror}")]) from None
    data = parse_text(text, "json" if p.suffix.lower() == ".json" else "toml")
    base = data.get("base")
    if isinstance(base, str):
        bp = (p.parent / base)
        try:
            btext = bp.read_text(encoding="utf-8")
        except OSError as exc:
            raise SweepError([("base", f"cannot read base scenario {str(bp)!r}: {exc.strerror}")]) from None
        data["base"] = parse_text(btext, "json" if bp.suffix.lower() == ".json" else "toml")
    return parse_spec(data)
