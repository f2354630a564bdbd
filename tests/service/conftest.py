"""A real ``drawbar serve`` process on loopback (uvicorn subprocess) and scenario helpers."""
from __future__ import annotations

import copy
import os
import signal
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "two_car_impact.toml"
TOKEN = "test-token-0123456789abcdef"
FINAL = ("complete", "incomplete", "failed", "cancelled")


def impact_doc(speed_kmh: float = 7.2, mass_kg: float = 80e3) -> dict:
    """The shipped two-car impact, shortened (0.3 s, looser tolerance) so a run takes a few tens of ms."""
    doc = tomllib.loads(EXAMPLE.read_text())
    doc["run"] = {"t_end_s": 0.3, "output_rate_hz": 200}
    doc["solver"] = {"rtol": 1e-6, "max_step_s": 5e-3}
    doc["consists"][1]["speed_kmh"] = speed_kmh
    doc["vehicles"]["wagon"]["mass_kg"] = mass_kg
    return doc


def slow_doc(t_end_s: float = 300.0) -> dict:
    """Two coupled wagons rolling on, kept slow by max_step 0.1 ms: about 0.4 s of wall time per simulated
    second with the service's recordings (2026-12-25; 0.05 s at max_step 1 ms, which a faster engine or
    machine could finish before a test's wait or the 10 s wall-time limit)."""
    return {"scenario": {"name": "slow"}, "run": {"t_end_s": t_end_s, "output_rate_hz": 10},
            "solver": {"max_step_s": 1e-4},
            "vehicles": {"w": {"kind": "wagon", "mass_kg": 80e3, "length_m": 14, "gear": "spring-buffer-1MN"}},
            "consists": [{"name": "a", "vehicles": ["w", "w"], "speed_kmh": 1.0}]}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``drawbar serve`` in a subprocess with its own config and data folder."""

    def __init__(self, tmp: Path, **settings):
        self.tmp = tmp
        self.data_dir = tmp / "data"
        self.settings = {"data_dir": str(self.data_dir), "workers": 2, "queue_size": 64, "write_rrd": True,
                         **settings}
        self.port = free_port()
        self.proc: subprocess.Popen | None = None
        self.log = tmp / "server.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def _config(self) -> Path:
        lines = []
        for k, v in self.settings.items():
            if isinstance(v, bool):
                lines.append(f"{k} = {'true' if v else 'false'}")
            elif isinstance(v, (int, float)):
                lines.append(f"{k} = {v}")
            elif isinstance(v, (list, tuple)):
                lines.append(f"{k} = [{', '.join(repr(str(x)) for x in v)}]".replace("'", '"'))
            else:
                lines.append(f'{k} = "{v}"')
        p = self.tmp / "service.toml"
        p.write_text("\n".join(lines) + "\n")
        return p

    def start(self, timeout_s: float = 60) -> "Server":
        env = {k: v for k, v in os.environ.items() if not k.startswith("DRAWBAR_")}
        self._logf = open(self.log, "ab")
        self.proc = subprocess.Popen([sys.executable, "-m", "drawbar.service.cli", "serve", "--config", str(self._config()),
                                      "--port", str(self.port), "--log-level", "warning"], cwd=self.tmp, env=env,
                                     stdout=self._logf, stderr=subprocess.STDOUT)
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.log.read_text()}")
            try:
                if httpx.get(self.url + "/v1/health", timeout=2).status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        raise RuntimeError("server did not start")

    def client(self, token: str | None = None, **kw) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=30, **kw)

    def kill(self) -> None:
        """SIGKILL: no shutdown code runs (a crash or power cut as far as the store is concerned)."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(30)
        self._logf.close()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        if self.proc is not None:
            self._logf.close()


def wait_final(client: httpx.Client, run_id: str, timeout_s: float = 120) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        st = client.get(f"/v1/runs/{run_id}").json()
        if st["status"] in FINAL:
            return st
        time.sleep(0.05)
    raise AssertionError(f"run {run_id} did not end: {st}")


def wait_status(client: httpx.Client, run_id: str, pred, timeout_s: float = 60) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        st = client.get(f"/v1/runs/{run_id}").json()
        if pred(st):
            return st
        time.sleep(0.05)
    raise AssertionError(f"run {run_id}: condition not reached: {st}")


@pytest.fixture(scope="package")
def server(tmp_path_factory):
    """One open (loopback, no token) server shared by the tests of this package."""
    s = Server(tmp_path_factory.mktemp("srv")).start()
    yield s
    s.stop()


@pytest.fixture
def make_server(tmp_path):
    """Factory for servers with their own settings; all are stopped at the end of the test."""
    made = []

    def make(**settings) -> Server:
        s = Server(tmp_path / f"s{len(made)}", **settings)
        s.tmp.mkdir(parents=True, exist_ok=True)
        made.append(s)
        return s.start()

    yield make
    for s in made:
        s.stop()


@pytest.fixture
def doc():
    return copy.deepcopy(impact_doc())
