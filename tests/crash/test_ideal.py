"""Ideal collision resistance characteristic: designed stepped levels crush in order, equal strengths do
not (verified by simulation, not by the static formula: docs/physics.md §6)."""
import pytest

from drawbar.crash import ideal
from tests.conftest import run_doc

MASSES = [40e3] * 4
V, F1, S = 10.0, 1.0e6, 0.5


@pytest.fixture(scope="module")
def design():
    return ideal.design(MASSES, MASSES, V, F1, S)


def test_design_levels_and_energy(design):
    E = 0.5 * (160e3 * 160e3 / 320e3) * V**2
    assert abs(design.energy_J - E) < 1e-6 * E
    absorbed = sum(len(L.interfaces) * L.force_N * L.stroke_m for L in design.levels)
    assert abs(absorbed - E) < 1e-6 * E
    forces = [L.force_N for L in design.levels]
    assert forces == sorted(forces) and forces[1] > forces[0]
    # docs/physics.md §6 static share for identical cars: (n - k)/(n - k + 1), n = 4
    assert [round(L.static_ratio, 12) for L in design.levels[1:]] == [round(3 / 4, 12), round(2 / 3, 12), 0.5]
    assert [L.interfaces for L in design.levels[:2]] == [["A1|B1"], ["A1|A2", "B1|B2"]]


def test_designed_characteristic_crushes_in_order(design):
    s, _ = run_doc(ideal.scenario(design))
    assert s["status"] == "complete", s["reason"]
    rep = ideal.crush_order(design, s["events"])
    assert rep["in_order"], rep["breaks"]
    names = ideal.interface_names(design)
    start = rep["crush_start_s"]
    # every used level crushed, each after the one before was exhausted
    for lo, hi in zip(design.levels, design.levels[1:]):
        t_done = max(rep["exhausted_s"][names[n]] for n in lo.interfaces)
        assert min(start[names[n]] for n in hi.interfaces) >= t_done
    # the last level needed crushes but is not used up (the design's stroke for it is an upper bound:
    # part of the energy stays elastic in the solid jolts and comes back as rebound)
    last = design.levels[-1]
    crush = {c["name"]: c["max_gear_travel_m"] for c in s["connections"]}
    for n in last.interfaces:
        assert 0 < crush[names[n]] <= last.stroke_m
        assert names[n] not in rep["exhausted_s"]


def test_equal_strengths_break_the_order(design):
    eq = ideal.equal_strength(design)
    s, _ = run_doc(ideal.scenario(eq))
    assert s["status"] == "complete", s["reason"]
    rep = ideal.crush_order(eq, s["events"])
    assert not rep["in_order"]
    first = rep["breaks"][0]
    assert first["level"] >= 2 and first["before_level"] == 1  # an inner zone starts before the first is used


def test_too_little_stroke_is_an_error():
    with pytest.raises(ValueError, match="cannot absorb"):
        ideal.design([40e3] * 2, [40e3] * 2, 20.0, 0.5e6, 0.1)


def test_wall_case_overshoot_is_found_and_designed_out():
    """Into a rigid wall each car's front stops abruptly when its zone is used up: the first design's
    order breaks there (dynamic overshoot); raising the steps until the simulation agrees fixes it."""
    def run(doc):
        return run_doc(doc)[0]["events"]

    d, tries = ideal.design_verified([40e3] * 4, None, 5.0, 1.0e6, 0.5, run)
    assert not tries[0]["in_order"] and tries[-1]["in_order"] and len(tries) >= 2
    assert tries[-1]["dynamic_factor"] > tries[0]["dynamic_factor"]
    assert ideal.crush_order(d, run(ideal.scenario(d)))["in_order"]
