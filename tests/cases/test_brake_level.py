"""The brake level each vehicle records (consists.history, ``array("brake")``) against the closed form of
a brake-pipe application: vehicle ``i`` at distance ``s_i`` from the head vehicle starts to brake when
the signal arrives, ``t_i = t_app + s_i / c``, and reaches the commanded level ``L`` after ``L T``
(``T`` its build-up time): ``l_i(t) = L clip((t - t_i) / (L T), 0, 1)`` (docs/forces.md, brakes).

The distances come from the vehicle lengths (vehicles of a consist stand end to end, so the centre of
vehicle ``i`` lies ``L_0 / 2 + L_1 + ... + L_(i-1) + L_i / 2`` behind the head's), not from the code.
The report draws the head, middle and last vehicle's level (section ``brake-level``)."""
import numpy as np
import pytest

from drawbar.consists.history import HistoryRecorder
from drawbar.consists.run import simulate
from drawbar.consists.scenario import validate
from drawbar.service.runner import run_to_dir

LOCO_L, WAGON_L, N_WAGONS = 20.0, 15.0, 12
T_APP = 0.5
RATE_HZ = 200.0


def _doc(kind: str, level: float | None = None, brakes: bool = True, t_end: float = 4.0) -> dict:
    app = {"t_s": T_APP, "kind": kind, **({"level": level} if level is not None else {})}
    doc = {
        "scenario": {"name": "brake level", "kind": "braking"},
        "run": {"t_end_s": t_end, "output_rate_hz": RATE_HZ},
        "solver": {"rtol": 1e-7},
        "gears": {"g": {"model": "friction_theoretical", "kL_N_per_m": 2.27e6 / 0.083, "eta": 0.8, "travel_m": 0.083}},
        "vehicles": {
            "loco": {"kind": "locomotive", "mass_kg": 120e3, "length_m": LOCO_L, "gear": "g"},
            "wagon": {"kind": "wagon", "mass_kg": 80e3, "length_m": WAGON_L, "gear": "g"},
        },
        "consists": [{"name": "t", "speed_kmh": 40.0, "slack_m": 0.01,
                      "vehicles": ["loco", {"type": "wagon", "count": N_WAGONS}]}],
        "forces": {},
    }
    if brakes:
        doc["forces"] = {
            "brakes": {"loco": {"max_force_N": 60e3, "build_up_s": 1.0},
                       "wagon": {"max_force_N": 40e3, "build_up_s": 1.5}},
            "brake_pipes": [{"emergency_propagation_mps": 250.0, "service_propagation_mps": 150.0,
                             "applications": [app]}],
        }
    return doc


def _distance_from_head_m(i: int) -> float:
    """Centre of vehicle i behind the centre of the loco (vehicle 0)."""
    return 0.0 if i == 0 else LOCO_L / 2 + (i - 1) * WAGON_L + WAGON_L / 2


def _closed_form(t, i, kind, level):
    c = 250.0 if kind == "emergency" else 150.0
    build_up = 1.0 if i == 0 else 1.5
    t_i = T_APP + _distance_from_head_m(i) / c
    return level * np.clip((t - t_i) / (level * build_up), 0.0, 1.0), t_i


def _history(doc):
    h = HistoryRecorder()
    result, _, _ = simulate(validate(doc), "", h)
    assert result.status == "complete", result.reason
    return h


@pytest.mark.parametrize("kind,level", [("emergency", None), ("service", 0.6)])
def test_recorded_brake_level_follows_the_propagation_delay(kind, level):
    target = 1.0 if level is None else level
    h = _history(_doc(kind, level))
    t, lv = h.array("t"), h.array("brake")
    n = N_WAGONS + 1
    assert lv.shape == (t.size, n)
    for i in (0, n // 2, n - 1):
        want, t_i = _closed_form(t, i, kind, target)
        assert np.max(np.abs(lv[:, i] - want)) < 1e-9, i
        # it starts at the signal's arrival: nothing before, something one output interval after
        assert np.all(lv[t <= t_i - 1e-9, i] == 0.0)
        assert np.all(lv[t >= t_i + 1.0 / RATE_HZ, i] > 0.0)
    # the last vehicle rises after the first one by the propagation delay, and reaches the full level
    c = 250.0 if kind == "emergency" else 150.0
    first_rise = [float(t[np.flatnonzero(lv[:, i] > 0)[0]]) for i in (0, n - 1)]
    delay = _distance_from_head_m(n - 1) / c
    assert abs((first_rise[1] - first_rise[0]) - delay) <= 1.0 / RATE_HZ + 1e-9
    assert lv[-1, n - 1] == pytest.approx(target, abs=1e-12)
    assert lv[-1, 0] == pytest.approx(target, abs=1e-12)


def test_report_draws_the_brake_level_or_says_there_is_none(tmp_path):
    sc = validate(_doc("emergency", t_end=3.0))
    run_to_dir(sc, "", tmp_path / "braked", mcap=False, rrd=False)
    html = (tmp_path / "braked" / "report.html").read_text(encoding="utf-8")
    k = html.index("<section id='brake-level'>")
    sec = html[k:html.index("</section>", k)]
    assert "<h2>Brake level against time</h2><img" in sec and "propagation delay" in sec
    sc = validate(_doc("emergency", brakes=False, t_end=1.0))
    run_to_dir(sc, "", tmp_path / "free", mcap=False, rrd=False)
    html = (tmp_path / "free" / "report.html").read_text(encoding="utf-8")
    assert "<section id='brake-level'>" in html and "No air brakes in this run" in html
