"""The collision process of docs/physics.md §6 (Lu 2011 ch. 6 §6) in the event log, two trains, public API."""
import numpy as np

from tests.conftest import run_doc

from ._docs import trains_doc

LEAD = "a.003|b.001"
ORDER = ["coupling", "gear_compress", "tube_crush_start", "tube_exhausted", "shear_off", "free_motion",
         "anticlimber_contact", "crumple_crush_start"]


def first_times(events, element):
    out = {}
    for e in events:
        if e["element"] == element and e["kind"] not in out:
            out[e["kind"]] = (e["t_s"], e.get("force_N", 0.0))
    return out


def test_leading_interface_goes_through_the_six_stages_in_order():
    s, rec = run_doc(trains_doc(n=3, v=10.0))
    assert s["status"] == "complete", s["reason"]
    ft = first_times(s["events"], LEAD)
    missing = [k for k in ORDER if k not in ft]
    assert not missing, missing
    times = [ft[k][0] for k in ORDER]
    assert times == sorted(times), list(zip(ORDER, times))
    assert times[-1] > times[0]
    # shear-off at its set force; the tube crushed at its own force before it
    assert abs(ft["shear_off"][1] - 1.6e6) < 1e-4 * 1.6e6
    assert abs(ft["tube_crush_start"][1] - 1.2e6) < 1e-4 * 1.2e6
    # free motion over the remaining gap: no force between shear-off and anticlimber contact
    t = rec.array("t")
    F = rec.array("force")[:, rec.meta.connection_names.index(LEAD)]
    between = (t > ft["shear_off"][0] + 1e-9) & (t < ft["anticlimber_contact"][0] - 1e-9)
    assert between.any() and np.all(F[between] == 0.0)
    # the same sequence at inner couplings of both trains, later
    for inner in ("a.002|a.003", "b.001|b.002"):
        fi = first_times(s["events"], inner)
        assert fi["tube_crush_start"][0] > ft["tube_crush_start"][0]


def test_automatic_coupling_keeps_the_trains_together():
    """At 0.5 m/s only stage 1 happens: the couplers couple, the gears take the impact elastically and the
    draft side then holds the units together; without automatic couplers they rebound apart."""
    coupled, _ = run_doc(trains_doc(n=1, v=0.5, t_end=2.0, gap=0.05))
    loose, _ = run_doc(trains_doc(n=1, v=0.5, t_end=2.0, gap=0.05, coupling_kmh=None))
    kinds_c = [e["kind"] for e in coupled["events"]]
    kinds_l = [e["kind"] for e in loose["events"]]
    assert kinds_c[0] == "coupling" and "tube_crush_start" not in kinds_c
    assert kinds_l[0] == "contact" and "coupling" not in kinds_l
    assert coupled["connections"][0]["max_tension_N"] > 0 and loose["connections"][0]["max_tension_N"] == 0
    vf_c, vf_l = coupled["final_speeds_mps"], loose["final_speeds_mps"]
    # loose: an elastic rebound (the gear is a spring), the struck unit ahead leaves faster
    assert vf_l[0] - vf_l[1] > 0.45
    # coupled: oscillating about the common speed, never separating by more than the gear stroke
    assert abs(vf_c[0] - vf_c[1]) <= 0.5 + 1e-9


def test_no_coupling_above_the_coupling_speed():
    s, _ = run_doc(trains_doc(n=1, v=10.0, coupling_kmh=15.0, t_end=0.4))
    kinds = [e["kind"] for e in s["events"] if e["element"] == "a.001|b.001"]
    assert kinds[0] == "contact" and "coupling" not in kinds and "shear_off" in kinds
