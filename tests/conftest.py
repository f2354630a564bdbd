"""Shared helpers: scenarios as dicts, run through the public API (scenario in, results out)."""
from __future__ import annotations

import os

import numpy as np
import pytest

from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import validate


class ListRecorder:
    """Keeps every sample and event in memory (tests only)."""

    def __init__(self):
        self.samples, self.events, self.meta, self.status = [], [], None, None

    def start(self, meta):
        self.meta = meta

    def sample(self, s):
        self.samples.append(s)

    def event(self, e):
        self.events.append(e)

    def finish(self, status, reason=""):
        self.status = (status, reason)

    def array(self, name):
        return np.array([getattr(s, name) for s in self.samples])


def _numba_missing() -> str | None:
    """Why the compiled kernel cannot load here (numba not importable), or None."""
    try:
        import numba  # noqa: F401
    except ImportError as exc:
        return str(exc)
    return None


NUMBA_MISSING = _numba_missing()


def pytest_sessionstart(session):
    """Compile (first run after a change) or load the numba kernel once, before any test: worker and
    server processes started by tests then find it in numba's cache instead of compiling in parallel.

    Skipped without numba (the reference path runs everything; tests of the compiled path skip through
    ``kernel``) or with ``DRAWBAR_TEST_WARM_UP=0`` (the kernel then compiles on first use, if a test
    needs it: a run of tests that do not, e.g. ``tests/service/test_sweep.py -k spec``, starts at once)."""
    if NUMBA_MISSING is not None or os.environ.get("DRAWBAR_TEST_WARM_UP", "1") == "0":
        return
    from drawbar.consists.kernel import warm_up

    warm_up()


# The evaluation paths that exist today; physics tests run on each (solver.kernel), so a bug in
# either one fails a closed-form test and not only the comparison of the two.
KERNELS = ("compiled", "reference")


@pytest.fixture(params=KERNELS)
def kernel(request):
    """A test that takes ``kernel`` runs once per evaluation path (the compiled one skips without numba)."""
    return request.param


def pytest_runtest_setup(item):
    """Without numba, a test parametrised onto the compiled path (the ``kernel`` fixture or a
    ``parametrize("kernel", KERNELS)``) is skipped; everything else runs on the reference path."""
    callspec = getattr(item, "callspec", None)
    if NUMBA_MISSING is not None and callspec is not None and callspec.params.get("kernel") == "compiled":
        pytest.skip(f"numba is not available: {NUMBA_MISSING}")


def run_doc(doc: dict, rtol_factor: float = 1.0, kernel: str | None = None):
    """Validate and run a scenario dict; return (summary, recorder). With ``kernel`` the run is forced
    onto that path ('compiled' fails when the train has no compiled twin) and the summary must say so."""
    if kernel is not None:
        doc = {**doc, "solver": {**doc.get("solver", {}), "kernel": kernel}}
    sc = validate(doc)
    rec = ListRecorder()
    result, system, info = simulate(sc, "", rec, rtol_factor=rtol_factor)
    s = summary(result, system, sc)
    if kernel is not None:
        assert s["solver"]["kernel"].split(":")[0] == kernel, s["solver"]["kernel"]
    return s, rec


def pair_doc(gear: dict | None, m1: float, m2: float | None, v: float, t_end: float = 0.5,
             slack_m: float = 0.0, rtol: float = 1e-9, output_rate_hz: float = 1000.0) -> dict:
    """Car 2 (rear, moving at v) runs into car 1 (front, standing); m2=None: car 1 is a wall."""
    vehicles = {"front": {"kind": "wagon", "mass_kg": m1, "length_m": 14.0},
                "rear": {"kind": "wagon", "mass_kg": m2, "length_m": 14.0}}
    if m2 is None:  # moving car hits a wall ahead of it
        vehicles = {"front": {"kind": "wall", "length_m": 1.0},
                    "rear": {"kind": "wagon", "mass_kg": m1, "length_m": 14.0}}
    doc = {
        "run": {"t_end_s": t_end, "output_rate_hz": output_rate_hz},
        "solver": {"rtol": rtol, "max_step_s": 1e-3},
        "vehicles": vehicles,
        "gears": {},
        "consists": [
            {"name": "a", "vehicles": ["front"]},
            {"name": "b", "vehicles": ["rear"], "speed_kmh": v * 3.6, "gap_m": slack_m},
        ],
    }
    if gear is not None:
        doc["gears"]["g"] = gear
        doc["vehicles"]["rear"]["gear"] = "g"
    return doc


@pytest.fixture
def rel():
    return lambda a, b: abs(a - b) / abs(b)
