"""The Python API: load from every kind of source with every problem named, replace and build in code,
runs in memory and into a folder read back by open_run, collision budgets, sweeps, the CLI's help,
and `import drawbar` staying light."""
from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import drawbar
from drawbar.service import cli

ROOT = Path(__file__).resolve().parents[2]
IMPACT = ROOT / "examples" / "two_car_impact.toml"
GEAR = {"model": "friction_theoretical", "kL_N_per_m": 20e6, "kU_N_per_m": 5e6, "travel_m": 0.2}


def _impact(**kw):
    return drawbar.scenario(
        t_end_s=0.6, output_rate_hz=1000, name="pair", kind="impact", gears={"friction": GEAR},
        vehicles={"wagon": {"kind": "wagon", "mass_kg": 80e3, "length_m": 13.9, "gear": "friction"}},
        consists=[drawbar.consist("standing", "wagon"), drawbar.consist("cut", "wagon", speed_kmh=7.2)], **kw)


# --- load ---------------------------------------------------------------------------------------
def test_load_from_path_text_dict_and_model_agree():
    text = IMPACT.read_text(encoding="utf-8")
    doc = tomllib.loads(text)
    a, b, c = drawbar.load(IMPACT), drawbar.load(str(IMPACT)), drawbar.load(text)
    d = drawbar.load(doc)
    e = drawbar.load(json.dumps(doc))
    assert a == b == c == d == e
    assert a.text == text and a.source == str(IMPACT)
    assert drawbar.load(a) is a
    assert drawbar.load(a.model).model == a.model
    assert a.run.t_end_s == 0.6 and a.consists[1].speed_kmh == 7.2 and a.name == "Two-car shunting impact"


def test_load_reports_every_problem_with_its_path():
    doc = tomllib.loads(IMPACT.read_text(encoding="utf-8"))
    doc["consists"][1]["speed_kmh"] = "fast"
    doc["run"]["t_end_s"] = -1
    doc["vehicles"]["wagon"]["colour"] = "red"
    with pytest.raises(drawbar.ScenarioError) as exc:
        drawbar.load(doc)
    paths = {p for p, _ in exc.value.problems}
    assert paths == {"consists[1].speed_kmh", "run.t_end_s", "vehicles.wagon.colour"}, exc.value.problems
    assert "got 'fast'" in dict(exc.value.problems)["consists[1].speed_kmh"]
    with pytest.raises(drawbar.ScenarioError, match="cannot read scenario file"):
        drawbar.load(ROOT / "examples" / "no_such_file.toml")
    with pytest.raises(drawbar.ScenarioError, match="not valid TOML"):
        drawbar.load("run = [\n")
    with pytest.raises(drawbar.ScenarioError, match="got int"):
        drawbar.load(42)


# --- replace and build --------------------------------------------------------------------------
def test_replace_is_a_validated_copy():
    sc = drawbar.load(IMPACT)
    new = sc.replace({"consists[1].speed_kmh": 15, "vehicles.wagon.mass_kg": 60e3}, run={"t_end_s": 1.0})
    assert (new.consists[1].speed_kmh, new.vehicles["wagon"].mass_kg, new.run.t_end_s) == (15, 60e3, 1.0)
    assert new.run.output_rate_hz == 200.0  # a whole table replaced: its other fields take their defaults
    assert (sc.consists[1].speed_kmh, sc.run.t_end_s) == (7.2, 0.6)  # unchanged
    assert new.get("consists[1].speed_kmh") == 15 and sc.get("consists[1].speed_kmh") == 7.2
    # a vehicle given by name becomes a table when a field below it is set
    more = sc.replace({"consists[1].vehicles[0].count": 3})
    assert more.consists[1].vehicles[0].count == 3 and sc.get("consists[1].vehicles[0]") == "wagon"
    # a default not written in the file can be set too
    assert sc.replace({"solver.rtol": 1e-9}).solver.rtol == 1e-9


def test_replace_names_every_problem():
    sc = drawbar.load(IMPACT)
    with pytest.raises(drawbar.ScenarioError) as exc:
        sc.replace({"consists[5].name": "x", "consists[1].speed_kmh": "fast", "run.t_ends": 3, "a..b": 1})
    paths = [p for p, _ in exc.value.problems]
    assert set(paths) == {"consists[5].name", "a..b", "consists[1].speed_kmh", "run.t_ends"}, exc.value.problems
    with pytest.raises(drawbar.ScenarioError, match="no such field"):
        sc.get("consists[1].colour")


def test_build_in_code_equals_the_file():
    built = _impact()
    filed = drawbar.load(IMPACT)
    assert built.model.consists[1].speed_kmh == filed.model.consists[1].speed_kmh
    long = _impact().replace({"consists[1].vehicles[0].count": 5})
    a, b = drawbar.run(filed), drawbar.run(built)
    assert a.connections["max_compression_N"].iloc[0] == pytest.approx(b.connections["max_compression_N"].iloc[0], rel=1e-12)
    r = drawbar.run(long)
    assert r.connection_names[0] == "standing.001|cut.001" and len(r.connection_names) == 5
    assert list(r.series("speed_mps").columns) == ["standing.001", *(f"cut.{i:03d}" for i in range(1, 6))]
    # momentum of the five-wagon cut (no external force): 5 m v0 at every output time
    assert r.series("speed_mps").sum(axis=1).to_numpy() * 80e3 == pytest.approx(5 * 80e3 * 2.0, rel=1e-7)


# --- runs ---------------------------------------------------------------------------------------
def test_run_into_a_folder_and_open_run_agree(tmp_path):
    sc = drawbar.load(IMPACT).replace({"consists[1].speed_kmh": 5.0})
    mem = drawbar.run(sc)
    disk = drawbar.run(sc, out=tmp_path / "r", outputs=["mcap"])
    back = drawbar.open_run(tmp_path / "r")
    assert {p.name for p in (tmp_path / "r").iterdir()} >= {"summary.json", "run.mcap", "report.html", "coupler_forces.csv"}
    assert not (tmp_path / "r" / "run.rrd").exists()
    assert back.scenario == sc and back.folder == tmp_path / "r"
    for q in ("force_N", "force_max_N", "stroke_m", "speed_mps", "position_m"):
        np.testing.assert_allclose(back.series(q).to_numpy(), mem.series(q).to_numpy(), rtol=1e-9, atol=1e-9, err_msg=q)
        np.testing.assert_allclose(disk.series(q).to_numpy(), mem.series(q).to_numpy(), rtol=1e-9, atol=1e-9, err_msg=q)
        assert list(back.series(q).columns) == list(mem.series(q).columns)
    num = mem.connections.select_dtypes("number").columns
    np.testing.assert_allclose(back.connections[num].to_numpy(float), mem.connections[num].to_numpy(float),
                               rtol=1e-9, equal_nan=True)
    assert list(back.events["kind"]) == list(mem.events["kind"])
    assert back.summary["energy"]["dissipated_J"] == pytest.approx(mem.summary["energy"]["dissipated_J"], rel=1e-9)
    # only the MCAP has accelerations: m a = the force on the front wagon (compression pushes it forward)
    acc = back.series("accel_mps2")["standing.001"]
    f = back.series("force_N").iloc[:, 0]
    np.testing.assert_allclose(80e3 * acc.to_numpy(), f.to_numpy(), rtol=1e-6, atol=1.0)
    with pytest.raises(KeyError, match="run.mcap"):
        mem.series("accel_mps2")
    assert back.report_html() == (tmp_path / "r" / "report.html").read_text(encoding="utf-8")


def test_bad_outputs_and_folders(tmp_path):
    with pytest.raises(ValueError, match="give out=FOLDER"):
        drawbar.run(IMPACT, outputs=["mcap"])
    with pytest.raises(ValueError, match="unknown outputs"):
        drawbar.run(IMPACT, out=tmp_path / "x", outputs=["csv"])
    with pytest.raises(FileNotFoundError, match="summary.json"):
        drawbar.open_run(tmp_path)


def test_collision_budget():
    run = drawbar.run(ROOT / "examples" / "en15227_s1_identical_units.toml")
    b = run.budget
    assert b is not None and {"interface", "kind", "stored_J", "dissipated_J"} <= set(b.columns)
    # per interface, its elements' energies add up to the connection's, as in the coupler table
    per = b.groupby("interface", sort=False)[["stored_J", "dissipated_J"]].sum()
    conn = run.connections.loc[per.index]
    ke0 = b.attrs["initial_kinetic_J"]
    assert np.abs(per["dissipated_J"] - conn["dissipated_J"]).max() <= 1e-3 * ke0
    assert b.attrs["initial_kinetic_J"] == run.summary["energy"]["initial_kinetic_J"]
    assert drawbar.run(IMPACT).budget is None  # not a collision


# --- sweeps -------------------------------------------------------------------------------------
def test_sweep_on_an_in_process_cluster():
    from dask.distributed import Client

    sc = drawbar.load(IMPACT)
    speeds = [3.6, 7.2]
    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=":0") as client:
        table = drawbar.sweep(sc, {"consists[1].speed_kmh": speeds, "vehicles.wagon.mass_kg": np.array([40e3, 80e3])},
                              outputs=["status", "peak_compression_N"], client=client)
    assert table.index.name == "point" and len(table) == 4
    assert list(table.columns) == ["consists[1].speed_kmh", "vehicles.wagon.mass_kg", "status", "peak_compression_N"]
    assert (table["status"] == "complete").all()
    for _, row in table.iterrows():
        one = drawbar.run(sc.replace({"consists[1].speed_kmh": row["consists[1].speed_kmh"],
                                      "vehicles.wagon.mass_kg": row["vehicles.wagon.mass_kg"]}))
        assert row["peak_compression_N"] == pytest.approx(one.connections["max_compression_N"].max(), rel=1e-12)
        # docs/verification.md V2: peak = v sqrt(mu k_L / 2), mu = m/2 (two equal wagons), k_L of one gear
        v, m = row["consists[1].speed_kmh"] / 3.6, row["vehicles.wagon.mass_kg"]
        assert row["peak_compression_N"] == pytest.approx(v * np.sqrt(m / 2 * GEAR["kL_N_per_m"] / 2), rel=1e-5)


# --- the command line and the package ---------------------------------------------------------
def test_every_cli_argument_has_help():
    import argparse

    ap = cli.parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    missing = [f"{name} {a.dest}" for name, p in sub.choices.items() for a in p._actions
               if not isinstance(a, argparse._HelpAction) and not a.help]
    assert missing == []
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0


def test_version_is_the_installed_one():
    import importlib.metadata as md

    assert drawbar.__version__ == md.version("drawbar")


def test_import_drawbar_is_light():
    code = ("import sys, drawbar; heavy = [m for m in ('pandas', 'numpy', 'pydantic', 'matplotlib', 'numba', 'rerun') "
            "if m in sys.modules]; print(heavy); drawbar.load; print('pandas' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert r.stdout.split("\n")[:2] == ["[]", "True"]
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        drawbar.nope  # noqa: B018
