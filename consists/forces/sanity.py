"""Physics sanity of a valid scenario: warnings (path, message) for values outside typical ranges.

Ranges are the typical figures of docs/physics.md §4 and docs/data-sources.md §2 (none is
normative): a warning asks the user to check a number, it does not refuse the scenario.
"""
from __future__ import annotations

import numpy as np

from .common import G_MPS2

NBR_RANGE = (0.05, 0.35)  # net braking ratio: AAR loaded ~0.065..0.10, P70 0.173..0.22, up to ~0.30
DECEL_RATIO_MAX = 0.25  # brake force / weight above ~adhesion: wheels would slide
BUILD_UP_RANGE_S = (1.0, 40.0)  # freight 3..10 s (docs/physics.md §4.5), UIC G filling 18..30 s (verify)
PROPAGATION_RANGE_MPS = (100.0, 350.0)  # 152 service .. 274 emergency (data-sources §2.4)
ADHESION_RANGE = (0.15, 0.45)  # 0.25..0.35 typical, HXD1 0.39 at start
DAVIS_A_RANGE_N_PER_KN = (0.3, 3.0)  # 0.9..1.1 N/kN for loaded freight cars (§2.3)
GRADE_MAX_PERMILLE = 40.0


def _kind_warnings(sc) -> list[tuple[str, str]]:
    f, kind, out = sc.forces, sc.scenario.kind, []
    if kind == "impact" and len(sc.consists) < 2 and not any(v.kind == "wall" for v in sc.vehicles.values()):
        out.append(("scenario.kind", "an impact needs a second consist (or a wall) to run into"))
    if kind == "impact" and len(sc.consists) >= 2 and all(c.speed_kmh == sc.consists[0].speed_kmh for c in sc.consists):
        out.append(("consists", "impact: every consist has the same speed, nothing closes the gap"))
    if kind == "braking" and not (f.brake_pipes or f.dynamic_brake):
        out.append(("forces", "kind 'braking' without [[forces.brake_pipes]] or [forces.dynamic_brake]"))
    if kind == "braking" and f.brake_pipes and not any(p.applications or p.initial_level > 0 for p in f.brake_pipes):
        out.append(("forces.brake_pipes", "kind 'braking' but no brake application"))
    if kind == "traction" and not f.traction:
        out.append(("forces", "kind 'traction' without [forces.traction.TYPE]"))
    return out


def sanity_warnings(sc) -> list[tuple[str, str]]:
    """Warnings for a validated scenario ``sc``."""
    f = sc.forces
    out = _kind_warnings(sc)
    for tname, vb in f.brakes.items():
        base = f"forces.brakes.{tname}"
        m = sc.vehicles[tname].mass_kg or np.inf
        if vb.net_braking_ratio is not None:
            lo, hi = NBR_RANGE
            if not lo <= vb.net_braking_ratio <= hi:
                out.append((f"{base}.net_braking_ratio", f"braking ratio {vb.net_braking_ratio} outside the typical {lo}..{hi}"))
            mu = vb.shoe_friction if vb.shoe_friction is not None else max(p.mu for p in vb.shoe_friction_curve)
            ratio = vb.net_braking_ratio * mu
        else:
            ratio = vb.max_force_N / (m * G_MPS2)
        if ratio > DECEL_RATIO_MAX:
            out.append((base, f"brake force {ratio:.2f} of the weight exceeds ~{DECEL_RATIO_MAX} (wheel-rail adhesion): wheels would slide"))
        lo, hi = BUILD_UP_RANGE_S
        if not lo <= vb.build_up_s <= hi:
            out.append((f"{base}.build_up_s", f"build-up time {vb.build_up_s} s outside the typical {lo}..{hi} s"))
    for p, pipe in enumerate(f.brake_pipes):
        if pipe.ecp:
            continue
        lo, hi = PROPAGATION_RANGE_MPS
        for key in ("emergency_propagation_mps", "service_propagation_mps"):
            val = getattr(pipe, key)
            if not lo <= val <= hi:
                out.append((f"forces.brake_pipes[{p}].{key}", f"{val} m/s outside the typical {lo}..{hi} m/s of air brakes"))
    for tname, tr in f.traction.items():
        base = f"forces.traction.{tname}"
        m = sc.vehicles[tname].mass_kg or np.inf
        f0 = max(pt.force_N for pt in tr.tractive_effort)
        if tr.adhesion_coefficient is None:
            if f0 > ADHESION_RANGE[1] * m * G_MPS2:
                out.append((f"{base}.tractive_effort", f"effort {f0 / 1e3:.0f} kN exceeds {ADHESION_RANGE[1]} of the weight "
                                                       "and no adhesion_coefficient caps it"))
        elif not ADHESION_RANGE[0] <= tr.adhesion_coefficient <= ADHESION_RANGE[1]:
            out.append((f"{base}.adhesion_coefficient", f"{tr.adhesion_coefficient} outside the typical {ADHESION_RANGE[0]}..{ADHESION_RANGE[1]}"))
    for tname, db in f.dynamic_brake.items():
        if db.effort[0].speed_mps == 0 and db.effort[0].force_N > 0:
            out.append((f"forces.dynamic_brake.{tname}.effort[0]", "a dynamic brake has no effort at standstill: "
                                                                   "the curve should fall to 0 at 0 m/s"))
    for tname, d in f.resistance.items():
        m = sc.vehicles[tname].mass_kg
        if m:
            a = d.A_N / (m * G_MPS2 / 1000.0)
            lo, hi = DAVIS_A_RANGE_N_PER_KN
            if not lo <= a <= hi:
                out.append((f"forces.resistance.{tname}.A_N", f"{a:.2f} N/kN of the weight, outside the typical {lo}..{hi} N/kN"))
    for k, g in enumerate(f.track.grade):
        if abs(g.grade_permille) > GRADE_MAX_PERMILLE:
            out.append((f"forces.track.grade[{k}].grade_permille", f"{g.grade_permille} per mille is steeper than "
                                                                    f"{GRADE_MAX_PERMILLE} (adhesion railways)"))
    return out
