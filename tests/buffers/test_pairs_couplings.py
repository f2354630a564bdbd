"""Side-buffer pair and screw coupling, each on its own: quasi-static cycles on their curves and the
energy of a cycle (area between the curves: psi x loading work for the pair, zero for the elastic
coupling)."""
import numpy as np
import pytest

from drawbar.consists.registry import catalog
from drawbar.consists.scenario import ScenarioError, validate
from tests.buffers.cycle import loop_area, wall_cycle
from tests.conftest import pair_doc


@pytest.mark.parametrize("name", ["en15551-a", "en15551-c"])
def test_side_buffer_pair_cycle(name):
    p = catalog()[name].params
    b = p.buffer
    e_full = 2 * b.power_force_N * b.power_stroke_m / 3  # the pair's work to full stroke (n = 2)
    assert abs(e_full - catalog()[name].rated["capacity_J"]) < 1e-6 * e_full  # = 2 x category energy
    m = 80e3
    ke = 0.6 * e_full
    s, r = wall_cycle(p.model_dump(), m, (2 * ke / m) ** 0.5, t_end=1.0)
    vt = b.transition_speed_mps
    fl = 2 * b.power_force_N * (np.maximum(r["u"], 0) / b.power_stroke_m) ** 2
    load, unl = r["w"] >= vt, (r["w"] <= -vt) & (r["u"] > 0)
    assert load.sum() > 50 and unl.sum() > 50
    assert np.all(np.abs(r["F"][load] - fl[load]) < 0.01 * r["F"].max())
    assert np.all(np.abs(r["F"][unl] - (1 - b.absorption_ratio) * fl[unl]) < 0.01 * r["F"].max())
    c = s["connections"][0]
    assert abs(c["dissipated_J"] - b.absorption_ratio * ke) < 0.01 * b.absorption_ratio * ke
    assert abs(loop_area(r["u"], r["F"]) - c["dissipated_J"]) < 0.01 * c["dissipated_J"]


def test_screw_coupling_end_cycle_is_elastic():
    """One coupling end in its own (stretch) coordinate: link alone to the preload, then link and
    draw gear in series, then the link alone; unloading on the same line, no energy absorbed."""
    p = catalog()["screw-coupling-uic"].params
    m, v = 40e3, 1.0
    s, r = wall_cycle(p.model_dump(), m, v, t_end=1.0)
    f = np.linspace(0.0, 1.2e6, 4001)
    u_of_f = f / p.link_k_N_per_m + np.clip((f - p.draw_gear_preload_N) / p.draw_gear_k_N_per_m, 0.0,
                                            p.draw_gear_travel_m)
    on = r["u"] > 0
    assert np.all(np.abs(r["F"][on] - np.interp(r["u"][on], u_of_f, f)) < 0.01 * r["F"].max())
    assert abs(s["connections"][0]["dissipated_J"]) < 1e-4 * 0.5 * m * v**2
    assert abs(abs(s["final_speeds_mps"][1]) - v) < 1e-3 * v
    kinds = [e["kind"] for e in s["events"]]
    assert "overload" in kinds and "overload_end" in kinds  # 20 kJ pushes it past 850 kN


def test_bad_pair_and_coupling_input():
    with pytest.raises(ScenarioError) as exc:
        validate(pair_doc({"model": "side_buffers", "buffer": "en15551-a", "n_parallel": 0}, 40e3, None, 1.0))
    assert any(p == "gears.g.n_parallel" for p, _ in exc.value.problems)
    with pytest.raises(ScenarioError) as exc:
        validate(pair_doc({"model": "screw_coupling", "draw_gear_k_N_per_m": -1, "draw_gear_travel_m": 0.05,
                           "link_k_N_per_m": 1e8}, 40e3, None, 1.0))
    assert any(p == "gears.g.draw_gear_k_N_per_m" and "-1" in m for p, m in exc.value.problems)
