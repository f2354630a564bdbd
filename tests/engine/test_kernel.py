"""The compiled path (consists.kernel) against the numpy reference it mirrors.

Two levels: single evaluations in states set at random (every mode of every lowered family, held and
sliding brakes, locked gears), compared field by field; and whole runs through the public API
(scenario in, summary out) with ``solver.kernel`` set to each path.
"""
from __future__ import annotations

import copy
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from drawbar.consists.builder import build
from drawbar.consists.integrator import Integrator, SolverOptions
from drawbar.consists.kernel import attach
from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import ScenarioError, validate

ROOT = Path(__file__).resolve().parents[2]


def example(name: str, t_end: float | None = None) -> dict:
    doc = tomllib.loads((ROOT / "examples" / name).read_text())
    if t_end is not None:
        doc["run"]["t_end_s"] = t_end
    return doc


def hilly_real_gears(n_wagons: int = 12) -> dict:
    """Velocity-blend real-characteristic gears with rate effects, grade and curves, brakes that bring
    cars to rest."""
    doc = example("freight_emergency_braking.toml")
    for vt in doc["vehicles"].values():
        vt["gear"] = "blend"
    doc["gears"] = {
        "blend": {"model": "friction_real", "loading_stroke_m": [0, 0.01, 0.06], "loading_force_N": [0, 300e3, 1.2e6],
                  "unloading_stroke_m": [0, 0.06], "unloading_force_N": [0, 300e3], "transition": "velocity_blend",
                  "preload_N": 30e3, "friction_rate_gain": 0.3, "c_Ns_per_m": 1e4},
    }
    c = doc["consists"][0]
    c["vehicles"] = ["loco", {"type": "wagon", "count": n_wagons}]
    c["speed_kmh"] = 25
    doc["forces"]["track"] = {"head_position_m": 100.0,
                              "grade": [{"from_m": -300, "grade_permille": 6}, {"from_m": -20, "grade_permille": -4}],
                              "curves": [{"from_m": -250, "radius_m": 400}, {"from_m": -60, "radius_m": float("inf")}]}
    doc["run"]["t_end_s"] = 25.0
    return doc


def sprung_impact() -> dict:
    """Preloaded spring buffers with a viscous term, driven into their solid stop."""
    v = {"kind": "coach", "mass_kg": 50e3, "length_m": 26.0, "gear": "sprung"}
    return {
        "run": {"t_end_s": 0.8, "output_rate_hz": 200.0},
        "vehicles": {"coach": v},
        "gears": {"sprung": {"model": "spring", "k_N_per_m": 4e6, "preload_N": 20e3, "travel_m": 0.05,
                             "c_Ns_per_m": 5e3}},
        "consists": [{"name": "standing", "vehicles": [{"type": "coach", "count": 3}], "slack_m": 0.01},
                     {"name": "moving", "vehicles": [{"type": "coach", "count": 2}], "speed_kmh": 12.0, "gap_m": 0.2}],
    }


def aar_freight() -> dict:
    """The PB1 train, shortened: AAR real-characteristic gears (locked-stiffness transition)."""
    from bench.run import pb1_doc

    doc = pb1_doc(quick=True)
    doc["run"]["t_end_s"] = 40.0  # to standstill: the brakes hold
    return doc


def unlike_real_gears() -> dict:
    """The shortened PB1 train with a high-capacity gear on the locomotives: at the loco-wagon interface
    two unlike real-characteristic gears in series (``buffers/series.py``), a tree of the kernel."""
    doc = aar_freight()
    doc["vehicles"]["loco"]["gear"] = "tf880-class"
    return doc


def unlike_lockable_gears(loco_gear: str = "aar-standard-friction") -> dict:
    """The freight emergency braking with another gear on the locomotive than the wagons' theoretical
    friction gears: at the loco-wagon interface a series (``buffers/series.py``) with a member that locks
    (a rigid mode). With a theoretical gear on the loco too, both members lock and the series is rigid."""
    doc = example("freight_emergency_braking.toml", 14.0)
    doc["vehicles"]["loco"]["gear"] = loco_gear
    return doc


def traction_then_dynamic_brake() -> dict:
    """Traction notched up and down (ramped), then the dynamic brake: throttle schedules on both."""
    doc = example("traction_start.toml", 30.0)
    doc["forces"]["traction"]["loco"]["notches"] = [{"t_s": 0.0, "level": 1.0}, {"t_s": 8.0, "level": 0.4},
                                                    {"t_s": 14.0, "level": 0.0}]
    doc["forces"]["dynamic_brake"] = {"loco": {
        "effort": [{"speed_mps": 0.0, "force_N": 0.0}, {"speed_mps": 2.0, "force_N": 300e3},
                   {"speed_mps": 20.0, "force_N": 460e3}],
        "notches": [{"t_s": 0.0, "level": 0.0}, {"t_s": 16.0, "level": 1.0}], "ramp_N_per_s": 50e3}}
    return doc


def uic_freight(n_wagons: int = 20) -> dict:
    """European practice: EN 15551 elastomer side-buffer pairs in compression, UIC screw couplings in
    tension, emergency braking."""
    doc = example("freight_emergency_braking.toml", 20.0)
    for vt in doc["vehicles"].values():
        vt.pop("gear", None)
        vt["buff_gear"], vt["draft_gear"] = "en15551-b", "screw-coupling-uic"
    doc["consists"][0]["vehicles"] = ["loco", {"type": "wagon", "count": n_wagons}]
    doc["consists"][0]["slack_m"] = 0.005
    return doc


def side_buffer_impact(buffer: str = "en15551-a") -> dict:
    """A side-buffered wagon into a standing rake hard enough to bottom the buffers (elastomer pairs, or
    a pair of springs), with screw couplings that pull the rake apart afterwards."""
    wagon = {"kind": "wagon", "mass_kg": 80e3, "length_m": 14.0, "buff_gear": buffer,
             "draft_gear": "screw-coupling-uic"}
    return {
        "run": {"t_end_s": 1.5, "output_rate_hz": 200.0},
        "vehicles": {"wagon": wagon},
        "gears": {"sprung_pair": {"model": "side_buffers", "n_parallel": 2,
                                  "buffer": {"model": "spring", "k_N_per_m": 3e6, "travel_m": 0.105}}},
        "consists": [{"name": "rake", "vehicles": [{"type": "wagon", "count": 3}], "slack_m": 0.01},
                     {"name": "cut", "vehicles": ["wagon"], "speed_kmh": 10.0, "gap_m": 0.05}],
    }


def hydraulic_impact(gear: str = "eocc-hydraulic") -> dict:
    """End-of-car cushioning units: a cut into a standing rake (orifice damping, return spring). No
    brakes: the hold/slip sequence of braked cars is tolerance-sensitive (docs/performance.md)."""
    from drawbar.buffers.hydraulic import Hydraulic

    doc = example("shunting_impact.toml", 1.2)  # the first impact (the rake then runs on for seconds)
    doc.pop("forces", None)
    doc["gears"] = {"gas_unit": Hydraulic.examples()[1].model_dump(),
                    "metered": Hydraulic.examples()[2].model_dump()}
    for vt in doc["vehicles"].values():
        vt["gear"] = gear
    return doc


def _systems():
    yield "hydraulic, catalog", hydraulic_impact()
    yield "hydraulic, gas spring", hydraulic_impact("gas_unit")
    yield "uic freight", uic_freight(6)
    yield "side-buffer impact", side_buffer_impact()
    yield "sprung side buffers", side_buffer_impact("sprung_pair")
    yield "traction and dynamic brake", traction_then_dynamic_brake()
    yield "freight, theoretical gears", example("freight_emergency_braking.toml")
    yield "aar freight", aar_freight()
    yield "unlike real gears in series", unlike_real_gears()
    yield "real and theoretical gears in series", unlike_lockable_gears()
    yield "two theoretical gears in series", unlike_lockable_gears("russian-friction-theoretical")
    yield "hilly, velocity-blend gears", hilly_real_gears()
    yield "sprung impact", sprung_impact()
    yield "shunting impact", example("shunting_impact.toml")


def _randomise(system, rng):
    """A random state: speeds and strokes, every connection side, every element mode, brakes."""
    n = system.n
    y = system.initial_y()
    y[:n] += rng.normal(0, 0.02, n)
    y[n : 2 * n] = rng.normal(3.0, 1.0, n)
    c = system.conns
    c.side[:] = rng.choice([-1, 0, 1], size=c.m)
    c.side[~c.has_draft & (c.side == -1)] = 0
    for g in c.groups.values():
        modes = sorted(g.elem.mode_names)
        g.z[:, 0] = rng.choice(modes, size=g.elem.n)
        if g.z.shape[1] > 1:
            g.z[:, 1:] = rng.uniform(0.0, 0.03, size=(g.elem.n, g.z.shape[1] - 1))
            g.z[:, 2:] *= 1e7
        if hasattr(g.elem, "blend"):  # a velocity-blend gear only knows its two modes
            g.z[g.elem.blend, 0] = rng.choice([3, 4], size=int(g.elem.blend.sum()))
            g.z[~g.elem.blend & (g.z[:, 0] == 4), 0] = 0
    c.version += 1
    for fe in system.external:
        if hasattr(fe, "held"):
            fe.held[:] = rng.random(fe.nb) < 0.3
            fe.dir[:] = np.where(fe.held, 0, rng.choice([-1, 1], size=fe.nb))
    system.state_version += 1
    return y


@pytest.mark.parametrize("name,doc", list(_systems()), ids=[n for n, _ in _systems()])
def test_one_evaluation_equals_the_reference(name, doc):
    system, _ = build(validate(doc))
    assert attach(system, "compiled") == "compiled"
    kern = system.kernel
    rng = np.random.default_rng(7)
    for trial in range(40):
        y = _randomise(system, rng)
        t = rng.uniform(0, 20)
        dy_k, ak = kern.evaluate(t, y)
        system.kernel = None
        dy_r, ar = system.evaluate(t, y)
        g_r = system.guards(ar)
        system.kernel = kern
        scale = np.maximum(np.abs(dy_r), 1.0)
        np.testing.assert_allclose(dy_k / scale, dy_r / scale, rtol=0, atol=1e-11, err_msg=f"{name} dy, trial {trial}")
        np.testing.assert_allclose(ak.S, ar.S, rtol=1e-11, atol=1e-6, err_msg=f"{name} S, trial {trial}")
        np.testing.assert_allclose(ak.reaction, ar.reaction, rtol=1e-11, atol=1e-6)
        np.testing.assert_array_equal(ak.rigid, ar.rigid)
        np.testing.assert_array_equal(ak.stuck, ar.stuck)
        np.testing.assert_allclose(ak.lo, ar.lo, rtol=1e-12)
        np.testing.assert_allclose(ak.hi, ar.hi, rtol=1e-12)
        gs = np.maximum(np.abs(g_r), 1.0)
        np.testing.assert_allclose(ak.g / gs, g_r / gs, rtol=0, atol=1e-11, err_msg=f"{name} guards, trial {trial}")
        for key in system.conns.groups:  # what the resets read (the force of an engaged instance only: the
            active = np.asarray(ar.cache[key][1], bool)  # compiled path skips a disengaged tree's)
            for q, (a, b) in enumerate(zip(ak.cache[key], ar.cache[key][:5])):
                a, b = np.asarray(a, float), np.asarray(b, float)
                if q == 4:
                    a, b = a[active], b[active]
                np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-9)


def _both(doc):
    out = {}
    for path in ("compiled", "reference"):
        d = copy.deepcopy(doc)
        d.setdefault("solver", {})["kernel"] = path
        sc = validate(d)
        result, system, _ = simulate(sc, "")
        out[path] = summary(result, system, sc)
    return out["compiled"], out["reference"]


@pytest.mark.parametrize("doc", [example("two_car_impact.toml"), example("shunting_impact.toml"),
                                 example("rescue_braking.toml", 15.0), example("freight_emergency_braking.toml", 14.0),
                                 aar_freight(), unlike_real_gears(), unlike_lockable_gears(),
                                 unlike_lockable_gears("russian-friction-theoretical"),
                                 hilly_real_gears(), sprung_impact(), traction_then_dynamic_brake(),
                                 uic_freight(), side_buffer_impact(), side_buffer_impact("sprung_pair"),
                                 hydraulic_impact("gas_unit"), hydraulic_impact("metered")],
                         ids=["two_car_impact", "shunting_impact", "rescue_braking", "freight_emergency", "aar_freight",
                              "unlike_real_gears", "real_and_theoretical_in_series", "two_theoretical_in_series",
                              "hilly_real", "sprung_impact", "traction_dynamic_brake", "uic_freight",
                              "side_buffer_impact", "sprung_side_buffers", "hydraulic_gas", "hydraulic_metered"])
def test_runs_equal_the_reference(doc):
    # (The catalog EOCC unit is compared per evaluation only: its peak is a spike between samples, and
    # both paths scatter by ~0.3 % around it at any tolerance, 100x tighter included.)
    k, r = _both(doc)
    assert k["status"] == r["status"] == "complete"
    assert k["solver"]["kernel"] == "compiled" and r["solver"]["kernel"].startswith("reference")
    peak = max(max(c["max_compression_N"], c["max_tension_N"]) for c in r["connections"])
    for ck, cr in zip(k["connections"], r["connections"]):
        for f in ("max_compression_N", "max_tension_N"):
            assert abs(ck[f] - cr[f]) <= 1e-5 * peak, (ck["name"], f, ck[f], cr[f])
    # what matters, not the identical sequence (a grazing slack closure, at 1e-9 m/s in the shunting case,
    # may be logged on one path and not the other after a harmless change of a parameter): the same kinds
    # of event, their counts within a few, and the first of each kind at the same time
    ck, cr = Counter(e["kind"] for e in k["events"]), Counter(e["kind"] for e in r["events"])
    assert set(ck) == set(cr), (ck, cr)
    for kind in cr:
        assert abs(ck[kind] - cr[kind]) <= max(2, 0.02 * cr[kind]), (kind, ck[kind], cr[kind])
        first_k = min(e["t_s"] for e in k["events"] if e["kind"] == kind)
        first_r = min(e["t_s"] for e in r["events"] if e["kind"] == kind)
        assert abs(first_k - first_r) < 1e-5, (kind, first_k, first_r)
    scale = max(k["energy"]["initial_kinetic_J"], abs(r["energy"]["external_work_J"]))  # a start from rest: work
    assert abs(k["energy"]["balance_error_J"]) < 1e-6 * scale
    assert abs(k["energy"]["dissipated_J"] - r["energy"]["dissipated_J"]) < 1e-5 * scale


@pytest.mark.parametrize("doc,kinds", [
    (hilly_real_gears(), {"brake_hold", "slack_closed_buff", "slack_closed_draft"}),
    (aar_freight(), {"reversal", "on_loading", "on_unloading", "brake_hold"}),
    (unlike_real_gears(), {"reversal", "on_loading", "on_unloading", "brake_hold"}),
    (unlike_lockable_gears(), {"lock", "unlock_loading", "unlock_unloading", "reversal"}),
    (unlike_lockable_gears("russian-friction-theoretical"), {"lock", "unlock_loading", "unlock_unloading"}),
    (sprung_impact(), {"bottoming", "solid_released", "contact", "slack_closed_buff"}),
    (example("freight_emergency_braking.toml", 14.0), {"lock", "unlock_loading", "unlock_unloading"}),
    (traction_then_dynamic_brake(), {"throttle", "dynamic_brake", "slack_closed_draft"}),
    (side_buffer_impact(), {"contact", "bottoming", "solid_released", "slack_closed_draft", "separation"}),
], ids=["hilly", "aar", "unlike_real", "real_and_theoretical", "two_theoretical", "sprung", "theoretical",
        "traction", "side_buffers"])
def test_the_cases_reach_the_modes_they_are_meant_to_compare(doc, kinds):
    """The comparisons above prove little unless the cases reach these modes and events."""
    k, _ = _both(doc)
    seen = {e["kind"] for e in k["events"]}
    assert kinds <= seen, seen


def test_the_cases_have_every_lowered_external_force():
    names = set()
    for doc in (hilly_real_gears(), traction_then_dynamic_brake()):
        system, _ = build(validate(doc))
        names |= {type(fe).__name__ for fe in system.external}
    assert {"GradeForce", "CurveResistance", "PneumaticBrakes", "RunningResistance", "Traction",
            "DynamicBrake"} <= names


def test_a_series_with_a_locking_member_locks_on_the_compiled_path():
    """The interface connection itself (the series) logs its member's locks, and both members are
    locked at once somewhere in the run with theoretical gears on both cars (the series rigid)."""
    for gear, both in (("aar-standard-friction", False), ("russian-friction-theoretical", True)):
        doc = unlike_lockable_gears(gear)
        sc = validate(doc)
        system, _ = build(sc)
        assert attach(system, "compiled") == "compiled"
        key = next(k for k, g in system.conns.groups.items() if type(g.elem).__name__ == "Series")
        g = system.conns.groups[key]
        seen_rigid = []
        integrator = Integrator(system, SolverOptions(rtol=sc.solver.rtol))
        original = system.conns.reset

        def spy(*args, **kwargs):
            out = original(*args, **kwargs)
            seen_rigid.append(bool(g.elem.rigid(g.z).any()))
            return out

        system.conns.reset = spy
        result = integrator.run(doc["run"]["t_end_s"])
        names = {system.conns.names[j] for j in g.conn}
        kinds = {e.kind for e in result.events if e.element in names}
        assert {"lock", "unlock_loading"} <= kinds, kinds
        assert any(seen_rigid) == both


def many_paths_impact() -> dict:
    """A car whose end is a parallel of 33 crumple zones: 67 guards per instance, more than the compiled
    kernel's guard buffer holds."""
    zone = {"model": "crumple_zone", "crush_m": [0.01, 0.3], "force_N": [5e5, 5e5]}
    return {
        "run": {"t_end_s": 0.05},
        "vehicles": {"car": {"kind": "wagon", "mass_kg": 40e3, "length_m": 14.0, "gear": "many"}},
        "gears": {"many": {"model": "parallel", "parts": [zone] * 33}},
        "consists": [{"name": "a", "vehicles": ["car"]}, {"name": "b", "vehicles": ["car"], "speed_kmh": 5.0,
                                                          "gap_m": 0.001}],
    }


def test_auto_falls_back_and_compiled_refuses_with_the_path():
    doc = many_paths_impact()
    doc["solver"] = {}
    result, system, _ = simulate(validate(doc), "")
    assert result.kernel.startswith("reference: element model 'parallel' has more than 64 guards")
    doc["solver"]["kernel"] = "compiled"
    with pytest.raises(ScenarioError) as exc:
        simulate(validate(doc), "")
    path, msg = exc.value.problems[0]
    assert path == "solver.kernel" and "more than 64 guards" in msg


CRASH_KINDS = {"tube_crush_start", "tube_crush_stop", "tube_exhausted", "shear_off", "free_motion", "gear_bottoming",
               "anticlimber_contact", "crumple_crush_start", "crumple_unload", "crumple_reload", "coupling"}


def test_crash_preset_equals_the_reference():
    """EN 15227 scenario 1 (parallel paths of coupler stacks and anticlimbers over crumple zones): the
    same peaks, the same crash events at the same times, the same energy budget. (The slack events of
    the couplings that start exactly closed may differ: both guards start at zero and round-off
    decides which side engages first.)"""
    k, r = _both(example("en15227_s1_identical_units.toml"))
    assert k["solver"]["kernel"] == "compiled"
    peak = max(max(c["max_compression_N"], c["max_tension_N"]) for c in r["connections"])
    for ck, cr in zip(k["connections"], r["connections"]):
        for f in ("max_compression_N", "max_tension_N"):
            assert abs(ck[f] - cr[f]) <= 1e-5 * peak, (ck["name"], f, ck[f], cr[f])

    def crash_events(s):
        return sorted((round(e["t_s"], 6), e["element"], e["kind"]) for e in s["events"] if e["kind"] in CRASH_KINDS)

    ek, er = crash_events(k), crash_events(r)
    assert [e[1:] for e in ek] == [e[1:] for e in er]
    assert max(abs(a[0] - b[0]) for a, b in zip(ek, er)) <= 2e-6
    ke0 = r["energy"]["initial_kinetic_J"]
    for key in ("dissipated_J", "stored_J", "final_kinetic_J"):
        assert abs(k["energy"][key] - r["energy"][key]) <= 1e-6 * ke0, key


@pytest.mark.parametrize("name", ["en15227_s2_80t_wagon.toml", "en15227_s3_15t_obstacle.toml"])
def test_series_crash_presets_run_compiled_and_converge(name):
    """EN 15227 scenarios 2 and 3 (the obstacle's crumple zone or the wagon's side buffers in series
    with the unit's front end, ``buffers/series.py``) run on the compiled path; its peaks equal the
    reference's, and its crash events stay put at a 10x tighter tolerance. (The reference path itself
    scatters by ~5e-5 s in scenario 3's first crumple-zone crush start between 1e-7, 1e-8 and 1e-9,
    0.032557 / 0.032621 / 0.032580 s, where the compiled path gives 0.032525 s at all three: there the
    split has two roots, and the reference's warm-started Newton step follows its history, the compiled
    bracket the state alone. The paths are compared on peaks and energy, the compiled one on its
    convergence.)"""
    doc = example(name)
    k, r = _both(doc)
    assert k["solver"]["kernel"] == "compiled" and r["solver"]["kernel"].startswith("reference")
    peak = max(max(c["max_compression_N"], c["max_tension_N"]) for c in r["connections"])
    for ck, cr in zip(k["connections"], r["connections"]):
        for f in ("max_compression_N", "max_tension_N"):
            assert abs(ck[f] - cr[f]) <= 1e-5 * peak, (ck["name"], f, ck[f], cr[f])
    ke0 = r["energy"]["initial_kinetic_J"]
    assert abs(k["energy"]["dissipated_J"] - r["energy"]["dissipated_J"]) <= 2e-5 * ke0
    assert abs(k["energy"]["balance_error_J"]) < 1e-6 * ke0

    def crash_events(s):
        return sorted((round(e["t_s"], 6), e["element"], e["kind"]) for e in s["events"] if e["kind"] in CRASH_KINDS)

    ek, er = crash_events(k), crash_events(r)
    assert {e[1:] for e in ek} == {e[1:] for e in er}
    tight = copy.deepcopy(doc)
    tight["solver"]["rtol"] = 0.1 * doc["solver"]["rtol"]
    sc = validate(tight)
    result, system, _ = simulate(sc, "")
    et = crash_events(summary(result, system, sc))
    assert [e[1:] for e in et] == [e[1:] for e in ek]
    assert max(abs(a[0] - b[0]) for a, b in zip(ek, et)) <= 5e-6


class _CompareEvery:
    """A recorder that, at every n-th sample of a compiled run, evaluates the same state on both paths."""

    def __init__(self, system, every=5):
        self.sys, self.every, self.k, self.checked = system, every, 0, 0
        self.worst, self.worst_guard = 0.0, 0.0

    def start(self, meta):
        pass

    def event(self, e):
        pass

    def finish(self, status, reason=""):
        pass

    def sample(self, smp):
        self.k += 1
        if self.k % self.every:
            return
        s = self.sys
        y = np.concatenate([smp.x, smp.v, np.zeros(s.ny - 2 * s.n)])
        kern = s.kernel
        dy_k, ak = kern.evaluate(smp.t, y)
        s.kernel = None
        try:
            dy_r, ar = s.evaluate(smp.t, y)
            g_r = s.guards(ar)
        finally:
            s.kernel = kern
        sc = np.maximum(np.abs(dy_r), 1.0)
        gs = np.maximum(np.abs(g_r), 1.0)
        self.worst = max(self.worst, float(np.max(np.abs(dy_k - dy_r) / sc)))
        self.worst_guard = max(self.worst_guard, float(np.max(np.abs(ak.g - g_r) / gs)))
        np.testing.assert_array_equal(ak.rigid, ar.rigid)
        self.checked += 1


@pytest.mark.parametrize("name", ["en15227_s1_identical_units.toml", "shunting_impact.toml",
                                  "en15227_s2_80t_wagon.toml"])
def test_every_visited_state_evaluates_alike(name):
    """Along a whole compiled run, the evaluations (derivatives and every guard) in the states visited,
    modes included, equal the reference's: derivatives to round-off, guards to the tolerance of the
    series split (below). (Not scenario 3: where the obstacle's crumple
    zone ends its ramp the series split ``f_A(u_A) = f_B(u - u_A)`` has more than one root, the
    unit's front end softening, and the reference's split, warm-started from its previous one, may
    take another root than the compiled bracket: ``test_series_crash_presets_run_compiled_and_converge``.)"""
    from drawbar.consists.integrator import Integrator
    from drawbar.consists.run import solver_options

    sc = validate(example(name))
    system, _ = build(sc)
    assert attach(system, "compiled") == "compiled"
    rec = _CompareEvery(system)
    result = Integrator(system, solver_options(sc), rec).run(sc.run.t_end_s)
    assert result.status == "complete"
    assert rec.checked > 50
    assert rec.worst < 1e-9
    # a series member's guards are strokes of the split f_A(u_A) = f_B(u - u_A), solved on each path
    # to a force tolerance of 1e-12 (|f| + 1) N: near zero force, where a member's curve is flat, the
    # split stroke is fixed only to some 1e-8 m (8.4e-9 seen on scenario 2 at 0.061 s, connection at 2 N)
    assert rec.worst_guard < 5e-8


def test_without_numba_runs_take_the_reference_path():
    """A machine where numba cannot be imported still runs everything, on the numpy path."""
    import subprocess
    import sys

    code = ("import sys; sys.modules['numba'] = None\n"
            "import tomllib\n"
            "from consists.run import simulate\n"
            "from consists.scenario import validate\n"
            "sc = validate(tomllib.load(open('examples/two_car_impact.toml', 'rb')))\n"
            "r, _, _ = simulate(sc, '')\n"
            "print(r.status, '|', r.kernel)\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    status, kernel = p.stdout.strip().split(" | ")
    assert status == "complete" and kernel.startswith("reference: numba is not available")
