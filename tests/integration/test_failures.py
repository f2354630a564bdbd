"""Runs that fail keep what they logged and say so: a killed run, a numerical failure."""
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from drawbar.consists.builder import build
from drawbar.consists.integrator import Integrator, SolverOptions
from drawbar.consists.scenario import validate
from drawbar.consists.system import ExternalForce
from drawbar.logs.mcap_reader import read_run
from drawbar.logs.mcap_writer import McapRecorder
from tests.conftest import pair_doc

ROOT = Path(__file__).resolve().parents[2]

LONG = """
[scenario]
name = "long run to be killed"
[run]
t_end_s = 600.0
output_rate_hz = 50
[solver]
max_step_s = 1e-4  # slow by its step, not by the machine: the train at rest went on too fast (2026-12-25)
[gears.f]
model = "friction_theoretical"
kL_N_per_m = 25.7e6
kU_N_per_m = 2.85e6
[vehicles.wagon]
kind = "wagon"
mass_kg = 90e3
length_m = 13.9
gear = "f"
[[consists]]
name = "train"
vehicles = [{type = "wagon", count = 60}]
slack_m = 0.02
[[consists]]
name = "loco"
speed_kmh = 7.2
vehicles = ["wagon"]
"""


def _sigint_default():
    """In the child: Ctrl-C at its default. A test session started with ``&`` from a script runs with
    SIGINT ignored (POSIX shells do that to background jobs), and its children inherit that: the
    interrupt below was lost and the 600 s run went to its end (issue 21)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _has_samples(tmp_path) -> bool:
    """The staged recording of the run under ``tmp_path`` holds connection samples (read as it grows)."""
    for mcap in tmp_path.glob(".staging-out.*/run.mcap"):
        try:
            return len(read_run(mcap).connections) > 0
        except Exception:  # noqa: BLE001  (a file caught between two writes: try again)
            return False
    return False


def _start_long(tmp_path, stderr=subprocess.DEVNULL):
    sc = tmp_path / "long.toml"
    sc.write_text(LONG)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "drawbar.service.cli", "run", str(sc), "--out", str(out), "--quiet"],
                         cwd=ROOT, stdout=subprocess.DEVNULL, stderr=stderr, text=True, preexec_fn=_sigint_default)
    # the run writes into a staging folder beside out/ until it ends: wait until its MCAP holds samples
    # (a first chunk reached the file: it closes every flush_interval_s = 5 s), i.e. the run integrates
    deadline = time.time() + 120
    while time.time() < deadline and p.poll() is None and not _has_samples(tmp_path):
        time.sleep(0.2)
    assert _has_samples(tmp_path), "no samples reached the staged recording while the run went (120 s at most)"
    assert p.poll() is None, "the run ended before it could be stopped"
    return p, out


def test_killed_run_leaves_readable_mcap_marked_incomplete(tmp_path):
    p, out = _start_long(tmp_path)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    mcaps = list(tmp_path.rglob("run.mcap"))
    assert len(mcaps) == 1 and mcaps[0].parent.name.startswith(".staging-out."), mcaps
    assert not out.exists()  # a killed run publishes nothing
    log = read_run(mcaps[0])
    assert log.status == "incomplete"
    assert log.metadata["scenario"]["text"] == LONG  # the scenario that was running, as given
    assert len(log.connections) > 0 and log.connections.t_s.max() > 0  # the samples of closed chunks


class _Breaks(ExternalForce):
    """A force that turns non-finite after 0.05 s (stands in for a model blowing up)."""

    name = "broken"

    def __init__(self, n):
        self.n = n

    def force(self, t, x, v):
        return np.full(self.n, np.nan if t > 0.05 else 0.0)


def test_numerical_failure_is_reported_and_log_kept(tmp_path):
    sc = validate(pair_doc({"model": "spring", "k_N_per_m": 20e6}, 80e3, 60e3, 2.0, t_end=0.5))
    system, _ = build(sc)
    system, _ = build(sc, external=[_Breaks(system.n)])
    rec = McapRecorder(tmp_path / "run.mcap", output_rate_hz=None)
    from drawbar.consists.recorder import RunMeta
    rec.start(RunMeta("x", "", system.body_names, np.ones(2), system.mass, ["wagon"] * 2, system.conns.names,
                      np.array([[0, 1]]), 0.5, 1000.0))
    result = Integrator(system, SolverOptions(), rec).run(0.5)
    rec.finish(result.status, result.reason)
    assert result.status == "incomplete" and "non-finite" in result.reason
    assert 0.04 < result.t_end_s <= 0.0501
    log = read_run(tmp_path / "run.mcap")
    assert log.status == "incomplete" and "non-finite" in log.reason
    assert log.connections.t_s.max() > 0.04  # what was computed before the failure is kept


def test_interrupted_run_keeps_recording_marked_incomplete(tmp_path):
    p, out = _start_long(tmp_path, stderr=subprocess.PIPE)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "incomplete" in err
    log = read_run(out / "run.mcap")
    assert log.status == "incomplete" and "KeyboardInterrupt" in log.reason
    assert not (out / "summary.json").exists()
