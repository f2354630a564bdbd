"""Cold compile time of the compiled kernel, against a fixed compile workload timed in the same process.

    .venv/bin/python -m bench.compile_time             # about 3 to 5 minutes: everything compiles afresh
    .venv/bin/python -m bench.compile_time --json compile.json

A fresh process with an empty numba cache (a temporary ``NUMBA_CACHE_DIR``) first compiles two reference
functions that are not the project's (a function making 40 calls with a tuple of 60 arrays, and the
same calls with one ``StructRef`` of 60 arrays: numba passes a tuple by value, the reason for
``consists/kernel/params.py``), then runs ``consists.kernel.warm_up()``, which compiles every function
the engine uses. The figures are seconds and ratios to the reference compiles of the same process, so
that a slow spell of the machine shows in both. numba's code generator is timed per compiled function
and per stage (LLVM's function passes, its module passes after linking the callees, machine code), by
wrapping three of its internal methods: those figures are absent if numba renames them.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
N_ARRAYS, N_CALLS = 60, 40


def _reference_compiles() -> dict:
    """Seconds to compile the tuple and the StructRef variants of the reference workload."""
    import numpy as np
    from numba import njit, types
    from numba.experimental import structref

    class RefType(types.StructRef):
        def preprocess_fields(self, fields):
            return tuple((name, types.unliteral(typ)) for name, typ in fields)

    structref.register(RefType)

    class Ref(structref.StructRefProxy):
        pass

    names = [f"a{i}" for i in range(N_ARRAYS)]
    structref.define_proxy(Ref, RefType, names)
    arrays = [np.ones(3) for _ in names]
    out = {}
    for tag, value, read in (("tuple", tuple(arrays), f"P[0][0] + P[{N_ARRAYS - 1}][0]"),
                             ("structref", Ref(*arrays), f"P.a0[0] + P.a{N_ARRAYS - 1}[0]")):
        ns: dict = {}
        exec(f"def g(P, i):\n    return {read} + i\n", ns)
        g = njit(ns["g"])
        calls = "".join(f"    if x > {k}:\n        s += g(P, {k})\n" for k in range(N_CALLS))
        exec(f"def f(P, x):\n    s = 0.0\n{calls}    return s\n", {"g": g}, ns)
        f = njit(ns["f"])
        t0 = time.perf_counter()
        f(value, 1.0)
        out[f"reference_{tag}_s"] = time.perf_counter() - t0
    return out


def _stage_timers():
    """Per compiled function: seconds in LLVM's function passes, module passes and machine code."""
    times = defaultdict(lambda: [0.0, 0.0, 0.0])
    try:
        from numba.core import codegen
        wraps = ((codegen.CPUCodeLibrary, "_optimize_functions", 0),
                 (codegen.CPUCodeLibrary, "_optimize_final_module", 1),
                 (codegen.JITCodeLibrary, "_finalize_specific", 2))
        for cls, name, k in wraps:
            original = getattr(cls, name)

            def timed(self, *args, _original=original, _k=k):
                t0 = time.perf_counter()
                try:
                    return _original(self, *args)
                finally:
                    times[self.name][_k] += time.perf_counter() - t0

            setattr(cls, name, timed)
    except (ImportError, AttributeError):
        return None
    return times


def child() -> None:
    """In the fresh process: the reference compiles, then the kernel's, as JSON on stdout."""
    figures = _reference_compiles()
    times = _stage_timers()
    from drawbar.consists.kernel import warm_up

    t0 = time.perf_counter()
    warm_up()
    figures["kernel_cold_compile_s"] = time.perf_counter() - t0
    if times is not None:
        figures["llvm_s"] = {stage: sum(v[k] for v in times.values())
                             for k, stage in enumerate(("function_passes", "module_passes", "machine_code"))}
        top = sorted(times.items(), key=lambda kv: -sum(kv[1]))[:8]
        figures["llvm_top_functions_s"] = {name: round(sum(v), 2) for name, v in top}
        figures["compiled_functions"] = len(times)
    print(json.dumps(figures))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="write the figures there too")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child()
        return 0
    with tempfile.TemporaryDirectory(prefix="drawbar-cold-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "OPENBLAS_NUM_THREADS": "1"}
        run = subprocess.run([sys.executable, "-m", "bench.compile_time", "--child"], cwd=ROOT, env=env,
                             capture_output=True, text=True)
    if run.returncode != 0:
        sys.stderr.write(run.stderr)
        return run.returncode
    figures = json.loads(run.stdout.strip().splitlines()[-1])
    ref = figures["reference_tuple_s"]
    figures["kernel_vs_reference_tuple"] = figures["kernel_cold_compile_s"] / ref
    figures["reference_tuple_vs_structref"] = ref / figures["reference_structref_s"]
    print(f"kernel cold compile: {figures['kernel_cold_compile_s']:.1f} s "
          f"= {figures['kernel_vs_reference_tuple']:.1f} x the reference compile ({ref:.2f} s: "
          f"{N_CALLS} calls with a tuple of {N_ARRAYS} arrays)")
    print(f"reference with one StructRef instead of the tuple: {figures['reference_structref_s']:.2f} s "
          f"(the tuple {figures['reference_tuple_vs_structref']:.1f} x slower to compile)")
    if "llvm_s" in figures:
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in figures["llvm_s"].items())
        print(f"LLVM over {figures['compiled_functions']} compiled functions: {stages}")
        print("largest: " + ", ".join(f"{k} {v:.1f} s" for k, v in figures["llvm_top_functions_s"].items()))
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
