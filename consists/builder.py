"""Consist builder: vehicles chained front to rear, a connection at every interface.

Bodies are numbered front to rear over all consists (the first consist is the one furthest ahead in
the direction of travel). A connection joins the rear end of one body to the front end of the next:
draft gear of the front car, coupler free slack, draft gear of the rear car. Between consists the
connection starts open over the gap and acts in compression when the coupler faces meet; two automatic
couplers couple there, and the joint then has a coupling's free slack both ways. A vehicle group of a
consist may have its own initial speed and initial slack state (of the coupling ahead of each vehicle).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drawbar.buffers.connection import ConnectionSpec

from .scenario import Scenario, ScenarioError, VehicleType, resolve_element
from .system import ExternalForce, TrainSystem


@dataclass
class Body:
    name: str
    consist: str
    type: str
    vt: VehicleType
    speed_mps: float
    reversed: bool = False  # turned round: front_end/rear_end swap
    slack_state: str = "centred"  # initial state of the coupling ahead of this body (inside its consist)


@dataclass
class BuildInfo:
    bodies: list[Body]
    connection_consist: list[str]  # consist name, or 'a|b' for an interface between consists
    lengths_m: np.ndarray


def _vehicle_list(sc: Scenario):
    bodies = []
    for c in sc.consists:
        k = 0
        for ref in c.vehicles:
            tname, count = (ref, 1) if isinstance(ref, str) else (ref.type, ref.count)
            rev = False if isinstance(ref, str) else ref.reversed
            # a group's own initial speed and slack state, else the consist's
            speed = c.speed_kmh if isinstance(ref, str) or ref.speed_kmh is None else ref.speed_kmh
            state = c.slack_state if isinstance(ref, str) or ref.slack_state is None else ref.slack_state
            for _ in range(count):
                k += 1
                bodies.append(Body(f"{c.name}.{k:03d}", c.name, tname, sc.vehicles[tname], speed / 3.6, rev, state))
    return bodies


def _sides(vt: VehicleType, sc: Scenario, path: str, end: str | None = None, rev: bool = False):
    """(buff params, draft params, same unit) of one vehicle end (``end``: 'front' or 'rear').

    A ``front_end``/``rear_end`` element (a crash stack) replaces the buff side at that end; a reversed
    vehicle swaps its ends."""
    if vt.gear:
        p = resolve_element(vt.gear, sc, f"{path}.gear")
        b, d, same = p, p, True
    else:
        b = resolve_element(vt.buff_gear, sc, f"{path}.buff_gear") if vt.buff_gear else None
        d = resolve_element(vt.draft_gear, sc, f"{path}.draft_gear") if vt.draft_gear else None
        same = False
    if end is not None:
        field = {"front": "front_end", "rear": "rear_end"}[end]
        if rev:
            field = "rear_end" if field == "front_end" else "front_end"
        ref = getattr(vt, field)
        if ref:
            b, same = resolve_element(ref, sc, f"{path}.{field}"), False
    return b, d, same


def _join(a, b, where: str):
    """Series composition of two vehicle ends' elements for one side (buff or draft)."""
    if a is None and b is None:
        return None, 1
    if a is None or b is None:
        return (a or b), 1
    if a == b:
        return a, 2
    return _series(a, b, where), 1


def _series(a, b, where: str):
    """Unlike elements in series: one composite (equal force, strokes add), ``buffers.series``."""
    from pydantic import ValidationError

    from drawbar.buffers.series import SeriesParams

    try:
        return SeriesParams(a=a, b=b)
    except ValidationError as exc:
        raise ScenarioError([(where, e["msg"].removeprefix("Value error, ")) for e in exc.errors()]) from None


def build(sc: Scenario, external: list[ExternalForce] | None = None) -> tuple[TrainSystem, BuildInfo]:
    bodies = _vehicle_list(sc)
    n = len(bodies)
    mass = np.array([np.inf if b.vt.kind == "wall" else b.vt.mass_kg for b in bodies])
    inertial = mass * (1 + np.array([b.vt.rotating_mass_factor for b in bodies]))
    lengths = np.array([b.vt.length_m for b in bodies])
    v0 = np.array([b.speed_mps for b in bodies])
    x0 = np.zeros(n)
    gaps = {c.name: c.gap_m for c in sc.consists}
    slack = {c.name: c.slack_m for c in sc.consists}
    specs, conn_consist = [], []
    for i in range(1, n):
        fa, fb = bodies[i - 1], bodies[i]
        between = fa.consist != fb.consist
        gap = gaps[fb.consist] if between else 0.0
        x0[i] = x0[i - 1] - lengths[i - 1] - gap
        where = f"interface {fa.name}|{fb.name}"
        ba, da, sa = _sides(fa.vt, sc, f"vehicles.{fa.type}", "rear", fa.reversed)
        bb, db, sb = _sides(fb.vt, sc, f"vehicles.{fb.type}", "front", fb.reversed)
        couple, coupled_slack = None, 0.0
        buff, nb = _join(ba, bb, where + " (buff)")
        if between:
            draft, nd = None, 1
            s_c, s_t, kind, cname = gap, 0.0, "contact", f"{fa.consist}|{fb.consist}"
            ca, cb = fa.vt.auto_coupling_max_kmh, fb.vt.auto_coupling_max_kmh
            if ca is not None and cb is not None:  # two automatic couplers: the draft side after coupling
                draft, nd = _join(da, db, where + " (draft)")
                couple = min(ca, cb) / 3.6 if draft is not None else None
                # once coupled, the joint has a coupling's free slack in service: the larger of the two
                # consists' slack_m (a consist that leaves it at 0, often a single vehicle without a
                # coupling of its own, does not take the slack away)
                coupled_slack = max(slack[fa.consist], slack[fb.consist])
        else:
            draft, nd = _join(da, db, where + " (draft)")
            total = slack[fa.consist]
            s_c, s_t = {"centred": (total / 2, total / 2), "bunched": (0.0, total),
                        "stretched": (total, 0.0)}[fb.slack_state]
            kind, cname = "slack", fa.consist
        if buff is None and draft is None:
            raise ScenarioError([(where, "no element at this interface: give the vehicles a gear")])
        if buff is not None and draft is not None and nb != nd:  # identical pair on one side only
            if nb == 2:
                buff, nb = _series(buff, buff, where + " (buff)"), 1
            else:
                draft, nd = _series(draft, draft, where + " (draft)"), 1
        specs.append(ConnectionSpec(
            name=f"{fa.name}|{fb.name}", front=i - 1, rear=i, buff=buff, draft=draft,
            same_unit=sa and sb, n_series=nb if buff is not None else nd,
            slack_compression_m=s_c, slack_tension_m=s_t, contact_kind=kind, coupling_max_mps=couple,
            coupled_slack_m=coupled_slack,
        ))
        conn_consist.append(cname)
    if external is None:  # the scenario's [forces]
        from .forces.assemble import build_forces
        external = build_forces(sc, bodies, mass, lengths, x0, v0)
    system = TrainSystem([b.name for b in bodies], mass, inertial, x0, v0, specs, external or [])
    return system, BuildInfo(bodies, conn_consist, lengths)


def check(sc: Scenario) -> tuple[TrainSystem, BuildInfo]:
    """``build`` as the last step of validation (CLI, service, Python API): a train the builder or a
    model refuses is a :class:`ScenarioError`, not a traceback."""
    try:
        return build(sc)
    except ScenarioError:
        raise
    except (ValueError, ArithmeticError, TypeError, IndexError, KeyError) as exc:
        raise ScenarioError([("", f"the scenario cannot be built: {type(exc).__name__}: {exc}")]) from None
