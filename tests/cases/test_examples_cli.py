"""Every file in examples/ runs with ``drawbar run`` into summary.json (with its coupler_forces
section), coupler_forces.csv and report.html, and the three agree with the run's summary; each says it
ran on the compiled path."""
import json
from pathlib import Path

import pandas as pd
import pytest

from drawbar.consists.kernel import compiled_available
from drawbar.service.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_runs_into_report_files(tmp_path, path):
    out = tmp_path / path.stem
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-rrd"]) == 0
    s = json.loads((out / "summary.json").read_text())
    if compiled_available():  # every shipped example runs on the compiled path (issue 13)
        assert s["solver"]["kernel"] == "compiled", s["solver"]["kernel"]
    cf = s["coupler_forces"]
    df = pd.read_csv(out / "coupler_forces.csv")
    assert len(df) == len(s["connections"]) == len(cf["connections"]) == len(cf["envelope"]["max_tension_N"])
    for row, c in zip(df.itertuples(), s["connections"]):
        assert row.connection == c["name"]
        assert row.max_compression_N == pytest.approx(c["max_compression_N"], rel=1e-12, abs=1e-9)
        assert row.max_tension_N == pytest.approx(c["max_tension_N"], rel=1e-12, abs=1e-9)
    html = (out / "report.html").read_text()
    for title in ("Force envelope along the train", "Force-time of the worst couplings",
                  "Force-stroke loops of the worst gears"):
        assert f"<h2>{title}</h2><img" in html
    for w in cf["warnings"]:
        assert w.split(":")[0] in html
