"""The catalog: every entry passes the shared element harness, the drop test on the AAR gear,
``drawbar catalog`` lists every entry, unknown names are reported with their path."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from drawbar.consists.registry import catalog
from drawbar.consists.scenario import ScenarioError, validate
from tests.buffers.cycle import curve_energy
from tests.conftest import run_doc
from tests.engine.element_harness import check_engagement, check_run

ROOT = Path(__file__).resolve().parents[2]
NEW = ["aar-standard-friction", "tf880-class", "rubber-pad-generic", "eocc-hydraulic", "en15551-a", "en15551-b",
       "en15551-c", "screw-coupling-uic"]
MPH = 0.44704


@pytest.mark.parametrize("name", sorted(catalog()))
def test_every_catalog_entry_passes_the_harness(name):
    p = catalog()[name].params
    check_engagement(p)
    check_run(p)


def drop_doc(mph, m=100e3):
    """Drop (impact) test: a 100 t car at ``mph`` into a standing 100 t car, AAR gears at both ends of
    the joint, the 11.9 mm connection slack of the source curve as the gap."""
    return {
        "run": {"t_end_s": 0.6, "output_rate_hz": 1000},
        "solver": {"rtol": 1e-8, "max_step_s": 1e-3},
        "vehicles": {"car": {"kind": "wagon", "mass_kg": m, "length_m": 16.0, "gear": "aar-standard-friction"}},
        "consists": [{"name": "standing", "vehicles": ["car"]},
                     {"name": "hammer", "vehicles": ["car"], "speed_kmh": mph * MPH * 3.6, "gap_m": 0.0119}],
    }


def test_drop_test_peaks_rise_with_speed_and_bottom_out():
    p = catalog()["aar-standard-friction"].params
    xl, fl = p.loading_stroke_m, p.loading_force_N
    peaks, strokes, kinds = [], [], []
    for mph in (4, 6, 8):
        s, rec = run_doc(drop_doc(mph))
        assert s["status"] == "complete", s["reason"]
        c = s["connections"][0]
        peaks.append(c["max_compression_N"])
        strokes.append(c["max_gear_travel_m"])
        kinds.append([e["kind"] for e in s["events"]])
    assert peaks[0] < peaks[1] < peaks[2]
    # 4 mph: relative energy mu v^2/2 = 80 kJ fits in the two gears (2 x 45 kJ): each gear takes half,
    # the peak is the loading curve at the stroke where its work is 40 kJ
    mu, v = 50e3, 4 * MPH
    u = brentq(lambda x: curve_energy(xl, fl, x) - 0.25 * mu * v**2, 1e-6, xl[-1])
    assert "bottoming" not in kinds[0]
    assert abs(peaks[0] - np.interp(u, xl, fl)) < 0.01 * peaks[0]
    assert abs(strokes[0] - 2 * u) < 0.01 * strokes[0]
    # 6 and 8 mph: the gears exhaust their travel and the solid stop takes the rest: far above the curve
    for k in (1, 2):
        assert "bottoming" in kinds[k]
        assert strokes[k] > 2 * xl[-1] and peaks[k] > 2 * max(fl)


def test_cli_catalog_lists_every_entry_with_data():
    r = subprocess.run([sys.executable, "-m", "drawbar.service.cli", "catalog", "--json"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    for name in NEW:
        assert name in doc and doc[name]["source"] and doc[name]["params"]["model"] == catalog()[name].params.model
    assert doc["en15551-b"]["params"]["buffer"]["model"] == "rubber"  # the member's data is listed too
    r = subprocess.run([sys.executable, "-m", "drawbar.service.cli", "catalog"], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert all(n in r.stdout for n in NEW)


def test_unknown_catalog_names_are_reported_with_their_path():
    doc = drop_doc(4)
    doc["vehicles"]["car"]["gear"] = "aar-standard-fricton"
    with pytest.raises(ScenarioError) as exc:
        validate(doc)
    assert any(p == "vehicles.car.gear" and "aar-standard-fricton" in m for p, m in exc.value.problems)
    doc = drop_doc(4)
    doc["gears"] = {"sb": {"model": "side_buffers", "buffer": "en15551-z"}}
    doc["vehicles"]["car"]["gear"] = "sb"
    with pytest.raises(ScenarioError) as exc:
        validate(doc)
    assert any(p == "gears.sb.buffer" and "unknown catalog name 'en15551-z'" in m for p, m in exc.value.problems), \
        exc.value.problems


def test_member_errors_name_the_inner_field():
    doc = drop_doc(4)
    doc["gears"] = {"sb": {"model": "side_buffers", "buffer": {"model": "hydraulic", "piston_area_m2": 0.01,
                                                                  "orifice_area_m2": -1e-4, "travel_m": 0.1}}}
    doc["vehicles"]["car"]["gear"] = "sb"
    with pytest.raises(ScenarioError) as exc:
        validate(doc)
    assert any(p == "gears.sb.buffer.orifice_area_m2" and "-0.0001" in m
               for p, m in exc.value.problems), exc.value.problems
