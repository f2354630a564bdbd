"""Natural frequencies and mode shapes of a consist, linearised about its initial state.

Seed ch. 1 §1 (Lu 2011, combined-matrix method): ``K = T^T k T`` with ``T`` the incidence matrix and
``k`` one stiffness per connection; the modes solve ``K phi = omega^2 M phi`` (``scipy.linalg.eigh``).

Each connection's ``k`` comes from its element through the element protocol (``buffers/base.py``):

* ``stiffness="loading"``: the tangent of the element's force at the linearisation stroke ``u_lin``
  (default 0, the unloaded initial state), at zero stroke rate, by a one-sided difference of
  ``force(u, 0, z)`` in the element's initial mode;
* ``stiffness="locked"``: the locked stiffness of friction gears (the element hook
  ``locked_stiffness_N_per_m``: ``k_lock_N_per_m`` of a real characteristic); a theoretical friction gear locks rigidly, so its connection becomes a rigid link
  that joins its two bodies (the eigenproblem is then reduced to the groups of bodies that move
  together). Elements without a locked branch keep their loading tangent.

Identical units in series (``n_series``) give ``k_unit / n``. Slack and the gap between consists are
taken as closed (the linearisation is about the gear, not the free play, where the stiffness is 0).
Fixed bodies (walls) are removed; a free train has one rigid-body mode (``omega = 0``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from drawbar.buffers.base import family_of

from .system import TrainSystem

STIFFNESS_CHOICES = ("loading", "locked")
_H_M = 1e-6  # difference step of the tangent (m of element stroke)


@dataclass
class ModalResult:
    """Modes of one consist; shapes are columns over *all* bodies (0 on fixed bodies)."""

    frequencies_Hz: np.ndarray
    shapes: np.ndarray  # (n_bodies, n_modes), mass-normalised: phi^T M phi = I
    body_names: list[str]
    connection_names: list[str]
    connection_stiffness_N_per_m: np.ndarray  # inf for a rigid (locked) link
    n_rigid_body: int
    stiffness: str
    notes: list[str] = field(default_factory=list)

    @property
    def omega_rad_s(self) -> np.ndarray:
        return 2 * np.pi * self.frequencies_Hz

    def table(self):
        """One row per mode: index, frequency, period, rigid-body flag."""
        import pandas as pd

        f = self.frequencies_Hz
        rigid = np.zeros(f.size, dtype=bool)
        rigid[: self.n_rigid_body] = True
        with np.errstate(divide="ignore"):
            period = np.where(rigid, np.inf, 1.0 / np.where(f > 0, f, 1.0))
        return pd.DataFrame({"mode": np.arange(1, f.size + 1), "frequency_Hz": f, "omega_rad_s": 2 * np.pi * f,
                             "period_s": period, "rigid_body": rigid})

    def to_dict(self, n_shapes: int | None = None) -> dict:
        k = n_shapes if n_shapes is not None else self.frequencies_Hz.size
        return {
            "stiffness": self.stiffness,
            "n_rigid_body": self.n_rigid_body,
            "frequencies_Hz": [float(v) for v in self.frequencies_Hz],
            "body_names": self.body_names,
            "shapes": [[float(v) for v in self.shapes[:, j]] for j in range(min(k, self.shapes.shape[1]))],
            "connections": [{"name": n, "stiffness_N_per_m": (None if not np.isfinite(s) else float(s))}
                            for n, s in zip(self.connection_names, self.connection_stiffness_N_per_m)],
            "notes": self.notes,
        }


def element_stiffness(params, stiffness: str = "loading", u_lin_m: float = 0.0) -> float:
    """Stiffness (N/m) of one element unit; ``inf`` for a rigid lock."""
    if stiffness not in STIFFNESS_CHOICES:
        raise ValueError(f"stiffness: expected one of {STIFFNESS_CHOICES}, got {stiffness!r}")
    if u_lin_m < 0:
        raise ValueError(f"u_lin_m: expected >= 0 (element compression), got {u_lin_m}")
    elem = family_of(params)([params])
    if stiffness == "locked":
        k_lock = elem.locked_stiffness_N_per_m()
        if k_lock is not None:
            return float(k_lock[0])
    z = elem.initial_state()
    if elem.rigid(z)[0]:  # starts locked (a rigid-plastic element): a rigid link
        return np.inf
    u0 = elem.rest_stroke(z) + u_lin_m
    w = np.zeros(1)
    f0 = elem.force(u0, w, z)
    f1 = elem.force(u0 + _H_M, w, z)
    return float((f1[0] - f0[0]) / _H_M)


def connection_stiffness(system: TrainSystem, stiffness: str = "loading", side: str = "buff",
                         u_lin_m: float = 0.0) -> np.ndarray:
    """Per connection stiffness (N/m): the chosen side's element, identical units in series."""
    if side not in ("buff", "draft"):
        raise ValueError(f"side: expected 'buff' or 'draft', got {side!r}")
    k = np.zeros(system.m)
    for j, spec in enumerate(system.conns.specs):
        p = spec.buff if side == "buff" else spec.draft
        p = p if p is not None else (spec.draft if side == "buff" else spec.buff)
        if p is None:
            continue
        k[j] = element_stiffness(p, stiffness, u_lin_m) / spec.n_series
    return k


def _groups(system: TrainSystem, rigid: np.ndarray) -> np.ndarray:
    """Group label per body after merging rigid links (union-find); fixed bodies share label -1."""
    parent = list(range(system.n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for j in np.flatnonzero(rigid):
        parent[root(system.front[j])] = root(system.rear[j])
    r = np.array([root(i) for i in range(system.n)])
    grounded = {r[i] for i in np.flatnonzero(system.fixed)}
    return np.array([-1 if ri in grounded else ri for ri in r])


def natural_modes(system: TrainSystem, stiffness: str = "loading", side: str = "buff", u_lin_m: float = 0.0,
          rigid_tol: float = 1e-6) -> ModalResult:
    """Modes of ``system`` (see module docstring). A mode counts as rigid-body when its frequency is
    below ``rigid_tol`` times the highest frequency."""
    k = connection_stiffness(system, stiffness, side, u_lin_m)
    rigid = ~np.isfinite(k)
    label = _groups(system, rigid)
    free_groups = sorted(set(label[label >= 0]))
    # x = G q: every body of a group moves with its group coordinate; grounded bodies do not move
    G = np.zeros((system.n, len(free_groups)))
    for c, gl in enumerate(free_groups):
        G[label == gl, c] = 1.0
    notes = []
    if rigid.any():
        notes.append(f"{int(rigid.sum())} connection(s) locked rigid: their bodies move as one")
    if np.any(k[~rigid] == 0):
        notes.append("some connections have zero stiffness at the linearisation stroke (e.g. a power-law "
                     "gear at u = 0): they add rigid-body modes; linearise about a loaded stroke")
    n_free = G.shape[1]
    if n_free == 0:
        return ModalResult(np.zeros(0), np.zeros((system.n, 0)), system.body_names, system.conns.names, k, 0,
                           stiffness, notes + ["no free body"])
    ke = np.where(rigid, 0.0, k)
    K = system.T.T @ (ke[:, None] * system.T)
    m = np.where(system.fixed, 0.0, system.m_inertial)
    Kr = G.T @ K @ G
    Mr = G.T @ (m[:, None] * G)
    w2, phi = sla.eigh(Kr, Mr)
    w = np.sqrt(np.clip(w2, 0.0, None))
    f = w / (2 * np.pi)
    n_rigid = int(np.count_nonzero(f <= rigid_tol * max(f.max(), 1e-300)))
    f[:n_rigid] = 0.0
    shapes = G @ phi
    # sign convention: the largest entry of each shape positive (eigh's sign is arbitrary)
    big = np.argmax(np.abs(shapes), axis=0)
    shapes = shapes * np.sign(shapes[big, np.arange(shapes.shape[1])])
    return ModalResult(f, shapes, system.body_names, system.conns.names, k, n_rigid, stiffness, notes)


def scenario_modes(sc, stiffness: str = "loading", side: str = "buff", u_lin_m: float = 0.0) -> ModalResult:
    """Build the train of scenario ``sc`` (no run) and return its modes."""
    from .builder import build

    system, _ = build(sc, external=[])
    return natural_modes(system, stiffness, side, u_lin_m)
