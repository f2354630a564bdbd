"""A recorder's samples from the compiled integration loop (``solver.advance`` with ``record``) against
the Python loop's: the same samples, bit for bit, in the same order with the events.

The compiled loop writes every sample the Python loop would send (each step's end, an event's instant
before and after its reset, the flips where a peak rose) into rows, with each event's change of mode;
``CompiledSystem._replay`` hands them over with the events in between, each mode change applied before
its event is logged. So each sample's mode codes and energies (read when it is received, as the MCAP
and Rerun writers read them) must be those of its own instant: a replay that applied the modes at the
end of the call, or logged the events after the samples, fails here.
"""
from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from drawbar.consists.builder import build
from drawbar.consists.integrator import Integrator
from drawbar.consists.kernel import attach
from drawbar.consists.recorder import Sample
from drawbar.consists.run import solver_options
from drawbar.consists.scenario import validate
from tests.engine.test_compiled_loop import CASES

_FIELDS = ("x", "v", "a", "force", "stroke", "stroke_rate", "mode", "stored", "dissipated", "work_J")


class _Tape:
    """Keeps everything a recorder is sent, in order; the energies read on receipt (``lazy``) or given."""

    def __init__(self, lazy: bool):
        self.reads_energies_on_receipt = lazy
        self.items: list = []

    def start(self, meta):
        pass

    def sample(self, s: Sample):
        self.items.append(("sample", s.t, s.kinetic_J, s.external_work_J,
                           *(np.array(getattr(s, f), copy=True) for f in _FIELDS),
                           {k: np.array(v, copy=True) for k, v in s.channels.items()}))

    def event(self, e):
        self.items.append(("event", e.t, e.element, e.kind, e.values))

    def finish(self, status, reason=""):
        pass


def _recorded(doc, compiled_loop: bool, lazy: bool = True):
    sc = validate(copy.deepcopy(doc))
    system, _ = build(sc)
    assert attach(system, "compiled") == "compiled"
    tape = _Tape(lazy)
    integrator = Integrator(system, solver_options(sc), recorder=tape)
    integrator.compiled_loop = compiled_loop
    return integrator.run(sc.run.t_end_s), tape.items


def _same(a, b):
    assert len(a) == len(b)
    for p, q in zip(a, b):
        assert p[0] == q[0] and len(p) == len(q), (p[:2], q[:2])
        for u, v in zip(p[1:], q[1:]):
            if isinstance(u, np.ndarray):
                np.testing.assert_array_equal(u, v, err_msg=f"{p[0]} at t = {p[1]}")
            elif isinstance(u, dict) and u and isinstance(next(iter(u.values())), np.ndarray):
                assert u.keys() == v.keys()
                for k in u:
                    np.testing.assert_array_equal(u[k], v[k])
            else:
                assert u == v, (p[:2], u, v)


@pytest.mark.parametrize("name", list(CASES))
def test_a_recorder_gets_the_same_samples_from_the_compiled_loop(name):
    doc, min_share, reached = CASES[name]
    fast, got = _recorded(doc, True)
    slow, want = _recorded(doc, False)
    assert fast.status == slow.status == "complete", (fast.reason, slow.reason)
    # the compiled loop did take the steps it can although a recorder listens
    assert fast.counters["compiled_loop_steps"] >= min_share * fast.counters["steps"], fast.counters
    assert slow.counters["compiled_loop_steps"] == 0
    for key in ("steps", "rejected", "events", "kinks_inside_steps"):
        assert fast.counters[key] == slow.counters[key], key
    _same(got, want)
    kinds = {item[3] for item in got if item[0] == "event"}
    assert reached <= kinds, reached - kinds
    if min_share > 0:  # the modes changed inside compiled calls, so the replay had something to do
        assert sum(item[0] == "sample" for item in got) > fast.counters["steps"]


def test_plain_samples_too():
    """A recorder that does not read energies on receipt gets plain samples (energies computed when sent),
    the same from both loops."""
    doc = CASES["aar freight to standstill"][0]
    doc = copy.deepcopy(doc)
    doc["run"]["t_end_s"] = min(doc["run"]["t_end_s"], 8.0)
    fast, got = _recorded(doc, True, lazy=False)
    slow, want = _recorded(doc, False, lazy=False)
    assert fast.counters["compiled_loop_steps"] > 0
    _same(got, want)


def test_a_run_stopped_inside_a_compiled_call_keeps_its_samples_in_time_order():
    """An event of a compiled call that stops the run (here: more than ``max_events``) is logged during the
    replay, after the samples before it: the run ends incomplete with those samples, in time order, and
    no sample from the call's start after them."""
    sc = validate(copy.deepcopy(CASES["aar freight to standstill"][0]))
    system, _ = build(sc)
    attach(system, "compiled")
    tape = _Tape(True)
    opt = dataclasses.replace(solver_options(sc), max_events=300)
    integrator = Integrator(system, opt, recorder=tape)
    result = integrator.run(sc.run.t_end_s)
    assert result.status == "incomplete" and "more than 300 events" in result.reason, result.reason
    assert result.counters["compiled_loop_steps"] > 0
    times = [item[1] for item in tape.items if item[0] == "sample"]
    assert np.all(np.diff(times) >= 0)
    assert sum(item[0] == "event" for item in tape.items) == 301
