"""Closed-form checks V1, V2, V3, V4, V5, V6 of docs/verification.md through the public API, on
every evaluation path that can run the case (``kernel``: compiled and reference)."""
import math

import numpy as np
import pytest

from tests.conftest import pair_doc, run_doc


def mu(m1, m2):
    return m1 * m2 / (m1 + m2)


@pytest.mark.parametrize("m1,m2,v,k", [(80e3, 60e3, 2.0, 20e6), (30e3, 90e3, 1.2, 5e6)])
def test_v1_linear_spring_impact(m1, m2, v, k, rel, kernel):
    s, rec = run_doc(pair_doc({"model": "spring", "k_N_per_m": k}, m1, m2, v, t_end=0.6), kernel=kernel)
    c = s["connections"][0]
    assert rel(c["max_compression_N"], v * math.sqrt(k * mu(m1, m2))) < 1e-3
    t_contact = [e["t_s"] for e in s["events"] if e["kind"] == "contact"]
    t_sep = [e["t_s"] for e in s["events"] if e["kind"] == "separation"]
    assert len(t_contact) == 1 and len(t_sep) == 1
    assert rel(t_sep[0] - t_contact[0], math.pi * math.sqrt(mu(m1, m2) / k)) < 1e-3
    # the peak is at the stroke-rate reversal, a quarter period after contact, at the stroke v / omega
    assert rel(c["t_max_compression_s"] - t_contact[0], 0.5 * math.pi * math.sqrt(mu(m1, m2) / k)) < 1e-3
    assert rel(c["max_gear_travel_m"], v * math.sqrt(mu(m1, m2) / k)) < 1e-3
    vf = s["final_speeds_mps"]
    assert rel(vf[1] - vf[0], -v) < 1e-3  # rebound with the same relative speed


@pytest.mark.parametrize("kL,kU", [(20e6, 5e6), (25.7e6, 2.85e6)])
def test_v2_theoretical_friction_gear(kL, kU, rel, kernel):
    m1, m2, v = 80e3, 60e3, 2.0
    gear = {"model": "friction_theoretical", "kL_N_per_m": kL, "kU_N_per_m": kU}
    s, rec = run_doc(pair_doc(gear, m1, m2, v, t_end=0.8), kernel=kernel)
    c = s["connections"][0]
    assert rel(c["max_compression_N"], v * math.sqrt(kL * mu(m1, m2))) < 1e-3
    vf = s["final_speeds_mps"]
    assert rel(vf[0] - vf[1], v * math.sqrt(kU / kL)) < 1e-3
    assert rel(c["dissipated_J"], (1 - kU / kL) * mu(m1, m2) * v**2 / 2) < 1e-3
    kinds = [e["kind"] for e in s["events"]]
    assert "lock" in kinds and "unlock_unloading" in kinds  # the vertical transition is a locked mode


@pytest.mark.parametrize("kla,kua,klb,kub", [(20e6, 5e6, 30e6, 3e6), (30e6, 3e6, 20e6, 5e6)],
                         ids=["front_unlocks_first", "rear_unlocks_first"])
def test_two_unlike_theoretical_gears_in_series(rel, kernel, kla, kua, klb, kub):
    """V2 for two different theoretical friction gears meeting at an impact (``buffers/series.py``): on
    loading the series line ``k = (1/kLa + 1/kLb)^-1``, so the peak is ``v sqrt(k mu)``; at the reversal
    both lock (the series rigid) and each member unlocks onto its own unloading line when the force
    falls to it, so the energy given back is what each holds on its unloading line at the peak,
    ``sum F^2 kU_i / (2 kL_i^2)``, whichever unlocks first (the one with the larger ``kU/kL``: both
    orders, so that each member is once the locked one while the other moves). Closed form from the two
    members' lines."""
    m1, m2, v = 80e3, 60e3, 2.0
    doc = pair_doc({"model": "friction_theoretical", "kL_N_per_m": klb, "kU_N_per_m": kub}, m1, m2, v, t_end=0.8)
    doc["gears"]["front_gear"] = {"model": "friction_theoretical", "kL_N_per_m": kla, "kU_N_per_m": kua}
    doc["vehicles"]["front"]["gear"] = "front_gear"
    s, rec = run_doc(doc, kernel=kernel)
    c = s["connections"][0]
    k = 1.0 / (1.0 / kla + 1.0 / klb)
    fm = v * math.sqrt(k * mu(m1, m2))
    assert rel(c["max_compression_N"], fm) < 1e-3
    e_in = 0.5 * mu(m1, m2) * v**2
    e_back = 0.5 * fm**2 * (kua / kla**2 + kub / klb**2)
    vf = s["final_speeds_mps"]
    assert rel(vf[0] - vf[1], math.sqrt(2 * e_back / mu(m1, m2))) < 1e-3
    assert rel(c["dissipated_J"], e_in - e_back) < 1e-3
    kinds = [e["kind"] for e in s["events"] if e["element"] == c["name"]]
    assert kinds.count("lock") == 2 and kinds.count("unlock_unloading") == 2, kinds


def test_v3_constant_force_crush_into_wall(rel, kernel):
    m, v, fp, ke = 40e3, 5.0, 400e3, 50e6
    tube = {"model": "deformation_tube", "crush_force_N": fp, "elastic_stiffness_N_per_m": ke}
    s, rec = run_doc(pair_doc(tube, m, None, v, t_end=1.5), kernel=kernel)
    c = s["connections"][0]
    assert rel(c["max_gear_travel_m"], m * v**2 / (2 * fp) + fp / (2 * ke)) < 1e-3
    assert rel(c["dissipated_J"], m * v**2 / 2 - fp**2 / (2 * ke)) < 1e-3


def test_v4_perfectly_plastic_interface(rel, kernel):
    m1, m2, v = 50e3, 150e3, 3.0
    tube = {"model": "deformation_tube", "crush_force_N": 500e3}  # rigid-plastic, ke = inf: it locks
    s, rec = run_doc(pair_doc(tube, m1, m2, v, t_end=2.0), kernel=kernel)
    assert "crush_stop" in {e["kind"] for e in s["events"]}  # it starts crushing at contact, then holds
    absorbed = s["energy"]["dissipated_J"]
    assert rel(absorbed, m1 * m2 * v**2 / (2 * (m1 + m2))) < 1e-3
    vf = s["final_speeds_mps"]
    # the rear car (mass m2 here) carried the speed: common final speed m_moving v / (m1 + m2)
    assert rel(vf[0], m2 * v / (m1 + m2)) < 1e-3 and rel(vf[1], m2 * v / (m1 + m2)) < 1e-3


@pytest.mark.parametrize("gear,kernel", [
    ({"model": "spring", "k_N_per_m": 20e6}, "compiled"),
    ({"model": "spring", "k_N_per_m": 20e6}, "reference"),
    ({"model": "friction_theoretical", "kL_N_per_m": 20e6, "eta": 0.6}, "compiled"),
    ({"model": "friction_theoretical", "kL_N_per_m": 20e6, "eta": 0.6}, "reference"),
    ({"model": "deformation_tube", "crush_force_N": 300e3, "elastic_stiffness_N_per_m": 30e6}, "compiled"),
    ({"model": "deformation_tube", "crush_force_N": 300e3, "elastic_stiffness_N_per_m": 30e6}, "reference"),
    ({"model": "deformation_tube", "crush_force_N": 300e3}, "compiled"),  # rigid-plastic: locks
    ({"model": "shear_off", "shear_force_N": 400e3, "stiffness_N_per_m": 50e6}, "compiled"),
])
def test_v5_v6_momentum_and_energy_three_cars(gear, kernel):
    doc = pair_doc(gear, 60e3, 60e3, 2.5, t_end=1.5)
    doc["vehicles"]["front"]["gear"] = "g"
    doc["consists"][0]["vehicles"] = ["front", "front"]
    doc["consists"][0]["slack_m"] = 0.02
    s, rec = run_doc(doc, kernel=kernel)
    p0, p1 = s["momentum"]["initial_Ns"], s["momentum"]["final_Ns"]
    assert abs(p1 - p0) <= 1e-9 * abs(p0)
    e = s["energy"]
    ke0 = e["initial_kinetic_J"]
    assert abs(e["balance_error_J"]) < 1e-3 * ke0
    # the balance from independent pieces: kinetic from speeds, not from the integrated work
    masses = [60e3, 60e3, 60e3]
    ke = 0.5 * sum(m * v**2 for m, v in zip(masses, s["final_speeds_mps"]))
    assert abs(ke0 - (ke + e["stored_J"] + e["dissipated_J"])) < 1e-3 * ke0


def test_events_located_to_better_than_1e5_s(kernel):
    """Slack closing at gap/v and separation at contact + pi sqrt(mu/k) (spring), in absolute time."""
    m1, m2, v, k, gap = 80e3, 60e3, 1.5, 20e6, 0.03
    doc = pair_doc({"model": "spring", "k_N_per_m": k}, m1, m2, v, t_end=0.3, slack_m=gap)
    s, rec = run_doc(doc, kernel=kernel)
    contact = [e["t_s"] for e in s["events"] if e["kind"] == "contact"]
    sep = [e["t_s"] for e in s["events"] if e["kind"] == "separation"]
    assert abs(contact[0] - gap / v) < 1e-5
    assert abs(sep[0] - (gap / v + math.pi * math.sqrt(mu(m1, m2) / k))) < 1e-5


def test_deterministic(kernel):
    doc = pair_doc({"model": "friction_theoretical", "kL_N_per_m": 20e6, "eta": 0.7}, 80e3, 60e3, 2.0, t_end=0.5)
    a, _ = run_doc(doc, kernel=kernel)
    b, _ = run_doc(doc, kernel=kernel)
    for key in ("connections", "energy", "events", "final_speeds_mps"):
        assert a[key] == b[key]
