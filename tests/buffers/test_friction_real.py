"""Friction gear, real characteristic: quasi-static cycles on the input curves, loop energy, both
transition formulations, velocity-dependent friction, solid stop, bad input."""
import numpy as np
import pytest
from scipy.optimize import brentq

from drawbar.consists.integrator import Integrator
from drawbar.consists.registry import catalog
from drawbar.consists.scenario import ScenarioError, validate
from tests.buffers.cycle import curve_energy, wall_cycle
from tests.conftest import pair_doc

AAR = catalog()["aar-standard-friction"].params.model_dump()
XL, FL = AAR["loading_stroke_m"], AAR["loading_force_N"]
XU, FU = AAR["unloading_stroke_m"], AAR["unloading_force_N"]
FMAX = max(FL)


def stroke_for(ke, x, f):
    """Stroke at which the work along the loading table equals ``ke`` (closed form of the impact)."""
    return brentq(lambda u: curve_energy(x, f, u) - ke, 1e-6, x[-1])


def test_locked_stiffness_cycle_follows_curves_and_loop_area():
    m, v = 50e3, 1.2
    ke = 0.5 * m * v**2
    s, r = wall_cycle(AAR, m, v, t_end=0.6)
    c = s["connections"][0]
    umax = stroke_for(ke, XL, FL)
    assert abs(c["max_gear_travel_m"] - umax) < 0.005 * umax
    K = AAR["k_lock_N_per_m"]
    ftop = np.interp(umax, XL, FL)
    load = r["w"] > 1e-3
    assert np.all(np.abs(r["F"][load] - np.interp(r["u"][load], XL, FL)) < 0.01 * FMAX)
    # unloading: down the locked-stiffness line, then on the unloading curve
    unl = (r["w"] < -1e-3) & (r["u"] > 0)
    expect = np.maximum(np.interp(r["u"][unl], XU, FU), ftop - K * (umax - r["u"][unl]))
    assert np.all(np.abs(r["F"][unl] - expect) < 0.01 * FMAX)
    assert unl.sum() > 50 and load.sum() > 50
    # energy per cycle = area of the loop: loading curve, K line, unloading curve (from the tables)
    u1 = brentq(lambda x: np.interp(x, XU, FU) - (ftop - K * (umax - x)), 0.0, umax)
    area = curve_energy(XL, FL, umax) - 0.5 * (ftop + np.interp(u1, XU, FU)) * (umax - u1) - curve_energy(XU, FU, u1)
    assert abs(c["dissipated_J"] - area) < 0.01 * area
    kinds = [e["kind"] for e in s["events"]]
    assert kinds == ["contact", "reversal", "on_unloading", "separation"]
    # the transition is compliant, not a rigid lock
    assert not any(k == "lock" for k in kinds)


def test_near_rigid_lock_absorbs_the_area_between_the_curves():
    gear = dict(AAR, k_lock_N_per_m=1e10)
    m, v = 50e3, 1.2
    s, r = wall_cycle(gear, m, v, t_end=0.6)
    umax = stroke_for(0.5 * m * v**2, XL, FL)
    between = curve_energy(XL, FL, umax) - curve_energy(XU, FU, umax)
    assert abs(s["connections"][0]["dissipated_J"] - between) < 0.01 * between


def test_velocity_blend_cycle():
    gear = dict(AAR, transition="velocity_blend", v_load_mps=0.02, v_unload_mps=0.01)
    m, v = 50e3, 1.2
    s, r = wall_cycle(gear, m, v, t_end=0.6)
    umax = stroke_for(0.5 * m * v**2, XL, FL)
    load, unl = r["w"] >= 0.02, (r["w"] <= -0.01) & (r["u"] > 0)
    assert load.sum() > 50 and unl.sum() > 50, "loading and unloading must both be recorded"
    assert np.all(np.abs(r["F"][load] - np.interp(r["u"][load], XL, FL)) < 0.01 * FMAX)
    assert np.all(np.abs(r["F"][unl] - np.interp(r["u"][unl], XU, FU)) < 0.01 * FMAX)
    # the blend: between the curves while |w| is inside the band, C1 in the stroke rate
    band = (r["w"] > -0.01) & (r["w"] < 0.02) & (r["u"] > 0.001)
    assert band.sum() > 5, "no sample in the transition band"
    fl, fu = np.interp(r["u"][band], XL, FL), np.interp(r["u"][band], XU, FU)
    assert np.all((r["F"][band] <= fl * (1 + 1e-9)) & (r["F"][band] >= fu * (1 - 1e-9)))
    between = curve_energy(XL, FL, umax) - curve_energy(XU, FU, umax)
    assert abs(s["connections"][0]["dissipated_J"] - between) < 0.01 * between


def test_tf880_class_reproduces_its_rating_point():
    """Impact energy = rated capacity 61.7 kJ: stroke 74.4 mm and force 2.52 MN (Miner TF-880 rating)."""
    gear = catalog()["tf880-class"].params.model_dump()
    m = 60e3
    v = (2 * 61.7e3 / m) ** 0.5
    s, r = wall_cycle(gear, m, v, t_end=0.6)
    c = s["connections"][0]
    assert abs(c["max_gear_travel_m"] - 0.0744) < 0.01 * 0.0744
    assert abs(c["max_compression_N"] - 2.52e6) < 0.01 * 2.52e6


@pytest.mark.parametrize("transition", ["locked_stiffness", "velocity_blend"])
def test_velocity_dependent_friction_raises_force_with_speed(transition):
    """Same impact energy at three speeds: a rate-free gear gives the same peak (it depends on the
    energy only), a gear with velocity-dependent friction a higher peak the faster the impact."""
    ke = 30e3
    peaks = {}
    for gain in (0.0, 0.5):
        gear = dict(AAR, transition=transition, friction_rate_gain=gain, friction_rate_speed_mps=0.5)
        peaks[gain] = []
        for v in (0.5, 1.0, 2.0):
            s, r = wall_cycle(gear, 2 * ke / v**2, v, t_end=1.0)
            peaks[gain].append(s["connections"][0]["max_compression_N"])
            assert abs(s["energy"]["balance_error_J"]) < 1e-4 * ke
    p0, p1 = np.array(peaks[0.0]), np.array(peaks[0.5])
    assert np.ptp(p0) < 0.01 * p0.mean()
    assert np.all(np.diff(p1) > 0.02 * p1[0])  # rises with the impact speed


@pytest.mark.parametrize("transition", ["locked_stiffness", "velocity_blend"])
def test_preload_and_continuous_solid_stop(transition, monkeypatch):
    """Continuity at the stop seen in the samples either side of its reset: with every event ending its
    step (a kink kept inside a step has no sample of its own), then the same events and peak with
    kinks kept inside steps."""
    gear = dict(AAR, preload_N=150e3, transition=transition)
    m, v = 80e3, 1.5  # 90 kJ > 45 kJ + preload work: bottoms
    whole, _ = wall_cycle(gear, m, v, t_end=0.6)
    monkeypatch.setattr(Integrator, "kinks_whole", False)
    s, r = wall_cycle(gear, m, v, t_end=0.6)
    assert [e["kind"] for e in whole["events"]] == [e["kind"] for e in s["events"]]
    assert max(abs(a["t_s"] - b["t_s"]) for a, b in zip(whole["events"], s["events"])) < 1e-6
    peak = s["connections"][0]["max_compression_N"]
    assert abs(whole["connections"][0]["max_compression_N"] - peak) < 1e-5 * peak
    load = (r["w"] > 1e-3) & (r["u"] > 0.005) & (r["u"] < XL[-1])
    assert load.sum() > 20, "no loading sample below the travel"
    assert np.all(np.abs(r["F"][load] - (np.interp(r["u"][load], XL, FL) + 150e3)) < 0.01 * FMAX)
    kinds = [e["kind"] for e in s["events"]]
    assert "bottoming" in kinds and "solid_released" in kinds
    for e in s["events"]:
        if e["kind"] in ("bottoming", "solid_released"):
            at = np.flatnonzero(np.abs(r["t"] - e["t_s"]) < 1e-12)
            assert at.size >= 2
            assert np.ptp(r["F"][at]) < 1e-6 * FMAX  # no jump in force at the stop
    assert s["connections"][0]["max_compression_N"] > FMAX + 150e3  # the solid stop took the rest


def _problems(gear):
    with pytest.raises(ScenarioError) as exc:
        validate(pair_doc(gear, 40e3, None, 1.0))
    return exc.value.problems


@pytest.mark.parametrize("change,path,detail", [
    ({"loading_stroke_m": [0, 0.02, 0.01, 0.0568]}, "gears.g.loading_stroke_m", "increase"),
    ({"unloading_force_N": [0, 120e3, 1.5e6]}, "gears.g.unloading_force_N", "above loading"),
    ({"loading_force_N": [0, 120e3, 681e3]}, "gears.g.loading_force_N", "one force per"),
    ({"loading_force_N": [0, 120e3, 681e3, -5.0]}, "gears.g.loading_force_N[3]", "greater than or equal to 0"),
    ({"k_lock_N_per_m": 20e6}, "gears.g.k_lock_N_per_m", "steepest slope"),
    ({"travel_m": 0.2}, "gears.g.travel_m", "last loading stroke"),
    ({"transition": "sticky"}, "gears.g.transition", "sticky"),
])
def test_bad_curves_name_the_field(change, path, detail):
    probs = _problems(dict(AAR, **change))
    assert any(p == path and detail in m for p, m in probs), probs
