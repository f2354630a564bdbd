"""The compiled integration loop (``consists.kernel.solver.advance``) against the Python loop it replaces
for the steps it can take: the same run step for step.

Both runs use the compiled right-hand side; only who drives the steps differs (``Integrator.compiled_loop``).
The compiled loop takes the steps whose events it resets itself (real friction gears' kinks, theoretical
gears' locks, springs and trees of parts that do not lock, the slack of couplings of such gears) and hands
every other step back, so the events, their times, the peaks with their times, the
gear travels, the final state and the energy balance must be *identical*, not close: the same arithmetic
in the same order. The cases reach every way the loop returns (kinks only, a lock or a brake hold handed
over, a scheduled input change, a cascade after a reset), and braked cars held or sliding back in it.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from bench.anchor import anchor_doc
from drawbar.consists.builder import build
from drawbar.consists.integrator import Integrator
from drawbar.consists.kernel import attach
from drawbar.consists.run import solver_options
from drawbar.consists.scenario import validate
from tests.engine.test_kernel import aar_freight, example, traction_then_dynamic_brake, unlike_real_gears


def _run(doc, compiled_loop: bool):
    sc = validate(copy.deepcopy(doc))
    system, _ = build(sc)
    assert attach(system, "compiled") == "compiled"
    integrator = Integrator(system, solver_options(sc))
    integrator.compiled_loop = compiled_loop
    return integrator.run(sc.run.t_end_s)


def _real_gears_everywhere(doc):
    for vt in doc["vehicles"].values():
        vt.pop("buff_gear", None), vt.pop("draft_gear", None)
        vt["gear"] = "aar-standard-friction"
    return doc


def near_duplicate_passes() -> dict:
    """The shortened PB1 train braked in service and released 8 s later, as the wagons' ramps end: each
    wagon's ramp end and its release arrival are computed in different orders, so several pairs of
    scheduled times lie closer than 1e-12 s, which the Python loop takes as one stop."""
    doc = aar_freight()
    doc["forces"]["brake_pipes"][0]["applications"] = [{"t_s": 0.7, "kind": "service", "level": 1.0},
                                                       {"t_s": 8.7, "kind": "release"}]
    doc["run"]["t_end_s"] = 15.0
    return doc


REAL_KINKS = {"reversal", "on_loading", "on_unloading"}
# name: (scenario, least share of the steps the compiled loop takes, event kinds it must reach)
CASES = {
    "aar freight to standstill": (aar_freight(), 0.5, REAL_KINKS),
    # a series is a tree: its members' kinks are jumps there (Element.kink), reset by the tree
    "unlike real gears in series": (unlike_real_gears(), 0.5, REAL_KINKS),
    "theoretical gears (locks)": (example("freight_emergency_braking.toml", 8.0), 0.0, {"lock"}),
    # the bench's anchor chain shortened: theoretical gears at every car end lock and unlock along the train
    # (the unlocks are mode selections over locked groups, made in the compiled loop)
    "theoretical gears everywhere (unlocks)": (anchor_doc(20, 6.0), 0.5,
                                               {"lock", "unlock_loading", "unlock_unloading"}),
    "real gears, traction notches": (_real_gears_everywhere(traction_then_dynamic_brake()), 0.3, REAL_KINKS),
    "real gears, shunting impact": (_real_gears_everywhere(example("shunting_impact.toml", 4.0)), 0.3, REAL_KINKS),
    "brake released as its ramps end": (near_duplicate_passes(), 0.3, REAL_KINKS),
    # the crash trees (coupler stack, anticlimber, crumple zones in parallel) reset in the compiled loop;
    # a shear-off is handed over (the connection set changes), and so are contacts between the units
    "EN 15227 scenario 1 (crash trees)": (example("en15227_s1_identical_units.toml", 1.5), 0.9,
                                          {"tube_crush_start", "tube_exhausted", "shear_off", "free_motion",
                                           "anticlimber_contact", "crumple_crush_start", "crumple_unload",
                                           "gear_bottoming", "gear_released", "slack_closed_buff"}),
    "EN 15227 scenario 3 (obstacle)": (example("en15227_s3_15t_obstacle.toml"), 0.9,
                                       {"tube_crush_start", "gear_bottoming", "slack_closed_buff"}),
}
def test_the_released_brake_case_has_scheduled_times_closer_than_the_tolerance():
    """What the case "brake released as its ramps end" is for: pairs of passive scheduled times closer
    than 1e-12 s, one stop for the Python loop, so one for the compiled loop too (one event each)."""
    sc = validate(near_duplicate_passes())
    system, _ = build(sc)
    times = np.array(sorted({float(ts) for fe in system.external for ts in fe.schedule_s}))
    gaps = np.diff(times)
    assert np.count_nonzero((gaps > 0) & (gaps < 1e-12)) >= 2


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_loop_takes_the_same_steps(name):
    doc, min_share, reached = CASES[name]
    fast, slow = _run(doc, True), _run(doc, False)
    assert fast.status == slow.status == "complete", (fast.reason, slow.reason)
    assert slow.counters["compiled_loop_steps"] == 0
    # it did take the steps it can: most of them where the events are kinks of real gears
    assert fast.counters["compiled_loop_steps"] >= min_share * fast.counters["steps"], fast.counters
    for key in ("steps", "rejected", "events"):
        assert fast.counters[key] == slow.counters[key], key
    assert [(e.t, e.element, e.kind, e.values) for e in fast.events] == \
        [(e.t, e.element, e.kind, e.values) for e in slow.events]
    for a, b in zip(fast.stats, slow.stats):
        assert a == b  # peaks, their times, gear travels: bit for bit
    np.testing.assert_array_equal(fast.y, slow.y)
    assert fast.energy == slow.energy
    kinds = {e.kind for e in fast.events}
    assert reached <= kinds, reached - kinds
    if "lock" in kinds:  # theoretical gears: their locks applied in compiled code (relinked, speeds projected)
        assert fast.counters["locks_in_compiled_loop"] > 0, fast.counters
        assert slow.counters["locks_in_compiled_loop"] == 0
    if kinds & {"unlock_loading", "unlock_unloading"}:  # and their unlocks, the mode selection in compiled code
        assert fast.counters["unlocks_in_compiled_loop"] > 0, fast.counters
        assert slow.counters["unlocks_in_compiled_loop"] == 0
    if "gear_compress" in kinds:  # (after a slack closes onto a coupler stack) a cascade settled in compiled code
        assert fast.counters["cascade_passes_in_compiled_loop"] > 0, fast.counters
    assert slow.counters["brake_events_in_compiled_loop"] == 0
    if "brake_hold" in kinds and "lock" not in kinds:  # braked cars stopping with nothing locked: their selection
        # (held, or sliding back) made in compiled code
        assert fast.counters["brake_events_in_compiled_loop"] > 0, fast.counters
    if "brake_signal" in kinds:  # the signal's arrivals (nothing to apply) are stepped through in compiled code
        assert fast.counters["scheduled_passed_in_compiled_loop"] > 0, fast.counters
        assert slow.counters["scheduled_passed_in_compiled_loop"] == 0


def test_a_full_event_buffer_hands_back_and_the_run_goes_on_the_same(monkeypatch):
    """The compiled loop returns (``YIELD``) before its event buffer could overflow, and the next call
    goes on where it stopped: with room for 24 events a call instead of 4,096, the run to standstill is
    the same, bit for bit, only in more calls."""
    from drawbar.consists.kernel.compiled import CompiledSystem

    doc = CASES["aar freight to standstill"][0]
    calls = []
    original = Integrator._advance

    def counted(self, *args, **kwargs):
        calls.append(CompiledSystem.EVENT_CAPACITY)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Integrator, "_advance", counted)
    roomy = _run(doc, True)
    n_roomy = len(calls)
    monkeypatch.setattr(CompiledSystem, "EVENT_CAPACITY", 24)
    tight = _run(doc, True)
    n_tight = len(calls) - n_roomy
    assert tight.status == roomy.status == "complete"
    assert n_tight > n_roomy + len(roomy.events) // 24, (n_tight, n_roomy, len(roomy.events))
    for key in ("steps", "rejected", "events"):
        assert tight.counters[key] == roomy.counters[key], key
    # a step whose candidate events would not fit in the room left goes to the Python loop (here one, where
    # braked cars come to rest in quick succession): who takes it differs, not what it gives
    assert tight.counters["compiled_loop_steps"] >= 0.99 * roomy.counters["compiled_loop_steps"]
    assert [(e.t, e.element, e.kind, e.values) for e in tight.events] == \
        [(e.t, e.element, e.kind, e.values) for e in roomy.events]
    assert tight.stats == roomy.stats
    np.testing.assert_array_equal(tight.y, roomy.y)
    assert tight.energy == roomy.energy


def test_a_lock_at_a_stroke_rate_fails_the_run_at_the_event_in_both_loops():
    """A theoretical gear that would lock at a stroke rate beyond ``lock_speed_tol_mps`` is a model error
    (``Integrator._check_lock_entry``; the compiled loop's ``LOCK_SPEED``). With the tolerance at 1e-300 the
    first lock fails the run: incomplete with the same reason from both loops, ending at that lock's
    instant and state (the compiled loop had returned the state of its call's start, t = 0)."""
    doc = CASES["theoretical gears (locks)"][0]
    out = {}
    for compiled_loop in (True, False):
        sc = validate(copy.deepcopy(doc))
        system, _ = build(sc)
        attach(system, "compiled")
        opt = solver_options(sc)
        opt.lock_speed_tol_mps = 1e-300
        integrator = Integrator(system, opt)
        integrator.compiled_loop = compiled_loop
        out[compiled_loop] = integrator.run(sc.run.t_end_s)
    fast, slow = out[True], out[False]
    assert fast.status == slow.status == "incomplete"
    assert "locked at stroke rate" in fast.reason and fast.reason == slow.reason
    assert fast.counters["compiled_loop_steps"] > 0 and fast.counters["steps"] == slow.counters["steps"]
    assert fast.t_end_s == slow.t_end_s > 0
    assert f"t = {fast.t_end_s:.6f} s" in fast.reason
    np.testing.assert_array_equal(fast.y, slow.y)


def _pair_closed_forms(result, m1, m2, v, kL, kU):
    """V1's closed forms of a two-car impact on a theoretical characteristic (docs/verification.md), 0.1 %:
    peak ``v sqrt(kL mu)``, rebound ``v sqrt(kU/kL)``, dissipated ``(1 - kU/kL) mu v^2 / 2``."""
    mu = m1 * m2 / (m1 + m2)
    assert result.stats[0].max_compression_N == pytest.approx(v * np.sqrt(kL * mu), rel=1e-3)
    vf = result.y[2:4]
    assert vf[0] - vf[1] == pytest.approx(v * np.sqrt(kU / kL), rel=1e-3)
    assert result.energy["dissipated_J"] == pytest.approx((1 - kU / kL) * mu * v**2 / 2, rel=1e-3)
    assert abs(result.energy["balance_error_J"]) < 1e-6 * result.energy["initial_kinetic_J"]


@pytest.mark.parametrize("kL,kU", [(20e6, 5e6), (25.7e6, 2.85e6)])
def test_v2_through_the_compiled_loop(kL, kU):
    """V2 of docs/verification.md, run by the compiled loop itself (no recorder): a real-characteristic
    gear with linear loading ``kL u`` and unloading ``kU u`` curves and a locked line 5,000 times
    stiffer than ``kL`` (the transition stores ``F^2 / (2 K_lock)``, 2e-4 of the peak's energy), so the
    closed forms of the theoretical gear hold to 0.1 %: peak ``v sqrt(kL mu)``, rebound ``v sqrt(kU/kL)``,
    dissipated ``(1 - kU/kL) mu v^2 / 2``. Its reversal and return onto the unloading curve are reset in
    compiled code."""
    from tests.conftest import pair_doc

    m1, m2, v = 80e3, 60e3, 2.0
    T = 0.5
    gear = {"model": "friction_real", "loading_stroke_m": [0.0, T], "loading_force_N": [0.0, kL * T],
            "unloading_stroke_m": [0.0, T], "unloading_force_N": [0.0, kU * T], "k_lock_N_per_m": 1e11}
    result = _run(pair_doc(gear, m1, m2, v, t_end=0.8), compiled_loop=True)
    assert result.status == "complete", result.reason
    assert result.counters["compiled_loop_steps"] >= 0.5 * result.counters["steps"]
    _pair_closed_forms(result, m1, m2, v, kL, kU)
    assert {"reversal", "on_unloading"} <= {e.kind for e in result.events}


def test_v1_theoretical_gear_locks_in_the_compiled_loop():
    """V1 of docs/verification.md (a theoretical friction gear, two cars, no external force): peak
    ``v sqrt(kL mu)``, rebound ``v sqrt(kU/kL)``, dissipated ``(1 - kU/kL) mu v^2 / 2``, with the lock at
    the reversal applied by the compiled loop (``solver.relink``, ``project_speeds``), and the unlock onto
    the unloading line that follows at once too (the mode selection over the locked pair,
    ``solver.unlock_selection``)."""
    from tests.conftest import pair_doc

    m1, m2, v = 80e3, 60e3, 2.0
    kL, kU = 20e6, 5e6
    gear = {"model": "friction_theoretical", "kL_N_per_m": kL, "kU_N_per_m": kU}
    result = _run(pair_doc(gear, m1, m2, v, t_end=0.8), compiled_loop=True)
    assert result.status == "complete", result.reason
    assert result.counters["locks_in_compiled_loop"] == 1
    assert result.counters["unlocks_in_compiled_loop"] == 1
    assert [e.kind for e in result.events].count("unlock_unloading") == 1
    _pair_closed_forms(result, m1, m2, v, kL, kU)
    assert [e.kind for e in result.events].count("lock") == 1


def test_a_shear_off_ends_the_compiled_call(monkeypatch):
    """A coupler that shears off leaves the load path and can no longer pull or couple, a change of the
    connection set the compiled loop does not make: the call returns at that instant (``CASCADE``), with
    no event after the shear-off's pass, and Python applies it (``ConnectionSet.sheared_off``) before it
    settles. Otherwise the loop would go on with the coupler still coupled."""
    from drawbar.consists.integrator import CASCADE
    from drawbar.consists.kernel.compiled import CompiledSystem

    calls = []
    advance = CompiledSystem.advance

    def spy(self, *args, log=None, **kwargs):
        logged = []

        def log_too(e):
            logged.append(e)
            log(e)

        r = advance(self, *args, log=log_too, **kwargs)
        calls.append((r[0], logged))
        return r

    monkeypatch.setattr(CompiledSystem, "advance", spy)
    result = _run(example("en15227_s1_identical_units.toml", 1.5), True)
    assert result.status == "complete"
    sheared = [(why, logged) for why, logged in calls if any(e.kind == "shear_off" for e in logged)]
    assert len(sheared) >= 3  # the case's shear-offs happen inside compiled calls
    for why, logged in sheared:
        t_shear = next(e.t for e in logged if e.kind == "shear_off")
        assert why == CASCADE
        assert all(e.t == t_shear for e in logged if e.t >= t_shear)


def test_an_unlock_with_a_standing_braked_car_in_its_group_is_handed_over():
    """The compiled loop's selection at an unlock (``solver.unlock_selection``) covers the locked group of
    the exit's bodies; where a braked car in that group stands (zero speed: the Python selection adds its
    ground link) it declines (``NOT_HERE``: the step goes to Python before anything changes). A guard of a
    compliant connection is no exit at all."""
    from drawbar.consists.kernel.solver import NO_EXIT, NOT_HERE, SELECTED, unlock_selection

    sc = validate(example("freight_emergency_braking.toml", 3.0))
    system, _ = build(sc)
    assert attach(system, "compiled") == "compiled"
    result = Integrator(system, solver_options(sc)).run(sc.run.t_end_s)
    k = system.kernel
    _, aux = k.evaluate(3.0, result.y)
    out, P, D = aux.kernel_out, k.P, k.D
    c = k.constants
    ik, side, buff_inst, draft_inst, br_body = c.ik, k.state.side, c.buff_inst, c.draft_inst, c.br_body
    locked = np.flatnonzero(out[13])
    assert locked.size >= 1 and not k.state.held.any()  # a locked gear, no car held
    j = int(locked[0])
    inst = buff_inst[j] if side[j] > 0 else draft_inst[j]
    exit_guard = np.array([ik[inst, 3]], dtype=np.int64)
    fired = np.ones(1, dtype=np.bool_)
    st, idx, sel_side, lo, hi = unlock_selection(exit_guard, fired, k.gmap, ik, out, P, D)
    assert st == SELECTED and j in idx
    q = int(np.flatnonzero(idx == j)[0])
    assert sel_side[q] == 0 and lo[q] <= aux.S[j] <= hi[q]  # within its bounds: it stays locked
    body = int(system.front[j])
    assert body in br_body
    v0 = out[0].copy()
    v0[body] = 0.0  # (the first half of dy: the speeds)
    standing = (v0,) + tuple(out[1:])
    assert unlock_selection(exit_guard, fired, k.gmap, ik, standing, P, D)[0] == NOT_HERE
    compliant = int(np.flatnonzero(~out[13] & (side != 0))[0])
    inst = buff_inst[compliant] if side[compliant] > 0 else draft_inst[compliant]
    assert unlock_selection(np.array([ik[inst, 3]], dtype=np.int64), fired, k.gmap, ik, out, P, D)[0] == NO_EXIT


def test_the_compiled_brake_selection_holds_within_the_brake_force_and_declines_what_python_settles():
    """The compiled loop's selection at a braked car's stop (``solver.brake_selection``), against the car's
    own balance: at zero speed it is held when the force on it without its brake (external forces, the
    sliding brake force taken out, and its connections) lies within its brake force at rest (plus the
    slip guard's margin), and slides back when that force pushes it the other way beyond it (one
    ``brake_reversal``, the brake turned). It declines (``NOT_HERE``, nothing changed) where the Python
    loop settles differently: a force pushing it on the way it slid (Python resets that stop by itself), a
    speed that jumped across zero, and any locked connection in the train."""
    from drawbar.consists.constraints import body_forces
    from drawbar.consists.kernel.solver import BRAKE_HOLD, BRAKE_REVERSAL, NOT_HERE, SELECTED, brake_selection

    doc = aar_freight()
    doc["run"]["t_end_s"] = 12.0  # the brakes applied, every car still sliding forwards
    sc = validate(doc)
    system, _ = build(sc)
    assert attach(system, "compiled") == "compiled"
    result = Integrator(system, solver_options(sc)).run(sc.run.t_end_s)
    k, br = system.kernel, system.kernel.brakes
    t, n = float(sc.run.t_end_s), system.n
    assert not br.held.any() and np.all(br.dir == 1)
    b = br.nb // 2
    i = int(br.bodies[b])
    y = result.y.copy()
    y[n + i] = 0.0  # car b has come to rest
    _, aux = k.evaluate(t, y)
    out, P, D = aux.kernel_out, k.P, k.D
    cap = float(br.capacity_N(t, np.zeros(br.nb), y[system.q0:])[b]) + float(br.eps[b])
    free = float(aux.F_ext[i] + br.dir[b] * (cap - br.eps[b]) + body_forces(aux.S, system.front, system.rear, n)[i])
    assert cap > 0 and abs(free) < cap  # (the train around it decelerates with it: it holds)
    cand = np.array([k.gmap.shape[0] + b], dtype=np.int64)
    fired = np.ones(1, dtype=np.bool_)
    st, brakes, held, direction, code = brake_selection(cand, fired, t, y, out, P, D)
    assert st == SELECTED and list(brakes) == [b] and held[0] == 1 and direction[0] == 0 and code[0] == BRAKE_HOLD
    assert not k.state.held[b]  # (nothing applied yet)

    def pushed(force):  # the same instant with an extra force on the car
        F = out[5].copy()
        F[i] += force
        return brake_selection(cand, fired, t, y, out[:5] + (F,) + out[6:], P, D)

    st, _, held, direction, code = pushed(-(cap + abs(free)) * 1.5)  # backwards beyond its brake force
    assert st == SELECTED and held[0] == 0 and direction[0] == -1 and code[0] == BRAKE_REVERSAL
    assert pushed((cap + abs(free)) * 1.5)[0] == NOT_HERE  # forwards, as it slid: Python's own reset
    y_fast = y.copy()
    y_fast[n + i] = -1e-3  # across zero at an event instant (a projection), not a stop
    assert brake_selection(cand, fired, t, y_fast, out, P, D)[0] == NOT_HERE
    rigid = out[13].copy()
    rigid[0] = True  # a locked connection anywhere: the group selection with ground links is Python's
    assert brake_selection(cand, fired, t, y, out[:13] + (rigid,) + out[14:], P, D)[0] == NOT_HERE


def test_a_hold_beside_parts_that_may_lock_returns_at_once(monkeypatch):
    """With theoretical gears in the train, the compiled loop may lock them only while no car is held (a held
    car's ground link and a locked group need a spanning forest, Python's). So after it holds or lets go a
    braked car itself (nothing locked at that instant), it returns (``YIELD``) with no step taken after, and
    the next call decides anew; the run is the Python loop's, bit for bit (the shunting example: theoretical
    gears, which lock in Python there, at the contacts between the cuts)."""
    from drawbar.consists.kernel.solver import YIELD

    doc = example("shunting_impact.toml", 4.0)
    slow = _run(doc, False)

    calls = []
    original = Integrator._advance

    def watched(self, *args, **kwargs):
        before = len(self.events)
        r = original(self, *args, **kwargs)
        calls.append((r[0], r[1], self.events[before:]))
        return r

    monkeypatch.setattr(Integrator, "_advance", watched)
    result = _run(doc, True)
    assert result.status == slow.status == "complete"
    assert result.counters["brake_events_in_compiled_loop"] > 0 and slow.counters["brake_events_in_compiled_loop"] == 0
    assert [(e.t, e.element, e.kind, e.values) for e in result.events] == \
        [(e.t, e.element, e.kind, e.values) for e in slow.events]
    for key in ("steps", "rejected", "events"):
        assert result.counters[key] == slow.counters[key], key
    assert result.stats == slow.stats
    np.testing.assert_array_equal(result.y, slow.y)
    assert {"lock", "brake_hold"} <= {e.kind for e in result.events}
    held_here = [(why, t, logged) for why, t, logged in calls
                 if any(e.kind in ("brake_hold", "brake_slip", "brake_reversal") for e in logged)]
    assert held_here
    for why, t, logged in held_here:
        t_brake = max(e.t for e in logged if e.kind.startswith("brake_") and e.kind != "brake_signal")
        assert why == YIELD and t == t_brake  # (a car held in a call that handed a later step over is not here)
