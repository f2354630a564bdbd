"""Connection behaviour: solid stop continuous in force, compression-only / tension-only, C matrix."""
import numpy as np
import pytest

from drawbar.consists.builder import build
from drawbar.consists.scenario import validate
from tests.conftest import pair_doc, run_doc


def test_solid_stop_is_continuous_in_force_and_energy_closes():
    kL, travel = 20e6, 0.04
    gear = {"model": "friction_theoretical", "kL_N_per_m": kL, "eta": 0.7, "travel_m": travel,
            "k_solid_N_per_m": 200e6}
    s, rec = run_doc(pair_doc(gear, 80e3, 80e3, 2.0, t_end=0.5))
    bottoming = [e for e in rec.events if e.kind == "bottoming"]
    assert len(bottoming) == 1
    # at bottoming the force equals the loading line at the travel limit: no jump
    assert bottoming[0].values["force_N"] == pytest.approx(kL * travel, rel=1e-4)
    F, t = rec.array("force")[:, 0], rec.array("t")
    i = int(np.searchsorted(t, bottoming[0].t))
    assert abs(F[i + 1] - F[i - 1]) < 0.05 * kL * travel  # neighbouring samples differ by little
    assert s["connections"][0]["max_compression_N"] > kL * travel  # the solid line carried more
    assert abs(s["energy"]["balance_error_J"]) < 1e-3 * s["energy"]["initial_kinetic_J"]


def test_solid_gear_is_released_only_while_unloading():
    """A theoretical friction gear at its solid stop leaves it back below the travel *and* unloading.
    A stroke just below the travel that is compressing again (a graze the event location catches on
    its rising side) stays solid: released there, the gear would have to lock at once at a non-zero
    stroke rate, which ended a 2-loco + 450-wagon emergency braking run as a model error at 19.687 s.
    Both paths: the element's guards and the compiled kernel's."""
    from drawbar.buffers.friction_theoretical import SOLID, FrictionTheoretical, FrictionTheoreticalParams
    from drawbar.consists.kernel.elements import friction_theoretical as kernel_ft

    T = 0.1
    el = FrictionTheoretical([FrictionTheoreticalParams(kL_N_per_m=20e6, kU_N_per_m=5e6, travel_m=T)])
    z = el.initial_state()
    z[:, 0] = SOLID
    pf = el.kernel_arrays()[0]  # the block the train kernel reads
    cases = {  # (u, w): whether the release guard fires
        (T + 1e-3, -0.5): False,  # in the solid, unloading: not yet at the travel
        (T - 1e-6, -0.5): True,  # back below the travel, unloading: released
        (T - 1e-6, +0.07): False,  # below the travel but compressing again: stays solid
        (T + 1e-3, +0.5): False,
    }
    for (u, w), fires in cases.items():
        ua, wa = np.array([u]), np.array([w])
        f = el.force(ua, wa, z)
        assert bool(el.guards(ua, wa, f, z)[0, 0] > 0) == fires, (u, w)
        g = np.zeros(2)
        kernel_ft(pf, 0, 0, z, 0, u, w, g, 0, True)
        assert bool(g[0] > 0) == fires, ("kernel", u, w)


def _two_cars_pulling_apart(vt_extra):
    doc = pair_doc(None, 50e3, 50e3, 0.0, t_end=0.6)
    doc["gears"]["s"] = {"model": "spring", "k_N_per_m": 10e6}
    doc["vehicles"]["front"].update(vt_extra)
    doc["vehicles"]["rear"].update(vt_extra)
    doc["consists"] = [{"name": "t", "vehicles": ["front", "rear"]}]
    return doc


@pytest.mark.parametrize("speed_kmh,sign", [(-3.6, -1), (3.6, +1)])
def test_tension_only_and_compression_only(speed_kmh, sign):
    # rear car moving backwards (-) stretches the coupling, forwards (+) compresses it
    for extra, acts in [({"draft_gear": "s"}, -1), ({"buff_gear": "s"}, +1), ({"gear": "s"}, 0)]:
        doc = _two_cars_pulling_apart(extra)
        doc["consists"] = [{"name": "a", "vehicles": ["front"]}, {"name": "b", "vehicles": ["rear"], "speed_kmh": speed_kmh}]
        # inside one consist so that the draft side exists
        doc["consists"] = [{"name": "t", "vehicles": ["front", "rear"]}]
        doc["vehicles"]["rear"]["kind"] = "wagon"
        sc = validate(doc)
        system, _ = build(sc)
        system.v0[1] = speed_kmh / 3.6
        from drawbar.consists.integrator import Integrator
        r = Integrator(system).run(0.6)
        st = r.stats[0]
        if acts == 0 or acts == sign:
            assert (st.max_compression_N if sign > 0 else st.max_tension_N) > 1e4
        else:
            assert st.max_compression_N == 0 and st.max_tension_N == 0


def test_damping_matrix_is_T_transpose_c_T():
    doc = pair_doc({"model": "spring", "k_N_per_m": 10e6, "c_Ns_per_m": 4e4}, 50e3, 50e3, 1.0)
    doc["vehicles"]["front"]["gear"] = "g"
    doc["consists"] = [{"name": "t", "vehicles": ["front", "rear", "front"]}]
    system, _ = build(validate(doc))
    C = system.damping_matrix()
    c = 4e4 / 2  # two dampers in series at each coupling
    ref = np.array([[c, -c, 0], [-c, 2 * c, -c], [0, -c, c]])
    assert np.allclose(C, ref)
