"""Crash elements against closed forms, one car into a rigid wall (public API: scenario dict in, summary
and energy budget out). Closed forms from the piecewise-linear laws (docs/physics.md §6; V3 is the tube alone)."""
import math

import pytest

from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import validate
from drawbar.crash.budget import energy_budget

from ._docs import end, stack, wall_doc, zone

M = 50e3
# coupler stack data of _docs: gear 10 MN/m to 80 mm then 300 MN/m; tube 400 MN/m, 1.2 MN, 200 mm, solid 300 MN/m
FGB, FP, FS = 0.8e6, 1.2e6, 1.6e6


def run(doc):
    sc = validate(doc)
    result, system, info = simulate(sc)
    return summary(result, system, sc), energy_budget(result, system, info, sc)


def elastic_energy(F, exhausted):
    """Energy held in gear and tube at force F (series: strokes add at equal force)."""
    eg = FGB**2 / (2 * 10e6) + max(F**2 - FGB**2, 0) / (2 * 300e6) if F > FGB else F**2 / (2 * 10e6)
    if exhausted and F > FP:
        et = FP**2 / (2 * 400e6) + (F**2 - FP**2) / (2 * 300e6)
    else:
        et = F**2 / (2 * 400e6)
    return eg + et


def test_coupler_stack_crush_below_shear(rel):
    v = 3.0
    s, b = run(wall_doc(stack(), m=M, v=v))
    ke = 0.5 * M * v**2
    p = (ke - elastic_energy(FP, False)) / FP  # plastic crush of the tube
    x_fp = 0.08 + (FP - FGB) / 300e6 + FP / 400e6
    c = s["connections"][0]
    assert rel(c["max_gear_travel_m"], x_fp + p) < 1e-4
    assert rel(c["dissipated_J"], FP * p) < 1e-4
    assert rel(abs(s["final_speeds_mps"][1]), math.sqrt(2 * elastic_energy(FP, False) / M)) < 1e-3  # elastic rebound
    kinds = [e["kind"] for e in s["events"]]
    assert kinds.index("gear_bottoming") < kinds.index("tube_crush_start") < kinds.index("tube_crush_stop")
    assert "shear_off" not in kinds
    zone_ = b["zones"][0]
    assert rel(zone_["crush_m"], p) < 1e-4 and zone_["available_m"] == 0.2


def test_shear_off_releases_at_its_force_and_loses_the_elastic_energy(rel):
    v = 4.0
    s, b = run(wall_doc(stack(), m=M, v=v))
    ev = {e["kind"]: e for e in s["events"]}
    assert rel(ev["shear_off"]["force_N"], FS) < 1e-4
    assert ev["tube_exhausted"]["t_s"] < ev["shear_off"]["t_s"]
    lost = FP * 0.20 + elastic_energy(FS, True)  # plastic work + energy released with the coupler
    ke_final = 0.5 * M * v**2 - lost
    assert rel(s["energy"]["final_kinetic_J"], ke_final) < 1e-4
    assert s["connections"][0]["max_compression_N"] <= FS * (1 + 1e-4)
    assert b["interfaces"][0]["elements"][0]["sheared"]


def _area(s_, pts):
    """Area under a piecewise-linear curve from 0 to s_."""
    a = 0.0
    for (s0, f0), (s1, f1) in zip(pts, pts[1:]):
        if s_ <= s0:
            break
        e = min(s_, s1)
        fe = f0 + (f1 - f0) * (e - s0) / (s1 - s0)
        a += 0.5 * (f0 + fe) * (e - s0)
    return a


PTS = [(0, 0), (0.02, 3.0e6), (0.05, 2.5e6), (0.6, 2.5e6)]
KU = 3.0e6 / 0.02  # steepest secant


def test_crumple_zone_crush_and_permanent_set(rel):
    v = 5.0
    s, b = run(wall_doc(zone(), m=M, v=v))
    ke = 0.5 * M * v**2
    smax = 0.05 + (ke - _area(0.05, PTS)) / 2.5e6
    c = s["connections"][0]
    assert rel(c["max_gear_travel_m"], smax) < 1e-4
    assert rel(c["dissipated_J"], ke - 2.5e6**2 / (2 * KU)) < 1e-4
    z = b["zones"][0]
    assert rel(z["crush_m"], smax) < 1e-4 and not z["survival_space_loaded"]
    kinds = [e["kind"] for e in s["events"]]
    assert kinds[:3] == ["contact", "crumple_crush_start", "crumple_unload"]


def test_survival_space_loading_is_reported(rel):
    v = 8.5
    s, b = run(wall_doc(zone(), m=M, v=v))
    ke = 0.5 * M * v**2
    e_beyond = ke - _area(0.6, PTS)
    ks = 300e6
    delta = (-2.5e6 + math.sqrt(2.5e6**2 + 2 * ks * e_beyond)) / ks
    z = b["zones"][0]
    assert z["survival_space_loaded"] and rel(z["beyond_m"], delta) < 1e-3
    assert not b["flags"]["survival_space_intact"] and not b["passed"]
    assert "survival_space_loaded" in [e["kind"] for e in s["events"]]


def test_anticlimber_contact_at_its_gap(rel):
    gap = 0.12
    el = {"model": "anticlimber", "gap_m": gap, "structure": zone()}
    s, b = run(wall_doc(el, m=M, v=3.0))
    ev = [e for e in s["events"] if e["kind"] == "anticlimber_contact"][0]
    assert abs(ev["stroke_m"] - gap) < 1e-6 and abs(ev["force_N"]) < 1.0


@pytest.mark.parametrize("v", [2.0, 6.0, 9.0])
def test_full_end_energy_by_element_matches_integrated_work(v):
    """The elements' own dissipation (state functions of their crush) equals the integrated work
    minus stored energy, interface by interface: an account the integrator did not compute."""
    s, b = run(wall_doc(end(), m=M, v=v, t_end=1.2))
    ke = b["initial_kinetic_J"]
    itf = b["interfaces"][0]
    assert abs(itf["element_accounting_error_J"]) < 1e-5 * ke
    assert abs(b["balance_error_J"]) < 1e-6 * ke
    parts = sum(p["dissipated_J"] for p in itf["elements"])
    assert abs(parts - itf["dissipated_J"]) < 1e-5 * ke


def test_deceleration_of_a_constant_force_pulse(rel):
    """One car into a wall through a constant force F: deceleration F/m, pulse m v / F (docs/physics.md §6)."""
    from drawbar.consists.history import HistoryRecorder

    F, v = 1.0e6, 5.0
    tube = {"model": "deformation_tube", "crush_force_N": F, "elastic_stiffness_N_per_m": 1e9, "crush_stroke_m": 1.0}
    sc = validate(wall_doc(tube, m=M, v=v, t_end=0.4))
    h = HistoryRecorder(5000)
    result, system, info = simulate(sc, "", h)
    car = energy_budget(result, system, info, sc, h)["cars"][0]
    assert rel(car["peak_decel_g"], F / M / 9.80665) < 1e-3
    assert rel(car["mean_decel_g"], F / M / 9.80665) < 0.02  # the elastic ramp and rebound shift it slightly
    assert rel(car["pulse_end_s"] - car["pulse_start_s"], 0.95 * M * v / F) < 0.03
