"""Property-based tests against a real server: schemathesis over every operation of the OpenAPI
document, and hypothesis mutations of a valid scenario (wrong types, removed keys, odd numbers)
posted to /v1/runs/validate. Neither may ever produce a 5xx or a stack trace."""
from __future__ import annotations

import copy
import json

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from hypothesis import strategies as st
from schemathesis import GenerationMode

from .conftest import Server, impact_doc


@pytest.fixture(scope="module")
def small_server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("prop"), workers=1, queue_size=4, max_t_end_s=1.0, max_vehicles=6,
               max_output_rate_hz=500.0, max_wall_s=10.0, write_rrd=False, max_body_bytes=50_000,
               max_sweep_points=4, sweep_workers=1).start()
    yield s
    s.stop()


def _operations(url):
    schema = schemathesis.openapi.from_url(url + "/v1/openapi.json")
    ops = []
    for res in schema.get_all_operations():
        ops.append(res.ok())
    return ops


def test_no_server_error_on_any_operation(small_server):
    """Every operation of the served OpenAPI document, with schemathesis-generated requests (positive
    and negative data). The schemathesis pytest plugin's fixture loader does not run on pytest 9, so the
    operations' hypothesis strategies are driven here directly."""
    ops = _operations(small_server.url)
    labels = {op.label for op in ops}
    assert {"POST /v1/runs", "GET /v1/runs/{run_id}", "POST /v1/sweeps", "DELETE /v1/runs/{run_id}"} <= labels
    seen: dict[str, set[int]] = {}
    with httpx.Client(base_url=small_server.url) as c:  # a real run, so path ids sometimes exist
        run_id = c.post("/v1/runs", json={"scenario": impact_doc()}).json()["id"]
    variants = []
    for op in ops:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            variants.append((op, op.as_strategy(generation_mode=mode)))
        if "{run_id}" in op.path:
            variants.append((op, op.as_strategy(path_parameters={"run_id": run_id})))
    for op, strategy in variants:
        @given(case=strategy)
        @settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck), database=None)
        def check(case):
            r = case.call(base_url=small_server.url, timeout=30)
            seen.setdefault(op.label, set()).add(r.status_code)
            assert r.status_code < 500, (case.method, case.formatted_path, r.status_code, r.text[:500])
            assert "Traceback" not in r.text

        try:
            check()
        except Unsatisfiable:  # negative data for an operation without parameters does not exist
            pass
    assert set(seen) == labels
    assert any(c == 422 for codes in seen.values() for c in codes)  # the generator did reach validation


JUNK = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                 st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=8),
                 st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=4), st.integers(), max_size=2))


def _paths(doc, prefix=()):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


BASE = impact_doc()
PATHS = sorted(_paths(BASE), key=repr)


@st.composite
def mutated(draw):
    doc = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        cur = doc
        try:
            for k in path[:-1]:
                cur = cur[k]
            if draw(st.booleans()) and isinstance(cur, dict):
                cur.pop(path[-1], None)
            else:
                cur[path[-1]] = draw(JUNK)
        except (KeyError, IndexError, TypeError):
            pass
    return doc


@given(doc=mutated())
@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
def test_mutated_scenarios_get_200_or_422_with_paths(small_server, doc):
    r = httpx.post(small_server.url + "/v1/runs/validate", json={"scenario": doc}, timeout=30)
    assert r.status_code in (200, 422), (r.status_code, r.text[:500], json.dumps(doc)[:500])
    if r.status_code == 422:
        body = r.json()
        assert body["problems"] and all(isinstance(p["path"], str) and p["message"] for p in body["problems"])


CORNERS = (None, True, -1, 0, 1e308, "x", [], {}, [1, 2])


def test_no_engine_exception_behind_a_422(small_server):
    """The service turns an unexpected validation exception into a 422 without a field path and logs it:
    none may occur (each would be a scenario-schema corner reported without its field path). The test
    sends its own corners (every key of a valid scenario set to each value of CORNERS), so it does not
    depend on what other tests happened to send to the shared server before it."""
    before = small_server.log.read_text() if small_server.log.exists() else ""
    sent = 0
    with httpx.Client(base_url=small_server.url, timeout=30) as c:
        for path in PATHS:
            for junk in CORNERS:
                doc = copy.deepcopy(BASE)
                cur = doc
                for k in path[:-1]:
                    cur = cur[k]
                cur[path[-1]] = junk
                r = c.post("/v1/runs/validate", json={"scenario": doc})
                sent += 1
                assert r.status_code in (200, 422), (path, junk, r.status_code, r.text[:300])
                if r.status_code == 422:
                    probs = r.json()["problems"]
                    unexplained = [p for p in probs if not p["path"] and "is not valid (" in p["message"]]
                    assert not unexplained, (path, junk, unexplained)
    assert sent == len(PATHS) * len(CORNERS) and sent > 100
    log = small_server.log.read_text()[len(before):]
    assert "validation raised" not in log, log[-2000:]  # service/intake.py: accept()
