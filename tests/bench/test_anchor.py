"""The fixed-step anchor of bench/anchor.py against what it did not compute: momentum conservation,
the closed forms of slack closing under a constant force and of a two-car impact through theoretical
friction gears (docs/verification.md V2: peak ``v sqrt(mu k)``, restitution ``sqrt(kU/kL)``), and
Drawbar's stopping times on a short braked train. No timing is asserted."""
import numpy as np
import pytest

from bench.anchor import DT_S, anchor_chain, anchor_doc, bench_anchor, run_anchor
from bench.run import _run


def _two_cars(m_front=60e3, m_rear=90e3, v=(3.0, 3.0), slack_t=0.0, slack_c=0.0):
    """A bare two-car chain for the loop: no resistance, no brakes (the tests switch parts on)."""
    from bench.anchor import ANCHOR_GEAR
    from drawbar.buffers.friction_theoretical import FrictionTheoreticalParams

    gp = FrictionTheoreticalParams(**{k: val for k, val in ANCHOR_GEAR.items() if k != "model"})
    one = lambda x: np.array([x], dtype=float)  # noqa: E731
    return {"n": 2, "inertial_kg": np.array([m_front, m_rear]), "v0_mps": np.array(v, dtype=float),
            "A_N": np.zeros(2), "B_N_per_mps": np.zeros(2), "C_N_per_mps2": np.zeros(2),
            "brake_full_N": np.zeros(2), "mu_v_mps": np.zeros((2, 1)), "mu": np.ones((2, 1)),
            "mu_n": np.ones(2, dtype=np.int64), "brake_arrival_s": np.full(2, -1.0), "build_up_s": np.full(2, 1e-9),
            "kL_N_per_m": one(gp.kL_N_per_m), "kU_N_per_m": one(gp.kU), "travel_m": one(gp.travel_m),
            "k_solid_N_per_m": one(gp.k_solid_N_per_m), "n_series": 2, "slack_c_m": one(slack_c),
            "slack_t_m": one(slack_t), "t_end_s": 1.0}


def test_momentum_conserved_without_external_forces():
    chain = anchor_chain(anchor_doc(5, 3.0))
    rng = np.random.default_rng(13)
    chain["v0_mps"] = 10.0 + rng.uniform(-1.0, 1.0, chain["n"])  # the slack closes both ways, gears lock
    for k in ("A_N", "B_N_per_mps", "C_N_per_mps2", "brake_full_N"):
        chain[k] = np.zeros(chain["n"])
    out = run_anchor(chain)
    m = chain["inertial_kg"]
    p0, p1 = m @ chain["v0_mps"], m @ out["v_mps"]
    assert out["max_compression_N"].max() > 1e5 and out["max_tension_N"].max() > 1e5  # the gears worked
    assert abs(p1 - p0) < 1e-10 * abs(p0)
    assert np.ptp(out["v_mps"]) < np.ptp(chain["v0_mps"])  # friction gears took relative motion out


@pytest.mark.parametrize("how", ["pull_front", "brake_rear"])
def test_slack_closes_at_the_closed_form_time(how):
    """Both cars at 3 m/s, a constant force F on one of them: a pull on the front car (a negative
    Davis A, tanh(v / v_reg) = 1 at this speed) or the rear's brake (mu = 1, full at once). The
    tension slack s closes when F t^2 / (2 m) = s, m the mass of the car the force acts on."""
    F, s = 90e3, 0.02
    chain = _two_cars(slack_t=s)
    if how == "pull_front":
        chain["A_N"] = np.array([-F, 0.0])
        m = chain["inertial_kg"][0]
    else:
        chain["brake_full_N"] = np.array([0.0, F])
        m = chain["inertial_kg"][1]
    t_c = np.sqrt(2 * s * m / F)
    before = run_anchor(chain, t_end_s=t_c - 5 * DT_S)
    after = run_anchor(chain, t_end_s=t_c + 5 * DT_S)
    assert before["max_tension_N"][0] == 0.0 and after["max_tension_N"][0] > 0.0
    assert before["max_compression_N"][0] == 0.0


@pytest.mark.parametrize("k_lock", [1e9, 1e11])
def test_two_car_impact_peak_and_restitution(k_lock):
    """Relative speed v through two gears in series (kL/2, kU/2): peak v sqrt(mu kL/2) while the
    stroke stays below travel; the cars part at e v with e = sqrt(kU/kL). The anchor's lock is a line
    of slope k_lock instead of vertical: it returns the area under that line and starts the unloading
    line lower by du = (kL - kU) u / k_lock, so e^2 = kU/kL + (kL - kU)^2 / (kL k_lock) to first order
    (+1.75 % of the impact energy at 1e9, +0.02 % at 1e11)."""
    v_rel = 1.5
    chain = _two_cars(v=(0.0, v_rel), slack_t=10.0)  # buffers only: the cars part freely after the impact
    out = run_anchor(chain, t_end_s=1.0, k_lock_N_per_m=k_lock)
    m1, m2 = chain["inertial_kg"]
    mu = m1 * m2 / (m1 + m2)
    kL, kU = chain["kL_N_per_m"][0], chain["kU_N_per_m"][0]
    peak = v_rel * np.sqrt(mu * kL / 2)
    assert peak / (kL / 2) < chain["travel_m"][0] * 2  # below solid: the closed form applies
    assert out["max_compression_N"][0] == pytest.approx(peak, rel=2e-3)
    e = (out["v_mps"][0] - out["v_mps"][1]) / v_rel
    extra = (kL - kU) ** 2 / (kL * k_lock)
    assert e == pytest.approx(np.sqrt(kU / kL + extra), rel=2e-3)
    assert abs(e - np.sqrt(kU / kL)) < (0.03 if k_lock == 1e9 else 0.001)


def test_anchor_and_drawbar_agree_on_a_short_braked_train():
    """5 wagons from 10 km/h, emergency braking to standstill (~5.8 s): each vehicle's first stop
    within 0.1 % (6 ms; seen 1.5 ms) of Drawbar's, both at rest at the end, the head's stopping
    distance within 0.1 % (seen 0.001 %), the train's peak run-in compression within 2 % (seen 0.3 %:
    the anchor's stiff lock and fixed step against the located events)."""
    doc = anchor_doc(5, 10.0)
    doc["consists"][0]["speed_kmh"] = 10.0
    result, system, _ = _run(doc)
    from bench.anchor import _drawbar_figures

    d = _drawbar_figures(result, system)
    a = run_anchor(anchor_chain(doc))
    assert (d["t_stop_s"] > 0).all() and (a["t_stop_s"] > 0).all()
    assert np.abs(a["t_stop_s"] - d["t_stop_s"]).max() <= max(1e-3 * d["t_stop_s"].max(), 2 * DT_S)
    assert np.abs(a["v_mps"]).max() == 0.0 and np.abs(d["v_mps"]).max() < 1e-6
    assert a["displacement_m"][0] == pytest.approx(d["displacement_m"][0], rel=1e-3)
    assert a["max_compression_N"].max() == pytest.approx(d["max_compression_N"].max(), rel=0.02)


def test_bench_anchor_reports_its_figures():
    r = bench_anchor(3, 1.0)
    assert r["kernel"] == "compiled" and r["vehicles"] == 5 and r["sim_s"] == pytest.approx(1.0)
    assert r["anchor_wall_s"] > 0 and r["drawbar_wall_s"] > 0
    assert r["drawbar_vs_anchor_cost_ratio"] == pytest.approx(
        r["drawbar_us_per_vehicle_sim_s"] / r["anchor_us_per_vehicle_sim_s"])
    assert abs(r["peak_compression_N_diff_pct"]) < 10
