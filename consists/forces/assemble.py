"""From a validated scenario's ``[forces]`` section to the list of external forces of the train."""
from __future__ import annotations

import numpy as np

from drawbar.consists.scenario import Scenario
from drawbar.consists.system import ExternalForce

from .common import G_MPS2, Schedule
from .curvature import CurveResistance
from .dynamic_brake import DynamicBrake
from .grade import GradeForce
from .pneumatic import PneumaticBrakes
from .resistance import RunningResistance
from .traction import Traction, adhesion_limit_N

_LEVEL = {"emergency": 1.0, "release": 0.0}


def _curve(points, field: str):
    return np.array([p.speed_mps for p in points]), np.array([getattr(p, field) for p in points])


def _schedule(cfg, f_max: float) -> Schedule:
    rate = None if cfg.ramp_N_per_s is None else cfg.ramp_N_per_s / max(f_max, 1e-9)
    return Schedule([(n.t_s, n.level) for n in cfg.notches], rate)


def build_forces(sc: Scenario, bodies, mass_kg: np.ndarray, length_m: np.ndarray, x0: np.ndarray,
                 v0: np.ndarray) -> list[ExternalForce]:
    """External forces of scenario ``sc`` for the bodies the builder laid out (front to rear)."""
    f = sc.forces
    n = len(bodies)
    m = np.where(np.isfinite(mass_kg), mass_kg, 0.0)  # a wall takes no external force
    types = [b.type for b in bodies]
    out: list[ExternalForce] = []
    if f.resistance:
        coef = np.zeros((3, n))
        for i, t in enumerate(types):
            d = f.resistance.get(t)
            if d is not None:
                coef[:, i] = (d.A_N, d.B_N_per_mps, d.C_N_per_mps2)
        out.append(RunningResistance(*coef))
    tr = f.track
    if tr.grade:
        out.append(GradeForce(m, length_m, tr.head_position_m, np.array([p.from_m for p in tr.grade]),
                              np.array([p.grade_permille for p in tr.grade])))
    if tr.curves:
        out.append(CurveResistance(m, length_m, tr.head_position_m, np.array([p.from_m for p in tr.curves]),
                                   np.array([p.radius_m for p in tr.curves]), tr.curve_resistance_m))
    idx = [i for i, t in enumerate(types) if t in f.traction]
    if idx:
        cfgs = [f.traction[types[i]] for i in idx]
        curves = [_curve(c.tractive_effort, "force_N") for c in cfgs]
        out.append(Traction(
            n, idx, curves, [c.power_W for c in cfgs],
            [adhesion_limit_N(c.adhesion_coefficient, m[i]) for c, i in zip(cfgs, idx)],
            [_schedule(c, float(np.max(cv[1]))) for c, cv in zip(cfgs, curves)],
        ))
    idx = [i for i, t in enumerate(types) if t in f.dynamic_brake]
    if idx:
        cfgs = [f.dynamic_brake[types[i]] for i in idx]
        curves = [_curve(c.effort, "force_N") for c in cfgs]
        out.append(DynamicBrake(n, idx, curves, [_schedule(c, float(np.max(cv[1]))) for c, cv in zip(cfgs, curves)]))
    brakes = _pneumatic(sc, bodies, m, length_m, x0, v0)
    if brakes is not None:
        out.append(brakes)
    return out


def _pneumatic(sc: Scenario, bodies, m, length_m, x0, v0) -> PneumaticBrakes | None:
    f = sc.forces
    if not f.brake_pipes:
        return None
    names = [b.name for b in bodies]
    centre = x0 - 0.5 * length_m
    all_consists = [c.name for c in sc.consists]
    sel, full, mu, l0, arrivals = [], [], [], [], []
    apps_per_body = []
    for p, pipe in enumerate(f.brake_pipes):
        members = pipe.consists if pipe.consists is not None else all_consists
        on_pipe = [i for i, b in enumerate(bodies) if b.consist in members]
        if not on_pipe:
            continue
        head = names.index(pipe.head) if pipe.head is not None else on_pipe[0]
        failed = set(pipe.failed)
        for i in on_pipe:
            b = bodies[i]
            vb = f.brakes.get(b.type)
            if vb is None or b.name in failed or b.consist in failed or not np.isfinite(m[i]) or m[i] == 0:
                continue
            sel.append(i)
            if vb.max_force_N is not None:
                full.append(vb.max_force_N)
                mu.append(None)
            else:
                w = vb.net_braking_ratio * m[i] * G_MPS2
                if vb.shoe_friction is not None:
                    full.append(w * vb.shoe_friction)
                    mu.append(None)
                else:
                    full.append(w)
                    mu.append(_curve(vb.shoe_friction_curve, "mu"))
            l0.append(pipe.initial_level)
            dist = abs(centre[i] - centre[head])
            ramps, level = [], pipe.initial_level
            for a in pipe.applications:
                target = a.level if a.kind == "service" else _LEVEL[a.kind]
                d = target - level
                level = target
                if d == 0:
                    continue
                speed = pipe.emergency_propagation_mps if a.kind == "emergency" else pipe.service_propagation_mps
                t_arr = a.t_s if pipe.ecp else a.t_s + dist / speed
                dur = abs(d) * (vb.build_up_s if d > 0 else (vb.release_s or vb.build_up_s))
                ramps.append((t_arr, d, dur))
            apps_per_body.append(ramps)
    if not sel:
        return None
    k_max = max(len(r) for r in apps_per_body)
    ramps = []
    for k in range(k_max):
        a = np.array([r[k][0] if k < len(r) else np.inf for r in apps_per_body])
        d = np.array([r[k][1] if k < len(r) else 0.0 for r in apps_per_body])
        T = np.array([r[k][2] if k < len(r) else 1.0 for r in apps_per_body])
        ramps.append((a, d, T))
    return PneumaticBrakes(len(bodies), np.array(sel), m, v0, np.array(full), mu, np.array(l0), ramps)


def brake_level_of(external: list[ExternalForce], n: int):
    """The air-brake level of every body as a function of time, ``t -> (n,)`` (fraction of a full
    application, NaN for a body without air brake), from the train's pneumatic brakes; None without.

    The level is the pneumatic model's own, ``PneumaticBrakes.level`` (a function of time alone: the
    brake-pipe ramps), read for the recorders' metadata (consists.recorder.RunMeta.brake_level)."""
    brakes = [fe for fe in external if isinstance(fe, PneumaticBrakes)]
    if not brakes:
        return None

    def level(t: float) -> np.ndarray:
        out = np.full(n, np.nan)
        for b in brakes:
            out[b.bodies] = b.level(t)
        return out

    return level
