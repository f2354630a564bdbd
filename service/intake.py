"""Accepting work for the service: a scenario document checked as the CLI checks it, then queued.

Routers call these and turn the results into responses; nothing here knows about HTTP.
"""
from __future__ import annotations

import logging

from drawbar.consists.scenario import ScenarioError, validate

from . import limits

log = logging.getLogger("drawbar.service")


def accept(data, settings):
    """``(scenario, system)`` of a scenario document, or :class:`ScenarioError` with every problem.

    The one validator of the CLI and the Python API (``consists.scenario.validate``: schema, ranges,
    vehicle cap), then the service limits (``limits.problems``), then the builder (``consists.builder.check``:
    what only an assembled train reveals)."""
    from drawbar.consists.builder import check

    try:
        sc = validate(data)
    except ScenarioError:
        raise
    except Exception as exc:  # noqa: BLE001  (a schema corner the engine does not report as ScenarioError)
        log.warning("scenario validation raised %s: %s", type(exc).__name__, exc)
        raise ScenarioError([("", f"the scenario is not valid ({type(exc).__name__}: {exc})")]) from None
    probs = limits.problems(sc, settings)
    if probs:
        raise ScenarioError(probs)
    system, _ = check(sc)
    return sc, system


def queue_run(sc, text: str, fmt: str, store, pool):
    """Queue accepted scenario ``sc`` (its source ``text`` in format ``fmt``); the new run record.
    The record is made only if the queue has room (:class:`worker.QueueFull` otherwise)."""
    return pool.submit(lambda: store.create_run(sc.scenario.name, sc.run.t_end_s, text, fmt))
