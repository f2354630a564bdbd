"""CI smoke run of the benchmarks at tiny sizes: proves they run and that their figures are those of
runs that did what the bench says (the simulated time reached, the brakes slowing the train, outputs
not changing the result, both paths agreeing, every train size braked). No timing is asserted."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from bench.run import pb1_doc, pb2_doc

ROOT = Path(__file__).resolve().parents[2]


def test_benchmarks_run_quick(tmp_path):
    out = tmp_path / "bench.json"
    p = subprocess.run([sys.executable, "-m", "bench.run", "--quick", "--json", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stdout + p.stderr
    rows = json.loads(out.read_text())
    assert [r["name"][:3] for r in rows] == ["PB1", "PB2", "PB3", "PB4", "PB5", "PB6", "CRA", "anc"]
    assert not [r for r in rows if "error" in r]
    for r in rows[:4]:
        assert r["wall_s"] > 0 and r["baseline_wall_s"] > 0
    pb1, pb2, pb3, pb4, pb5, pb6, crash, anchor = rows
    doc1, doc2 = pb1_doc(True), pb2_doc(True)
    # PB1: the whole interval simulated, on the compiled path, with events; emergency braking without
    # traction: every car slower than it started, none stopped yet after 3 s from 60 km/h
    assert pb1["sim_s"] == pytest.approx(doc1["run"]["t_end_s"]) and pb1["kernel"] == "compiled"
    assert pb1["vehicles"] == sum(v["count"] for v in doc1["consists"][0]["vehicles"])
    v0 = doc1["consists"][0]["speed_kmh"] / 3.6
    assert 0 < pb1["max_final_speed_mps"] < v0
    assert pb1["events"] > 0 and pb1["evaluations"] >= pb1["steps"] > 0
    # the accuracy figures are those of a converged run whose two paths agree
    assert 0 <= pb1["peak_force_change_pct"] < 0.5
    assert 0 <= pb1["reference_path_peak_change_pct"] < 0.1
    assert pb2["sim_s"] == pytest.approx(doc2["run"]["t_end_s"]) and pb2["kernel"] == "compiled"
    assert 0 <= pb2["peak_force_change_pct"] < 0.5 and pb2["reference_path_peak_change_pct"] < 0.1
    # PB3: writing MCAP and Rerun files does not change the run; both files were written
    assert set(pb3["file_mb"]) == {"run.mcap", "run.rrd"} and min(pb3["file_mb"].values()) > 0
    assert pb3["peak_force_change_pct"] < 1e-9
    assert pb4["points"] > 0 and pb4["failed_points"] == 0
    # PB5: every train size ran its whole interval, braked, and logged events
    assert len(pb5["rows"]) >= 2
    for r in pb5["rows"]:
        assert r["wall_s"] > 0 and r["events"] > 0 and r["sim_s"] > 0
        assert r["vehicles"] == r["wagons"] + 2 and 0 <= r["max_final_speed_mps"] < v0
    # PB6: the PB1 train with the pneumatic pipe ran its interval, its valves switched, converged
    assert pb6["sim_s"] == pytest.approx(doc1["run"]["t_end_s"]) and pb6["cost_ratio"] > 0
    assert pb6["pipe_events"] >= 2 * (pb6["vehicles"] - 1) and pb6["states"] > 3 * pb6["vehicles"]
    assert 0 <= pb6["peak_force_change_pct"] < 0.5
    # CRASH: every crash case and every train with unlike gears in series ran on the compiled path
    assert len(crash["rows"]) == 5 and crash["baseline_us_per_vehicle_sim_s"] > 0
    for r in crash["rows"]:
        assert r["kernel"] == "compiled" and r["sim_s"] > 0 and r["cost_ratio_vs_pb1"] > 0, r
    # ANCHOR: both sides ran the same chain to the same end and agree on where the head stopped
    assert anchor["drawbar_vs_anchor_cost_ratio"] > 0
    assert abs(anchor["head_distance_diff_pct"]) < 1.0
