"""Kinks are not restarts (issue 13): the events of ``friction_real`` gears whose reset only relabels the
mode (returns onto a curve, bottoming, release from the stop) are located and logged without ending the
step (``Integrator._kinks_before``, compiled ``solver.kinks_before``).

Checked against the same run with every event ending its step (``Integrator.kinks_whole = False``) and
against a reference at a 100x tighter tolerance: the same events at the same instants (to the accuracy
of the error control), the same peaks, an energy balance that closes, and fewer steps; on both the
compiled loop and the Python loop.
"""
from __future__ import annotations

import copy
from collections import Counter

import numpy as np
import pytest

from drawbar.consists.builder import build
from drawbar.consists.integrator import Integrator
from drawbar.consists.kernel import attach
from drawbar.consists.run import solver_options
from drawbar.consists.scenario import validate
from tests.engine.test_kernel import aar_freight

KINKS = {"on_loading", "on_unloading", "bottoming", "solid_released"}


def _run(doc, kinks_whole: bool, compiled_loop: bool = True):
    sc = validate(copy.deepcopy(doc))
    system, _ = build(sc)
    assert attach(system, "compiled") == "compiled"
    integrator = Integrator(system, solver_options(sc))
    integrator.kinks_whole = kinks_whole
    integrator.compiled_loop = compiled_loop
    result = integrator.run(sc.run.t_end_s)
    assert result.status == "complete", result.reason
    return result


def _peaks(result):
    return np.array([[s.max_compression_N, s.max_tension_N] for s in result.stats])


@pytest.mark.parametrize("compiled_loop", [True, False])
def test_kinks_inside_steps_keep_the_events_and_peaks_and_save_steps(compiled_loop):
    doc = aar_freight()
    kept, restarted = _run(doc, True, compiled_loop), _run(doc, False, compiled_loop)
    n_kinks = sum(e.kind in KINKS for e in kept.events)
    assert n_kinks > 100
    # nearly every kink stayed inside its step, and none did with the option off
    assert kept.counters["kinks_inside_steps"] >= 0.8 * n_kinks, kept.counters
    assert restarted.counters["kinks_inside_steps"] == 0
    assert kept.counters["steps"] < 0.9 * restarted.counters["steps"], (kept.counters, restarted.counters)
    # the same events: per kind within 2 % (a step ends elsewhere, so a marginal event may come or go)
    a, b = Counter(e.kind for e in kept.events), Counter(e.kind for e in restarted.events)
    assert set(a) == set(b)
    for kind in b:
        assert abs(a[kind] - b[kind]) <= max(2, 0.02 * b[kind]), (kind, a[kind], b[kind])
    # ... at the same instants, to the accuracy of the error control: against a reference at a 100x
    # tighter tolerance (every event ending its step), the kinks' times over the first 5 s are no more
    # than 4x further off than those of the run that restarts at every event
    tight = copy.deepcopy(doc)
    tight.setdefault("solver", {})["rtol"] = doc["solver"]["rtol"] / 100
    ref = _run(tight, False, compiled_loop)
    index = {}
    for e in ref.events:
        index.setdefault((e.element, e.kind), []).append(e.t)

    def off(r):
        return np.median([min(abs(t - e.t) for t in index.get((e.element, e.kind), [np.inf]))
                          for e in r.events if e.kind in KINKS and e.t < 5.0])

    assert off(kept) < 4 * off(restarted) + 1e-9 and off(kept) < 1e-4, (off(kept), off(restarted))
    pr = _peaks(ref)
    for r in (kept, restarted):
        assert np.max(np.abs(_peaks(r) - pr)) < 1e-3 * pr.max()
    # the same peaks as each other, and an energy balance that closes in both
    pa, pb = _peaks(kept), _peaks(restarted)
    assert np.max(np.abs(pa - pb)) < 1e-3 * pb.max()
    for r in (kept, restarted):
        e = r.energy
        assert abs(e["balance_error_J"]) < 1e-6 * e["initial_kinetic_J"], e
    # every event is logged in time order, kinks inside a step included
    t = np.array([e.t for e in kept.events])
    assert np.all(np.diff(t) >= -1e-12)


@pytest.mark.parametrize("compiled_loop", [True, False])
def test_an_event_located_among_the_other_events_is_not_located_again(compiled_loop):
    """Where no kink crossed before a step's earliest other event, the location among those events is the
    step's (``Integrator.locate_once``): against the old way, which located the step again over every
    candidate, the same events at the same instants (to the event tolerance) and the same peaks, for
    fewer evaluations."""
    doc = aar_freight()
    runs = {}
    for once in (True, False):
        Integrator.locate_once = once
        try:
            runs[once] = _run(doc, True, compiled_loop)
        finally:
            Integrator.locate_once = True
    a, b = runs[True], runs[False]
    assert a.counters["evaluations"] < b.counters["evaluations"], (a.counters, b.counters)
    assert [(e.element, e.kind) for e in a.events] == [(e.element, e.kind) for e in b.events]
    tol = solver_options(validate(copy.deepcopy(doc))).event_tol_s
    assert np.max(np.abs(np.array([e.t for e in a.events]) - np.array([e.t for e in b.events]))) < 100 * tol
    pa, pb = _peaks(a), _peaks(b)
    assert np.max(np.abs(pa - pb)) < 1e-6 * pb.max()
    for r in (a, b):
        assert abs(r.energy["balance_error_J"]) < 1e-6 * r.energy["initial_kinetic_J"], r.energy
