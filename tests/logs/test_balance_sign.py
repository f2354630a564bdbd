"""One sign for the energy balance error: ``summary.json`` ``energy.balance_error_J``, the last record of
``run.mcap``'s ``/energy`` topic and the Python API's ``run.energy`` give the same number for one run
(initial account minus the final one, docs/outputs.md)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import drawbar
from drawbar.logs.mcap_reader import read_run

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "two_car_impact.toml"


def test_summary_mcap_and_api_agree_on_the_balance_error(tmp_path):
    # a loose tolerance leaves a balance error well above round-off, so its sign is a real test
    sc = drawbar.load(EXAMPLE).replace({"solver.rtol": 1e-3, "run.t_end_s": 0.6})
    run = drawbar.run(sc, out=tmp_path / "r", outputs=["mcap"])
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    e = summary["energy"]
    want = e["balance_error_J"]
    assert summary["status"] == "complete" and abs(want) > 1e-12 * e["initial_kinetic_J"], e
    # the summary's definition, from its own account
    account = e["initial_kinetic_J"] + e["external_work_J"] - (e["final_kinetic_J"] + e["stored_J"] + e["dissipated_J"])
    assert math.isclose(want, account, rel_tol=1e-9, abs_tol=1e-12 * e["initial_kinetic_J"])
    energy = read_run(tmp_path / "r" / "run.mcap").energy
    assert energy.t_s.iloc[-1] == summary["t_end_s"] and energy.balance_error_J.iloc[0] == 0.0
    assert math.isclose(energy.balance_error_J.iloc[-1], want, rel_tol=1e-6)
    assert math.isclose(run.energy["balance_error_J"].iloc[-1], want, rel_tol=1e-6)
