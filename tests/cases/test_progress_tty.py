"""``drawbar run`` on a terminal: the progress bar shows the writing phases after the simulation (closing
the recordings, summary.json, the reports, publishing the folder) by name and ends at 100 %. The CLI
runs in a child process whose stderr is a pseudo-terminal (``pty``), as in a shell."""
import os
import pty
import re
import select
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BAR = re.compile(r"\[([# ]{30})\]\s+(\d+\.\d) %  ([^\r\n]*?)\s*(?=\r|\n|$)")


def _run_on_a_tty(args, timeout_s=300.0) -> tuple[int, str]:
    master, slave = pty.openpty()
    p = subprocess.Popen([sys.executable, "-m", "drawbar.service.cli", *args], cwd=ROOT, stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=slave, close_fds=True)
    os.close(slave)
    chunks, end = [], time.monotonic() + timeout_s
    while time.monotonic() < end:
        r, _, _ = select.select([master], [], [], 0.5)
        if r:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        elif p.poll() is not None:
            break
    os.close(master)
    return p.wait(timeout=60), b"".join(chunks).decode("utf-8", "replace")


def test_progress_bar_names_the_writing_phases_and_ends_at_100(tmp_path):
    text = (ROOT / "examples" / "two_car_impact.toml").read_text()
    sc = tmp_path / "s.toml"
    sc.write_text(text)
    rc, err = _run_on_a_tty(["run", str(sc), "--out", str(tmp_path / "out")])
    assert rc == 0, err
    frames = [(float(pct), label, bar) for bar, pct, label in BAR.findall(err)]
    assert frames, err
    labels = [label for _, label, _ in frames]
    for phase in ("closing run.mcap, run.rrd", "writing summary.json", "writing coupler_forces.csv",
                  "writing report.html", "publishing the run folder"):
        assert phase in labels, (phase, labels)
    # the phases come in this order, after every simulation frame, and the figure never goes back
    order = [labels.index(x) for x in ("closing run.mcap, run.rrd", "writing summary.json", "writing report.html",
                                       "publishing the run folder", "done")]
    assert order == sorted(order)
    assert all(label.startswith("t = ") for label in labels[:order[0]])
    pct = [p for p, _, _ in frames]
    assert pct == sorted(pct)
    assert 95.0 <= pct[order[1]] < 100.0  # summary.json is written after the simulation's 95 %
    assert frames[-1][:2] == (100.0, "done") and frames[-1][2] == "#" * 30
    assert (tmp_path / "out" / "report.html").is_file()


def test_no_bar_when_stderr_is_not_a_terminal(tmp_path):
    sc = ROOT / "examples" / "two_car_impact.toml"
    r = subprocess.run([sys.executable, "-m", "drawbar.service.cli", "run", str(sc), "--out", str(tmp_path / "o"),
                        "--no-rrd"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "%" not in r.stderr and "writing" not in r.stderr
