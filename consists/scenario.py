"""Scenario files: a TOML (or JSON) text validated by a schema with units in every field name.

See ``docs/scenarios.md`` for the format and every field's allowed range. Every error names the field
path, what was expected and what was given, e.g. ``consists[0].vehicles[1]: unknown vehicle type 'wagn'``;
all problems of a document are reported at once. ``validate`` is the one validator of the CLI, the HTTP
service and the Python API: numbers are numbers (no ``true`` or ``"80000"`` for a mass), finite, and
within a range a real vehicle or gear could have.
"""
from __future__ import annotations

import json
import math
import re
import tomllib
import typing
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, field_validator
from pydantic.fields import FieldInfo

from drawbar.buffers.base import Count, ElementParams, Num, typical

from . import registry
from .forces.schema import Forces, Limits, forces_problems


class ScenarioError(ValueError):
    """Invalid scenario: ``problems`` is a list of ``(path, message)``."""

    def __init__(self, problems: list[tuple[str, str]]):
        self.problems = problems
        super().__init__("\n".join(f"{p}: {m}" if p else m for p, m in problems))


#: vehicles per scenario, all consists together (the CLI and the service; checked before building)
MAX_VEHICLES = 1000  # the longest trains run: 682 wagons + 8 locomotives (BHP, 2001); PB5 scales to 802
#: nesting depth of tables and arrays in a scenario document (the format needs 6)
MAX_DEPTH = 32


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ScenarioInfo(_Strict):
    name: str = "unnamed"
    description: str = ""
    kind: Literal["impact", "braking", "traction", "collision", "generic"] = "generic"


class RunSettings(_Strict):
    t_end_s: Num = Field(gt=0, le=3600, description="simulated time")
    output_rate_hz: Num = Field(200.0, gt=0, le=100_000, description="rate of logged samples")


class SolverSettings(_Strict):
    rtol: Num = Field(1e-7, ge=1e-12, le=1e-3, description="relative tolerance of the integrator")
    max_step_s: Num = Field(1e-2, ge=1e-7, le=0.1)
    event_tol_s: Num = Field(1e-8, ge=1e-12, le=1e-5, description="event location accuracy")
    kernel: Literal["auto", "compiled", "reference"] = Field(
        "auto", description="evaluation path: compiled (numba) where every part has a compiled twin, "
        "else the numpy reference; 'compiled' fails if it cannot be used")


class VehicleType(_Strict):
    kind: Literal["locomotive", "wagon", "coach", "obstacle", "wall"]
    mass_kg: Num | None = Field(None, ge=10, le=2e6, json_schema_extra=typical(1e3, 3e5),
                                description="static mass (not for a wall)")
    length_m: Num = Field(ge=0.1, le=100, json_schema_extra=typical(2.0, 50.0), description="length over couplers/buffers")
    rotating_mass_factor: Num = Field(0.0, ge=0, le=0.3, json_schema_extra=typical(0.0, 0.15),
                                      description="equivalent rotating mass / mass")
    gear: str | None = Field(None, description="draft gear at each end, acting in buff and draft")
    buff_gear: str | None = Field(None, description="compression element (e.g. side buffers)")
    draft_gear: str | None = Field(None, description="tension element (e.g. screw coupling)")
    front_end: str | None = Field(None, description="compression element at the front end (crash stack), overrides buff side")
    rear_end: str | None = Field(None, description="compression element at the rear end (crash stack), overrides buff side")
    auto_coupling_max_kmh: Num | None = Field(
        None, gt=0, le=200, json_schema_extra=typical(0.5, 15.0), description="automatic coupler: couples on contact up to this closing speed")


class VehicleRef(_Strict):
    type: str
    count: Count = Field(1, ge=1, le=MAX_VEHICLES)
    reversed: Annotated[bool, Strict()] = Field(False, description="vehicle turned round: its front_end faces the rear")
    speed_kmh: Num | None = Field(None, ge=-400, le=400, json_schema_extra=typical(-200.0, 200.0),
                                  description="initial speed of these vehicles (default: the consist's), travel direction +")
    slack_state: Literal["centred", "bunched", "stretched"] | None = Field(
        None, description="initial state of the coupling ahead of each of these vehicles (default: the consist's)")


class Consist(_Strict):
    name: str
    speed_kmh: Num = Field(0.0, ge=-400, le=400, json_schema_extra=typical(-200.0, 200.0),
                           description="initial speed, travel direction +")
    vehicles: list[Union[str, VehicleRef]] = Field(min_length=1)
    slack_m: Num = Field(0.0, ge=0, le=0.5, json_schema_extra=typical(0.0, 0.1), description="total free slack per coupling")
    slack_state: Literal["centred", "bunched", "stretched"] = "centred"
    gap_m: Num = Field(0.0, ge=0, le=10_000, description="gap to the consist ahead")


class Scenario(_Strict):
    scenario: ScenarioInfo = ScenarioInfo()
    run: RunSettings
    solver: SolverSettings = SolverSettings()
    vehicles: dict[str, VehicleType]
    gears: dict[str, dict] = Field(default_factory=dict, description="named element definitions")
    consists: list[Consist] = Field(min_length=1)
    forces: Forces = Forces()  # external forces (consists/forces/schema.py)
    limits: dict[str, Limits] = Field(default_factory=dict, description="rated limits per vehicle type")

    @field_validator("consists")
    @classmethod
    def _unique_names(cls, v):
        names = [c.name for c in v]
        if len(set(names)) != len(names):
            raise ValueError(f"consist names must be unique, got {names}")
        return v


def _path(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("str", "VehicleRef") or "[" in str(part):
            continue  # union branch labels
        else:
            out += ("." if out else "") + str(part)
    return out


def _unwrap(tp):
    """The model class an annotation holds (through Optional, Annotated, list, dict, tuple), else None."""
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
            continue
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            return tp
        if origin is None:
            return None
        for arg in typing.get_args(tp):
            found = _unwrap(arg)
            if found is not None:
                return found
        return None


def _model_at(model: type[BaseModel] | None, loc) -> type[BaseModel] | None:
    """The model class that pydantic location ``loc`` ends on inside ``model`` (None: a plain value)."""
    for part in loc:
        if model is None:
            return None
        if isinstance(part, int):
            continue
        if part in model.model_fields:
            model = _unwrap(model.model_fields[part].annotation)
        elif part in ("str", "VehicleRef") or "[" in str(part):
            continue  # union branch label
        elif typing.get_origin(model) is None:
            continue  # a dict key (vehicle type names, ...)
    return model


_FIELD_REF = re.compile(r"\b([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*(?:\[\d+\])?)")


def _field_in_message(model: type[BaseModel] | None, msg: str) -> str | None:
    """The first field of ``model`` a model-level message names (``kU_N_per_m must be < ...``), so that
    the problem is reported at that field, not at the table; None when it names none."""
    if model is None:
        return None
    for m in _FIELD_REF.finditer(msg):
        ref = m.group(1)
        first = re.split(r"[.\[]", ref, maxsplit=1)[0]
        if first in model.model_fields and first != "model" and ("_" in first or "." in ref):
            return ref
    return None


_NESTED = re.compile(r"^([A-Za-z_]\w*(?:\.[A-Za-z_]\w*|\[\d+\])*): (.+)$", re.S)


def _join(prefix: str, path: str) -> str:
    if not prefix:
        return path
    return prefix + ("." + path if path and not path.startswith("[") else path)


def _pydantic_problems(err: ValidationError, prefix: str = "", model: type[BaseModel] | None = None
                       ) -> list[tuple[str, str]]:
    probs = []
    for e in err.errors():
        path = _path(e["loc"])
        given = e.get("input")
        msg = e["msg"]
        if e["type"] == "missing":
            msg = "required field is missing"
        elif e["type"] == "extra_forbidden":
            msg = "unknown key"
        elif e["type"] == "value_error":  # a validator's message; add the input when it is short
            msg = msg.removeprefix("Value error, ")
            last = next((p for p in reversed(e["loc"]) if isinstance(p, str)), None)
            nested = [_NESTED.match(m) for m in re.split(r"; (?=[A-Za-z_][\w.\[\]]*: )", msg)]
            if last is not None and nested and all(m and re.split(r"[.\[]", m.group(1))[0] == last for m in nested):
                # a member table's own problems (side buffers, series, parallel paths): at their paths
                head = path[: len(path) - len(last)].rstrip(".")
                for m in nested:
                    sub = m.group(1)
                    probs.append((_join(prefix, f"{head}.{sub}" if head else sub), m.group(2)))
                continue
            field = _field_in_message(_model_at(model, e["loc"]), msg)
            if field is not None:  # a model validator's message about one field: report it there
                path = f"{path}.{field}" if path else field
            elif len(repr(given)) <= 60 and repr(given) not in msg:
                msg = f"{msg}, got {given!r}"
        elif e["type"] in ("float_type", "int_type", "bool_type", "string_type") and isinstance(given, (bool, str)):
            msg = f"{msg} (no conversion: write {'a number' if e['type'] != 'bool_type' else 'true or false'} "\
                  f"without quotes), got {given!r}"
        else:
            msg = f"{msg}, got {given!r}"
        probs.append((_join(prefix, path), msg))
    # a union of str | table reports both branches; keep distinct messages only
    return list(dict.fromkeys(probs))


def decode(raw: bytes, what: str = "the scenario file") -> str:
    """UTF-8 text of ``raw`` (a leading byte-order mark dropped); not UTF-8: :class:`ScenarioError`."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        bad = raw[exc.start:exc.start + 1].hex()
        raise ScenarioError([("", f"{what} is not UTF-8 text: byte 0x{bad} at offset {exc.start} "
                                  f"({exc.reason}); save it as UTF-8")]) from None


def _depth_problem(data) -> tuple[str, str] | None:
    """A table or array nested deeper than :data:`MAX_DEPTH` (iterative: no recursion to exhaust)."""
    stack = [(data, "", 1)]
    while stack:
        node, path, depth = stack.pop()
        if isinstance(node, dict):
            items = ((f"{path}.{k}" if path else str(k), v) for k, v in node.items())
        elif isinstance(node, list):
            items = ((f"{path}[{i}]", v) for i, v in enumerate(node))
        else:
            continue
        if depth > MAX_DEPTH:
            return path, f"tables and arrays nested more than {MAX_DEPTH} levels deep"
        stack.extend((v, p, depth + 1) for p, v in items)
    return None


def parse_text(text: str, fmt: str = "toml") -> dict:
    """The document of a TOML or JSON text; anything that is not a scenario-shaped document (bad syntax,
    nesting beyond :data:`MAX_DEPTH`, a JSON value that is not an object) is a :class:`ScenarioError`."""
    text = text.removeprefix("\ufeff")
    try:
        data = tomllib.loads(text) if fmt == "toml" else json.loads(text)
    except RecursionError:
        raise ScenarioError([("", f"not valid {fmt.upper()}: nested too deeply (at most {MAX_DEPTH} levels)")]) from None
    except ValueError as exc:  # TOMLDecodeError, JSONDecodeError, an integer beyond Python's digit limit
        raise ScenarioError([("", f"not valid {fmt.upper()}: {exc}")]) from None
    if not isinstance(data, dict):
        raise ScenarioError([("", f"a scenario must be a table/object, got {type(data).__name__}")])
    deep = _depth_problem(data)
    if deep is not None:
        raise ScenarioError([deep])
    return data


def load_file(path: str | Path) -> tuple["Scenario", str]:
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError([("", f"cannot read scenario file {str(p)!r}: {exc.strerror}")]) from None
    text = decode(raw)
    fmt = "json" if p.suffix.lower() == ".json" else "toml"
    return validate(parse_text(text, fmt)), text


def _element_params(raw: dict, path: str) -> ElementParams:
    """A ``[gears.NAME]`` table through the one parser (``consists.registry``), problems at their fields."""
    model = raw.get("model")
    if not isinstance(model, str) or model not in registry.models():
        raise ScenarioError([(f"{path}.model", f"unknown model {model!r}; known: {sorted(registry.models())}")])
    try:
        return registry.element_params(raw, path)
    except registry.ParamsError as exc:
        raise ScenarioError(_pydantic_problems(exc.error, exc.where, exc.cls)) from None
    except (ValueError, TypeError, ArithmeticError) as exc:  # a model's own check on a corner the schema let by
        raise ScenarioError([(path, f"invalid element: {exc}")]) from None


def resolve_element(name: str, sc: "Scenario", path: str) -> ElementParams:
    """An element by scenario-local name (``[gears.NAME]``) or by catalog name."""
    if name in sc.gears:
        return _element_params(dict(sc.gears[name]), f"gears.{name}")
    unit = registry.catalog().get(name)
    if unit is not None:
        return unit.params
    raise ScenarioError([(path, f"unknown element {name!r}: not in [gears] nor in the catalog")])


def vehicle_count(data) -> int:
    """Vehicles of all consists of a scenario (validated, or a raw document as far as it is readable)."""
    n = 0
    consists = data.consists if isinstance(data, Scenario) else (data.get("consists") if isinstance(data, dict) else None)
    for c in consists if isinstance(consists, list) else ():
        refs = c.vehicles if isinstance(c, Consist) else (c.get("vehicles") if isinstance(c, dict) else None)
        for v in refs if isinstance(refs, list) else ():
            if isinstance(v, VehicleRef):
                n += v.count
            elif isinstance(v, dict):
                k = v.get("count", 1)
                n += k if isinstance(k, int) and not isinstance(k, bool) and k > 0 else 1
            else:
                n += 1
    return n


def _count_problem(data) -> list[tuple[str, str]]:
    n = vehicle_count(data)
    if n > MAX_VEHICLES:
        return [("consists", f"at most {MAX_VEHICLES} vehicles per scenario (all consists together), got {n}")]
    return []


def _gear_table_problems(data: dict) -> list[tuple[str, str]]:
    """Problems of the ``[gears]`` tables alone (reported with the schema's when that fails too)."""
    gears = data.get("gears")
    out: list[tuple[str, str]] = []
    if not isinstance(gears, dict):
        return out
    for name, raw in gears.items():
        if isinstance(raw, dict):
            try:
                _element_params(raw, f"gears.{name}")
            except ScenarioError as exc:
                out.extend(exc.problems)
    return out


def validate(data: dict) -> "Scenario":
    """Schema validation plus cross-references; raises :class:`ScenarioError` with all problems."""
    if not isinstance(data, dict):
        raise ScenarioError([("", f"a scenario must be a table/object, got {type(data).__name__}")])
    deep = _depth_problem(data)
    if deep is not None:
        raise ScenarioError([deep])
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as exc:
        probs = _pydantic_problems(exc, model=Scenario) + _gear_table_problems(data) + _count_problem(data)
        raise ScenarioError(list(dict.fromkeys(probs))) from None
    problems: list[tuple[str, str]] = _count_problem(sc)
    for vname, vt in sc.vehicles.items():
        base = f"vehicles.{vname}"
        if vt.kind == "wall":
            if vt.mass_kg is not None:
                problems.append((f"{base}.mass_kg", f"a wall is fixed and has no mass, got {vt.mass_kg}"))
        elif vt.mass_kg is None:
            problems.append((f"{base}.mass_kg", "required field is missing"))
        if vt.gear and (vt.buff_gear or vt.draft_gear):
            problems.append((f"{base}.gear", "give either gear or buff_gear/draft_gear, not both"))
        for field in ("gear", "buff_gear", "draft_gear", "front_end", "rear_end"):
            ref = getattr(vt, field)
            if ref is not None:
                try:
                    resolve_element(ref, sc, f"{base}.{field}")
                except ScenarioError as exc:
                    problems.extend(exc.problems)
    for i, c in enumerate(sc.consists):
        for k, v in enumerate(c.vehicles):
            tname = v if isinstance(v, str) else v.type
            if tname not in sc.vehicles:
                problems.append((f"consists[{i}].vehicles[{k}]", f"unknown vehicle type {tname!r}; defined: {sorted(sc.vehicles)}"))
        if i == 0 and c.gap_m != 0:
            problems.append((f"consists[0].gap_m", f"the first consist has nothing ahead, got {c.gap_m}"))
    for name, raw in sc.gears.items():
        if not isinstance(raw, dict):
            problems.append((f"gears.{name}", f"must be a table, got {raw!r}"))
            continue
        try:
            resolve_element(name, sc, f"gears.{name}")
        except ScenarioError as exc:
            problems.extend(exc.problems)
    problems.extend(forces_problems(sc))
    for tname in sc.limits:
        if tname not in sc.vehicles:
            problems.append((f"limits.{tname}", f"unknown vehicle type {tname!r}; defined: {sorted(sc.vehicles)}"))
    if problems:
        raise ScenarioError(list(dict.fromkeys(problems)))  # one element named twice: report once
    return sc


def _typical_problems(obj, path: str, out: list) -> None:
    if isinstance(obj, BaseModel):
        for name, info in type(obj).model_fields.items():
            value = getattr(obj, name)
            sub = f"{path}.{name}" if path else name
            extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
            rng = extra.get("typical")
            if rng and isinstance(value, (int, float)) and math.isfinite(value) and not rng[0] <= value <= rng[1]:
                out.append((sub, f"{value:g} is outside the usual range {rng[0]:g} .. {rng[1]:g}: "
                                 f"possible, but check the unit and the figure"))
            else:
                _typical_problems(value, sub, out)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _typical_problems(v, f"{path}.{k}", out)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _typical_problems(v, f"{path}[{i}]", out)


def range_warnings(sc: "Scenario") -> list[tuple[str, str]]:
    """Values of validated ``sc`` that are allowed but unusual (outside a field's ``typical`` range)."""
    out: list[tuple[str, str]] = []
    _typical_problems(sc.model_copy(update={"gears": {}}), "", out)
    for name, raw in sc.gears.items():
        _typical_problems(_element_params(dict(raw), f"gears.{name}"), f"gears.{name}", out)
    return out


def _container_suffix(ann) -> str:
    """``[]`` for a list of models, ``.NAME`` for a dict of them (the placeholder of a path in the docs)."""
    origin = typing.get_origin(ann)
    if origin is Annotated:
        return _container_suffix(typing.get_args(ann)[0])
    if origin in (list, tuple):
        return "[]"
    if origin is dict:
        return ".NAME"
    for arg in typing.get_args(ann) if origin is not None else ():
        suffix = _container_suffix(arg)
        if suffix:
            return suffix
    return ""


def _item_metadata(ann) -> list:
    """The constraints of the items of ``list[Annotated[Num, Field(...)]]`` (and Optional of it)."""
    for arg in typing.get_args(ann):
        if typing.get_origin(arg) is Annotated:
            out = []
            for m in typing.get_args(arg)[1:]:
                out.extend(m.metadata if isinstance(m, FieldInfo) else [] if isinstance(m, Strict) else [m])
            return out
        found = _item_metadata(arg)
        if found:
            return found
    return []


def _bounds(meta) -> str:
    parts, inf_ok = [], False
    for m in meta:
        for attr, op in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
            v = getattr(m, attr, None)
            if v is not None:
                parts.append(f"{op} {v:g}")
        inf_ok |= getattr(m, "allow_inf_nan", None) is True
    return ", ".join(parts) + (", or inf" if inf_ok else "")


def field_ranges() -> list[tuple[str, str, str, str]]:
    """``(field path, allowed, usual, default)`` of every numeric field of the scenario schema and of
    every element model, for ``docs/scenarios.md`` (``tests/cases/test_hardening_docs.py`` compares)."""
    rows: list[tuple[str, str, str, str]] = []

    def walk(model: type[BaseModel], path: str, seen: frozenset) -> None:
        for name, info in model.model_fields.items():
            ann, sub_path = info.annotation, f"{path}.{name}" if path else name
            sub = _unwrap(ann)
            if sub is not None:
                if sub not in seen and not issubclass(sub, ElementParams):
                    walk(sub, sub_path + _container_suffix(ann), seen | {sub})
                continue
            items = _item_metadata(ann)
            text = str(ann)
            if not (items or "float" in text or "int" in text) or "bool" in text:
                continue
            allowed = ("each " + _bounds(items)) if items else _bounds(info.metadata)
            extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
            usual = "{:g} .. {:g}".format(*extra["typical"]) if "typical" in extra else ""
            default = "" if info.is_required() else info.get_default(call_default_factory=True)
            default = f"{default:g}" if isinstance(default, (int, float)) and not isinstance(default, bool) else ""
            rows.append((sub_path, allowed or "finite", usual, default))

    walk(Scenario, "", frozenset({Scenario}))
    for model, cls in registry.models().items():
        walk(cls.Params, f"gears.NAME ({model})", frozenset())
    return rows
