"""Comparing run folders (logs/compare.py): only the changed gear's coupling differs; a run against its
own repeat differs nowhere; different trains are refused unless aligned."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import drawbar.study as study
from drawbar.consists.scenario import validate
from drawbar.logs.compare import CompareError, compare
from drawbar.service.cli import main
from drawbar.service.runner import run_to_dir

THEO = {"model": "friction_theoretical", "kL_N_per_m": 20e6, "kU_N_per_m": 5e6, "travel_m": 0.2}
SPRING = {"model": "spring", "k_N_per_m": 15e6, "travel_m": 0.2}


def two_impacts(gear_d, kind="collision", cars_c=1):
    """B runs into A, and (50 m behind, never reached) D runs into C; only D carries gear ``d``."""
    return {"scenario": {"name": "two impacts", "kind": kind}, "run": {"t_end_s": 0.5, "output_rate_hz": 1000},
            "gears": {"g": THEO, "d": gear_d},
            "vehicles": {"car": {"kind": "wagon", "mass_kg": 80e3, "length_m": 14.0, "gear": "g"},
                         "cd": {"kind": "wagon", "mass_kg": 80e3, "length_m": 14.0, "gear": "d"}},
            "consists": [{"name": "A", "vehicles": ["car"]}, {"name": "B", "vehicles": ["car"], "speed_kmh": 7.2},
                         {"name": "C", "vehicles": [{"type": "car", "count": cars_c}], "gap_m": 50.0},
                         {"name": "D", "vehicles": ["cd"], "speed_kmh": 7.2}]}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for name, doc in (("ref", two_impacts(THEO)), ("repeat", two_impacts(THEO)), ("spring_d", two_impacts(SPRING)),
                      ("longer", two_impacts(THEO, cars_c=2))):
        run_to_dir(validate(doc), "", root / name, rrd=False, mcap=name != "longer")
        out[name] = root / name
    return out


def test_run_against_its_repeat_gives_all_zeros(runs):
    c = compare([runs["ref"], runs["repeat"]])
    assert c.max_abs_difference() == 0.0
    assert np.all(c.energy["delta[repeat]"] == 0.0)
    assert c.most_changed is None
    assert np.all(c.budgets["delta[repeat]"] == 0.0)


def test_one_gear_changed_differs_only_where_it_acts(runs):
    c = compare([runs["ref"], runs["spring_d"]])
    d = c.table.set_index(["connection", "quantity"])["rel_delta[spring_d]"]
    changed = "C.001|D.001"
    assert c.most_changed == changed
    assert abs(d[(changed, "max_compression_N")]) > 0.05 and abs(d[(changed, "dissipated_J")]) > 0.5
    # B|C is never loaded: exactly zero; A|B shares only the integrator's step sequence with C|D, so its
    # values agree to the integration tolerance, not bit for bit (its dissipated energy, 60 kJ exactly
    # in the limit, differs by 3.2e-6 between the two runs at rtol 1e-7, 7.6e-8 at 1e-8, 6.1e-9 at 1e-9)
    assert np.all(d.xs("B.001|C.001") == 0.0)
    assert np.max(np.abs(d.xs("A.001|B.001"))) < 1e-5
    budget = c.budgets.set_index(["interface", "energy"])["delta[spring_d]"]
    assert abs(budget[(changed, "dissipated_J")]) > 1e4 and abs(budget[("A.001|B.001", "dissipated_J")]) < 1.0


def test_different_trains_need_align(runs):
    with pytest.raises(CompareError, match="different trains.*--align"):
        compare([runs["ref"], runs["longer"]])
    by_name = compare([runs["ref"], runs["longer"]], align="name")
    assert list(by_name.matched["connection"]) == ["A.001|B.001", "B.001|C.001"]  # C.001|D.001 is C.002|D.001 there
    by_index = compare([runs["ref"], runs["longer"]], align="index")
    assert len(by_index.matched) == 3 and by_index.notes
    assert list(by_index.matched["name[longer]"]) == ["A.001|B.001", "B.001|C.001", "C.001|C.002"]


def test_cli_and_python_write_the_same_table(runs, tmp_path, capsys):
    assert main(["compare", str(runs["ref"]), str(runs["spring_d"]), "--out", str(tmp_path / "cli")]) == 0
    assert "most changed coupling: C.001|D.001" in capsys.readouterr().out
    csv = pd.read_csv(tmp_path / "cli" / "compare.csv")
    c = study.compare([runs["ref"], runs["spring_d"]], out=tmp_path / "py")
    assert len(csv) == len(c.table) == 15
    assert np.allclose(csv["delta[spring_d]"], c.table["delta[spring_d]"], rtol=0, atol=0)
    html = (tmp_path / "cli" / "compare.html").read_text()
    assert html.count("<img") == 3  # envelopes, force-time of the most changed coupling, budgets
    assert main(["compare", str(runs["ref"]), str(runs["longer"]), "--out", str(tmp_path / "x")]) == 2
    assert "--align" in capsys.readouterr().err


def test_not_a_run_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(CompareError, match="no summary.json"):
        compare([tmp_path / "empty", tmp_path / "empty"])
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "summary.json").write_text(json.dumps({"connections": [{"name": "x", "index": 0}]}))
    with pytest.raises(CompareError, match=r"connections\[0\] lacks"):
        compare([tmp_path / "bad", tmp_path / "bad"])
