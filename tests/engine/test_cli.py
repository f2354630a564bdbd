"""``drawbar run`` / ``validate``: the summary keys, and bad scenarios stop with the path, exit 2,
nothing written."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "two_car_impact.toml"


def drawbar(*args):
    return subprocess.run([sys.executable, "-m", "drawbar.service.cli", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_run_writes_summary(tmp_path):
    out = tmp_path / "out"
    r = drawbar("run", EXAMPLE, "--out", out, "--quiet", "--no-rrd")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    for key in ("t_end_s", "wall_s", "connections", "energy", "events"):
        assert key in s
    c = s["connections"][0]
    for key in ("name", "max_tension_N", "max_compression_N", "max_gear_travel_m", "dissipated_J"):
        assert key in c
    for key in ("initial_kinetic_J", "final_kinetic_J", "stored_J", "dissipated_J", "external_work_J",
                "balance_error_J"):
        assert key in s["energy"]
    for e in s["events"]:
        assert {"t_s", "kind", "element"} <= set(e)
    assert s["t_end_s"] == pytest.approx(0.6)


BAD = {
    "negative mass": ('mass_kg = 80e3', 'mass_kg = -5', "vehicles.wagon.mass_kg", "-5"),
    "unknown element": ('gear = "friction"', 'gear = "fricton"', "vehicles.wagon.gear", "fricton"),
    "missing field": ('length_m = 13.9\n', '\n', "vehicles.wagon.length_m", "missing"),
    "string for number": ('t_end_s = 0.6', 't_end_s = "long"', "run.t_end_s", "long"),
    "unknown key": ('[run]\n', '[run]\ncolour = "red"\n', "run.colour", "unknown key"),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_bad_scenarios_exit_2_and_write_nothing(tmp_path, case):
    old, new, path, detail = BAD[case]
    text = EXAMPLE.read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    out = tmp_path / "out"
    r = drawbar("run", bad, "--out", out, "--quiet")
    assert r.returncode == 2
    assert path in r.stderr and detail in r.stderr, r.stderr
    assert not out.exists()
    r = drawbar("validate", bad)
    assert r.returncode == 2 and path in r.stderr
