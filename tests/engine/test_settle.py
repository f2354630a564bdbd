"""A train that comes to rest settles once (issue 12): no hold/slip or lock/unlock chatter at
standstill, brakes that hold on a gentle grade, a train that creeps down a steep one as the closed form
says (docs/verification.md V8 with the rotating-mass factor), and an event storm that ends the run
incomplete, naming the elements, instead of spinning."""
from __future__ import annotations

import time

import numpy as np
import pytest

from drawbar.consists.history import HistoryRecorder
from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import validate
from drawbar.consists.system import ExternalForce

G = 9.80665
STATIC_KINDS = {"brake_hold", "brake_slip", "brake_reversal", "lock", "unlock_loading", "unlock_unloading"}


def freight(n_wagons=30, speed_kmh=30.0, t_end=40.0, grade_permille=None, kernel="auto", level0=None):
    """The shipped freight example's vehicles and gears (MT-2 theoretical friction gears), shorter."""
    wagon = {"kind": "wagon", "mass_kg": 93.8e3, "length_m": 17.066, "rotating_mass_factor": 0.04,
             "gear": "mt2-theoretical"}
    loco = {"kind": "locomotive", "mass_kg": 184e3, "length_m": 35.22, "rotating_mass_factor": 0.05,
            "gear": "mt2-theoretical"}
    pipe = {"emergency_propagation_mps": 274.0}
    if level0 is None:
        pipe["applications"] = [{"t_s": 0.0, "kind": "emergency"}]
    else:
        pipe["initial_level"] = level0
    doc = {
        "run": {"t_end_s": t_end, "output_rate_hz": 50.0},
        "solver": {"rtol": 1e-6, "kernel": kernel},
        "vehicles": {"loco": loco, "wagon": wagon},
        "consists": [{"name": "train", "speed_kmh": speed_kmh, "slack_m": 0.0119, "slack_state": "centred",
                      "vehicles": ["loco", {"type": "wagon", "count": n_wagons}]}],
        "forces": {
            "resistance": {"wagon": {"A_N": 846.0, "B_N_per_mps": 15.9, "C_N_per_mps2": 1.49},
                           "loco": {"A_N": 2205.0, "B_N_per_mps": 60.5, "C_N_per_mps2": 5.8}},
            "brakes": {"loco": {"max_force_N": 300e3, "build_up_s": 6.0},
                       "wagon": {"net_braking_ratio": 0.173, "shoe_friction": 0.4, "build_up_s": 8.0}},
            "brake_pipes": [pipe],
        },
    }
    if grade_permille is not None:
        doc["forces"]["track"] = {"grade": [{"from_m": -1e5, "grade_permille": grade_permille}]}
    return doc


def _run(doc, history=False):
    sc = validate(doc)
    rec = HistoryRecorder() if history else None
    result, system, _ = simulate(sc, "", recorder=rec)
    return result, system, summary(result, system, sc), rec


def _rest_instant(events):
    """The last brake_hold: from then on every vehicle stands held."""
    return max(e.t for e in events if e.kind == "brake_hold")


@pytest.mark.parametrize("kernel", ["compiled", "reference"])
def test_braked_to_rest_on_level_track_stays_settled(kernel):
    result, system, s, rec = _run(freight(n_wagons=30 if kernel == "compiled" else 12, t_end=45.0, kernel=kernel),
                                  history=True)
    assert s["status"] == "complete", s["reason"]
    v = np.array(s["final_speeds_mps"])
    assert np.all(v == 0.0)
    t_rest = _rest_instant(result.events)
    assert result.t_end_s - t_rest >= 10.0, t_rest  # 10 s of standstill simulated
    late = [e for e in result.events if e.t > t_rest + 1e-9]
    assert not [e for e in late if e.kind in STATIC_KINDS], late[:10]
    # at standstill the coupler forces are constant: no chatter band
    t = rec.array("t")
    F = rec.array("force")
    still = t > t_rest + 1e-6
    assert still.sum() > 100
    band = F[still].max(axis=0) - F[still].min(axis=0)
    assert band.max() < 1e-6 * max(1.0, np.abs(F).max()), band.max()
    # and something is left in the couplings (a run-in that ends bunched or stretched), carried constantly
    assert np.abs(F[still][-1]).max() > 1e3
    # energy account closes
    scale = s["energy"]["initial_kinetic_J"]
    assert abs(s["energy"]["balance_error_J"]) < 1e-6 * scale


def test_brakes_hold_a_standing_train_on_a_gentle_grade():
    # 1 per mille: m g i = 0.92 kN per wagon against ~37 kN of brake force: the train stays where it is
    result, system, s, rec = _run(freight(n_wagons=20, speed_kmh=0.0, t_end=10.0, grade_permille=1.0, level0=1.0),
                                  history=True)
    assert s["status"] == "complete", s["reason"]
    assert np.all(np.array(s["final_speeds_mps"]) == 0.0)
    x = rec.array("x")
    assert np.max(np.abs(x - x[0])) < 1e-9
    assert not [e for e in result.events if e.kind in ("brake_slip",)]


@pytest.mark.parametrize("kernel", ["compiled", "reference"])
def test_train_creeps_down_a_steep_grade_as_the_closed_form_says(kernel):
    # identical wagons with identical brakes (constant shoe friction, B = 0.173 * 0.4 * m g = 0.069 m g)
    # on a uniform 100 per mille descent (m g i = 0.1 m g > B), no running resistance: every wagon
    # slips at once and the train moves as one body, with no coupler force:
    # a = (m g i - B) / (m (1 + gamma))  (V8 with the rotating-mass factor, on a grade).
    doc = freight(n_wagons=6, speed_kmh=0.0, t_end=3.0, grade_permille=-100.0, level0=1.0, kernel=kernel)
    doc["consists"][0]["vehicles"] = [{"type": "wagon", "count": 6}]
    del doc["forces"]["resistance"]
    result, system, s, rec = _run(doc, history=True)
    assert s["status"] == "complete", s["reason"]
    m, gamma = 93.8e3, 0.04
    B = 0.173 * 0.4 * m * G
    a = (m * G * 0.1 - B) / (m * (1 + gamma))
    v = np.array(s["final_speeds_mps"])
    # rising grade positive: -100 per mille falls in the travel direction, the train runs forwards
    np.testing.assert_allclose(v, a * 3.0, rtol=1e-6)
    # the wagons start at rest and slip at once: no hold logged before the slip
    assert {e.kind for e in result.events} & {"brake_slip", "brake_reversal"}
    assert max(abs(c["max_compression_N"]) + abs(c["max_tension_N"]) for c in s["connections"]) < 1.0


def test_grown_example_settles():
    """The shipped example grown 1.5x (2 locos + 150 wagons) to 60 s: it used to spin forever at 32 s."""
    from drawbar.consists.scenario import load_file

    sc, text = load_file("examples/freight_emergency_braking.toml")
    doc = sc.model_dump(mode="json", exclude_none=True)
    doc["consists"][0]["vehicles"] = ["loco", "loco", {"type": "wagon", "count": 150}]
    doc["run"]["t_end_s"] = 60.0
    wall = time.perf_counter()
    result, system, s, _ = _run(doc)
    assert s["status"] == "complete", s["reason"]
    assert time.perf_counter() - wall < 600  # a bound against spinning, not a speed claim
    t_rest = _rest_instant(result.events)
    assert t_rest < 50.0
    assert not [e for e in result.events if e.t > t_rest + 1e-9]
    assert np.max(np.abs(s["final_speeds_mps"])) < 1e-12


class _Zeno(ExternalForce):
    """A constructed chatter: an input that toggles every 1e-7 s for ever (a Zeno sequence of events),
    as a mode machine bug would."""

    name = "toggler"
    n_guards = 1

    def __init__(self, n):
        self.n, self.t_next, self.on = n, 1e-3, False

    def force(self, t, x, v):
        f = np.zeros(self.n)
        f[0] = 1e3 if self.on else 0.0
        return f

    def guards(self, t, x, v, reaction):
        return np.array([t - self.t_next])

    def reset(self, k, t, x, v, reaction):
        self.on, self.t_next = not self.on, t + 1e-7
        return 0, "toggle"


@pytest.mark.parametrize("kernel", ["reference"])
def test_event_storm_ends_incomplete_and_names_the_cycling_elements(kernel):
    from drawbar.consists.builder import build
    from drawbar.consists.integrator import Integrator
    from drawbar.consists.run import solver_options
    from drawbar.consists.system import TrainSystem

    sc = validate(freight(n_wagons=4, speed_kmh=5.0, t_end=1.0, kernel=kernel))
    base, _ = build(sc)
    system = TrainSystem(base.body_names, base.mass, base.m_inertial, base.x0, base.v0, base.conns.specs,
                         [*base.external, _Zeno(base.n)])
    wall = time.perf_counter()
    result = Integrator(system, solver_options(sc)).run(1.0)
    assert time.perf_counter() - wall < 60
    assert result.status == "incomplete"
    assert "event storm" in result.reason, result.reason
    assert "toggler:" in result.reason and "toggle" in result.reason, result.reason
    assert result.t_end_s < 2.5e-3  # stopped within the first window or two of the storm
