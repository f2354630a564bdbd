"""The checks of the shared element harness, as plain functions: ``tests/engine/test_element_harness.py``
runs them over every model's examples, ``tests/buffers/test_catalog.py`` over every catalog entry.

* force continuous at first contact: the element's own force at a vanishing stroke in its engaged
  initial state, and in a run the force right after every slack closing or contact (rate-independent
  models; a damped one starts at ``c w`` by design),
* the wrapper's slack band: a side is engaged only at or beyond the band's edge,
* dissipated energy never decreasing, in every connection,
* the energy balance closes (KE0 + W_ext = KE + stored + dissipated).
"""
import numpy as np

from drawbar.buffers.base import ElementParams, family_of
from tests.conftest import run_doc

SLACK_M = 0.02  # total free slack inside the standing consist (centred: 10 mm each way)
GAP_M = 0.01  # gap between the consists (the second connection)
BAND_TOL_M = 1e-6  # event location leaves the stroke within nanometres of the band edge
K_MAX_N_PER_M = 1e11  # the stiffest stiffness a parameter schema allows
#: the harness checks the numpy reference, the specification (tests/engine/test_kernel.py compares the twins)
KERNEL = "reference"


def harness_doc(params: dict, v=2.0):
    """Three cars, 20 mm slack: an impact that runs in, rebounds and stretches the couplings."""
    return {
        "run": {"t_end_s": 1.2, "output_rate_hz": 1000},
        "solver": {"rtol": 1e-8, "max_step_s": 1e-3},
        "gears": {"g": params},
        "vehicles": {"car": {"kind": "wagon", "mass_kg": 40e3, "length_m": 14.0, "gear": "g"}},
        "consists": [
            {"name": "standing", "vehicles": [{"type": "car", "count": 2}], "slack_m": SLACK_M},
            {"name": "cut", "vehicles": ["car"], "speed_kmh": v * 3.6, "gap_m": GAP_M},
        ],
    }


def check_engagement(params: ElementParams) -> None:
    """At first contact (``engage`` from the initial state, zero rate) the force rises from 0: a jump
    there is an impulse the integrator cannot carry (ElastoGap's rule). 1 nm of stroke at the stiffest
    allowed stiffness is 100 N."""
    elem = family_of(params)([params])
    z = elem.initial_state()
    elem.engage(0, z)
    for u in (1e-9, 1e-7):
        f = float(elem.force(np.array([u]), np.zeros(1), z)[0])
        assert 0.0 <= f <= K_MAX_N_PER_M * u + 1e-6, (params.model, u, f)


def check_run(params: ElementParams) -> None:
    """The harness impact with ``params`` at every car end: the run-level checks (module docstring)."""
    s, rec = run_doc(harness_doc(params.model_dump()), kernel=KERNEL)
    assert s["status"] == "complete", s["reason"]
    F = rec.array("force")
    mode = rec.array("mode")
    d = rec.array("stroke")
    diss = rec.array("dissipated")
    t = rec.array("t")
    # the slack band: a side is engaged only at or beyond its edge (mode > 0 buff, < 0 draft; the edge moves
    # out by an element's permanent set, never in); connection 0 has the centred slack, connection 1 the gap
    edge_buff = np.array([SLACK_M / 2, GAP_M]) - BAND_TOL_M
    edge_draft = np.array([-SLACK_M / 2, -np.inf]) + BAND_TOL_M
    for k in range(2):
        dk, mk = d[:, k], mode[:, k]
        assert np.all(dk[mk > 0] >= edge_buff[k]), f"buff engaged inside the band, connection {k}"
        assert np.all(dk[mk < 0] <= edge_draft[k]), f"draft engaged inside the band, connection {k}"
    # force continuous at first contact: the sample right after the reset of every slack closing
    closings = [e for e in rec.events if e.kind in ("contact", "slack_closed_buff", "slack_closed_draft")]
    assert closings, "no slack closed: the harness tested nothing"
    if family_of(params).is_rate_independent(params):
        names = list(rec.meta.connection_names)
        for e in closings:
            after = np.flatnonzero(t == e.t)[-1]
            k = names.index(e.element)
            # the stroke the event location left past the edge (nanometres) at the stiffest stiffness
            edge = SLACK_M / 2 if k == 0 else GAP_M
            past = max(abs(d[after, k]) - edge, 0.0)
            assert abs(F[after, k]) <= 1.0 + K_MAX_N_PER_M * past, (e.kind, e.t, F[after], d[after])
    # dissipated energy never decreases (tolerance: integration round-off)
    scale = s["energy"]["initial_kinetic_J"]
    assert np.all(np.diff(diss, axis=0) > -1e-6 * scale)
    assert np.all(diss[-1] >= -1e-6 * scale)
    # energy balance closes
    assert abs(s["energy"]["balance_error_J"]) < 1e-3 * scale
    # something happened: the moving car hit the standing ones
    assert np.max(F) > 0
