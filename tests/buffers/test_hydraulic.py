"""Hydraulic buffer: V9 closed form through the public API (constant, geometric and metered orifice),
return spring closed form (no orifice force on return), quasi-static gas spring, bad input."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from drawbar.consists.registry import catalog
from drawbar.consists.scenario import ScenarioError, validate
from tests.buffers.cycle import loop_area, wall_cycle
from tests.conftest import pair_doc

M, V0 = 40e3, 3.0
KNOTS = [0.1, 0.2, 0.3, 0.4]  # metering-table breakpoints (for the quadrature)


def check_v9(gear, c_of_s, s_max, kernel):
    """v(s) = v0 exp(-(1/m) ∫_0^s c) on every sample of the compression stroke (0.5 %, V9)."""
    s, r = wall_cycle(gear, M, V0, t_end=0.4, kernel=kernel)
    on = (r["u"] > 0) & (r["u"] < s_max)
    assert on.sum() > 100
    us = r["u"][on]
    integral = np.array([quad(c_of_s, 0.0, x, limit=200, points=KNOTS)[0] for x in us[:: max(1, on.sum() // 200)]])
    expect = V0 * np.exp(-integral / M)
    got = r["v"][on][:: max(1, on.sum() // 200)]  # the car runs forward into the wall ahead
    assert np.all(np.abs(got - expect) < 5e-3 * expect), np.max(np.abs(got / expect - 1))
    return s, r


def test_v9_constant_c(kernel):
    c = 2e5
    s, r = check_v9({"model": "hydraulic", "c_Ns2_per_m2": c, "travel_m": 1.0}, lambda x: c, 0.6, kernel)
    # and the closed form at one stroke, written out: v(0.3 m) = v0 exp(-c 0.3 / m)
    k = np.argmin(np.abs(r["u"] - 0.3))
    assert abs(r["v"][k] - V0 * math.exp(-c * r["u"][k] / M)) < 5e-3 * V0 * math.exp(-1.5)


def test_v9_c_from_piston_and_orifice(kernel):
    ap, ao, cd, rho = 0.0127, 1.0e-4, 0.65, 870.0
    c = rho * ap**3 / (2 * cd**2 * ao**2)
    gear = {"model": "hydraulic", "piston_area_m2": ap, "orifice_area_m2": ao, "discharge_coefficient": cd,
            "oil_density_kg_per_m3": rho, "travel_m": 1.0}
    check_v9(gear, lambda x: c, 0.6, kernel)


def test_v9_metering_pin(kernel):
    ap, cd, rho = 0.0127, 0.65, 870.0
    xs, areas = [0.0, 0.1, 0.2, 0.3, 0.4], [3e-4, 2.2e-4, 1.6e-4, 1.2e-4, 1.0e-4]
    gear = {"model": "hydraulic", "piston_area_m2": ap, "metering_stroke_m": xs, "metering_area_m2": areas,
            "travel_m": 0.5}
    check_v9(gear, lambda x: rho * ap**3 / (2 * cd**2 * np.interp(x, xs, areas) ** 2), 0.4, kernel)


def test_return_spring_closed_form_and_no_orifice_on_return():
    """m u'' = -(k u + c u'^2): u'^2 = (v0^2 - a) e^(-2cu/m) + a + b u with a = k m/(2c^2), b = -k/c.
    On return only the spring acts: the car leaves at umax sqrt(k/m)."""
    c, k = 1e5, 2e6
    s, r = wall_cycle({"model": "hydraulic", "c_Ns2_per_m2": c, "spring_k_N_per_m": k, "travel_m": 1.0}, M, V0,
                      t_end=1.5)
    a, b = k * M / (2 * c**2), -k / c
    umax = brentq(lambda u: (V0**2 - a) * math.exp(-2 * c * u / M) + a + b * u, 1e-6, 1.0)
    cc = s["connections"][0]
    assert abs(cc["max_gear_travel_m"] - umax) < 1e-3 * umax
    v_out = -s["final_speeds_mps"][1]  # rebounds backwards
    assert abs(v_out - umax * math.sqrt(k / M)) < 1e-3 * umax * math.sqrt(k / M)
    # energy absorbed = the orifice work on compression only
    assert abs(cc["dissipated_J"] - (0.5 * M * V0**2 - 0.5 * M * v_out**2)) < 1e-3 * 0.5 * M * V0**2
    back = (r["w"] < 0) & (r["u"] > 0)
    assert back.sum() > 50, "no return stroke was recorded"
    assert np.all(np.abs(r["F"][back] - k * r["u"][back]) < 1e-6 * k * umax)


def test_quasi_static_gas_spring_cycle():
    """A heavy car (1500 t, under the schema's 2000 t cap), slow (~0.13 m/s), through a wide orifice: the
    orifice force c v^2 is ~0.1 % of the gas force, so the force follows the gas spring F0 (L/(L-u))^n
    both ways and the cycle absorbs (almost) nothing — the area between the curves."""
    f0, L, n = 50e3, 0.6, 1.3
    gear = {"model": "hydraulic", "piston_area_m2": 0.0127, "orifice_area_m2": 6e-4, "spring": "gas",
            "preload_N": f0, "gas_column_m": L, "polytropic_index": n, "travel_m": 0.3}
    e_target = f0 * L / (n - 1) * ((L / (L - 0.2)) ** (n - 1) - 1)  # work of the gas spring to 0.2 m
    m = 1.5e6
    v = (2 * e_target / m) ** 0.5
    s, r = wall_cycle(gear, m, v, t_end=40.0, max_step_s=0.05, rtol=1e-8)
    on = r["u"] > 0.005
    assert on.sum() > 50, "the buffer was hardly compressed"
    fgas = f0 * (L / (L - r["u"][on])) ** n
    assert np.all(np.abs(r["F"][on] - fgas) < 0.01 * fgas.max())
    assert abs(s["connections"][0]["max_gear_travel_m"] - 0.2) < 0.01 * 0.2
    assert abs(loop_area(r["u"], r["F"])) < 0.01 * e_target
    assert s["connections"][0]["dissipated_J"] < 0.01 * e_target


def test_eocc_catalog_unit_holds_a_near_constant_force():
    """The metering pin of the catalog EOCC is laid out for 1.43 MN at 10 mph with 50 t: check it."""
    e = catalog()["eocc-hydraulic"]
    s, r = wall_cycle(e.params.model_dump(), 50e3, 4.47, t_end=0.6)
    mid = (r["u"] > 0.05) & (r["u"] < 0.3) & (r["w"] > 0)
    assert mid.sum() > 50, "no sample in the middle of the stroke"
    f = e.rated["max_force_N"]
    assert np.all(np.abs(r["F"][mid] - f) < 0.1 * f)
    assert s["connections"][0]["max_gear_travel_m"] < e.params.travel_m


def _problems(gear):
    with pytest.raises(ScenarioError) as exc:
        validate(pair_doc(gear, 40e3, None, 1.0))
    return exc.value.problems


@pytest.mark.parametrize("gear,path,detail", [
    ({"piston_area_m2": 0.01, "orifice_area_m2": -1e-4}, "gears.g.orifice_area_m2", "greater than 0"),
    ({"piston_area_m2": -0.01, "orifice_area_m2": 1e-4}, "gears.g.piston_area_m2", "greater than 0"),
    ({"piston_area_m2": 0.01, "metering_stroke_m": [0, 0.1], "metering_area_m2": [1e-4, -1e-5]},
     "gears.g.metering_area_m2[1]", "got -1e-05"),
    ({"piston_area_m2": 0.01, "metering_stroke_m": [0, 0.1], "metering_area_m2": [1e-4, 0.0]},
     "gears.g.metering_area_m2", "must be > 0"),  # a closed orifice: infinite force
    ({"piston_area_m2": 0.01, "metering_stroke_m": [0, 0.1, 0.05], "metering_area_m2": [1e-4, 1e-4, 1e-4]},
     "gears.g.metering_stroke_m", "increase"),
    ({"c_Ns2_per_m2": 1e5, "orifice_area_m2": 1e-4}, "gears.g.c_Ns2_per_m2", "exactly one"),
    ({"c_Ns2_per_m2": 1e5, "spring": "gas", "preload_N": 1e4, "gas_column_m": 0.1}, "gears.g.gas_column_m",
     "must exceed travel_m"),
])
def test_bad_hydraulic_input(gear, path, detail):
    probs = _problems({"model": "hydraulic", "travel_m": 0.2, **gear})
    assert any(p == path and detail in m for p, m in probs), probs
