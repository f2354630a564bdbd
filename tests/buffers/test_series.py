"""Unlike gears in series: x(F) = x_A(F) + x_B(F) on loading and unloading, the loss of both loops,
the builder composing them; side-buffer pairs in compression with screw couplings in tension."""
import numpy as np
import pytest
from scipy.optimize import brentq

from drawbar.consists.registry import catalog
from drawbar.consists.builder import build
from drawbar.consists.scenario import ScenarioError, validate
from tests.buffers.cycle import curve_energy
from tests.conftest import run_doc


def two_car_doc(front_gear, rear_gear, m, v, t_end=0.6, **vehicle):
    return {
        "run": {"t_end_s": t_end, "output_rate_hz": 2000},
        "solver": {"rtol": 1e-9, "max_step_s": 1e-3},
        "vehicles": {"front": {"kind": "wagon", "mass_kg": m, "length_m": 15.0, "gear": front_gear},
                     "rear": {"kind": "wagon", "mass_kg": m, "length_m": 15.0, "gear": rear_gear}},
        "consists": [{"name": "standing", "vehicles": ["front"]},
                     {"name": "moving", "vehicles": ["rear"], "speed_kmh": v * 3.6}],
    }


def tables(name):
    p = catalog()[name].params
    return (np.array(p.loading_stroke_m), np.array(p.loading_force_N), np.array(p.unloading_stroke_m),
            np.array(p.unloading_force_N), p.k_lock_N_per_m)


def test_unlike_friction_gears_in_series_add_strokes():
    m, v = 100e3, 1.4  # mu v^2 / 2 = 49 kJ: neither gear reaches its travel
    s, rec = run_doc(two_car_doc("aar-standard-friction", "tf880-class", m, v))
    assert s["status"] == "complete", s["reason"]
    F, d, w = (rec.array(k)[:, 0] for k in ("force", "stroke", "stroke_rate"))
    A, B = tables("aar-standard-friction"), tables("tf880-class")

    def x_load(T, f):
        return np.interp(f, T[1], T[0])

    ftop = F.max()
    load = (w > 1e-3) & (F > 1e3)
    assert load.sum() > 50, "no loading sample"
    assert np.all(np.abs(d[load] - (x_load(A, F[load]) + x_load(B, F[load]))) < 0.01 * d.max())

    def x_unload(T, f):  # down the locked-stiffness line from the top, then on the unloading curve
        top = x_load(T, ftop)
        return np.minimum(top - (ftop - f) / T[4], np.interp(f, T[3], T[2]))

    unl = (w < -1e-3) & (F > 1e3)
    assert unl.sum() > 50
    assert np.all(np.abs(d[unl] - (x_unload(A, F[unl]) + x_unload(B, F[unl]))) < 0.01 * d.max())
    # the loss is the sum of the two loops (each: loading, K line, unloading), from the tables
    loss = 0.0
    for T in (A, B):
        umax = x_load(T, ftop)
        u1 = brentq(lambda x: np.interp(x, T[2], T[3]) - (ftop - T[4] * (umax - x)), 0.0, umax)
        loss += curve_energy(T[0], T[1], umax) - 0.5 * (ftop + np.interp(u1, T[2], T[3])) * (umax - u1) \
            - curve_energy(T[2], T[3], u1)
    assert abs(s["connections"][0]["dissipated_J"] - loss) < 0.01 * loss
    # and the energy pieces close: relative energy mu v^2/2 = loss + rebound energy
    vf = s["final_speeds_mps"]
    assert abs(0.25 * m * v**2 - loss - 0.25 * m * (vf[0] - vf[1]) ** 2) < 0.01 * 0.25 * m * v**2


def test_friction_gear_in_series_with_a_spring():
    """x(F) = x_gear(F) + F / k on loading."""
    k = 15e6
    doc = two_car_doc("aar-standard-friction", "sp", 80e3, 1.2)
    doc["gears"] = {"sp": {"model": "spring", "k_N_per_m": k}}
    s, rec = run_doc(doc)
    assert s["status"] == "complete", s["reason"]
    F, d, w = (rec.array(k_)[:, 0] for k_ in ("force", "stroke", "stroke_rate"))
    A = tables("aar-standard-friction")
    load = (w > 1e-3) & (F > 1e3)
    assert load.sum() > 50, "no loading sample"
    assert np.all(np.abs(d[load] - (np.interp(F[load], A[1], A[0]) + F[load] / k)) < 0.01 * d.max())
    names = {c.buff.model for c in build(validate(doc))[0].conns.specs}
    assert names == {"series"}


def test_rate_dependent_member_in_series_is_refused_with_the_interface():
    doc = two_car_doc("aar-standard-friction", "rubber-pad-generic", 80e3, 1.0)
    with pytest.raises(ScenarioError) as exc:
        build(validate(doc))
    (path, msg), = exc.value.problems
    assert path == "interface standing.001|moving.001 (buff)" and "stroke rate" in msg and "rubber" in msg


def test_side_buffers_in_compression_screw_coupling_in_tension():
    """Three wagons with EN 15551 category A pairs and UIC screw couplings: inside the consist the
    compression follows two buffer pairs in series, the tension two screw-coupling ends in series."""
    doc = {
        "run": {"t_end_s": 1.5, "output_rate_hz": 2000},
        "solver": {"rtol": 1e-9, "max_step_s": 1e-3},
        "vehicles": {"w": {"kind": "wagon", "mass_kg": 40e3, "length_m": 14.0,
                           "buff_gear": "en15551-a", "draft_gear": "screw-coupling-uic"}},
        "consists": [{"name": "rake", "vehicles": [{"type": "w", "count": 2}]},
                     {"name": "shunt", "vehicles": ["w"], "speed_kmh": 1.5 * 3.6}],
    }
    s, rec = run_doc(doc)
    assert s["status"] == "complete", s["reason"]
    F, d, w = (rec.array(k)[:, 0] for k in ("force", "stroke", "stroke_rate"))  # inside the rake
    bp = catalog()["en15551-a"].params.buffer
    comp = (d > 0) & (w / 2 >= bp.transition_speed_mps)  # each end sees half the stroke rate
    expect = 2 * bp.power_force_N * (d[comp] / 2 / bp.power_stroke_m) ** 2  # two buffers, two ends
    assert comp.sum() > 50
    assert np.all(np.abs(F[comp] - expect) < 0.01 * F.max())
    sc = catalog()["screw-coupling-uic"].params
    ten = d < 0
    assert ten.sum() > 50 and F[ten].min() < -50e3, "the coupling must be stretched in this run"
    fgrid = np.linspace(0.0, 1.2 * -F[ten].min(), 2001)
    u_end = fgrid / sc.link_k_N_per_m + np.clip((fgrid - sc.draw_gear_preload_N) / sc.draw_gear_k_N_per_m, 0.0,
                                                sc.draw_gear_travel_m)
    assert np.all(np.abs(-F[ten] - np.interp(-d[ten] / 2, u_end, fgrid)) < 0.01 * -F[ten].min())
    assert (d > 0).sum() > 50 and np.all(F[d > 0] >= 0) and np.all(F[d < 0] <= 0)


def test_mixed_ends_yoke_gear_against_side_buffers():
    """A car with an AAR yoke gear coupled to a car with side buffers and a screw coupling: each side
    is a series composite (gear + buffer pair, gear + coupling end); the run closes its energy."""
    doc = {
        "run": {"t_end_s": 1.0, "output_rate_hz": 1000},
        "solver": {"rtol": 1e-8, "max_step_s": 1e-3},
        "vehicles": {"us": {"kind": "wagon", "mass_kg": 60e3, "length_m": 15.0, "gear": "aar-standard-friction"},
                     "eu": {"kind": "wagon", "mass_kg": 40e3, "length_m": 14.0, "buff_gear": "sb",
                            "draft_gear": "screw-coupling-uic"}},
        "gears": {"sb": {"model": "side_buffers", "buffer": {"model": "spring", "k_N_per_m": 5e6, "travel_m": 0.105}}},
        "consists": [{"name": "pair", "vehicles": ["us", "eu"], "slack_m": 0.01},
                     {"name": "shunt", "vehicles": ["us"], "speed_kmh": 5.0}],
    }
    sc = validate(doc)
    system, _ = build(sc)
    spec = system.conns.specs[0]
    assert spec.buff.model == "series" and spec.draft.model == "series" and spec.n_series == 1
    s, rec = run_doc(doc)
    assert s["status"] == "complete", s["reason"]
    assert abs(s["energy"]["balance_error_J"]) < 1e-4 * s["energy"]["initial_kinetic_J"]


def test_theoretical_friction_gear_with_a_spring_closed_form():
    """Theoretical friction gear (kL, kU, a rigid lock at reversal) in series with a spring k:
    loading stiffness k1 = (1/kL + 1/k)^-1, peak v sqrt(k1 mu); only the gear's loop dissipates:
    (1 - kU/kL) F^2 / (2 kL). The locked member keeps its stroke while the spring unloads."""
    kL, kU, k = 20e6, 5e6, 15e6
    m, v = 60e3, 1.5
    doc = two_car_doc("fr", "sp", m, v, t_end=0.8)
    doc["gears"] = {"fr": {"model": "friction_theoretical", "kL_N_per_m": kL, "kU_N_per_m": kU},
                    "sp": {"model": "spring", "k_N_per_m": k}}
    s, rec = run_doc(doc)
    assert s["status"] == "complete", s["reason"]
    mu = m / 2
    k1 = 1 / (1 / kL + 1 / k)
    ftop = v * (k1 * mu) ** 0.5
    c = s["connections"][0]
    assert abs(c["max_compression_N"] - ftop) < 1e-3 * ftop
    loss = (1 - kU / kL) * ftop**2 / (2 * kL)
    assert abs(c["dissipated_J"] - loss) < 1e-3 * loss
    # during the lock the connection unloads along the spring alone: d = uA_top + F / k
    F, d, w = (rec.array(x)[:, 0] for x in ("force", "stroke", "stroke_rate"))
    locked = (w < -1e-3) & (F > kU * ftop / kL * 1.001)
    assert locked.sum() > 10
    assert np.all(np.abs(d[locked] - (ftop / kL + F[locked] / k)) < 1e-3 * d.max())
