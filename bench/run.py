"""Benchmarks PB1..PB4 (issue 8), PB5 (issue 12, scaling with train length), PB6 (issue 19, PB1 with the
pneumatic brake pipe), CRASH (issue 13, the crash cases and unlike gears in series against PB1's cost
per vehicle-second) and ANCHOR (issue 13, against a fixed-step loop): each prints wall time, simulated time, real-time factor, peak memory,
the ratio against a baseline run in the same process, and the accuracy figure (change of the peak
coupler force against the same run at a 10x tighter tolerance).

    python -m bench.run            # full sizes (minutes)
    python -m bench.run --quick    # tiny sizes: proves the benchmarks run (CI smoke), figures meaningless
    python -m bench.run --only PB1,PB3 --json out.json

Each benchmark runs in a subprocess of its own, so that its peak RSS is its own; its baseline runs in
that same subprocess.
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the drawbar CLI does (service/cli.py)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


# --- scenarios ---------------------------------------------------------------------------------------
def pb1_doc(quick: bool) -> dict:
    """2 locomotives + 150 wagons, real-characteristic friction gears with slack, emergency braking from
    60 km/h with brake propagation, to standstill (based on examples/freight_emergency_braking.toml)."""
    doc = tomllib.loads((ROOT / "examples" / "freight_emergency_braking.toml").read_text())
    n_wagons = 10 if quick else 150
    doc["scenario"]["name"] = f"PB1 freight emergency braking, 2 locos + {n_wagons} wagons"
    for vt in doc["vehicles"].values():
        vt["gear"] = "aar-standard-friction"
    c = doc["consists"][0]
    c["vehicles"] = [{"type": "loco", "count": 2}, {"type": "wagon", "count": n_wagons}]
    c["slack_m"] = 0.0119
    doc["run"]["t_end_s"] = 3.0 if quick else 45.0
    doc["run"]["output_rate_hz"] = 100.0
    return doc


def pb2_doc(quick: bool) -> dict:
    doc = tomllib.loads((ROOT / "examples" / "en15227_s1_identical_units.toml").read_text())
    doc["run"]["t_end_s"] = 0.2 if quick else 1.5
    return doc


# --- measurement helpers -----------------------------------------------------------------------------
def _run(doc: dict, rtol_factor: float = 1.0, recorder=None, kernel: str | None = None):
    from drawbar.consists.run import simulate
    from drawbar.consists.scenario import validate

    if kernel is not None:
        doc = copy.deepcopy(doc)
        doc.setdefault("solver", {})["kernel"] = kernel
    sc = validate(doc)
    t0 = time.perf_counter()
    result, system, _ = simulate(sc, json.dumps(doc), recorder, rtol_factor=rtol_factor)
    wall = time.perf_counter() - t0
    if result.status != "complete":
        raise RuntimeError(f"{doc['scenario']['name']}: {result.reason}")
    return result, system, wall


def _best(doc: dict, repeat: int = 2):
    """``_run`` ``repeat`` times: the last result and the shortest wall time. The first full-size run of
    a process was measured up to 30 % slower than the next identical one (PB2, same steps), so a single
    run would bias whichever variant is timed first."""
    walls = []
    for _ in range(repeat):
        result, system, wall = _run(doc)
        walls.append(wall)
    return result, system, min(walls)


def _peak(result) -> float:
    return max(max(s.max_compression_N, s.max_tension_N) for s in result.stats)


def _accuracy(doc, result) -> dict:
    """Change at a 10x tighter tolerance, in %: of the train's peak coupler force (the figure the
    target is about), and the worst change of any connection's own peak (those above 1 % of the
    train's peak)."""
    tight, _, _ = _run(doc, rtol_factor=0.1)
    a = np.array([[s.max_compression_N, s.max_tension_N] for s in result.stats])
    b = np.array([[s.max_compression_N, s.max_tension_N] for s in tight.stats])
    big = b > 0.01 * b.max()
    rel = np.abs(a[big] - b[big]) / b[big]
    return {"peak_force_change_pct": float(100 * abs(a.max() - b.max()) / b.max()),
            "worst_connection_peak_change_pct": float(100 * rel.max())}


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class _EagerModel:
    """The same train model as a plain ODE right-hand side for ``scipy.integrate.solve_ivp``: no event
    location, modes switched eagerly inside the right-hand side when a guard is found positive. The
    evaluation is the engine's own (numpy reference, or compiled when the system has its kernel)."""

    def __init__(self, system):
        self.sys = system

    def __call__(self, t, y):
        dy, aux = self.sys.evaluate(t, y)
        g = self.sys.guards(aux)
        fired = np.flatnonzero(g > 0)
        if fired.size:
            for flat in fired:
                self.sys.reset(int(flat), aux)
            dy, aux = self.sys.evaluate(t, y)
        return dy


def baseline_solve_ivp(doc: dict, t_end: float, compiled: bool = False) -> float:
    """Wall time of RK45 (scipy) on the same model over ``t_end`` s, with the numpy reference evaluation
    or (``compiled``) the compiled one."""
    from scipy.integrate import solve_ivp

    from drawbar.consists.builder import build
    from drawbar.consists.kernel import attach
    from drawbar.consists.scenario import validate

    sc = validate(doc)
    system, _ = build(sc)
    attach(system, "compiled" if compiled else "reference")
    y0 = system.initial_y()
    fun = _EagerModel(system)
    t0 = time.perf_counter()
    sol = solve_ivp(fun, (0.0, t_end), y0, method="RK45", rtol=sc.solver.rtol, atol=1e-8)
    wall = time.perf_counter() - t0
    if not sol.success:
        raise RuntimeError(f"baseline failed: {sol.message}")
    return wall


# --- benchmarks ----------------------------------------------------------------------------------------
def _baselines(doc: dict, t_base: float, wall_short: float) -> dict:
    """solve_ivp over ``t_base`` s with either evaluation (the shortest of 2 runs with the numpy one, of 3
    with the compiled one: a single run swung 2x between bench runs, as the engine's best of 2 does not),
    and the engine's ratios against them."""
    out = {}
    for tag, compiled in (("numpy", False), ("compiled", True)):
        b = min(baseline_solve_ivp(doc, t_base, compiled) for _ in range(3 if compiled else 2))
        out[f"baseline_{tag}_rhs_wall_s"] = b
        out[f"speedup_vs_{tag}_rhs_same_interval"] = b / wall_short
    return out


def _both_paths(doc: dict):
    """The run on the default (compiled) path, and the figures of the same run on the numpy path."""
    result, system, wall = _best(doc)
    ref, _, wall_ref = _run(doc, kernel="reference")
    figures = {"kernel": result.kernel, "reference_path_wall_s": wall_ref, "compiled_vs_reference": wall_ref / wall,
               "reference_path_peak_change_pct": 100 * abs(_peak(ref) - _peak(result)) / _peak(ref)}
    return result, system, wall, figures


def _loops(doc: dict, result, wall: float) -> dict:
    """The same run with every step driven from Python (``Integrator.compiled_loop`` off), in this
    process: the compiled loop's speed-up, the share of steps it took, and that it changed nothing."""
    from drawbar.consists.integrator import Integrator

    Integrator.compiled_loop = False
    try:
        slow, _, wall_slow = _best(doc)
    finally:
        Integrator.compiled_loop = True
    same = (len(slow.events) == len(result.events) and all(a == b for a, b in zip(slow.stats, result.stats)))
    return {"python_loop_wall_s": wall_slow, "compiled_loop_speedup": wall_slow / wall,
            "compiled_loop_steps_share": result.counters["compiled_loop_steps"] / max(result.counters["steps"], 1),
            "python_loop_same_events_and_peaks": bool(same)}


def _kinks(doc: dict, result, wall: float) -> dict:
    """The same run with every event ending its step (``Integrator.kinks_whole`` off), in this process:
    what keeping the kinks inside their steps saves."""
    from drawbar.consists.integrator import Integrator

    Integrator.kinks_whole = False
    try:
        restart, _, wall_restart = _best(doc)
    finally:
        Integrator.kinks_whole = True
    return {"kinks_restart_wall_s": wall_restart, "kinks_inside_speedup": wall_restart / wall,
            "kinks_inside_steps": result.counters["kinks_inside_steps"],
            "kinks_restart_steps": restart.counters["steps"], "kinks_restart_evaluations": restart.counters["evaluations"],
            "kinks_restart_peak_change_pct": 100 * abs(_peak(restart) - _peak(result)) / _peak(restart)}


def _counts(result) -> dict:
    return {"events": len(result.events), "steps": result.counters["steps"],
            "evaluations": result.counters["evaluations"]}


def bench_pb1(quick: bool) -> dict:
    doc = pb1_doc(quick)
    _run(pb1_doc(True))  # a short run of the same kind first: first-use costs of this process out of the timing
    result, system, wall, paths = _both_paths(doc)
    loops = _loops(doc, result, wall)
    kinks = _kinks(doc, result, wall)
    t_base = 0.5 if quick else 2.0
    short = copy.deepcopy(doc)
    short["run"]["t_end_s"] = t_base
    _, _, wall_short = _best(short, 3)  # the engine over the baseline's interval, for a like-for-like ratio
    base = _baselines(doc, t_base, wall_short)
    v = system.split(result.y)[1]
    return {
        "name": "PB1 freight braking", "vehicles": system.n, "wall_s": wall, "sim_s": result.t_end_s,
        "rtf": result.t_end_s / wall, **paths, **loops, **kinks,
        "baseline": f"solve_ivp RK45, no events, first {t_base} s", "baseline_wall_s": base["baseline_numpy_rhs_wall_s"],
        "speedup_per_sim_s": (base["baseline_numpy_rhs_wall_s"] / t_base) / (wall / result.t_end_s),
        "speedup_per_sim_s_vs_compiled_rhs": (base["baseline_compiled_rhs_wall_s"] / t_base) / (wall / result.t_end_s),
        "engine_wall_same_interval_s": wall_short, **base, **_counts(result),
        "max_final_speed_mps": float(np.max(np.abs(v))),
        **_accuracy(doc, result), "peak_rss_mb": _rss_mb(),
    }


def bench_pb2(quick: bool) -> dict:
    doc = pb2_doc(quick)
    _run(pb2_doc(True))  # first-use costs of this process out of the timing
    result, system, wall, paths = _both_paths(doc)
    loops = _loops(doc, result, wall)
    kinks = _kinks(doc, result, wall)
    t_base = result.t_end_s
    base = _baselines(doc, t_base, wall)
    return {
        "name": "PB2 crash (EN 15227 s1 preset)", "vehicles": system.n, "wall_s": wall, "sim_s": result.t_end_s,
        "rtf": result.t_end_s / wall, **paths, **loops, **kinks,
        "baseline": f"solve_ivp RK45, no events, {t_base} s", "baseline_wall_s": base["baseline_numpy_rhs_wall_s"],
        "speedup_per_sim_s": base["baseline_numpy_rhs_wall_s"] / wall, **base, **_counts(result),
        **_accuracy(doc, result), "peak_rss_mb": _rss_mb(),
    }


def bench_pb3(quick: bool) -> dict:
    from drawbar.consists.integrator import Integrator
    from drawbar.consists.recorder import MultiRecorder
    from drawbar.logs.mcap_writer import McapRecorder
    from drawbar.logs.rerun_writer import RerunRecorder

    doc = pb1_doc(quick)
    result0, system, wall0 = _run(doc)
    with tempfile.TemporaryDirectory() as tmp:
        rec = MultiRecorder([McapRecorder(Path(tmp) / "run.mcap", output_rate_hz=100.0),
                             RerunRecorder(Path(tmp) / "run.rrd", output_rate_hz=100.0)])
        result1, _, wall1 = _run(doc, recorder=rec)
        sizes = {p.name: p.stat().st_size / 1e6 for p in Path(tmp).iterdir()}
        # the same with every step driven from Python (before the compiled loop wrote the samples, a
        # recorder made every run take this path)
        Integrator.compiled_loop = False
        try:
            rec = MultiRecorder([McapRecorder(Path(tmp) / "slow.mcap", output_rate_hz=100.0),
                                 RerunRecorder(Path(tmp) / "slow.rrd", output_rate_hz=100.0)])
            _, _, wall_slow = _run(doc, recorder=rec)
        finally:
            Integrator.compiled_loop = True
    return {
        "name": "PB3 outputs (MCAP + Rerun at 100 Hz)", "vehicles": system.n, "wall_s": wall1,
        "sim_s": result1.t_end_s, "rtf": result1.t_end_s / wall1, "baseline": "PB1 without outputs",
        "baseline_wall_s": wall0, "outputs_added_pct": 100 * (wall1 - wall0) / wall0,
        "python_loop_wall_s": wall_slow, "compiled_loop_speedup": wall_slow / wall1,
        "compiled_loop_steps_share": result1.counters["compiled_loop_steps"] / max(result1.counters["steps"], 1),
        "file_mb": sizes, "peak_force_change_pct": 100 * abs(_peak(result1) - _peak(result0)) / _peak(result0),
        "peak_rss_mb": _rss_mb(),
    }


def bench_pb4(quick: bool) -> dict:
    from drawbar.service.sweep import run_sweep

    base = pb2_doc(True)  # each point a short collision run
    n = 8 if quick else 200
    speeds = list(np.linspace(20.0, 40.0, n))
    spec = {"name": "PB4", "base": base, "mode": "list",
            "axes": [{"path": "consists[1].speed_kmh", "values": speeds}]}
    if not any("speed_kmh" in c for c in base["consists"][1:2]):
        spec["axes"][0]["path"] = "consists[0].speed_kmh"
    from drawbar.service.sweep import _Cluster

    out = {}
    for workers in (1, 2):
        cluster = _Cluster(None, workers)  # started and warmed up outside the timing
        try:
            cluster.client.wait_for_workers(workers)
            cluster.client.run(lambda: __import__("drawbar.consists.kernel").consists.kernel.warm_up())
            t0 = time.perf_counter()
            table = run_sweep(spec, client=cluster.client)
            wall = time.perf_counter() - t0
        finally:
            cluster.close()
        failed = int((table["status"] != "complete").sum())
        out[workers] = (wall, failed)
    return {
        "name": f"PB4 sweep ({n} points of a PB2-type run)", "wall_s": out[2][0], "baseline": "1 worker",
        "baseline_wall_s": out[1][0], "throughput_ratio_2_vs_1": out[1][0] / out[2][0],
        "points": n, "failed_points": out[1][1] + out[2][1], "peak_rss_mb": _rss_mb(),
    }


def scaling_doc(n_wagons: int) -> dict:
    """The PB1 train with ``n_wagons`` wagons, run to standstill: the brake signal reaches the rear after
    length / 274 m/s, and the last car stops some 35 s later."""
    doc = pb1_doc(False)
    doc["consists"][0]["vehicles"][1]["count"] = n_wagons
    doc["scenario"]["name"] = f"PB5 scaling, 2 locos + {n_wagons} wagons"
    length = 2 * 35.22 + n_wagons * 17.066
    doc["run"]["t_end_s"] = float(np.ceil(45.0 + length / 274.0))
    return doc


def bench_pb5(quick: bool) -> dict:
    """Cost per vehicle per simulated second and events per vehicle against train length, to standstill
    (issue 12: roughly constant events per vehicle, cost per vehicle-second within 2x from 100 to 800)."""
    sizes = (10, 20, 40) if quick else (50, 100, 200, 400, 800)
    rows = []
    for n_w in sizes:
        doc = scaling_doc(n_w)
        if quick:
            doc["run"]["t_end_s"] = 40.0
        cpu0 = time.process_time()
        result, system, wall = _run(doc)
        cpu = time.process_time() - cpu0  # this process's CPU time: less sensitive to the other core's load
        v = system.split(result.y)[1]
        ev = result.events
        rows.append({"wagons": n_w, "vehicles": system.n, "sim_s": result.t_end_s, "wall_s": wall, "cpu_s": cpu,
                     "rtf": result.t_end_s / wall, "events": len(ev),
                     "events_per_vehicle": len(ev) / system.n,
                     "hold_slip_events": sum(e.kind in ("brake_hold", "brake_slip", "brake_reversal") for e in ev),
                     "rejected": result.counters["rejected"],
                     "us_per_vehicle_sim_s": 1e6 * wall / (system.n * result.t_end_s),
                     "cpu_us_per_vehicle_sim_s": 1e6 * cpu / (system.n * result.t_end_s),
                     "max_final_speed_mps": float(np.max(np.abs(v)))})
    ref = rows[1] if len(rows) > 1 else rows[0]  # the baseline: the second size, in this same process
    for r in rows:
        r["cost_ratio_vs_baseline"] = r["us_per_vehicle_sim_s"] / ref["us_per_vehicle_sim_s"]
        r["cpu_cost_ratio_vs_baseline"] = r["cpu_us_per_vehicle_sim_s"] / ref["cpu_us_per_vehicle_sim_s"]
        r["events_per_vehicle_ratio_vs_baseline"] = r["events_per_vehicle"] / ref["events_per_vehicle"]
    return {"name": "PB5 scaling (PB1 train to standstill)", "baseline": f"{ref['wagons']} wagons", "rows": rows,
            "peak_rss_mb": _rss_mb()}


def bench_pb6(quick: bool) -> dict:
    """PB1 with the pneumatic brake pipe (issue 19) against PB1 with the fixed-speed pipe, both compiled,
    in this process: the pipe's air (a cell per vehicle, its valves and distributors) should cost at
    most 2x."""
    doc = pb1_doc(quick)
    doc["scenario"]["name"] = doc["scenario"]["name"].replace("PB1", "PB6") + ", pneumatic brake pipe"
    air = copy.deepcopy(doc)
    air["forces"]["brake_pipes"][0]["model"] = "pneumatic"
    fixed, _, wall_fixed = _run(doc, kernel="compiled")
    result, system, wall = _run(air, kernel="compiled")
    kinds: dict = {}
    for e in result.events:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    return {
        "name": "PB6 PB1 with the pneumatic brake pipe", "vehicles": system.n, "states": system.ny,
        "wall_s": wall, "sim_s": result.t_end_s, "rtf": result.t_end_s / wall,
        "baseline": "PB1, fixed-speed pipe, compiled", "baseline_wall_s": wall_fixed,
        "cost_ratio": wall / wall_fixed, **_counts(result), "baseline_events": len(fixed.events),
        "pipe_events": sum(v for k, v in kinds.items() if k.startswith(("vent", "distributor"))),
        **_accuracy(air, result), "peak_rss_mb": _rss_mb(),
    }


def _example(name: str) -> dict:
    return tomllib.loads((ROOT / "examples" / name).read_text())


def crash_docs(quick: bool) -> dict:
    """The crash presets and the PB1 train with unlike gears at the loco-wagon interfaces (a ``series``
    each): real gears of two kinds, and a real gear against the wagons' theoretical gears, which lock."""
    docs = {name: _example(f"{name}.toml") for name in
            ("en15227_s1_identical_units", "en15227_s2_80t_wagon", "en15227_s3_15t_obstacle")}
    unlike = pb1_doc(quick)
    unlike["vehicles"]["loco"]["gear"] = "tf880-class"
    docs["PB1 train, TF-880 locos"] = unlike
    lockable = pb1_doc(quick)
    lockable["vehicles"]["wagon"]["gear"] = "mt2-theoretical"
    docs["PB1 train, MT-2 theoretical wagons"] = lockable
    if quick:
        for d in docs.values():
            d["run"]["t_end_s"] = min(d["run"]["t_end_s"], 0.2)
    return docs


def bench_crash(quick: bool) -> dict:
    """The crash cases and freight trains with unlike gears in series (issue 13: all on the compiled path,
    within 2x of PB1's cost per vehicle per simulated second): each one's cost per vehicle-second as a
    ratio to PB1's, measured in this process."""
    _run(pb1_doc(True))  # first-use costs of this process out of the timing
    pb1, system, wall = _best(pb1_doc(quick))
    base = 1e6 * wall / (system.n * pb1.t_end_s)
    rows = []
    for name, doc in crash_docs(quick).items():
        # a crash preset runs in tens of milliseconds: the best of 7 (of 2 for the trains), so that one slow
        # spell of the machine does not set its ratio
        result, system, wall = _best(doc, 7 if name.startswith("en15227") else 2)
        cost = 1e6 * wall / (system.n * result.t_end_s)
        rows.append({"case": name, "kernel": result.kernel, "vehicles": system.n, "sim_s": result.t_end_s,
                     "wall_s": wall, "events": len(result.events), "us_per_vehicle_sim_s": cost,
                     "cost_ratio_vs_pb1": cost / base})
    return {"name": "CRASH crash cases and unlike gears in series, per vehicle-second", "baseline": "PB1",
            "baseline_us_per_vehicle_sim_s": base, "rows": rows, "peak_rss_mb": _rss_mb()}


def bench_anchor(quick: bool) -> dict:
    """Drawbar against the fixed-step anchor (bench/anchor.py): the PB1 chain with theoretical friction
    gears, semi-implicit Euler at dt 1e-4 s in numba; the goal is a cost ratio below 1 (issue 13)."""
    from bench.anchor import bench_anchor as run_pair

    return run_pair(10, 5.0) if quick else run_pair(150, 45.0)


BENCHES = {"PB1": bench_pb1, "PB2": bench_pb2, "PB3": bench_pb3, "PB4": bench_pb4, "PB5": bench_pb5,
           "PB6": bench_pb6, "CRASH": bench_crash, "ANCHOR": bench_anchor}


def _fmt(r: dict) -> str:
    keys = [k for k in r if k != "name"]
    parts = []
    for k in keys:
        v = r[k]
        if k == "rows":
            parts += [", ".join(f"{kk}={vv:.4g}" if isinstance(vv, float) else f"{kk}={vv}" for kk, vv in row.items())
                      for row in v]
            continue
        parts.append(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")
    return f"{r['name']}\n    " + "\n    ".join(parts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny sizes (CI smoke)")
    ap.add_argument("--only", default="PB1,PB2,PB3,PB4,PB5,PB6,CRASH,ANCHOR")
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        from drawbar.consists.kernel import warm_up

        load = warm_up()  # numba's cached machine code (compiled on the first run after a change)
        r = BENCHES[args.child](args.quick)
        r["kernel_load_s"] = load
        print(json.dumps(r))
        return 0
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"{platform.platform()}")
    results = []
    for name in args.only.split(","):
        cmd = [sys.executable, "-m", "bench.run", "--child", name] + (["--quick"] if args.quick else [])
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if p.returncode != 0:
            print(f"{name}: FAILED\n{p.stderr[-3000:]}")
            results.append({"name": name, "error": p.stderr[-3000:]})
            continue
        r = json.loads(p.stdout.strip().splitlines()[-1])
        results.append(r)
        print(_fmt(r), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 1 if any("error" in r for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
