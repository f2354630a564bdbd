"""Deliberate bugs, one at a time, in a copy of the repository: which tests catch each one (issue 21).

    .venv/bin/python tests/mutations/run.py                 # every mutation, its own test files, committed code
    .venv/bin/python tests/mutations/run.py --physics       # every closed-form file for each mutation (slower)
    .venv/bin/python tests/mutations/run.py --only rotating_mass_dropped --worktree
    .venv/bin/python tests/mutations/run.py --list

The repository is copied to a temporary folder (``git archive HEAD``, or the working files with
``--worktree``); the package is laid out there as installed (``drawbar/`` with its subpackages) and put
first on ``sys.path``, so the copy's code is what the tests import and the repository itself is never
written to. Each mutation is a textual replacement that must match exactly once (else it is reported as
not applicable: the code it targets has changed). The copy is restored after each mutation.

By default the twin comparison (``tests/engine/test_kernel.py``) is left out, so the table says which
*physics* tests catch a bug; ``--with-twins`` adds it. Not part of the normal suite (pytest collects
``test_*.py`` only). Lives here because ``dev`` at the repository root is the developer script.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SUBPACKAGES = ("buffers", "crash", "consists", "logs", "service")  # pyproject.toml package-dir mapping
# every closed-form and physics file (--tests with these, or --wide for every physics folder)
PHYSICS = ["tests/engine/test_verification.py", "tests/engine/test_modal.py", "tests/engine/test_connections.py",
           "tests/cases/test_unguarded_closed_forms.py", "tests/cases/test_braking_closed_form.py",
           "tests/cases/test_forces_closed_form.py", "tests/cases/test_case_physics.py",
           "tests/buffers/test_friction_real.py", "tests/buffers/test_series.py", "tests/buffers/test_hydraulic.py",
           "tests/crash/test_elements.py"]
WIDE = ["tests/engine", "tests/cases", "tests/buffers", "tests/crash", "tests/integration/test_examples.py"]
TWINS = "tests/engine/test_kernel.py"


@dataclass(frozen=True)
class Edit:
    path: str
    old: str
    new: str


@dataclass(frozen=True)
class Mutation:
    name: str
    bug: str
    edits: tuple[Edit, ...]
    tests: tuple[str, ...]  # the files that should catch it (default selection; --tests/--wide widen it)


MUTATIONS = (
    # since issue 13 a model's force is written once (buffers/friction_theoretical.py), for both paths
    Mutation("kU_negated", "kU -> -kU in friction_theoretical (its one implementation)", (
        Edit("buffers/friction_theoretical.py", "f = (kU if m == UNLOADING else kL) * u",
             "f = (-kU if m == UNLOADING else kL) * u"),
    ), ("tests/engine/test_verification.py", "tests/cases/test_case_physics.py")),
    Mutation("rotating_mass_dropped", "rotating_mass_factor dropped in the builder", (
        Edit("consists/builder.py", "inertial = mass * (1 + np.array([b.vt.rotating_mass_factor for b in bodies]))",
             "inertial = mass * (1 + 0 * np.array([b.vt.rotating_mass_factor for b in bodies]))"),
    ), ("tests/cases/test_unguarded_closed_forms.py", "tests/cases/test_braking_closed_form.py", "tests/cases/test_forces_closed_form.py")),
    Mutation("incidence_row_short", "incidence matrix built one row short", (
        Edit("consists/system.py", "self.T[np.arange(self.m), self.front] = -1.0\n        self.T[np.arange(self.m), self.rear] = 1.0",
             "self.T[np.arange(self.m - 1), self.front[:-1]] = -1.0\n        self.T[np.arange(self.m - 1), self.rear[:-1]] = 1.0"),
    ), ("tests/engine/test_verification.py", "tests/engine/test_modal.py")),
    Mutation("crumple_dissipated_wrong_k", "crumple-zone `dissipated` using the wrong stiffness", (
        Edit("crash/crumple_zone.py", "return self.area(smax) - fmax**2 / (2 * self._k(smax))",
             "return self.area(smax) - fmax**2 / (2 * self.ku)"),
    ), ("tests/cases/test_unguarded_closed_forms.py", "tests/crash/test_elements.py")),
    Mutation("tension_slack_ignored", "tension slack ignored", (
        Edit("buffers/connection.py", "self.off_t = np.array([s.slack_tension_m for s in specs], dtype=float)",
             "self.off_t = np.array([0.0 * s.slack_tension_m for s in specs], dtype=float)"),
    ), ("tests/cases/test_unguarded_closed_forms.py", "tests/cases/test_case_physics.py", "tests/engine/test_connections.py")),
    Mutation("propagation_delay_skipped", "propagation delay skipped", (
        Edit("consists/forces/assemble.py", "t_arr = a.t_s if pipe.ecp else a.t_s + dist / speed", "t_arr = a.t_s"),
    ), ("tests/cases/test_unguarded_closed_forms.py", "tests/cases/test_braking_closed_form.py", "tests/cases/test_case_physics.py")),
    Mutation("service_at_emergency_speed", "service and release signals sent at the emergency speed", (
        Edit("consists/forces/assemble.py",
             'speed = pipe.emergency_propagation_mps if a.kind == "emergency" else pipe.service_propagation_mps',
             "speed = pipe.emergency_propagation_mps"),
    ), ("tests/cases/test_unguarded_closed_forms.py", "tests/cases/test_braking_closed_form.py")),
    # since 2026-12-21 the reference path and the mode selection put connection forces onto bodies by a
    # scatter (consists.constraints.body_forces), not through the incidence matrix, which now feeds modal only
    Mutation("body_forces_one_short", "connection forces onto bodies one connection short (the scatter)", (
        Edit("consists/constraints.py", "for j in range(S.size):  # every connection onto its two bodies",
             "for j in range(S.size - 1):  # every connection onto its two bodies"),
    ), ("tests/engine/test_verification.py", "tests/cases/test_braking_closed_form.py")),
    Mutation("stop_margin_lost", "a car coming to rest slides back without the slip guard's margin", (
        Edit("consists/system.py", "c = c + np.where(np.isin(ks, stops_here), fe.eps[ks], 0.0)", "c = c"),
    ), ("tests/cases/test_braking_closed_form.py",)),
    Mutation("flip_peak_wrong_side", "a flip's peak sample reads the buffer side's element on the draft side too", (
        Edit("consists/kernel/rhs.py", "i = buff_inst[j] if s > 0 else draft_inst[j]\n    off = off_c[j]",
             "i = buff_inst[j]\n    off = off_c[j]"),
    ), ("tests/engine/test_peak_samples.py", "tests/engine/test_verification.py")),
    Mutation("flip_peak_time_at_step_start", "a flip's peak is dated at the start of its step (compiled path)", (
        Edit("consists/kernel/solver.py", "        tq = t0 + th[q] * h\n", "        tq = t0 + 0.0 * th[q] * h\n"),
    ), ("tests/engine/test_peak_samples.py", "tests/engine/test_verification.py")),
    Mutation("solid_release_while_compressing", "a solid theoretical friction gear released while compressing", (
        Edit("buffers/friction_theoretical.py", "g0 = min(T - u, -w - W_EPS_MPS)", "g0 = T - u"),
    ), ("tests/engine/test_connections.py",)),
    Mutation("kink_reset_wrong_guard", "the compiled loop resets an element (a real friction gear's kink among them) as "
             "if its guard 0 fired", (
        Edit("consists/kernel/solver.py", "code = tree_reset(pf, inst, z, col, ev[8][inst],",
             "code = tree_reset(pf, inst, z, 0, ev[8][inst],"),
    ), ("tests/engine/test_compiled_loop.py", "tests/engine/test_verification.py")),
    # the mode selection is written once (consists/constraints.py), for the Python loop and the compiled unlocks
    Mutation("unlock_at_the_wrong_line", "the compiled loop's unlock resets a gear leaving at its unloading line as "
             "if it left at its loading line", (
        Edit("consists/kernel/solver.py", "                flats[nrel] = ik[inst, 3] + col",
             "                flats[nrel] = ik[inst, 3] + 1 - col"),
    ), ("tests/engine/test_compiled_loop.py", "tests/engine/test_verification.py")),
    Mutation("selection_link_forces_turned", "the mode selection's free accelerations take the connection forces with "
             "the wrong sign", (
        Edit("consists/constraints.py", "return minv * (F + body_forces(S, front, rear, F.size))",
             "return minv * (F - body_forces(S, front, rear, F.size))"),
    ), ("tests/engine/test_settle.py", "tests/engine/test_compiled_loop.py", "tests/engine/test_verification.py")),
    Mutation("kink_logged_at_step_end", "a kink kept inside a step is logged at the step's end, not at its instant", (
        Edit("consists/kernel/solver.py", "ev_t[n_ev], ev_j[n_ev], ev_code[n_ev] = te, conn[q], codes[q]",
             "ev_t[n_ev], ev_j[n_ev], ev_code[n_ev] = t + th_end * h, conn[q], codes[q]"),
    ), ("tests/engine/test_kinks_inside_steps.py",)),
    # the composites are written once, in the compiled tree (buffers/tree.py), for both paths
    Mutation("series_lock_snapped_back", "a locked series member's force snapped within 1e-8 of its bound, more "
             "than the mode selection's release margin (the bug of 2026-12-22)", (
        Edit("buffers/tree.py", "SNAP_RTOL = 1e-10", "SNAP_RTOL = 1e-8"),
    ), ("tests/engine/test_verification.py",)),
    Mutation("series_locked_member_moves", "a locked series member keeps moving (its stroke not frozen)", (
        Edit("buffers/tree.py", "    if ra:\n        return z[i, 1], ra, rb", "    if False:\n        return z[i, 1], ra, rb"),
    ), ("tests/engine/test_verification.py",)),
    # a recorder's samples from the compiled loop (consists/kernel/compiled.py: _replay, solver._row)
    Mutation("replay_samples_before_events", "the compiled loop's samples handed over before any of its events", (
        Edit("consists/kernel/compiled.py", "            upto(int(rec[6][r]))", "            upto(0)"),
    ), ("tests/engine/test_compiled_loop_samples.py",)),
    Mutation("replay_modes_not_applied", "the modes the compiled loop's events set not applied before their samples", (
        Edit("consists/kernel/compiled.py", "                    g.z[i - a] = zr[q, : g.z.shape[1]]",
             "                    pass"),
    ), ("tests/engine/test_compiled_loop_samples.py",)),
    Mutation("flip_samples_dropped", "no sample for a recorder where a flip raised a peak in a step without events", (
        Edit("consists/kernel/solver.py",
             "                    n_eval += flip_rows(raised, t, y, K, h, P, D, PD, tmp, rec, n_ev)\n            t, y, dy, out",
             "                    pass\n            t, y, dy, out"),
    ), ("tests/engine/test_compiled_loop_samples.py",)),
    # the train's constants as one compiled object (consists/kernel/params.py): never passed from Python to a
    # function compiled without numba's runtime
    Mutation("params_counted_from_python", "Python calls the evaluation compiled without the runtime itself", (
        Edit("consists/kernel/compiled.py", "from .rhs import evaluate_from_python, outputs, scratch",
             "from .rhs import evaluate_into as evaluate_from_python, outputs, scratch"),
    ), ("tests/engine/test_params.py",)),
    # a theoretical gear's lock applied by the compiled loop (consists/kernel/solver.py: relink, project_speeds)
    Mutation("compiled_lock_speeds_not_projected", "after a lock in the compiled loop the relative speeds are kept", (
        Edit("consists/kernel/solver.py", "        project_speeds(y[n:2 * n], rows, bod, sgn, cb, P.minv)\n",
             ""),
    ), ("tests/engine/test_compiled_loop.py",)),
    # (keeping the old rigid links after a lock survives: the evaluation then gives the new locked gear no force,
    # its unlock guard is positive, and the Python settle that this cascade hands over to relinks and corrects it)
    Mutation("compiled_lock_rows_reversed", "after a lock in the compiled loop the rigid links are not in chain order", (
        Edit("consists/kernel/solver.py", "    rows, bod, sgn, ab = link_band(rk, ri, front, rear, minv)",
             "    ri = ri[::-1].copy()\n    rows, bod, sgn, ab = link_band(rk, ri, front, rear, minv)"),
    ), ("tests/engine/test_compiled_loop.py",)),
    # since issue 13 the crash elements' and composites' resets are compiled (buffers/tree.py), for both paths
    Mutation("free_motion_not_flagged", "a coupler that shears off with nothing else carrying does not flag free motion", (
        Edit("buffers/tree.py", "            z[i, zo + 1] = 1.0  # nothing else carries", "            pass  # nothing else carries"),
    ), ("tests/engine/test_compiled_loop.py", "tests/crash/test_budget_examples.py")),
    Mutation("shear_off_energy_kept", "the elastic energy a coupler stack holds at shear-off is not counted as lost", (
        Edit("crash/coupler_stack.py", "    z[i, zo + 3] = stack_held(pf, i, o, F, True)", "    z[i, zo + 3] = 0.0"),
    ), ("tests/crash/test_elements.py", "tests/crash/test_budget_examples.py")),
    Mutation("shear_off_kept_in_compiled_loop", "the compiled loop goes on after a shear-off with the coupler still coupled", (
        Edit("consists/kernel/solver.py", "        sheared = code == SHEAR_EVENTS[0] or code == SHEAR_EVENTS[1]\n",
             "        sheared = False\n"),
    ), ("tests/engine/test_compiled_loop.py",)),
    Mutation("cascade_two_resets_per_connection", "a cascade in the compiled loop resets every positive guard of a "
             "connection in one pass (Python: one per connection)", (
        Edit("consists/kernel/solver.py", "                    if done[j]:\n                        continue\n                    done[j] = True\n",
             "                    done[j] = True\n"),
    ), ("tests/engine/test_compiled_loop.py",)),
    Mutation("kink_clamp_dropped", "a real friction gear in transition no longer clamped at the loading curve", (
        Edit("buffers/friction_real.py", "fq = max(fu, min(fl + ks * beyond, ln))", "fq = max(fu, ln)"),
    ), ("tests/engine/test_kinks_inside_steps.py", "tests/buffers/test_friction_real.py")),
)


def make_copy(dest: Path, worktree: bool) -> Path:
    """The repository at ``dest/repo``, its package laid out as installed in ``dest/repo/drawbar``."""
    repo = dest / "repo"
    repo.mkdir()
    if worktree:
        files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, check=True,
                               capture_output=True, text=True).stdout.split("\n")
        for f in filter(None, files):
            src = ROOT / f
            if src.is_file():
                (repo / f).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, repo / f)
    else:
        tar = subprocess.run(["git", "archive", "HEAD"], cwd=ROOT, check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(repo)], input=tar, check=True)
    # the package as installed: drawbar/ holding its subpackages. The copy's root is first on sys.path
    # (pytest's rootdir, python -c), so its drawbar/ must be complete, else the editable install of ROOT
    # would supply the subpackages.
    for sub in SUBPACKAGES:
        (repo / "drawbar" / sub).symlink_to(Path("..") / sub)
    return repo


def apply(repo: Path, m: Mutation) -> tuple[dict[Path, bytes], str | None]:
    """Apply every edit of ``m``; returns the originals (to restore) and why it is not applicable."""
    originals: dict[Path, bytes] = {}
    for e in m.edits:
        p = repo / e.path
        if not p.exists():
            return originals, f"{e.path} does not exist"
        text = p.read_text()
        if text.count(e.old) != 1:
            return originals, f"{e.path}: the targeted line occurs {text.count(e.old)} times"
        originals.setdefault(p, p.read_bytes())
        p.write_text(text.replace(e.old, e.new))
    return originals, None


def restore(originals: dict[Path, bytes]) -> None:
    for p, data in originals.items():
        p.write_bytes(data)


def _env(repo: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(repo)}
    env.pop("PYTEST_ADDOPTS", None)
    return env


def run_tests(repo: Path, selection: list[str], timeout_s: int, junit: Path) -> tuple[list[str], int, float]:
    """(failing test ids, tests run, seconds) of one pytest session in the copy."""
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--timeout={timeout_s}",
           f"--junitxml={junit}", *selection]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=repo, env=_env(repo), capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if not junit.exists():
        raise RuntimeError(f"pytest did not run (exit {p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    failed, n = [], 0
    for case in ET.parse(junit).getroot().iter("testcase"):
        n += 1
        if case.find("failure") is not None or case.find("error") is not None:
            cls = case.get("classname", "").replace(".", "/")
            failed.append(f"{cls}.py::{case.get('name')}")
    return failed, n, dt


def check_isolated(repo: Path) -> None:
    """The tests in the copy must import the copy's package, not the editable install of ``ROOT``."""
    code = "import drawbar.consists.builder as b, tests.conftest as c; print(b.__file__); print(c.__file__)"
    out = subprocess.run([sys.executable, "-c", code], cwd=repo, env=_env(repo), capture_output=True,
                         text=True, check=True).stdout.split()
    for f in out:
        if not Path(f).resolve().is_relative_to(repo.resolve()):
            raise RuntimeError(f"the copy imports {f}, not its own code: refusing to run")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", action="append", help="mutation name (repeatable); default: all")
    ap.add_argument("--tests", nargs="+", help="one test selection for every mutation (default: each mutation's own)")
    ap.add_argument("--physics", action="store_true", help="every closed-form and physics file for each mutation")
    ap.add_argument("--wide", action="store_true", help="every physics folder and the examples (slow)")
    ap.add_argument("--with-twins", action="store_true", help="also run the compiled/reference comparison")
    ap.add_argument("--worktree", action="store_true", help="copy the working files instead of HEAD")
    ap.add_argument("--timeout", type=int, default=180, help="per-test timeout in the copy, s")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    ap.add_argument("--list", action="store_true")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or m.name in args.only]
    if args.list or not chosen:
        for m in MUTATIONS:
            print(f"{m.name:30s} {m.bug}")
        return 0 if chosen else 2
    ignore = [] if args.with_twins else [f"--ignore={TWINS}"]

    def selection_of(m: Mutation | None) -> list[str]:
        if args.wide or args.tests or args.physics:
            return list(WIDE if args.wide else PHYSICS if args.physics else args.tests) + ignore
        files = sorted({f for c in chosen for f in c.tests}) if m is None else list(m.tests)
        return files + ignore

    with tempfile.TemporaryDirectory(prefix="drawbar-mutations-") as tmp:
        tmp = Path(tmp)
        repo = make_copy(tmp, args.worktree)
        check_isolated(repo)
        print(f"copy: {repo} ({'working files' if args.worktree else 'HEAD'})", flush=True)
        rows = []
        base: set[str] = set()
        if not args.no_baseline:
            failed, n, dt = run_tests(repo, selection_of(None), args.timeout, tmp / "baseline.xml")
            print(f"baseline ({' '.join(selection_of(None))}): {n} tests, {len(failed)} failing, {dt:.0f} s", flush=True)
            for f in failed:
                print(f"  baseline failure (not counted below): {f}")
            base = set(failed)
        for m in chosen:
            originals, why = apply(repo, m)
            try:
                if why:
                    rows.append((m, None, 0, why))
                    print(f"{m.name}: not applicable ({why})", flush=True)
                    continue
                failed, n, dt = run_tests(repo, selection_of(m), args.timeout, tmp / f"{m.name}.xml")
                caught = [f for f in failed if f not in base]
                rows.append((m, caught, n, ""))
                print(f"{m.name}: {len(caught)} of {n} tests fail ({dt:.0f} s)", flush=True)
                for c in caught:
                    print(f"  {c}")
            finally:
                restore(originals)
        print("\n| deliberate bug | caught by |\n|---|---|")
        for m, caught, n, why in rows:
            if caught is None:
                cell = f"not applicable: {why}"
            elif not caught:
                cell = f"**survives** (0 of {n} tests fail)"
            else:
                by_test: dict[str, int] = {}
                for c in caught:  # one entry per test function, with its number of failing cases
                    key = c.split("[")[0].removeprefix("tests/")
                    by_test[key] = by_test.get(key, 0) + 1
                shown = ", ".join(f"`{k}`" + (f" ({v})" if v > 1 else "") for k, v in by_test.items())
                cell = f"caught, {len(caught)} of {n} fail: {shown}"
            print(f"| {m.bug} | {cell} |")
        return 1 if any(caught == [] for _, caught, *_ in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
