"""Every shipped example runs to completion, closes its energy balance, and converges: a 10x tighter
tolerance changes no peak coupler force by more than 0.5 % (docs/verification.md, convergence). Both runs
must complete and close their balance (V6): a tight run that stops early or leaks energy proves nothing."""
from pathlib import Path

import numpy as np
import pytest

from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import load_file

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples").glob("*.toml"))


def _check_complete_and_balanced(s):
    assert s["status"] == "complete", s["reason"]
    e = s["energy"]
    scale = max(e["initial_kinetic_J"] + abs(e["external_work_J"]), 1.0)
    assert abs(e["balance_error_J"]) <= 1e-3 * scale, e
    # the balance from its pieces, not from the reported error alone
    lhs = e["initial_kinetic_J"] + e["external_work_J"]
    rhs = e["final_kinetic_J"] + e["stored_J"] + e["dissipated_J"]
    assert abs(lhs - rhs) <= 1e-3 * scale, (lhs, rhs)
    assert e["dissipated_J"] >= -1e-6 * scale


def _peaks(s):
    return np.array([[c["max_compression_N"], c["max_tension_N"]] for c in s["connections"]])


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_converges(path):
    sc, text = load_file(path)
    r1, sys1, _ = simulate(sc, text)
    s1 = summary(r1, sys1, sc)
    _check_complete_and_balanced(s1)
    r2, sys2, _ = simulate(sc, text, rtol_factor=0.1)
    s2 = summary(r2, sys2, sc)
    _check_complete_and_balanced(s2)
    assert s1["t_end_s"] == pytest.approx(sc.run.t_end_s) and s2["t_end_s"] == pytest.approx(sc.run.t_end_s)
    p1, p2 = _peaks(s1), _peaks(s2)
    scale = max(np.max(p2), 1.0)
    # relative change of every peak that matters (peaks below 1 % of the largest are noise-level)
    big = p2 > 0.01 * scale
    assert big.any(), "no coupler force at all: nothing converged"
    assert np.all(np.abs(p1[big] - p2[big]) <= 5e-3 * p2[big]), np.max(np.abs(p1[big] - p2[big]) / p2[big])
