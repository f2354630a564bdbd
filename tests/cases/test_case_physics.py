"""The physics a reviewer expects of the chapter-6 cases (docs/physics.md §5), each against numbers the
code does not produce itself: the quasi-static inertia of the vehicles behind a coupling, closed-form
impact peaks (V1/V2), and comparisons between variants of the same train."""
import math

import numpy as np
import pytest

from tests.cases._docs import LOCO_T, WAGON_T, train_doc
from tests.conftest import pair_doc, run_doc

N = 10
B_LOCO = 300e3


def _peaks(s, key):
    return np.array([c[key] for c in s["connections"]])


def _rescue(slack_state: str) -> dict:
    """Loco + N wagons at 30 km/h, wagon brakes cut out, loco brake B_LOCO built up over 3 s."""
    d = train_doc(N, speed_kmh=30, slack_state=slack_state, t_end=8.0)
    d["scenario"]["kind"] = "braking"
    d["forces"]["brakes"] = {"loco": {"max_force_N": B_LOCO, "build_up_s": 3.0}}
    d["forces"]["brake_pipes"] = [{"failed": [f"t.{i:03d}" for i in range(2, N + 2)],
                                   "applications": [{"t_s": 0.0, "kind": "emergency"}]}]
    return d


def _inertia_behind():
    """Quasi-static coupling force while the loco brakes the whole train: (mass behind) x B / M."""
    return WAGON_T * np.arange(N, 0, -1) * B_LOCO / (LOCO_T + N * WAGON_T)


@pytest.fixture(scope="module")
def rescue_runs():
    return {state: run_doc(_rescue(state)) for state in ("bunched", "stretched")}


def test_rescue_braking_couplings_go_into_compression(rescue_runs):
    for state, (s, rec) in rescue_runs.items():
        assert s["status"] == "complete", s["reason"]
        assert np.all(_peaks(s, "max_compression_N") > 0), state
        assert np.all(_peaks(s, "max_tension_N") < 1.0), state  # never in tension (round-off: < 1 N)
        assert np.all(rec.array("force") > -1.0)


def test_bunched_slack_friction_gears_force_is_inertia_behind(rescue_runs):
    s, rec = rescue_runs["bunched"]
    quasi = _inertia_behind()
    final = rec.array("force")[-1]
    assert np.allclose(final, quasi, rtol=0.01)  # the locked gears carry the inertia behind them
    peaks = _peaks(s, "max_compression_N")
    assert np.argmax(peaks) == 0  # largest next to the locomotive
    assert np.all(np.diff(peaks) < 0)  # and falling along the train
    assert np.all(peaks < 1.4 * quasi)  # bunched: little dynamic overshoot


def test_free_slack_run_in_raises_the_peaks(rescue_runs):
    bunched = _peaks(rescue_runs["bunched"][0], "max_compression_N")
    free = _peaks(rescue_runs["stretched"][0], "max_compression_N")
    rear = slice(N // 2, N)
    assert np.all(free[rear] > bunched[rear])  # run-in impacts along the rear half
    assert np.all(free[-3:] > 2 * bunched[-3:])
    assert free[-1] > 5 * _inertia_behind()[-1]
    assert np.any(np.diff(free) > 0)  # the envelope rises again towards the rear


def test_traction_start_slack_taken_up_from_the_front_and_snatch():
    F = 400e3
    d = train_doc(N, slack_state="bunched", t_end=8.0)
    d["scenario"]["kind"] = "traction"
    d["forces"]["traction"] = {"loco": {"tractive_effort": [{"speed_mps": 0, "force_N": F}]}}
    s, rec = run_doc(d)
    closes = [e for e in s["events"] if e["kind"] == "slack_closed_draft"]
    first = {}
    for e in closes:
        first.setdefault(e["element"], e["t_s"])
    names = [c["name"] for c in s["connections"]]
    times = [first[n] for n in names]  # every coupling's slack closes, in order from the front
    assert np.all(np.diff(times) > 0)
    steady = F * WAGON_T * np.arange(N, 0, -1) / (LOCO_T + N * WAGON_T)
    assert np.allclose(-rec.array("force")[-1], steady, rtol=0.01)  # settles to the steady pull
    peaks = _peaks(s, "max_tension_N")
    assert np.all(peaks > 1.2 * steady)  # snatch: the peak tension exceeds the steady pull


def _long_train(ecp: bool, n=50):
    d = train_doc(n, speed_kmh=60, t_end=10.0, rtol=1e-6)
    d["forces"]["brakes"] = {"loco": {"max_force_N": B_LOCO, "build_up_s": 6.0},
                             "wagon": {"net_braking_ratio": 0.173, "shoe_friction": 0.35, "build_up_s": 8.0}}
    d["forces"]["brake_pipes"] = [{"ecp": ecp, "applications": [{"t_s": 0.0, "kind": "emergency"}]}]
    return d


def test_long_train_propagation_delay_raises_peak_compression_over_ecp():
    pneumatic, _ = run_doc(_long_train(False))
    ecp, _ = run_doc(_long_train(True))
    p = _peaks(pneumatic, "max_compression_N").max()
    e = _peaks(ecp, "max_compression_N").max()
    assert p > 1.5 * e
    # with ECP the forces stay near the quasi-static value the stronger loco brake imposes
    m_tot = LOCO_T + 50 * WAGON_T
    a_train = (B_LOCO + 50 * 0.173 * 0.35 * 9.80665 * WAGON_T) / m_tot
    quasi_first = LOCO_T * a_train - B_LOCO  # loco's share of deceleration minus its own brake, sign
    assert e < 1.5 * abs(quasi_first)


@pytest.mark.parametrize("gear,key", [({"model": "spring", "k_N_per_m": 20e6}, "k_N_per_m"),
                                      ({"model": "friction_theoretical", "kL_N_per_m": 20e6, "kU_N_per_m": 5e6}, "kL_N_per_m")])
def test_shunting_impact_one_car_standing_cut_matches_v1_v2(gear, key, rel):
    """An impact case with brake equipment on board but released and a coupling gap: the peak is
    the closed form v sqrt(k mu) of V1 / V2 (docs/verification.md)."""
    m1, m2, v = 80e3, 60e3, 2.0
    d = pair_doc(gear, m1, m2, v, t_end=1.5, slack_m=0.3)
    d["scenario"] = {"name": "impact", "kind": "impact"}
    d["vehicles"]["front"]["gear"] = "g"
    d["forces"] = {"brakes": {"front": {"max_force_N": 80e3, "build_up_s": 5.0},
                              "rear": {"max_force_N": 60e3, "build_up_s": 5.0}},
                   "brake_pipes": [{"consists": ["a"]}, {"consists": ["b"]}]}
    s, _ = run_doc(d)
    mu = m1 * m2 / (m1 + m2)
    # two equal gears in series: one connection of stiffness k / 2
    assert rel(s["connections"][0]["max_compression_N"], v * math.sqrt(gear[key] / 2 * mu)) < 1e-3


def test_braked_standing_train_raises_the_impact_peak():
    m1, m2, v = 80e3, 80e3, 2.0
    gear = {"model": "friction_theoretical", "kL_N_per_m": 20e6, "kU_N_per_m": 5e6}
    peaks = []
    for level in (0.0, 1.0):
        d = pair_doc(gear, m1, m2, v, t_end=1.0)
        d["vehicles"]["front"]["gear"] = "g"
        d["forces"] = {"brakes": {"front": {"max_force_N": 0.5 * m1 * 9.80665, "build_up_s": 5.0}},
                       "brake_pipes": [{"consists": ["a"], "initial_level": level}]}
        s, _ = run_doc(d)
        peaks.append(s["connections"][0]["max_compression_N"])
    assert peaks[1] > peaks[0]
