"""The example of docs/python.md, executed as written, against the ``summary.json`` that ``drawbar run``
writes for the same scenario file; the series against closed-form momentum and the CLI's MCAP."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = "examples/two_car_impact.toml"


def docs_example() -> str:
    text = (ROOT / "docs" / "python.md").read_text(encoding="utf-8")
    section = text.split("## Example", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "impact"
    subprocess.run([sys.executable, "-m", "drawbar.service.cli", "run", SCENARIO, "--out", str(out), "--quiet",
                    "--no-rrd"], cwd=ROOT, check=True, timeout=600)
    return out, json.loads((out / "summary.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def ns(monkeypatch_module):
    monkeypatch_module.chdir(ROOT)
    env: dict = {}
    exec(compile(docs_example(), "docs/python.md", "exec"), env)
    return env


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_connections_and_summary_match_the_cli(ns, cli_run):
    _, doc = cli_run
    peaks, run = ns["peaks"], ns["run"]
    assert list(peaks.index) == [c["name"] for c in doc["connections"]]
    assert peaks.index.name == "connection"
    for c in doc["connections"]:
        for col in ("max_compression_N", "t_max_compression_s", "max_gear_travel_m", "dissipated_J"):
            assert peaks.loc[c["name"], col] == pytest.approx(c[col], rel=1e-9, abs=1e-9), col
    # the full table equals the CLI's coupler_forces section, column by column
    cf = pd.DataFrame(doc["coupler_forces"]["connections"]).set_index("connection")
    assert list(run.connections.columns) == list(cf.columns)
    for col in cf.columns:
        a = pd.to_numeric(cf[col], errors="coerce") if cf[col].dtype == object else cf[col]
        if pd.api.types.is_numeric_dtype(run.connections[col]):
            np.testing.assert_allclose(run.connections[col].to_numpy(float), np.asarray(a, float), rtol=1e-9,
                                       atol=1e-9, equal_nan=True, err_msg=col)
        else:
            assert list(run.connections[col]) == list(cf[col]), col
    for key in ("initial_kinetic_J", "final_kinetic_J", "dissipated_J", "stored_J"):
        assert run.summary["energy"][key] == pytest.approx(doc["energy"][key], rel=1e-9, abs=1e-6)
    assert run.summary["status"] == doc["status"] == "complete"


def test_events_match_the_cli(ns, cli_run):
    _, doc = cli_run
    ev = ns["events"]
    assert list(ev["kind"]) == [e["kind"] for e in doc["events"]]
    assert list(ev["element"]) == [e["element"] for e in doc["events"]]
    np.testing.assert_allclose(ev["t_s"], [e["t_s"] for e in doc["events"]], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ev["force_N"], [e["force_N"] for e in doc["events"]], rtol=1e-9, atol=1e-6)


def test_series_are_labelled_and_agree(ns, cli_run):
    out, doc = cli_run
    force, speed, run = ns["force"], ns["speed"], ns["run"]
    assert force.index.name == "t_s" and force.columns.name == "force_N"
    assert list(force.columns) == [c["name"] for c in doc["connections"]]
    assert list(speed.columns) == run.body_names and speed.columns.name == "speed_mps"
    assert force.attrs["unit"].startswith("N") and force.attrs["over"] == "connection"
    assert force.index[0] == 0.0 and force.index[-1] == pytest.approx(doc["t_end_s"])
    assert force.index.is_monotonic_increasing
    # window extremes keep the peak exactly; the regular samples never exceed it
    for c in doc["connections"]:
        assert run.series("force_max_N")[c["name"]].max() == pytest.approx(c["max_compression_N"], rel=1e-12)
        assert force[c["name"]].max() <= c["max_compression_N"] * (1 + 1e-12)
    # final speeds as in the summary, and momentum conserved (no external force): m (v1 + v2) = m * 2 m/s
    np.testing.assert_allclose(speed.iloc[-1].to_numpy(), doc["final_speeds_mps"], rtol=1e-9, atol=1e-9)
    assert speed.sum(axis=1).to_numpy() == pytest.approx(2.0, rel=1e-7)
    # the same records as the CLI's run.mcap (two writers of one decimation rule)
    import drawbar

    folder = drawbar.open_run(out)
    np.testing.assert_allclose(folder.series("force_N").index, force.index, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(folder.series("force_N").to_numpy(), force.to_numpy(), rtol=1e-7, atol=1e-3)
    fe, me = folder.energy, ns["energy"]
    np.testing.assert_allclose(fe.index, me.index, rtol=1e-9, atol=1e-12)
    for col in me.columns:  # the MCAP keeps per-connection energies at a bounded rate (NaN between)
        keep = fe[col].notna().to_numpy()
        assert keep.sum() >= 0.5 * len(keep), col
        np.testing.assert_allclose(fe[col].to_numpy()[keep], me[col].to_numpy()[keep], rtol=1e-7, atol=1e-3,
                                   err_msg=col)


def test_energy_account_over_time(ns, cli_run):
    _, doc = cli_run
    en = ns["energy"]
    assert list(en.columns) == ["kinetic_J", "stored_J", "dissipated_J", "external_work_J", "balance_error_J"]
    assert en["kinetic_J"].iloc[0] == pytest.approx(0.5 * 80e3 * 2.0 ** 2, rel=1e-12)  # 80 t at 7.2 km/h
    last = en.iloc[-1]
    assert last["kinetic_J"] == pytest.approx(doc["energy"]["final_kinetic_J"], rel=1e-9)
    assert last["dissipated_J"] == pytest.approx(doc["energy"]["dissipated_J"], rel=1e-6)
    assert abs(en["balance_error_J"]).max() < 1e-6 * en["kinetic_J"].iloc[0]
    assert en.attrs["account"]["initial_kinetic_J"] == doc["energy"]["initial_kinetic_J"]


def test_replace_scales_the_peak_with_speed(ns):
    # docs/verification.md V2: friction gear without slack, peak force = v sqrt(mu k_L / 2) is linear in v
    assert ns["ratio"] == pytest.approx(10.8 / 7.2, rel=1e-6)
    assert ns["faster"].scenario.consists[1].speed_kmh == 10.8
    assert ns["sc"].consists[1].speed_kmh == 7.2  # the original is unchanged


def test_notebook_display(ns):
    run = ns["run"]
    html = run._repr_html_()
    assert run.name in html and "max_compression_kN" in html and "complete" in html
    head = run.headline()
    assert head["max_compression_kN"].iloc[0] == pytest.approx(run.connections["max_compression_N"].max() / 1e3)
    report = run.report_html()
    assert report.startswith("<!doctype html>") and run.name in report and "Force envelope" in report


def test_example_script_runs(tmp_path):
    # the sweep part is tested in test_api.py (a local cluster's processes would double this test's time)
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "python_api.py"), str(tmp_path), "--no-sweep"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "collision" / "summary.json").is_file()
    assert math.isfinite(float(r.stdout.strip().splitlines()[-1].split()[-1]))
