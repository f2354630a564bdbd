"""Rubber gear: each curve form (polynomial, power law, table) reproduced in a cycle, hysteresis
energy = psi x loading work, rate dependence, bad input."""
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from drawbar.consists.scenario import ScenarioError, validate
from tests.buffers.cycle import wall_cycle
from tests.conftest import pair_doc

CASES = {
    "power": ({"curve": "power", "power_force_N": 1.5e6, "power_stroke_m": 0.07, "power_exponent": 2.5,
               "travel_m": 0.07}, lambda u: 1.5e6 * (u / 0.07) ** 2.5),
    "polynomial": ({"curve": "polynomial", "poly_N_per_m_i": [5e6, 0.0, 2e9], "travel_m": 0.08},
                   lambda u: 5e6 * u + 2e9 * u**3),
    "table": ({"curve": "table", "loading_stroke_m": [0, 0.02, 0.04, 0.06], "loading_force_N": [0, 100e3, 350e3, 900e3],
               "travel_m": 0.06}, lambda u: np.interp(u, [0, 0.02, 0.04, 0.06], [0, 100e3, 350e3, 900e3])),
}
PSI, VT = 0.35, 0.02


def gear(kind, **kw):
    return {"model": "rubber", "absorption_ratio": PSI, "transition_speed_mps": VT, **CASES[kind][0], **kw}


def work(FL, u):
    return quad(FL, 0.0, u, limit=200, points=[0.02, 0.04])[0] if u > 0.04 else quad(FL, 0.0, u, limit=200)[0]


@pytest.mark.parametrize("kind", list(CASES))
def test_cycle_reproduces_curves_and_absorbs_psi(kind):
    p, FL = CASES[kind]
    m = 60e3
    ke = 0.7 * work(FL, p["travel_m"])
    v = (2 * ke / m) ** 0.5
    s, r = wall_cycle(gear(kind), m, v, t_end=0.8)
    fmax = FL(p["travel_m"])
    umax = brentq(lambda u: work(FL, u) - ke, 1e-6, p["travel_m"])
    c = s["connections"][0]
    assert abs(c["max_gear_travel_m"] - umax) < 0.005 * umax
    load, unl = r["w"] >= VT, (r["w"] <= -VT) & (r["u"] > 0)
    assert load.sum() > 50 and unl.sum() > 50
    assert np.all(np.abs(r["F"][load] - FL(r["u"][load])) < 0.01 * fmax)
    assert np.all(np.abs(r["F"][unl] - (1 - PSI) * FL(r["u"][unl])) < 0.01 * fmax)
    assert abs(c["dissipated_J"] - PSI * ke) < 0.01 * PSI * ke
    # rebound speed from the energy left: (1 - psi) ke
    assert abs(abs(s["final_speeds_mps"][1]) - (2 * (1 - PSI) * ke / m) ** 0.5) < 0.01 * v


def test_rate_dependence_adds_damping_loss():
    """Hunt-Crossley damping lambda F_L(u) w: on loading the force is the curve times (1 + lambda w),
    and the loss is the hysteresis loss plus ∫ lambda F_L w^2 dt (from the recorded samples)."""
    p, FL = CASES["power"]
    m, v, lam = 60e3, 1.0, 0.3
    s0, r0 = wall_cycle(gear("power"), m, v, t_end=0.8)
    s1, r1 = wall_cycle(gear("power", damping_s_per_m=lam), m, v, t_end=0.8)
    load = r1["w"] >= VT
    assert np.all(np.abs(r1["F"][load] - FL(r1["u"][load]) * (1 + lam * r1["w"][load])) < 0.01 * FL(0.07))
    on = r1["u"] > 0
    t, q = r1["t"][on], lam * FL(r1["u"][on]) * r1["w"][on] ** 2
    damp = float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(t)))
    assert damp > 0.05 * s0["connections"][0]["dissipated_J"]  # the effect is not negligible here
    hyst = PSI * work(FL, s1["connections"][0]["max_gear_travel_m"])
    assert abs(s1["connections"][0]["dissipated_J"] - (hyst + damp)) < 0.01 * (hyst + damp)
    # continuous at first contact: the first samples after contact carry (almost) no force
    first = np.flatnonzero(r1["u"] > 0)[:3]
    assert np.all(r1["F"][first] < 1e-3 * FL(0.07))


def _problems(g):
    with pytest.raises(ScenarioError) as exc:
        validate(pair_doc(g, 40e3, None, 1.0))
    return exc.value.problems


@pytest.mark.parametrize("g,path,detail", [
    ({"curve": "polynomial", "poly_N_per_m_i": [5e6, -2e8], "travel_m": 0.08}, "gears.g.poly_N_per_m_i", "must not decrease"),
    ({"curve": "table", "loading_stroke_m": [0, 0.03, 0.02], "loading_force_N": [0, 1e5, 2e5], "travel_m": 0.02},
     "gears.g.loading_stroke_m", "increase"),
    ({"curve": "table", "loading_stroke_m": [0, 0.02, 0.04], "loading_force_N": [0, 2e5, 1e5], "travel_m": 0.04},
     "gears.g.loading_force_N", "must not decrease"),
    ({"curve": "power", "power_force_N": 1e6, "power_stroke_m": 0.07, "travel_m": 0.07}, "gears.g.power_exponent",
     "needs power_exponent"),  # a missing field of the chosen curve: at its path (issue 14)
])
def test_bad_rubber_input(g, path, detail):
    probs = _problems({"model": "rubber", "absorption_ratio": 0.3, **g})
    assert any(p == path and detail in m for p, m in probs), probs


def test_absorption_ratio_out_of_range():
    probs = _problems(gear("power", absorption_ratio=1.2))
    assert any(p == "gears.g.absorption_ratio" and "1.2" in m for p, m in probs), probs
