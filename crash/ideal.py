"""Ideal collision resistance characteristic (docs/physics.md §6): rectangular force-crush curves whose force levels
step up going away from the collision interface, so the zones crush interface by interface.

Levels. Train A (moving, leading car first) meets train B (standing, facing car first) or a rigid wall.
Level 1 is the collision interface; level ``k >= 2`` holds the interfaces ``A_{k-1}|A_k`` and
``B_{k-1}|B_k`` (crushing together, one in each train).

Force levels. While level ``k`` crushes at ``F_k`` the cars behind it move as a rigid block, so the next
interface carries the share ``F_k (M - m_1..m_k)/(M - m_1..m_{k-1})`` of the train's mass behind it
(the static condition of docs/physics.md §6, ``F_{k+1} > F_k (n-k)/(n-k+1)`` for identical cars). The elastic wave and
the jolt when a zone runs solid overshoot that static share, so the design steps up by a dynamic
factor: ``F_{k+1} = max(step, dynamic_factor * static ratio) * F_k``.

Energy and stroke. The energy to absorb is ``1/2 mu v^2`` (``mu`` the reduced mass of the two trains,
the train's mass against a wall; plastic impact, docs/physics.md §6). The levels take it in order: each level
``k`` provides ``n_k F_k s`` (``n_k`` interfaces, zone stroke ``s``) until the total is reached; the
last level needed gets just the stroke still required. :func:`crush_order` reads a simulation's event
log and reports where the designed order breaks (dynamic overshoot): the verification by simulation.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Level:
    level: int
    interfaces: list[str]  # 'A1|B1', 'A1|A2', 'B1|B2', ...
    force_N: float
    stroke_m: float  # stroke each interface of this level must provide
    energy_J: float  # energy each interface of this level absorbs in the design
    static_ratio: float  # share of F_{k-1} the level sees statically while the level before crushes


@dataclass
class IdealDesign:
    masses_a_kg: list[float]
    masses_b_kg: list[float] | None  # None: rigid wall
    speed_mps: float
    zone_stroke_m: float
    energy_J: float
    levels: list[Level] = field(default_factory=list)
    unused: list[Level] = field(default_factory=list)  # levels beyond the energy (kept as reserve)

    def level_of(self) -> dict[str, int]:
        return {name: lv.level for lv in self.levels + self.unused for name in lv.interfaces}


def design(masses_a_kg, masses_b_kg, speed_mps: float, base_force_N: float, zone_stroke_m: float,
           step: float = 1.2, dynamic_factor: float = 1.6) -> IdealDesign:
    """Stepped constant force levels, strokes and energies for a collision at ``speed_mps``."""
    ma = [float(m) for m in masses_a_kg]
    mb = None if masses_b_kg is None else [float(m) for m in masses_b_kg]
    if not ma or any(m <= 0 for m in ma) or (mb is not None and (not mb or any(m <= 0 for m in mb))):
        raise ValueError("masses must be positive and each train needs at least one car")
    if speed_mps <= 0 or base_force_N <= 0 or zone_stroke_m <= 0 or step < 1 or dynamic_factor < 1:
        raise ValueError("speed, base force and zone stroke must be > 0; step and dynamic_factor >= 1")
    MA = sum(ma)
    mu = MA if mb is None else MA * sum(mb) / (MA + sum(mb))
    E = 0.5 * mu * speed_mps**2
    d = IdealDesign(ma, mb, speed_mps, zone_stroke_m, E)
    n_levels = len(ma) if mb is None else max(len(ma), len(mb))
    F, left = base_force_N, E
    for k in range(1, n_levels + 1):
        if k == 1:
            names, ratio = ["A1|wall" if mb is None else "A1|B1"], 1.0
        else:
            names = [f"A{k - 1}|A{k}"] if k <= len(ma) else []
            if mb is not None and k <= len(mb):
                names.append(f"B{k - 1}|B{k}")
            # static share of the train behind level k-1 (the lighter-behind train is the critical one)
            ratios = []
            for m in ([ma] if mb is None else [ma, mb]):
                if k <= len(m):
                    ratios.append(sum(m[k - 1:]) / sum(m[k - 2:]))
            ratio = max(ratios)
            F = F * max(step, dynamic_factor * ratio)
        if left > 0:
            s = min(zone_stroke_m, left / (len(names) * F))
            d.levels.append(Level(k, names, F, s, F * s, ratio))
            left -= len(names) * F * s
        else:
            d.unused.append(Level(k, names, F, 0.0, 0.0, ratio))
    if left > 1e-9 * E:
        raise ValueError(f"the zones cannot absorb {E:.4g} J: {left:.4g} J left with {n_levels} levels of "
                         f"{zone_stroke_m} m; raise the base force or the zone stroke")
    return d


def equal_strength(d: IdealDesign) -> IdealDesign:
    """The same layout with every interface as strong as level 1 (the counter-example)."""
    F = d.levels[0].force_N
    out = IdealDesign(d.masses_a_kg, d.masses_b_kg, d.speed_mps, d.zone_stroke_m, d.energy_J)
    for lv in d.levels + d.unused:
        (out.levels if lv in d.levels else out.unused).append(
            Level(lv.level, lv.interfaces, F, d.zone_stroke_m, F * d.zone_stroke_m, lv.static_ratio))
    return out


def scenario(d: IdealDesign, elastic_stiffness_N_per_m: float = 200e6, car_length_m: float = 20.0,
             t_end_s: float | None = None, reserve: float = 1.0) -> dict:
    """A scenario dict for the design: one rectangular zone (``deformation_tube``) per interface, on the
    end of the car further from the collision. Every zone gets the full zone stroke (times ``reserve``)."""
    lv_of = d.level_of()
    force = {name: lv.force_N for lv in d.levels + d.unused for name in lv.interfaces}
    gears, vehicles = {}, {}

    def zone(name):
        key = "zone_" + name.replace("|", "_")
        gears[key] = {"model": "deformation_tube", "crush_force_N": force[name],
                      "elastic_stiffness_N_per_m": elastic_stiffness_N_per_m,
                      "crush_stroke_m": d.zone_stroke_m * reserve, "k_solid_N_per_m": 300e6}
        return key

    for k, m in enumerate(d.masses_a_kg, start=1):
        name = ("A1|wall" if d.masses_b_kg is None else "A1|B1") if k == 1 else f"A{k - 1}|A{k}"
        vehicles[f"A{k}"] = {"kind": "coach", "mass_kg": m, "length_m": car_length_m, "front_end": zone(name)}
    if d.masses_b_kg is None:
        vehicles["wall"] = {"kind": "wall", "length_m": 1.0}
        first = {"name": "wall", "vehicles": ["wall"]}
    else:
        for k, m in enumerate(d.masses_b_kg, start=1):
            v = {"kind": "coach", "mass_kg": m, "length_m": car_length_m}
            if k + 1 <= len(d.masses_b_kg):  # B_k's end facing B_{k+1} carries that interface's zone
                v["front_end"] = zone(f"B{k}|B{k + 1}")
            vehicles[f"B{k}"] = v
        first = {"name": "B", "vehicles": [f"B{k}" for k in range(len(d.masses_b_kg), 0, -1)]}
    E = d.energy_J
    t_end = t_end_s or max(0.5, 6.0 * E / (d.levels[0].force_N * d.speed_mps))
    assert lv_of  # every interface has a level
    return {
        "scenario": {"name": "ideal collision resistance characteristic", "kind": "collision"},
        "run": {"t_end_s": t_end, "output_rate_hz": 1000},
        "solver": {"rtol": 1e-8, "max_step_s": 1e-3},
        "gears": gears,
        "vehicles": vehicles,
        "consists": [first, {"name": "A", "vehicles": [f"A{k}" for k in range(1, len(d.masses_a_kg) + 1)],
                             "speed_kmh": d.speed_mps * 3.6, "gap_m": 0.0}],
    }


def interface_names(d: IdealDesign) -> dict[str, str]:
    """Design names ('A1|A2') to the built connection names ('A.001|A.002')."""
    nb = 0 if d.masses_b_kg is None else len(d.masses_b_kg)
    out = {}

    def a(k):
        return f"A.{k:03d}"

    def b(k):  # B_k is vehicle number nb - k + 1 of consist B
        return f"B.{nb - k + 1:03d}"

    out["A1|wall" if nb == 0 else "A1|B1"] = f"wall.001|{a(1)}" if nb == 0 else f"{b(1)}|{a(1)}"
    for k in range(2, len(d.masses_a_kg) + 1):
        out[f"A{k - 1}|A{k}"] = f"{a(k - 1)}|{a(k)}"
    for k in range(2, nb + 1):
        out[f"B{k - 1}|B{k}"] = f"{b(k)}|{b(k - 1)}"
    return out


def crush_order(d: IdealDesign, events) -> dict:
    """Check a simulated event log against the designed order.

    In order means: no interface starts to crush while an interface of a lower level that is used
    in the design has not yet used its designed stroke (``crush_exhausted``, or crushing stopped for
    the last level). Returns the first crush start and exhaustion per interface and the breaks found.
    """
    names = interface_names(d)
    lv = {names[n]: k for n, k in d.level_of().items()}
    start, done = {}, {}
    for e in events:
        el, kind, t = (e.element, e.kind, e.t) if hasattr(e, "kind") else (e["element"], e["kind"], e["t_s"])
        if el not in lv:
            continue
        if kind == "crush_start" and el not in start:
            start[el] = t
        if kind == "crush_exhausted" and el not in done:
            done[el] = t
    used = {names[n] for L in d.levels for n in L.interfaces}
    last = max(L.level for L in d.levels)
    breaks = []
    for el, t0 in sorted(start.items(), key=lambda kv: kv[1]):
        for other, k in lv.items():
            if k < lv[el] and other in used and k < last:
                t_done = done.get(other, np.inf)
                if t_done > t0 + 1e-9:
                    breaks.append({"interface": el, "level": lv[el], "t_start_s": t0, "before": other,
                                   "before_level": k, "before_exhausted_s": None if np.isinf(t_done) else t_done})
                    break
    return {"crush_start_s": start, "exhausted_s": done, "level": lv, "breaks": breaks,
            "in_order": not breaks}


def design_verified(masses_a_kg, masses_b_kg, speed_mps: float, base_force_N: float, zone_stroke_m: float,
                    run, step: float = 1.2, dynamic_factor: float = 1.6, grow: float = 1.15,
                    max_tries: int = 8) -> tuple[IdealDesign, list[dict]]:
    """Design, simulate, and where the order breaks raise the dynamic factor until it holds.

    ``run(scenario_dict) -> events`` is the simulation (the caller passes the engine in, e.g.
    ``lambda doc: run_doc(doc)[0]['events']``: this module stays below ``consists``). Returns the
    design that crushes in order and the history of tries (dynamic factor, breaks found)."""
    tries = []
    for _ in range(max_tries):
        d = design(masses_a_kg, masses_b_kg, speed_mps, base_force_N, zone_stroke_m, step, dynamic_factor)
        rep = crush_order(d, run(scenario(d)))
        tries.append({"dynamic_factor": dynamic_factor, "forces_N": [L.force_N for L in d.levels],
                      "in_order": rep["in_order"], "breaks": rep["breaks"]})
        if rep["in_order"]:
            return d, tries
        dynamic_factor *= grow
        step *= grow
    raise ValueError(f"crush order still breaks after {max_tries} tries: {tries[-1]['breaks'][:1]}")
