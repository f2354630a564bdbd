"""V7: a linear chain of n equal cars and springs follows modal superposition from K = T^T k T."""
import numpy as np
import scipy.linalg as sla

from drawbar.consists.builder import build
from drawbar.consists.scenario import validate
from tests.conftest import run_doc


def chain_doc(n, m, k, v0, t_end):
    return {
        "run": {"t_end_s": t_end, "output_rate_hz": 1000},
        "solver": {"rtol": 1e-10, "max_step_s": 1e-3},
        "gears": {"s": {"model": "spring", "k_N_per_m": k}},
        "vehicles": {"car": {"kind": "wagon", "mass_kg": m, "length_m": 15.0, "gear": "s"}},
        "consists": [
            {"name": "train", "vehicles": [{"type": "car", "count": n - 1}]},
            {"name": "kicker", "vehicles": ["car"], "speed_kmh": v0 * 3.6},
        ],
    }


def test_v7_modal_superposition(kernel):
    n, m, k, v0, t_end = 5, 50e3, 16e6, 1.0, 0.4
    doc = chain_doc(n, m, k, v0, t_end)
    # every coupling holds two identical gears in series (one per car end): effective k/2
    s, rec = run_doc(doc, kernel=kernel)
    # independent reference: eigen-decomposition of the hand-written chain matrices
    k_eff = np.full(n - 1, k / 2)
    T = np.zeros((n - 1, n))
    for j in range(n - 1):
        T[j, j], T[j, j + 1] = -1, 1
    K = T.T @ np.diag(k_eff) @ T
    M = np.eye(n) * m
    w2, phi = sla.eigh(K, M)
    w = np.sqrt(np.clip(w2, 0, None))
    vel0 = np.zeros(n)
    vel0[-1] = v0
    q0dot = phi.T @ M @ vel0

    def strokes(t):
        q = np.where(w > 1e-9, q0dot * np.sin(w * t) / np.where(w > 1e-9, w, 1), q0dot * t)
        return T @ (phi @ q)

    # the interface between consists starts open at zero gap and only pushes: compare while all
    # couplings are engaged is unnecessary for springs acting both ways inside the consist; restrict the
    # comparison to the time before the interface (index n-2) first goes into tension
    t = rec.array("t")
    d = rec.array("stroke")
    d_ref = np.array([strokes(ti) for ti in t])
    first_tension = np.flatnonzero(d_ref[:, -1] < 0)
    stop = first_tension[0] if first_tension.size else len(t)
    assert stop > 50
    err = np.max(np.abs(d[:stop] - d_ref[:stop]))
    assert err < 1e-3 * np.max(np.abs(d_ref[:stop]))


def test_natural_frequencies_from_builder_match_hand_matrix():
    n, m, k = 6, 40e3, 10e6
    doc = chain_doc(n, m, k, 0.0, 0.1)
    doc["consists"] = [{"name": "train", "vehicles": [{"type": "car", "count": n}]}]
    system, _ = build(validate(doc))
    f, phi = system.natural_modes()
    # closed form for a free-free chain of equal masses and springs: w_r = 2 sqrt(k/m) sin(r pi / (2n))
    r = np.arange(n)
    f_ref = 2 * np.sqrt((k / 2) / m) * np.sin(r * np.pi / (2 * n)) / (2 * np.pi)
    assert np.allclose(f, f_ref, rtol=1e-9, atol=1e-9)
    assert abs(f[0]) < 1e-6  # rigid-body mode
