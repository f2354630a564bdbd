"""Scenario in, results out: the public entry point of the engine."""
from __future__ import annotations

import importlib.metadata as md
from functools import lru_cache

import numpy as np

from .builder import BuildInfo, build
from .forces.assemble import brake_level_of
from .kernel import KernelUnavailable, attach
from .integrator import Integrator, RunResult, SolverOptions
from .recorder import NullRecorder, Recorder, RunMeta
from .scenario import Scenario, ScenarioError
from .system import TrainSystem


def _versions() -> dict:
    return dict(_installed_versions())  # (a copy: the caller's metadata may be changed)


@lru_cache(maxsize=1)
def _installed_versions() -> tuple:
    """The versions of the packages a run's metadata names, read once per process (reading the installed
    metadata costs about 10 ms, 8 % of a PB2 run)."""
    out = {}
    for pkg in ("drawbar", "numpy", "scipy", "pandas", "mcap", "rerun-sdk"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return tuple(out.items())


def solver_options(sc: Scenario, rtol_factor: float = 1.0) -> SolverOptions:
    return SolverOptions(rtol=sc.solver.rtol * rtol_factor, max_step_s=sc.solver.max_step_s,
                         event_tol_s=sc.solver.event_tol_s)


def simulate(sc: Scenario, text: str = "", recorder: Recorder | None = None, progress=None,
             rtol_factor: float = 1.0) -> tuple[RunResult, TrainSystem, BuildInfo]:
    """Build the train of scenario ``sc`` and integrate it over ``run.t_end_s``."""
    system, info = build(sc)
    try:
        path = attach(system, sc.solver.kernel)
    except KernelUnavailable as exc:
        raise ScenarioError([("solver.kernel", str(exc))]) from None
    rec = recorder or NullRecorder()
    rec.start(RunMeta(
        scenario_name=sc.scenario.name, scenario_text=text, body_names=system.body_names,
        body_lengths_m=info.lengths_m, body_masses_kg=system.mass,
        body_kinds=[b.vt.kind for b in info.bodies], connection_names=system.conns.names,
        connection_bodies=np.stack([system.front, system.rear], axis=1), t_end_s=sc.run.t_end_s,
        output_rate_hz=sc.run.output_rate_hz, versions=_versions(),
        connection_units=system.conns.scale.copy(),
        connection_slack_m=np.array([(c.slack_compression_m, c.slack_tension_m) for c in system.conns.specs],
                                    dtype=float).reshape(-1, 2),
        brake_level=brake_level_of(system.external, system.n),
    ))
    try:
        result = Integrator(system, solver_options(sc, rtol_factor), rec, progress).run(sc.run.t_end_s)
    except BaseException as exc:  # interrupted (Ctrl-C) or a programming error: mark the logs incomplete
        rec.finish("incomplete", f"run aborted: {type(exc).__name__}: {exc}")
        raise
    result.kernel = path
    rec.finish(result.status, result.reason)
    return result, system, info


def summary(result: RunResult, system: TrainSystem, sc: Scenario) -> dict:
    """The ``summary.json`` document (keys documented in docs/outputs.md)."""
    conns = []
    for j, name in enumerate(system.conns.names):
        st = result.stats[j]
        conns.append({
            "name": name,
            "index": j,
            "max_tension_N": st.max_tension_N,
            "t_max_tension_s": st.t_max_tension_s,
            "max_compression_N": st.max_compression_N,
            "t_max_compression_s": st.t_max_compression_s,
            "max_gear_travel_m": st.max_gear_travel_m,
            "stored_J": float(result.stored_J[j]),
            "dissipated_J": float(result.dissipated_J[j]),
        })
    x, v, _, _ = system.split(result.y)
    return {
        "scenario": sc.scenario.name,
        "kind": sc.scenario.kind,
        "status": result.status,
        "reason": result.reason,
        "t_end_s": result.t_end_s,
        "wall_s": result.wall_s,
        "solver": {"rtol": sc.solver.rtol, "max_step_s": sc.solver.max_step_s, "kernel": result.kernel,
                   **result.counters},
        "connections": conns,
        "energy": result.energy,
        "momentum": {"final_Ns": system.momentum(v), "initial_Ns": system.momentum(system.v0)},
        "final_speeds_mps": [float(s) for s in v],
        "events": [{"t_s": e.t, "kind": e.kind, "element": e.element, **e.values} for e in result.events],
        "versions": _versions(),
    }
