"""Energy budget of a collision (docs/physics.md §6, "Budget"): where the initial kinetic energy went.

``KE0 + W_ext = KE + sum(stored) + sum(dissipated)``: the integrator integrates each connection's work,
the elements give stored energy and — for crash elements — their dissipation as a state function of
their crush (tube ``Fp p``, crumple zone area minus elastic part, energy lost at shear-off), so every
interface is split by element and checked against its integrated work. Per car: mean and peak
deceleration over the collision pulse (5 g criterion for the survival space, EN 15227 scenarios 1-2,
docs/data-sources.md §3.1: a preset criterion, verify before quoting); per zone: crush used versus available and crush
beyond the zone (survival space); the stage timeline of every interface.

:func:`energy_budget` builds the dict, the ``summary.json`` key ``energy_budget`` (put there by
``logs.report.build_summary``); ``energy_budget.csv`` and the ``report.html`` section are written from
the summary by ``logs.budget_report``. Engine floor: no ``logs``/``service``.
"""
from __future__ import annotations

import numpy as np

G = 9.80665
DECEL_LIMIT_G = 5.0
STAGES = ("coupling", "contact", "gear_compress", "gear_bottoming", "tube_crush_start", "tube_exhausted",
          "shear_off", "free_motion", "anticlimber_contact", "crumple_crush_start", "survival_space_loaded",
          "separation")


ASSESSED_NOT = ("obstacle", "wall")  # the criteria are the train's, not the obstacle's


# --- element breakdown ------------------------------------------------------------------------
def _is_series(system, j) -> bool:
    ref = system.conns.buff_ref[j]
    return ref is not None and ref[0] == "series"


def _vehicle_of(system, j: int, part: dict) -> str | None:
    """Which car's end a part belongs to: unit 0 / member A the front car's rear end, 1 / B the rear car's."""
    front, rear = system.body_names[system.front[j]], system.body_names[system.rear[j]]
    if part.get("unit") is not None:
        return front if part["unit"] == 0 else rear
    tag = part["part"].split(".", 1)[0]
    if tag in ("A", "B"):
        return front if tag == "A" else rear
    if system.fixed[system.front[j]]:
        return rear
    if system.fixed[system.rear[j]]:
        return front
    return None


def _connection_parts(system, j: int, d, dd) -> list[dict]:
    cs = system.conns
    n_units = int(cs.scale[j])
    parts = []
    refs = [("buff", cs.buff_ref[j])]
    if cs.draft_ref[j] is not None and cs.draft_ref[j] != cs.buff_ref[j]:
        refs.append(("draft", cs.draft_ref[j]))
    for side, ref in refs:
        if ref is None:
            continue
        key, gi = ref
        g = cs.groups[key]
        u, _ = cs.element_strokes(key, d, dd)
        rep = g.elem.describe(u, g.z)[gi]
        for unit in range(n_units):
            for p in rep:
                q = dict(p)
                q["side"] = side
                q["unit"] = unit if n_units > 1 else None
                parts.append(q)
    return parts


# --- decelerations ------------------------------------------------------------------------------
def _decelerations(system, info, history) -> list[dict] | None:
    """Mean |dv|/T and peak |a| of every car over its own collision pulse (from the history)."""
    if history is None:
        return None
    t = history.array("t")
    if t.size < 3:
        return None
    v = history.array("v")
    S = history.array("force")
    minv = system.minv
    a = -(S @ system.T) * minv  # connection forces only (a collision: brakes off), m/s^2
    out = []
    for i, name in enumerate(system.body_names):
        if system.fixed[i]:
            continue
        ai = np.abs(a[:, i])
        peak = float(ai.max())
        kind = info.bodies[i].vt.kind
        row = {"car": name, "kind": kind, "mass_kg": float(system.mass[i]), "assessed": kind not in ASSESSED_NOT}
        if peak <= 0:
            row.update(pulse_start_s=None, pulse_end_s=None, mean_decel_g=0.0, peak_decel_g=0.0, passes_5g=True)
            out.append(row)
            continue
        # the pulse: from first loading until the speed change reaches 95 % of its largest value
        k0 = int(np.flatnonzero(ai > 0.01 * peak)[0])
        dv = np.abs(v[:, i] - v[k0, i])
        k1 = int(np.flatnonzero(dv >= 0.95 * dv.max())[0]) if dv.max() > 0 else k0
        T = t[k1] - t[k0]
        mean = dv[k1] / T if T > 0 else 0.0
        row.update(pulse_start_s=float(t[k0]), pulse_end_s=float(t[k1]), delta_v_mps=float(v[k1, i] - v[k0, i]),
                   mean_decel_g=float(mean / G), peak_decel_g=float(peak / G),
                   passes_5g=bool(mean / G <= DECEL_LIMIT_G))
        out.append(row)
    return out


# --- stage timeline -------------------------------------------------------------------------------
def stage_timeline(events) -> dict[str, list[dict]]:
    """Per interface, its crash-process events in time order (time, kind, force)."""
    tl: dict[str, list[dict]] = {}
    for e in events:
        if e.kind in STAGES or e.kind in ("tube_crush_stop", "crumple_unload", "anticlimber_separation"):
            tl.setdefault(e.element, []).append(
                {"t_s": float(e.t), "kind": e.kind, "force_N": float(e.values.get("force_N", 0.0))})
    return tl


def energy_budget(result, system, info, sc, history=None) -> dict:
    """The ``energy_budget`` section: energies (J), per interface and element, per car, per zone."""
    e = result.energy
    ke0 = float(e["initial_kinetic_J"])
    x, v, _, _ = system.split(result.y)
    d, dd = system.strokes(x, v)
    interfaces, zones = [], []
    sum_elem_err = 0.0
    for j, name in enumerate(system.conns.names):
        st, di = float(result.stored_J[j]), float(result.dissipated_J[j])
        parts = _connection_parts(system, j, d, dd)
        known = [p["dissipated_J"] for p in parts if p.get("dissipated_J") is not None]
        n_unknown = sum(1 for p in parts if p.get("dissipated_J") is None)
        elem_diss = float(sum(known))
        if n_unknown:  # elements that do not report their dissipation get the remainder
            rest = (di - elem_diss) / n_unknown
            for p in parts:
                if p.get("dissipated_J") is None:
                    p["dissipated_J"] = rest
                    p["dissipated_from"] = "remainder of integrated work"
            acc_err = 0.0
        else:
            acc_err = di - elem_diss
        node_release = 0.0
        if not n_unknown and _is_series(system, j):
            # a massless node between unlike ends: when one end lets go at once (shear-off) the other's
            # elastic energy is released at that instant; it is dissipated but belongs to no element
            node_release, acc_err = acc_err, 0.0
        sum_elem_err += abs(acc_err)
        interfaces.append({
            "interface": name, "index": j, "between_consists": system.conns.contact_kind[j] == "contact",
            "work_J": st + di, "stored_J": st, "dissipated_J": di, "element_accounting_error_J": acc_err,
            "released_at_interface_node_J": node_release, "elements": parts,
        })
        for p in parts:
            p["vehicle"] = _vehicle_of(system, j, p)
            if p.get("available_m"):
                used = float(p.get("crush_m", 0.0))
                veh = p["vehicle"]
                kind = info.bodies[system.body_names.index(veh)].vt.kind if veh else None
                zones.append({"interface": name, "vehicle": veh, "vehicle_kind": kind, "side": p["side"],
                              "unit": p["unit"], "part": p["part"],
                              "kind": p["kind"], "crush_m": used, "available_m": float(p["available_m"]),
                              "used_fraction": used / float(p["available_m"]),
                              "beyond_m": float(p.get("beyond_m", 0.0)),
                              "survival_space_loaded": bool(p.get("beyond_m", 0.0) > 0)})
    ext = []
    if result.external_work_J is not None:
        for k, fe in enumerate(system.external):
            ext.append({"name": getattr(fe, "name", f"external{k}"), "work_J": float(result.external_work_J[k])})
    bal = float(e["balance_error_J"])
    decel = _decelerations(system, info, history)
    flags = {
        "energy_balance_closes": bool(abs(bal) <= 1e-3 * max(ke0, 1e-9)),
        "element_accounting_closes": bool(sum_elem_err <= 1e-3 * max(ke0, 1e-9)),
        "survival_space_intact": bool(all(not z["survival_space_loaded"] for z in zones
                                          if z["vehicle_kind"] not in ASSESSED_NOT)),
        "mean_decel_within_5g": None if decel is None else bool(all(c["passes_5g"] for c in decel if c["assessed"])),
    }
    return {
        "units": "J, m, s, g (9.80665 m/s^2); peak deceleration from connection forces at the output rate; mean "
                 "deceleration = speed change / duration of each car's pulse (first loading until 95 % of its "
                 "largest speed change)",
        "initial_kinetic_J": ke0,
        "final_kinetic_J": float(e["final_kinetic_J"]),
        "stored_J": float(e["stored_J"]),
        "dissipated_J": float(e["dissipated_J"]),
        "external_work_J": float(e["external_work_J"]),
        "external": ext,
        "balance_error_J": bal,
        "balance_error_fraction_of_KE0": bal / ke0 if ke0 > 0 else 0.0,
        "interfaces": interfaces,
        "zones": zones,
        "cars": decel,
        "stages": stage_timeline(result.events),
        "flags": flags,
        "passed": bool(all(v is not False for v in flags.values())),
        "criteria": "5 g mean deceleration, survival space intact: EN 15227-inspired presets, not compliance",
    }
