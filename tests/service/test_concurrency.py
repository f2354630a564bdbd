"""20 submissions at once all complete with correct results: each peak coupler force equals the closed
form of two equal masses meeting through linear loading lines (docs/verification.md V2,
F = v sqrt(mu k), mu = m/2, k = kL/2 for the two gears in series) and the in-process run."""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import pytest

from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import validate

from .conftest import impact_doc, wait_final

SPEEDS_KMH = [1.0 + 0.25 * i for i in range(20)]  # 1 .. 5.75 km/h: travel 0.2 m is never used up


def test_twenty_concurrent_submissions(server):
    docs = [impact_doc(speed_kmh=v) for v in SPEEDS_KMH]

    def submit_and_wait(doc):
        with server.client() as c:
            r = c.post("/v1/runs", json={"scenario": doc})
            assert r.status_code == 202, r.text
            st = wait_final(c, r.json()["id"])
            return st, c.get(f"/v1/runs/{st['id']}/summary").json()

    with ThreadPoolExecutor(20) as ex:
        out = list(ex.map(submit_and_wait, docs))
    assert len({st["id"] for st, _ in out}) == 20
    m, kL = 80e3, 20e6
    for v_kmh, doc, (st, s) in zip(SPEEDS_KMH, docs, out):
        assert st["status"] == "complete", st
        peak = s["connections"][0]["max_compression_N"]
        closed = v_kmh / 3.6 * math.sqrt(m / 2 * kL / 2)
        assert peak == pytest.approx(closed, rel=2e-3), v_kmh
        sc = validate(doc)
        res, system, _ = simulate(sc, "")
        assert peak == summary(res, system, sc)["connections"][0]["max_compression_N"]  # same bits
