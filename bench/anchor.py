"""Fixed-step anchor for the cost of PB1 (issue 13): the same chain as PB1 with theoretical friction
gears, integrated by a plain semi-implicit (symplectic) Euler loop at dt = 1e-4 s in numba, and
Drawbar on the same scenario, both timed in this process. The figure is Drawbar's cost per vehicle
per simulated second as a ratio to the anchor's (the issue's goal: below 1).

    python -m bench.anchor                    # 2 locos + 150 wagons, 45 s
    python -m bench.anchor --wagons 20 --t-end 10 --json out.json

The anchor is a yardstick for cost, not a second engine: one loop, no events, preallocated arrays.
Its gear law is the theoretical characteristic (docs/physics.md §3.2) with the locked transition as
a stiff line ``dF = k_lock du`` clamped between the unloading and loading lines (the form of
``friction_real``'s ``locked_stiffness`` transition, GE/Wabtec FastSim, docs/models.md), where
Drawbar holds a locked gear rigid; so the two agree to within the lock compliance and the step.
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as bench/run.py and the drawbar CLI do

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from bench.run import _run, pb1_doc  # noqa: E402

DT_S = 1e-4
# Stiffness of a locked gear unit in the anchor (Drawbar's lock is rigid): ~3700x the loading line of
# the gear below, so a locked connection is close to rigid, while dt * omega_max = dt 2 sqrt(k_lock /
# (2 m_wagon)) ~ 0.14 stays far inside the explicit limit 2. On PB1's chain the train's peak
# compression moves by 8 %, 2.7 %, 0.6 % from Drawbar's at 1e9, 1e10, 1e11 (measured, 150 wagons).
K_LOCK_N_PER_M = 1e11
# MT-2 as a theoretical characteristic: the catalog entry `mt2-theoretical` (buffers/catalog.py,
# docs/data-sources.md §1.2: 2.27 MN at 83 mm, absorption >= 80 %; docs/models.md typical ranges).
ANCHOR_GEAR = {"model": "friction_theoretical", "kL_N_per_m": 2.27e6 / 0.083, "eta": 0.8, "travel_m": 0.083,
               "k_solid_N_per_m": 200e6}
GEAR_NAME = "anchor-friction-theoretical"


# --- the scenario ----------------------------------------------------------------------------------
def anchor_doc(n_wagons: int = 150, t_end_s: float = 45.0) -> dict:
    """PB1's chain (2 locos + ``n_wagons`` wagons, emergency braking from 60 km/h, 11.9 mm slack
    centred) with a theoretical friction gear (:data:`ANCHOR_GEAR`) at every car end."""
    doc = pb1_doc(False)
    doc["scenario"]["name"] = f"anchor chain, 2 locos + {n_wagons} wagons, theoretical friction gears"
    doc.setdefault("gears", {})[GEAR_NAME] = dict(ANCHOR_GEAR)
    for vt in doc["vehicles"].values():
        vt["gear"] = GEAR_NAME
    doc["consists"][0]["vehicles"][1]["count"] = int(n_wagons)
    doc["run"]["t_end_s"] = float(t_end_s)
    return doc


def _fail(path: str, expected: str, got) -> ValueError:
    return ValueError(f"{path}: expected {expected}, got {got!r}")


def anchor_chain(doc: dict) -> dict:
    """The arrays the anchor loop needs, read from a scenario document of the PB1 shape (one consist,
    one theoretical friction gear type, Davis resistance, pneumatic brakes on one pipe with one
    emergency application). Formulas as in consists/builder.py and consists/forces/ (SI)."""
    from drawbar.buffers.friction_theoretical import FrictionTheoreticalParams
    from drawbar.consists.forces.common import G_MPS2
    from drawbar.consists.scenario import validate

    sc = validate(doc)
    if len(sc.consists) != 1:
        raise _fail("consists", "one consist", len(sc.consists))
    c = sc.consists[0]
    f = sc.forces
    if f.track.grade or f.track.curves or f.traction or f.dynamic_brake:
        raise _fail("forces", "resistance and brakes only", "track, traction or dynamic brake")
    types = []
    for ref in c.vehicles:
        if isinstance(ref, str):
            types.append(ref)
            continue
        if ref.speed_kmh is not None or ref.slack_state is not None or ref.reversed:
            raise _fail("consists[0].vehicles", "type and count only", ref)
        types += [ref.type] * ref.count
    n = len(types)
    gears = {sc.vehicles[t].gear for t in types}
    if len(gears) != 1 or next(iter(gears)) not in sc.gears:
        raise _fail("vehicles.*.gear", "one [gears] name shared by every vehicle", sorted(map(str, gears)))
    g = dict(sc.gears[next(iter(gears))])
    if g.pop("model", None) != "friction_theoretical":
        raise _fail("gears.*.model", "'friction_theoretical'", sc.gears[next(iter(gears))].get("model"))
    gp = FrictionTheoreticalParams(**g)
    vt = [sc.vehicles[t] for t in types]
    mass = np.array([v.mass_kg for v in vt], dtype=float)
    inertial = mass * (1.0 + np.array([v.rotating_mass_factor for v in vt]))
    length = np.array([v.length_m for v in vt], dtype=float)
    x0 = -np.concatenate([[0.0], np.cumsum(length[:-1])])  # front ends, the head at 0 (builder)
    res = np.zeros((3, n))
    for i, t in enumerate(types):
        r = f.resistance.get(t)
        if r is not None:
            res[:, i] = (r.A_N, r.B_N_per_mps, r.C_N_per_mps2)
    # brakes: full force F_i (or ratio x m g x mu(v)), arrival s_i / c, linear build-up (pneumatic.py)
    kmax = 1
    for t in set(types):
        b = f.brakes.get(t)
        if b is not None and b.shoe_friction_curve:
            kmax = max(kmax, len(b.shoe_friction_curve))
    full = np.zeros(n)
    mu_v = np.zeros((n, kmax))
    mu = np.ones((n, kmax))
    mu_n = np.ones(n, dtype=np.int64)
    build = np.ones(n)
    arrival = np.full(n, np.inf)
    if len(f.brake_pipes) > 1:
        raise _fail("forces.brake_pipes", "at most one pipe", len(f.brake_pipes))
    if f.brake_pipes:
        pipe = f.brake_pipes[0]
        apps = pipe.applications
        if (pipe.initial_level != 0 or len(apps) != 1 or apps[0].kind != "emergency" or pipe.failed
                or pipe.head is not None or pipe.ecp):
            raise _fail("forces.brake_pipes[0]", "one emergency application from released, head first", pipe)
        centre = x0 - 0.5 * length
        for i, t in enumerate(types):
            b = f.brakes.get(t)
            if b is None:
                continue
            arrival[i] = apps[0].t_s + abs(centre[i] - centre[0]) / pipe.emergency_propagation_mps
            build[i] = b.build_up_s
            if b.max_force_N is not None:
                full[i] = b.max_force_N
            elif b.shoe_friction is not None:
                full[i] = b.net_braking_ratio * mass[i] * G_MPS2 * b.shoe_friction
            else:
                full[i] = b.net_braking_ratio * mass[i] * G_MPS2
                pts = b.shoe_friction_curve
                mu_n[i] = len(pts)
                mu_v[i, :len(pts)] = [p.speed_mps for p in pts]
                mu[i, :len(pts)] = [p.mu for p in pts]
    half = {"centred": (0.5, 0.5), "bunched": (0.0, 1.0), "stretched": (1.0, 0.0)}[c.slack_state]
    m = n - 1
    return {
        "n": n, "types": types, "mass_kg": mass, "inertial_kg": inertial, "length_m": length, "x0_m": x0,
        "v0_mps": np.full(n, c.speed_kmh / 3.6), "A_N": res[0], "B_N_per_mps": res[1], "C_N_per_mps2": res[2],
        "brake_full_N": full, "mu_v_mps": mu_v, "mu": mu, "mu_n": mu_n, "brake_arrival_s": arrival,
        "build_up_s": build, "kL_N_per_m": np.full(m, gp.kL_N_per_m), "kU_N_per_m": np.full(m, gp.kU),
        "travel_m": np.full(m, min(gp.travel_m, 1e6)), "k_solid_N_per_m": np.full(m, gp.k_solid_N_per_m),
        "n_series": 2, "slack_c_m": np.full(m, half[0] * c.slack_m), "slack_t_m": np.full(m, half[1] * c.slack_m),
        "t_end_s": sc.run.t_end_s,
    }


# --- the loop --------------------------------------------------------------------------------------
@njit(cache=True, fastmath=False)
def anchor_loop(minv, v0, A, B, C, full, mu_v, mu, mu_n, arrival, build, kL, kU, travel, ks, k_lock,
                n_series, s_c, s_t, v_reg, dt, n_steps):
    """Semi-implicit Euler ``v += dt a(t, q, v); q += dt v`` over a chain of ``n`` bodies joined by
    ``n - 1`` slack + theoretical friction gear connections (``n_series`` units in series, each sees
    ``u = stroke / n_series``; force positive in compression, ``a_i = (S_i - S_{i-1} + F_ext) / m_i``).

    Gear force ``F = clamp(F_prev + k_lock du, kU u, kL u)`` (above ``travel``: ``kL travel + ks (u -
    travel)`` both ways), reset to 0 when the slack opens. Davis resistance ``-tanh(v/v_reg) A - (B +
    C|v|) v``. Brake ``l(t) F mu(|v|)``, ``l = clip((t - arrival)/build, 0, 1)``; the brake stops a car
    (speed clamped to 0 when a step would reverse it) and holds it while the other forces stay within
    ``l F mu(0)``. Returns final displacements and speeds, peak compression and tension per
    connection (N), and each vehicle's first stop time (s, -1 if it did not stop)."""
    n = minv.size
    m = n - 1
    q = np.zeros(n)
    v = v0.copy()
    S = np.zeros(m)
    F = np.zeros(m)
    u_prev = np.zeros(m)
    side = np.zeros(m, dtype=np.int64)
    peak_c = np.zeros(m)
    peak_t = np.zeros(m)
    t_stop = np.full(n, -1.0)
    for step in range(n_steps):
        t = step * dt
        for j in range(m):
            d = q[j + 1] - q[j]
            if d > s_c[j]:
                sg = 1
                u = (d - s_c[j]) / n_series
            elif d < -s_t[j]:
                sg = -1
                u = (-d - s_t[j]) / n_series
            else:
                sg = 0
                u = 0.0
            if sg != side[j]:  # slack closed or opened: a fresh engagement from rest
                side[j] = sg
                F[j] = 0.0
                u_prev[j] = 0.0
            if sg == 0:
                S[j] = 0.0
                continue
            if u > travel[j]:
                hi = kL[j] * travel[j] + ks[j] * (u - travel[j])
                lo = hi
            else:
                hi = kL[j] * u
                lo = kU[j] * u
            f = F[j] + k_lock * (u - u_prev[j])
            f = min(max(f, lo), hi)
            F[j] = f
            u_prev[j] = u
            S[j] = sg * f
            if sg > 0:
                if f > peak_c[j]:
                    peak_c[j] = f
            elif f > peak_t[j]:
                peak_t[j] = f
        for i in range(n):
            vi = v[i]
            fo = -np.tanh(vi / v_reg) * A[i] - (B[i] + C[i] * abs(vi)) * vi
            if i < m:
                fo += S[i]
            if i > 0:
                fo -= S[i - 1]
            fb = 0.0
            if full[i] > 0.0 and t > arrival[i]:
                lev = min((t - arrival[i]) / build[i], 1.0)
                s = abs(vi)
                k = mu_n[i]
                if k == 1 or s <= mu_v[i, 0]:
                    mu_s = mu[i, 0]
                elif s >= mu_v[i, k - 1]:
                    mu_s = mu[i, k - 1]
                else:
                    p = 1
                    while mu_v[i, p] < s:
                        p += 1
                    r = (s - mu_v[i, p - 1]) / (mu_v[i, p] - mu_v[i, p - 1])
                    mu_s = mu[i, p - 1] + r * (mu[i, p] - mu[i, p - 1])
                fb = lev * full[i] * mu_s
            if vi == 0.0:
                if abs(fo) <= fb:  # held by the brake (fb is at zero speed here)
                    continue
                vn = dt * (fo - np.sign(fo) * fb) * minv[i]
            else:
                vn = vi + dt * (fo - np.sign(vi) * fb) * minv[i]
                if fb > 0.0 and vn * vi < 0.0:  # the brake stops the car; it does not reverse it
                    vn = 0.0
                    if t_stop[i] < 0.0:
                        t_stop[i] = t + dt
            v[i] = vn
            q[i] += dt * vn
    return q, v, peak_c, peak_t, t_stop


def run_anchor(chain: dict, t_end_s: float | None = None, dt: float = DT_S, k_lock_N_per_m: float = K_LOCK_N_PER_M):
    """Call :func:`anchor_loop` on a chain from :func:`anchor_chain`; a dict of its results."""
    from drawbar.consists.forces.common import V_REG_MPS

    t_end = chain["t_end_s"] if t_end_s is None else t_end_s
    n_steps = int(round(t_end / dt))
    q, v, pc, pt, ts = anchor_loop(
        1.0 / chain["inertial_kg"], chain["v0_mps"], chain["A_N"], chain["B_N_per_mps"], chain["C_N_per_mps2"],
        chain["brake_full_N"], chain["mu_v_mps"], chain["mu"], chain["mu_n"], chain["brake_arrival_s"],
        chain["build_up_s"], chain["kL_N_per_m"], chain["kU_N_per_m"], chain["travel_m"], chain["k_solid_N_per_m"],
        float(k_lock_N_per_m), float(chain["n_series"]), chain["slack_c_m"], chain["slack_t_m"], V_REG_MPS,
        float(dt), n_steps)
    return {"t_end_s": n_steps * dt, "displacement_m": q, "v_mps": v, "max_compression_N": pc,
            "max_tension_N": pt, "t_stop_s": ts}


# --- the bench ---------------------------------------------------------------------------------------
def _drawbar_figures(result, system) -> dict:
    """Final displacements and speeds, peaks per connection and each vehicle's first stop: its first
    brake hold, or, for a vehicle that comes to rest locked to held neighbours (never held itself),
    the instant its speed last went through zero (its last ``brake_reversal``)."""
    x, v = system.split(result.y)[:2]
    first, through_zero = {}, {}
    for e in result.events:
        body = e.element.rsplit(":", 1)[-1]  # 'brakes:<vehicle name>'
        if e.kind == "brake_hold" and body not in first:
            first[body] = e.t
        elif e.kind == "brake_reversal":
            through_zero[body] = e.t
    first = {**{b: t for b, t in through_zero.items() if b not in first}, **first}
    t_stop = np.array([first.get(name, -1.0) for name in system.body_names])
    return {"displacement_m": np.asarray(x) - np.asarray(system.x0), "v_mps": np.asarray(v),
            "max_compression_N": np.array([s.max_compression_N for s in result.stats]),
            "max_tension_N": np.array([s.max_tension_N for s in result.stats]), "t_stop_s": t_stop}


def _pct(a: float, b: float) -> float:
    """Difference of ``a`` (Drawbar) from ``b`` (anchor), in % of ``b``."""
    return float(100.0 * (a - b) / b) if b else float("nan")


def compare(drawbar: dict, anchor: dict) -> dict:
    """The train's figures side by side: peak compression and tension, the head's stopping distance,
    the stop time of the head and of the last car to stop (first stop of each), the largest final speed."""
    out = {}
    for key, name in (("max_compression_N", "peak_compression_N"), ("max_tension_N", "peak_tension_N")):
        a, b = float(drawbar[key].max()), float(anchor[key].max())
        out[f"{name}_drawbar"], out[f"{name}_anchor"], out[f"{name}_diff_pct"] = a, b, _pct(a, b)
    a, b = float(drawbar["displacement_m"][0]), float(anchor["displacement_m"][0])
    out["head_distance_m_drawbar"], out["head_distance_m_anchor"], out["head_distance_diff_pct"] = a, b, _pct(a, b)
    for tag, pick in (("head", lambda ts: ts[0]), ("last", lambda ts: ts.max() if (ts >= 0).all() else -1.0)):
        a, b = float(pick(drawbar["t_stop_s"])), float(pick(anchor["t_stop_s"]))
        out[f"stop_time_{tag}_s_drawbar"], out[f"stop_time_{tag}_s_anchor"] = a, b
        out[f"stop_time_{tag}_diff_pct"] = _pct(a, b) if a >= 0 and b >= 0 else float("nan")
    out["max_final_speed_mps_drawbar"] = float(np.abs(drawbar["v_mps"]).max())
    out["max_final_speed_mps_anchor"] = float(np.abs(anchor["v_mps"]).max())
    return out


def bench_anchor(n_wagons: int = 150, t_end_s: float = 45.0, k_lock_N_per_m: float = K_LOCK_N_PER_M) -> dict:
    """Time the anchor loop and Drawbar (compiled kernel) on the same chain in this process, both warmed
    up outside the timing; cost per vehicle per simulated second of each, their ratio, and the sanity
    comparison of the two runs."""
    from drawbar.consists.kernel import warm_up

    load_s = warm_up()
    doc = anchor_doc(n_wagons, t_end_s)
    doc.setdefault("solver", {})["kernel"] = "compiled"
    chain = anchor_chain(doc)
    t0 = time.perf_counter()
    run_anchor(chain, t_end_s=10 * DT_S, k_lock_N_per_m=k_lock_N_per_m)  # compile (or load) the loop
    compile_s = time.perf_counter() - t0
    short = copy.deepcopy(doc)
    short["run"]["t_end_s"] = 0.05
    _run(short)  # Drawbar's warm-up on this very train type (lowering, first calls)
    t0 = time.perf_counter()
    anc = run_anchor(chain, k_lock_N_per_m=k_lock_N_per_m)
    wall_anchor = time.perf_counter() - t0
    result, system, wall_drawbar = _run(doc)
    n = chain["n"]
    us_a = 1e6 * wall_anchor / (n * anc["t_end_s"])
    us_d = 1e6 * wall_drawbar / (n * result.t_end_s)
    steps = int(round(anc["t_end_s"] / DT_S))
    return {
        "name": f"anchor: semi-implicit Euler dt {DT_S:g} s (numba) vs Drawbar, theoretical friction gears",
        "vehicles": n, "sim_s": result.t_end_s, "kernel": result.kernel,
        "anchor_wall_s": wall_anchor, "drawbar_wall_s": wall_drawbar,
        "anchor_us_per_vehicle_sim_s": us_a, "drawbar_us_per_vehicle_sim_s": us_d,
        "drawbar_vs_anchor_cost_ratio": us_d / us_a,
        "anchor_ns_per_car_step": 1e9 * wall_anchor / (n * steps), "anchor_k_lock_N_per_m": k_lock_N_per_m,
        "drawbar_events": len(result.events), "drawbar_steps": result.counters.get("steps"),
        "drawbar_evaluations": result.counters.get("evaluations"),
        **compare(_drawbar_figures(result, system), anc),
        "anchor_compile_s": compile_s, "kernel_load_s": load_s,
    }


def _fmt(r: dict) -> str:
    parts = [f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items() if k != "name"]
    return f"{r['name']}\n    " + "\n    ".join(parts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--wagons", type=int, default=150)
    ap.add_argument("--t-end", type=float, default=45.0, help="simulated time, s")
    ap.add_argument("--k-lock", type=float, default=K_LOCK_N_PER_M, help="anchor's locked-gear stiffness per unit, N/m")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args(argv)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    r = bench_anchor(args.wagons, args.t_end, args.k_lock)
    print(_fmt(r), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
