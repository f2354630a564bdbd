"""Issue 14 through the real CLI: bad input refused with its field path (exit 2, nothing written), bad
--out refused before the run, run folders all-or-nothing, SIGTERM and repeated Ctrl-C handled."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drawbar.logs.mcap_reader import read_run

ROOT = Path(__file__).resolve().parents[2]
EX = ROOT / "examples"
IMPACT = (EX / "two_car_impact.toml").read_text()

# two coupled wagons rolling on, no events: ~0.3 s of wall time per simulated second (max_step 1 ms)
LONG = """
[scenario]
name = "long run to be stopped"
[run]
t_end_s = 600.0
output_rate_hz = 50
[solver]
max_step_s = 1e-4  # kept slow by its step (not by the machine), like the service tests' slow run
[vehicles.w]
kind = "wagon"
mass_kg = 80e3
length_m = 14.0
gear = "spring-buffer-1MN"
[[consists]]
name = "a"
speed_kmh = 1.0
vehicles = ["w", "w"]
"""


def cli(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "drawbar.service.cli", *map(str, args)], cwd=cwd or ROOT,
                          capture_output=True, text=True, timeout=timeout)


def refused(r, *needles):
    """Exit 2 with a clear message (no traceback) naming every needle."""
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in r.stderr, (n, r.stderr)


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


# ---- item 4: no coercion; item 5: inf refused by the CLI as by the service; item 6: ranges --------------
@pytest.mark.parametrize("value, needle", [
    ("true", "valid number"), ('"80000"', "valid number"), ("inf", "finite"), ("nan", "finite"),
    ("1e300", "less than or equal to 2000000"), ("1e-300", "greater than or equal to 10"),
])
def test_mass_must_be_a_plausible_number(tmp_path, value, needle):
    sc = _write(tmp_path, IMPACT.replace("mass_kg = 80e3", f"mass_kg = {value}", 1))
    out = tmp_path / "out"
    refused(cli("run", sc, "--out", out), "vehicles.wagon.mass_kg", needle)
    assert not out.exists() and not list(tmp_path.glob(".staging-*"))
    refused(cli("validate", sc), "vehicles.wagon.mass_kg", needle)


@pytest.mark.parametrize("old, new, path", [
    ("length_m = 13.9", "length_m = 1e-12", "vehicles.wagon.length_m"),
    ("travel_m = 0.2", "travel_m = 0.2\nk_solid_N_per_m = inf", "gears.friction.k_solid_N_per_m"),
    ("kL_N_per_m = 20e6", "kL_N_per_m = inf", "gears.friction.kL_N_per_m"),
    ("kL_N_per_m = 20e6", "kL_N_per_m = 1e30", "gears.friction.kL_N_per_m"),
    ('gear = "friction"', 'gear = "friction"\n[limits.wagon]\ncoupler_tension_N = inf', "limits.wagon.coupler_tension_N"),
    ("kU_N_per_m = 5e6", "kU_N_per_m = 30e6", "gears.friction.kU_N_per_m"),  # kU > kL: at the field
])
def test_impossible_values_refused_at_their_field(tmp_path, old, new, path):
    assert old in IMPACT
    refused(cli("validate", _write(tmp_path, IMPACT.replace(old, new, 1))), path)


def test_unusual_value_is_a_warning_not_a_refusal(tmp_path):
    r = cli("validate", _write(tmp_path, IMPACT.replace("mass_kg = 80e3", "mass_kg = 500", 1)))
    assert r.returncode == 0, r.stderr
    assert "warning: vehicles.wagon.mass_kg" in r.stdout and "usual range" in r.stdout


def test_every_problem_reported_at_once(tmp_path):
    text = (IMPACT.replace("mass_kg = 80e3", 'mass_kg = "80000"', 1).replace("length_m = 13.9", "length_m = -1", 1)
            .replace("kU_N_per_m = 5e6", "kU_N_per_m = 30e6", 1))
    refused(cli("validate", _write(tmp_path, text)), "vehicles.wagon.mass_kg", "vehicles.wagon.length_m",
            "gears.friction.kU_N_per_m")


# ---- items 1, 2, 7, 10: encoding, nesting, BOM, vehicle cap ----------------------------------------------
def test_not_utf8_deep_nesting_and_bom(tmp_path):
    refused(cli("validate", _write(tmp_path, IMPACT.encode().replace(b"Two-car", b"Two\xff-car"))), "not UTF-8", "offset")
    refused(cli("validate", _write(tmp_path, "x = " + "[" * 100_000 + "]" * 100_000)), "nested")
    refused(cli("validate", _write(tmp_path, json.dumps({"a": 1}).replace("1", "[" * 100_000 + "]" * 100_000), "d.json")),
            "nested")
    r = cli("validate", _write(tmp_path, b"\xef\xbb\xbf" + IMPACT.encode()))
    assert r.returncode == 0 and "valid" in r.stdout, r.stderr


def test_one_vehicle_cap_before_building(tmp_path):
    text = IMPACT.replace('vehicles = ["wagon"]', 'vehicles = [{type = "wagon", count = 600}]')
    refused(cli("validate", _write(tmp_path, text)), "consists", "at most 1000 vehicles", "got 1200")


# ---- item 3: bad --out refused before the run, nothing written ------------------------------------------
def test_bad_out_refused_before_the_run(tmp_path):
    sc = _write(tmp_path, IMPACT)
    (tmp_path / "afile").write_text("keep")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "thesis.docx").write_text("keep")
    cases = [("", "empty path"), (tmp_path / "afile", "not a folder"), (tmp_path / "afile" / "sub", "is a file"),
             ("/proc/x", "cannot write"), (tmp_path / "foreign", "not a Drawbar run folder")]
    for out, needle in cases:
        before = sorted(p.name for p in tmp_path.iterdir())
        refused(cli("run", sc, "--out", out, cwd=tmp_path), needle)
        assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written anywhere
    assert (tmp_path / "afile").read_text() == "keep"
    assert sorted(p.name for p in (tmp_path / "foreign").iterdir()) == ["thesis.docx"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a mode-555 folder")
def test_unwritable_parent_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    refused(cli("run", _write(tmp_path, IMPACT), "--out", ro / "x"), "cannot write")


# ---- item 11 and 13: one run per folder, swapped in whole; stale staging cleaned -------------------------
def test_reused_out_holds_exactly_the_last_run(tmp_path):
    out = tmp_path / "out"
    r = cli("run", EX / "en15227_s3_15t_obstacle.toml", "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert (out / "energy_budget.csv").is_file() and (out / "run.rrd").is_file()
    stale = tmp_path / ".staging-out.999999999.0123456789abcdef0123456789abcdef"  # a dead process's
    stale.mkdir()
    (stale / "run.mcap").write_bytes(b"x" * 1000)
    r = cli("run", EX / "two_car_impact.toml", "--out", out, "--quiet", "--no-rrd")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert "energy_budget.csv" not in names and "run.rrd" not in names, names
    assert json.loads((out / "summary.json").read_text())["scenario"] == "Two-car shunting impact"
    assert not list(tmp_path.glob(".staging-*")), list(tmp_path.glob(".staging-*"))


# ---- item 12: SIGTERM like Ctrl-C; three quick Ctrl-C -----------------------------------------------------
def _start(tmp_path):
    sc = _write(tmp_path, LONG, "long.toml")
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "drawbar.service.cli", "run", str(sc), "--out", str(out), "--quiet"],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while not list(tmp_path.glob(".staging-out.*/run.mcap")) and time.time() < deadline and p.poll() is None:
        time.sleep(0.05)
    time.sleep(1.0)
    assert p.poll() is None, p.communicate()
    return p, out


@pytest.mark.parametrize("signals, code, name", [
    ([signal.SIGTERM], 143, "SIGTERM"),
    ([signal.SIGINT] * 3, 130, "SIGINT"),
])
def test_signals_close_the_logs_marked_incomplete(tmp_path, signals, code, name):
    p, out = _start(tmp_path)
    for s in signals:
        p.send_signal(s)
        time.sleep(0.02)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert "Traceback" not in err and "incomplete" in err
    log = read_run(out / "run.mcap")  # the indexed reader opens it: the writer finished it
    assert log.status == "incomplete" and name in log.reason, log.reason
    assert sorted(x.name for x in out.iterdir()) == [".drawbar-run", "run.mcap", "run.rrd"]
    assert not list(tmp_path.glob(".staging-*"))
