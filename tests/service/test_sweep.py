"""Sweeps on a local Dask cluster: a 100-point grid whose table equals the same points run one by one
in this process; list mode; bad axes; `drawbar sweep`; a sweep through the HTTP API."""
from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import validate
from drawbar.service.sweep import SweepError, get_path, parse_spec, point_docs, run_sweep

from .conftest import EXAMPLE, ROOT, impact_doc

SPEEDS = [round(1.0 + 0.2 * i, 6) for i in range(25)]
MASSES = [40e3, 60e3, 80e3, 100e3]
OUTPUTS = ["status", "peak_compression_N", "max_gear_travel_m", "energy.dissipated_J", "connections[0].t_max_compression_s"]


def _spec(**kw):
    return {"name": "speed x mass", "base": impact_doc(),
            "axes": [{"path": "consists[1].speed_kmh", "values": SPEEDS},
                     {"path": "vehicles.wagon.mass_kg", "values": MASSES}], "outputs": OUTPUTS, **kw}


def test_grid_of_100_points_matches_one_by_one(tmp_path):
    spec = parse_spec(_spec())
    assert spec.n_points() == 100
    table = run_sweep(spec, tmp_path / "sw", n_workers=2)
    assert len(table) == 100 and list(table.columns) == ["point", "consists[1].speed_kmh", "vehicles.wagon.mass_kg", *OUTPUTS]
    assert (table["status"] == "complete").all()
    csv = pd.read_csv(tmp_path / "sw" / "sweep.csv", float_precision="round_trip")
    # one by one, in this process, from the same points
    for i, (pt, doc) in enumerate(point_docs(spec)):
        sc = validate(doc)
        res, system, _ = simulate(sc, "")
        s = summary(res, system, sc)
        row = csv.iloc[i]
        assert (row["consists[1].speed_kmh"], row["vehicles.wagon.mass_kg"]) == pt
        for o in OUTPUTS[1:]:
            assert row[o] == get_path(s, o), (i, o)
    # grid order: the last axis varies fastest
    assert list(csv["vehicles.wagon.mass_kg"][:4]) == MASSES and (csv["consists[1].speed_kmh"][:4] == 1.0).all()
    # and the physics: peak force v sqrt(mu k) with mu = m/2, k = kL/2 (docs/verification.md V2)
    closed = csv["consists[1].speed_kmh"] / 3.6 * np.sqrt(csv["vehicles.wagon.mass_kg"] / 2 * 10e6)
    assert np.allclose(csv["peak_compression_N"], closed, rtol=2e-3)
    html = (tmp_path / "sw" / "report.html").read_text()
    assert "data:image/png;base64," in html and "100 points" in html
    assert (tmp_path / "sw" / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert len(list((tmp_path / "sw" / "points").iterdir())) == 100


def test_list_mode_and_ranges(tmp_path):
    spec = {"name": "list", "base": impact_doc(), "mode": "list",
            "axes": [{"path": "consists[1].speed_kmh", "start": 2.0, "stop": 4.0, "num": 3},
                     {"path": "scenario.name", "values": ["a", "b", "c"]}],
            "outputs": ["peak_compression_N", "scenario"]}
    table = run_sweep(spec, tmp_path / "l", n_workers=1)
    assert list(table["consists[1].speed_kmh"]) == [2.0, 3.0, 4.0]
    assert list(table["scenario"]) == ["a", "b", "c"]
    assert table["peak_compression_N"].is_monotonic_increasing


@pytest.mark.parametrize("edit,path,msg", [
    ({"axes": [{"path": "consists[7].speed_kmh", "values": [1]}]}, "axes[0].path", "does not exist"),
    ({"axes": [{"path": "vehicles.wagon.mass_kg", "values": [1e3, -1]}]}, "points[1].vehicles.wagon.mass_kg",
     "greater than or equal to 10"),
    ({"axes": [{"path": "run..t", "values": [1]}]}, "axes[0]", "malformed path"),
    ({"mode": "list", "axes": [{"path": "run.t_end_s", "values": [1, 2]},
                               {"path": "consists[1].speed_kmh", "values": [1]}]}, "", "equal length"),
    ({"axes": [{"path": "run.t_end_s", "values": [1], "num": 3}]}, "axes[0]", "not both"),
])
def test_bad_sweeps_name_the_path(edit, path, msg):
    with pytest.raises(SweepError) as e:
        point_docs(parse_spec({**_spec(), **edit}))
    assert any(p == path and msg in m for p, m in e.value.problems), e.value.problems


def test_point_limit():
    with pytest.raises(SweepError) as e:
        point_docs(parse_spec(_spec()), max_points=50)
    assert e.value.problems == [("axes", "100 points exceed the limit of 50 points per sweep")]


def test_cli_sweep(tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'name = "cli"\nbase = "{EXAMPLE.as_posix()}"\noutputs = ["peak_compression_N"]\n'
                    '[[axes]]\npath = "consists[1].speed_kmh"\nvalues = [3.6, 7.2]\n')
    r = subprocess.run([sys.executable, "-m", "drawbar.service.cli", "sweep", str(spec), "--out", str(tmp_path / "o"),
                        "--workers", "1", "--artifacts"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    for i in (0, 1):  # --artifacts: each point is a full run folder written by run_to_dir
        files = {p.name for p in (tmp_path / "o" / "points" / f"{i:05d}").iterdir()}
        assert {"summary.json", "run.mcap"} <= files and not any(f.startswith(".") for f in files - {".drawbar-run"})
    t = pd.read_csv(tmp_path / "o" / "sweep.csv")
    assert t["peak_compression_N"][1] == pytest.approx(2 * t["peak_compression_N"][0], rel=1e-3)  # F ~ v
    spec.write_text(spec.read_text().replace("speed_kmh", "sped_kmh"))
    r = subprocess.run([sys.executable, "-m", "drawbar.service.cli", "sweep", str(spec), "--out", str(tmp_path / "p")],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "points[0].consists[1].sped_kmh: unknown key" in r.stderr


def test_sweep_through_the_api(server):
    with server.client() as c:
        bad = c.post("/v1/sweeps", json={**_spec(), "axes": [{"path": "consists[9].speed_kmh", "values": [1]}]})
        assert bad.status_code == 422 and bad.json()["problems"][0]["path"] == "axes[0].path"
        r = c.post("/v1/sweeps", json={**_spec(), "axes": [{"path": "consists[1].speed_kmh", "values": [2.0, 4.0, 6.0]}]})
        assert r.status_code == 202, r.text
        sid = r.json()["id"]
        t0 = time.monotonic()
        while (st := c.get(f"/v1/sweeps/{sid}").json())["status"] in ("queued", "running"):
            assert time.monotonic() - t0 < 120
            time.sleep(0.2)
        assert st["status"] == "complete" and st["n_done"] == st["n_points"] == 3
        assert set(st["artifacts"]) == {"sweep.csv", "report.html", "sweep.png", "spec.json"}
        csv = c.get(f"/v1/sweeps/{sid}/artifacts/sweep.csv")
        assert csv.headers["content-type"].startswith("text/csv")
        lines = csv.text.strip().splitlines()
        assert len(lines) == 4 and lines[0].startswith("point,consists[1].speed_kmh,")
        peaks = [float(x.split(",")[3]) for x in lines[1:]]
        assert peaks[1] == pytest.approx(2 * peaks[0], rel=1e-3) and peaks[2] == pytest.approx(3 * peaks[0], rel=1e-3)
        assert c.post(f"/v1/sweeps/{sid}/cancel").status_code == 409
        assert math.isfinite(peaks[0])
