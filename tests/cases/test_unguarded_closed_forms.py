"""Closed forms for what the suite left to the comparison of the two evaluation paths (issue 21):
rotating mass in braking and on a grade, draft-slack take-up under a constant pull, service and
release brake applications, crumple-zone accounting once the survival space is loaded.

Every test runs a scenario through the public API on each evaluation path (``solver.kernel``) and
compares with a formula derived here from Newton's second law, not computed by the code under test.
"""
import math

import numpy as np
import pytest

from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import validate
from drawbar.crash.budget import energy_budget
from tests.cases._docs import single_car_doc
from tests.conftest import KERNELS, ListRecorder, pair_doc, run_doc

G = 9.80665


def _rel(a, b):
    return abs(a - b) / abs(b)


# --- V8 with a rotating-mass factor ------------------------------------------------------------
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("gamma", [0.0, 0.12])
def test_v8_stopping_distance_with_rotating_mass(kernel, gamma):
    """Constant brake force B on a car of static mass m and rotating-mass factor gamma: the inertia is
    m (1 + gamma), so it stops after m (1 + gamma) v^2 / (2B) at t = m (1 + gamma) v / B and stays there."""
    m, v, B = 60e3, 8.0, 45e3
    mi = m * (1 + gamma)
    doc = single_car_doc(m, v, t_end=mi * v / B + 3.0)
    doc["vehicles"]["car"]["rotating_mass_factor"] = gamma
    doc["forces"]["brakes"] = {"car": {"max_force_N": B, "build_up_s": 1.0}}
    doc["forces"]["brake_pipes"] = [{"applications": [{"t_s": -2.0, "kind": "emergency"}]}]
    s, rec = run_doc(doc, kernel=kernel)
    assert s["status"] == "complete", s["reason"]
    x, t, vv = rec.array("x")[:, 0], rec.array("t"), rec.array("v")[:, 0]
    assert _rel(x[-1] - x[0], mi * v**2 / (2 * B)) < 1e-3
    moving = t[np.abs(vv) > 1e-9]
    assert _rel(moving.max(), mi * v / B) < 1e-3  # still moving until, not after, the stopping time
    assert abs(s["final_speeds_mps"][0]) < 1e-9
    assert abs(s["energy"]["balance_error_J"]) < 1e-3 * 0.5 * mi * v**2


@pytest.mark.parametrize("kernel", KERNELS)
def test_grade_deceleration_with_rotating_mass(kernel):
    """On an upgrade i with no other force: m (1 + gamma) a = -m g i, so a = -g i / (1 + gamma)."""
    m, v0, gamma, permille, T = 40e3, 6.0, 0.2, 15.0, 5.0
    doc = single_car_doc(m, v0, t_end=T)
    doc["vehicles"]["car"]["rotating_mass_factor"] = gamma
    doc["forces"]["track"] = {"grade": [{"from_m": -1e4, "grade_permille": permille}]}
    s, rec = run_doc(doc, kernel=kernel)
    a = -G * permille / 1000 / (1 + gamma)
    assert _rel(s["final_speeds_mps"][0] - v0, a * T) < 1e-3
    x = rec.array("x")[:, 0]
    assert _rel(x[-1] - x[0], v0 * T + 0.5 * a * T**2) < 1e-3


# --- draft slack taken up under a constant pull ------------------------------------------------
def _pulled_pair(F, m_front, m_rear, slack_m, k, t_end):
    """A locomotive pulled forward by a constant F, a free wagon behind it, the draft slack open
    (``bunched``: all free slack on the tension side), a spring gear at each car end (two in series)."""
    return {
        "run": {"t_end_s": t_end, "output_rate_hz": 2000},
        "solver": {"rtol": 1e-9, "max_step_s": 1e-3},
        "gears": {"g": {"model": "spring", "k_N_per_m": k}},
        "vehicles": {"loco": {"kind": "locomotive", "mass_kg": m_front, "length_m": 20.0, "gear": "g"},
                     "wagon": {"kind": "wagon", "mass_kg": m_rear, "length_m": 14.0, "gear": "g"}},
        "consists": [{"name": "t", "vehicles": ["loco", "wagon"], "slack_m": slack_m, "slack_state": "bunched"}],
        "forces": {"traction": {"loco": {"tractive_effort": [{"speed_mps": 0.0, "force_N": F},
                                                             {"speed_mps": 100.0, "force_N": F}]}}},
    }


@pytest.mark.parametrize("kernel", KERNELS)
def test_draft_slack_take_up_time_and_snatch(kernel):
    """Front car alone accelerates at F/m_f until the slack s closes: t = sqrt(2 s m_f / F), the front
    car then at F t / m_f and the rear car still at rest (the speed step the gear must take up).

    After closure the stretch e of the gears (series stiffness k/2) obeys mu e'' = F mu/m_f - k e:
    the peak tension is F mu/m_f + sqrt((F mu/m_f)^2 + k mu w0^2) with w0 the closing speed."""
    F, mf, mr, s, k = 200e3, 120e3, 80e3, 0.05, 20e6
    t_close = math.sqrt(2 * s * mf / F)
    doc = _pulled_pair(F, mf, mr, s, k, t_end=t_close + 0.3)
    out, rec = run_doc(doc, kernel=kernel)
    assert out["status"] == "complete", out["reason"]
    closed = [e for e in out["events"] if e["kind"] == "slack_closed_draft"]
    assert closed, [e["kind"] for e in out["events"]]
    assert abs(closed[0]["t_s"] - t_close) < 1e-5
    t, v = rec.array("t"), rec.array("v")
    i = int(np.searchsorted(t, closed[0]["t_s"]))  # first sample at or after the closure
    w0 = F * t_close / mf
    assert _rel(v[i, 0], w0) < 1e-4
    assert abs(v[i, 1]) < 1e-6 * w0
    mu = mf * mr / (mf + mr)
    k_eff = k / 2
    snatch = F * mu / mf + math.sqrt((F * mu / mf) ** 2 + k_eff * mu * w0**2)
    # (with the slack ignored the same pull would reach only 2 F mu / m_f, 160 kN instead of 374 kN)
    assert _rel(out["connections"][0]["max_tension_N"], snatch) < 1e-3


# --- service and release applications ---------------------------------------------------------
def _two_cars_on_one_pipe(m, v, B, c_service, t_end, build_up_s=2.0, release_s=None, initial_level=0.0,
                          applications=()):
    """Two free cars whose centres are 1000 m apart (the rear one 1000 m - 14 m behind), one brake pipe
    from the front car; no coupling ever closes (same speed, same braking, the rear one brakes later)."""
    doc = single_car_doc(m, v, t_end=t_end)
    doc["consists"].append({"name": "b", "vehicles": ["car"], "speed_kmh": v * 3.6, "gap_m": 1000.0 - 14.0})
    doc["vehicles"]["car"]["gear"] = "g"  # a buffer for the interface, never reached
    doc["gears"] = {"g": {"model": "spring", "k_N_per_m": 1e6}}
    brake = {"max_force_N": B, "build_up_s": build_up_s}
    if release_s is not None:
        brake["release_s"] = release_s
    doc["forces"]["brakes"] = {"car": brake}
    doc["forces"]["brake_pipes"] = [{"applications": list(applications), "service_propagation_mps": c_service,
                                     "emergency_propagation_mps": 290.0, "initial_level": initial_level}]
    return doc


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("c_service", [120.0, 200.0])
def test_service_application_reaches_the_last_car_at_the_service_speed(kernel, c_service):
    """Service level L at t = 0: each car's force ramps to L B over L T_b from its signal arrival, so
    at the end (both still moving) v = v0 - L B (t_end - t_arr - L T_b / 2) / m; the two cars' speeds
    differ by L B (1000 m / c_service) / m, and the front car's speed gives its own arrival (0)."""
    m, v, B, L, Tb, t_end = 40e3, 20.0, 20e3, 0.6, 2.0, 12.0
    doc = _two_cars_on_one_pipe(m, v, B, c_service, t_end, build_up_s=Tb,
                                applications=[{"t_s": 0.0, "kind": "service", "level": L}])
    s, rec = run_doc(doc, kernel=kernel)
    assert s["status"] == "complete", s["reason"]
    va, vb = s["final_speeds_mps"]

    def speed(t_arr):
        return v - L * B * (t_end - t_arr - L * Tb / 2) / m

    assert _rel(va, speed(0.0)) < 1e-6
    assert _rel(vb, speed(1000.0 / c_service)) < 1e-6
    # the rear car keeps its speed exactly until the signal arrives
    t, vv = rec.array("t"), rec.array("v")[:, 1]
    before = t < 1000.0 / c_service - 1e-3
    after = t > 1000.0 / c_service + 0.05
    assert before.any() and after.any()
    assert np.all(np.abs(vv[before] - v) < 1e-9) and np.all(vv[after] < v - 1e-6)


@pytest.mark.parametrize("kernel", KERNELS)
def test_release_ramps_down_over_release_s_from_the_service_signal(kernel):
    """Fully applied (initial level 1) until a release at t = 0: the force falls linearly from B to 0
    over release_s R from the signal's arrival, so the speed lost is B (t_arr + R/2) / m."""
    m, v, B, c, R, t_end = 40e3, 20.0, 20e3, 150.0, 5.0, 15.0
    doc = _two_cars_on_one_pipe(m, v, B, c, t_end, build_up_s=1.0, release_s=R, initial_level=1.0,
                                applications=[{"t_s": 0.0, "kind": "release"}])
    s, rec = run_doc(doc, kernel=kernel)
    assert s["status"] == "complete", s["reason"]
    va, vb = s["final_speeds_mps"]
    assert _rel(v - va, B * R / 2 / m) < 1e-6
    assert _rel(v - vb, B * (1000.0 / c + R / 2) / m) < 1e-6
    # after the release both coast at constant speed (no force left)
    t, vv = rec.array("t"), rec.array("v")
    late = t > 1000.0 / c + R + 0.01
    assert late.any() and np.ptp(vv[late], axis=0).max() < 1e-9


# --- crumple zone beyond its crush: the survival space -----------------------------------------
@pytest.mark.parametrize("kernel", KERNELS)
def test_crumple_zone_accounting_with_survival_space_loaded(kernel):
    """A car into a wall through a crumple zone (ramp to Fp over s1, plateau Fp to s_end) with more
    kinetic energy than the zone's area A_end: the survival line F = Fp + ks (s - s_end) takes the rest,
    A_end + Fp e + ks e^2/2 = m v^2/2 fixes the crush beyond e; unloading at max(ku, ks) = ks returns
    F_max^2/(2 ks) as rebound energy and the zone keeps A(s_max) - F_max^2/(2 ks) (docs/verification.md)."""
    m, v, s1, s_end, Fp, ku, ks = 20e3, 3.5, 0.01, 0.2, 400e3, 60e6, 100e6
    zone = {"model": "crumple_zone", "crush_m": [s1, s_end], "force_N": [Fp, Fp],
            "unloading_stiffness_N_per_m": ku, "survival_stiffness_N_per_m": ks}
    doc = pair_doc(zone, m, None, v, t_end=0.5)
    doc["scenario"] = {"name": "crumple", "kind": "collision"}
    doc["solver"]["kernel"] = kernel
    sc = validate(doc)
    result, system, info = simulate(sc, "", ListRecorder())
    s = summary(result, system, sc)
    assert s["solver"]["kernel"].split(":")[0] == kernel
    ke0 = 0.5 * m * v**2
    a_end = 0.5 * s1 * Fp + (s_end - s1) * Fp
    e = (-Fp + math.sqrt(Fp**2 + 2 * ks * (ke0 - a_end))) / ks
    f_max = Fp + ks * e
    absorbed = ke0 - f_max**2 / (2 * ks)
    c = s["connections"][0]
    assert _rel(c["max_compression_N"], f_max) < 1e-3
    assert _rel(c["max_gear_travel_m"], s_end + e) < 1e-3
    assert _rel(c["dissipated_J"], absorbed) < 1e-3
    assert _rel(abs(s["final_speeds_mps"][1]), f_max / math.sqrt(ks * m)) < 1e-3  # rebound
    assert "survival_space_loaded" in [ev["kind"] for ev in s["events"]]
    b = energy_budget(result, system, info, sc)
    (itf,) = b["interfaces"]
    (elem,) = [p for p in itf["elements"] if p["kind"] == "crumple_zone"]
    assert _rel(elem["dissipated_J"], absorbed) < 1e-3  # the element's own state function
    assert elem["stored_J"] < 1e-6 * ke0  # separated: unloaded to its permanent set
    assert _rel(elem["beyond_m"], e) < 1e-3 and elem["survival_space_loaded"]
    assert abs(itf["element_accounting_error_J"]) < 1e-3 * ke0
    assert b["flags"]["element_accounting_closes"] and b["flags"]["energy_balance_closes"]
