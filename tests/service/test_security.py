"""Tokens, body size (413), validation (422 with the field path), problem-size limits, the bounded
queue (429 + Retry-After), the wall-time limit, and `drawbar serve` refusing to bind beyond loopback
without a token."""
from __future__ import annotations

import json
import subprocess
import sys

import httpx
import pytest

from .conftest import ROOT, TOKEN, impact_doc, slow_doc, wait_final, wait_status


@pytest.fixture(scope="module")
def locked(tmp_path_factory):
    from .conftest import Server

    s = Server(tmp_path_factory.mktemp("locked"), tokens=[TOKEN], max_body_bytes=20_000, max_vehicles=10,
               max_t_end_s=5.0, max_output_rate_hz=1000.0, workers=1).start()
    yield s
    s.stop()


PRIVATE = [("get", "/v1/runs"), ("post", "/v1/runs"), ("get", "/v1/catalog"), ("get", "/v1/sweeps"),
           ("get", "/v1/runs/" + "0" * 32), ("delete", "/v1/runs/" + "0" * 32), ("post", "/v1/runs/file")]


@pytest.mark.parametrize("method,path", PRIVATE)
def test_refused_without_valid_token(locked, method, path):
    for headers in ({}, {"Authorization": "Bearer wrong-token-0123456789"}, {"Authorization": TOKEN},
                    {"Authorization": f"Basic {TOKEN}"}):
        r = httpx.request(method, locked.url + path, headers=headers, json={"scenario": impact_doc()})
        assert r.status_code == 401, (headers, r.text)
        assert r.headers["www-authenticate"] == "Bearer"
        assert r.json()["detail"] == "missing or invalid bearer token"


def test_accepted_with_token(locked):
    with locked.client(TOKEN) as c:
        r = c.post("/v1/runs", json={"scenario": impact_doc()})
        assert r.status_code == 202
        assert wait_final(c, r.json()["id"])["status"] == "complete"
    assert httpx.get(locked.url + "/v1/health").status_code == 200  # liveness needs no token


def test_oversized_body_413(locked):
    doc = impact_doc()
    doc["scenario"]["description"] = "x" * 30_000
    with locked.client(TOKEN) as c:
        r = c.post("/v1/runs", json={"scenario": doc})
        assert r.status_code == 413 and "20000 bytes" in r.json()["detail"]

        def chunks():  # no Content-Length: counted while it arrives
            for _ in range(40):
                yield b" " * 1000

        r = c.post("/v1/runs", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413
        r = c.post("/v1/runs/file", files={"file": ("a.toml", b"#" * 30_000)})
        assert r.status_code == 413


MALFORMED = {
    "negative mass": (("vehicles", "wagon", "mass_kg"), -5, "vehicles.wagon.mass_kg", "greater than or equal to 10"),
    "string for number": (("run", "t_end_s"), "long", "run.t_end_s", "valid number"),
    "unknown gear": (("vehicles", "wagon", "gear"), "fricton", "vehicles.wagon.gear", "fricton"),
    "bad kind": (("vehicles", "wagon", "kind"), "tram", "vehicles.wagon.kind", "tram"),
    "negative speed limit": (("consists", 1, "speed_kmh"), 1e6, "consists[1].speed_kmh", "less than or equal"),
}


@pytest.mark.parametrize("case", MALFORMED, ids=list(MALFORMED))
def test_malformed_scenario_422_with_path(locked, case):
    keys, value, path, detail = MALFORMED[case]
    doc = impact_doc()
    cur = doc
    for k in keys[:-1]:
        cur = cur[k]
    cur[keys[-1]] = value
    with locked.client(TOKEN) as c:
        r = c.post("/v1/runs", json={"scenario": doc})
        assert r.status_code == 422, r.text
        body = r.json()
        assert body["detail"] == "invalid scenario"
        assert any(p["path"] == path and detail in p["message"] for p in body["problems"]), body
        assert "Traceback" not in r.text


def test_request_shape_422(locked):
    with locked.client(TOKEN) as c:
        r = c.post("/v1/runs", json={"scenaro": {}})
        assert r.status_code == 422
        paths = {p["path"] for p in r.json()["problems"]}
        assert {"body.scenario", "body.scenaro"} <= paths
        r = c.post("/v1/runs", content=b"{not json", headers={"content-type": "application/json"})
        assert r.status_code == 422 and "Traceback" not in r.text
        r = c.post("/v1/runs", content=b'{"scenario": {"run": {"t_end_s": NaN}}}',
                   headers={"content-type": "application/json"})
        assert r.status_code == 422
        doc = impact_doc()
        doc["vehicles"]["wagon"]["rotating_mass_factor"] = float("inf")
        r = c.post("/v1/runs", content=json.dumps({"scenario": doc}).encode(), headers={"content-type": "application/json"})
        assert r.status_code == 422
        assert r.json()["problems"] == [{"path": "vehicles.wagon.rotating_mass_factor",
                                         "message": "Input should be a finite number, got inf"}]


LIMITS = {
    "vehicles": (lambda d: d["consists"][0].update(vehicles=[{"type": "wagon", "count": 20}]), "consists",
                 "21 vehicles exceed the service limit of 10"),
    "run length": (lambda d: d["run"].update(t_end_s=60), "run.t_end_s", "limit of 5 s"),
    "output rate": (lambda d: d["run"].update(output_rate_hz=5000), "run.output_rate_hz", "limit of 1000 Hz"),
}


@pytest.mark.parametrize("case", LIMITS, ids=list(LIMITS))
def test_problem_size_limits(locked, case):
    edit, path, msg = LIMITS[case]
    doc = impact_doc()
    edit(doc)
    with locked.client(TOKEN) as c:
        r = c.post("/v1/runs", json={"scenario": doc})
        assert r.status_code == 422
        assert [p["path"] for p in r.json()["problems"]] == [path]
        assert msg in r.json()["problems"][0]["message"]


def test_full_queue_429_retry_after(make_server):
    s = make_server(workers=1, queue_size=2, retry_after_s=7)
    with s.client() as c:
        first = c.post("/v1/runs", json={"scenario": slow_doc()}).json()
        wait_status(c, first["id"], lambda st: st["status"] == "running")
        waiting = [c.post("/v1/runs", json={"scenario": slow_doc()}) for _ in range(2)]
        assert [r.status_code for r in waiting] == [202, 202]
        r = c.post("/v1/runs", json={"scenario": slow_doc()})
        assert r.status_code == 429 and r.headers["retry-after"] == "7"
        assert "queue is full" in r.json()["detail"]
        total = c.get("/v1/runs").json()["total"]
        assert total == 3  # the refused run left no record
        c.post(f"/v1/runs/{waiting[0].json()['id']}/cancel")
        assert c.post("/v1/runs", json={"scenario": impact_doc()}).status_code == 202  # room again


def test_wall_time_limit_stops_the_worker(make_server):
    # the limit leaves the short impact run (report included) room on a loaded machine: a fresh
    # worker loads everything before it takes a run, so the limit counts the run alone
    s = make_server(workers=1, max_wall_s=10)
    with s.client() as c:
        slow = c.post("/v1/runs", json={"scenario": slow_doc()}).json()
        st = wait_final(c, slow["id"])
        assert st["status"] == "failed" and "wall-time limit of 10 s exceeded" in st["error"]
        assert 0 < st["progress"]["t_sim_s"] < 300
        ok = wait_final(c, c.post("/v1/runs", json={"scenario": impact_doc()}).json()["id"])
        assert ok["status"] == "complete", ok  # a fresh worker took over


def test_serve_refuses_public_bind_without_token(tmp_path):
    r = subprocess.run([sys.executable, "-m", "drawbar.service.cli", "serve", "--host", "0.0.0.0", "--data-dir",
                        str(tmp_path / "d")], cwd=ROOT, capture_output=True, text=True, timeout=60,
                       env={"PATH": "/usr/bin:/bin"})
    assert r.returncode == 2
    assert "not a loopback address" in r.stderr and "token" in r.stderr
    assert not (tmp_path / "d").exists()
    r = subprocess.run([sys.executable, "-m", "drawbar.service.cli", "serve", "--host", "0.0.0.0", "--data-dir",
                        str(tmp_path / "d")], cwd=ROOT, capture_output=True, text=True, timeout=60,
                       env={"PATH": "/usr/bin:/bin", "DRAWBAR_TOKENS": "short"})
    assert r.returncode == 2 and "at least 16 characters" in r.stderr
