"""Rigid links of a train and the choice of which of them hold at an event instant.

A *rigid link* is a locked connection (a friction gear whose wedges stick, a rigid-plastic element
after reversal: row ``T_j`` of the incidence matrix) or a body held at rest by its brakes (a link to
the ground: row ``e_i``). Their forces ``lam`` solve ``(T_R M^-1 T_R^T) lam = T_R a_free``
(architecture.md, "Equation of motion").

Chain structure. Bodies are numbered front to rear and connections join neighbours, so with the rows
ordered along the train (ground link of body ``i`` at key ``2i``, a connection between ``i`` and
``i+1`` at ``2i+1``) the matrix is banded (half-bandwidth 2 for a chain: a connection shares a body
with the next connection and with two ground links). It is factored once per mode state by a banded
Cholesky decomposition (Golub & Van Loan, *Matrix Computations*, §4.3.5) and every solve is O(N).
Any other topology (a branch, consists meeting) only widens the band.

Redundancy. When a group of bodies joined by locked links is held to the ground twice (two braked,
held cars with a locked gear between them), the matrix is singular: the split of the load between the
gear and the two brakes is statically indeterminate. The links then form a graph over the bodies and
the ground; a spanning forest is kept (ground links first), and each link that closes a cycle is
*frozen*: it carries the constant force it had when the cycle closed (nothing in the group moves, so
its stroke and its bounds do not change either). The remaining matrix is regular.

Mode selection (Pfeiffer & Glocker, *Multibody Dynamics with Unilateral Contacts*, 1996, ch. 5; the
box-constrained LCP). At an event instant every link that may hold (locked connections, held bodies,
braked bodies standing at zero speed) gets its admissible force interval ``[lo, hi]`` (the lock bounds
of a gear, ``±`` the brake force of a car). The links that hold are chosen for all of them at once:
``lam`` in ``[lo, hi]`` with ``acc = b - A lam`` zero where ``lam`` is inside, ``acc >= 0`` at ``hi``
(the gear loads, the car slides forward) and ``acc <= 0`` at ``lo``. That is the optimality condition
of the convex quadratic programme ``min 1/2 lam' A lam - b' lam`` over the box, solved here by a
primal-dual active-set iteration (Hintermüller, Ito & Kunisch, SIAM J. Optim. 13, 2003) with a small
proximal term towards the forces before the event, which makes the answer unique when ``A`` is
singular: of all the admissible splits, the one that changes the forces least.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from drawbar.buffers.jit import njit

CONN, BODY = 0, 1


@njit(cache=True)
def chain_rows(front, rear, conns, bodies):
    """Rows of the links ``conns`` (connection indices) and ``bodies`` (held bodies), ordered along the
    train (a connection between ``i`` and ``i + 1`` at key ``2i + 1``, body ``i``'s ground link at ``2i``;
    equal keys in the order given): ``(kind, index)`` arrays, ``kind`` CONN or BODY. Compiled: the rigid
    solve and the compiled loop's relinking after a lock order them alike."""
    nc, nb = conns.size, bodies.size
    key = np.empty(nc + nb)
    kind = np.empty(nc + nb, dtype=np.int64)
    idx = np.empty(nc + nb, dtype=np.int64)
    for r in range(nc):
        key[r], kind[r], idx[r] = 2 * min(front[conns[r]], rear[conns[r]]) + 1, CONN, conns[r]
    for r in range(nb):
        key[nc + r], kind[nc + r], idx[nc + r] = 2 * bodies[r], BODY, bodies[r]
    order = np.argsort(2.0 * key + kind, kind="mergesort")  # by key, then kind, stable
    return kind[order], idx[order]


@njit(cache=True)
def link_band(kind, idx, front, rear, minv):
    """``T_R`` of the rows ``(kind, idx)`` as (row, body, sign) triplets (a connection's row: -1 at its
    front body, then +1 at its rear body; a ground link: +1 at its body) and ``A = T_R M^-1 T_R^T`` in
    lower band storage: ``A[q, r] = sum_b minv_b s_qb s_rb`` over the bodies the two rows share (each cell
    a sum of at most two exact terms, so the order of the sums does not matter). Written once, compiled:
    :class:`Links` and the compiled loop's relinking after a lock (``consists.kernel.solver.relink``)."""
    nr = kind.size
    nc = 0
    for r in range(nr):
        if kind[r] == CONN:
            nc += 1
    ne = nr + nc
    rows = np.empty(ne, dtype=np.int64)
    bod = np.empty(ne, dtype=np.int64)
    sgn = np.empty(ne)
    e = nr
    for r in range(nr):
        rows[r] = r
        if kind[r] == CONN:
            bod[r], sgn[r] = front[idx[r]], -1.0
            rows[e], bod[e], sgn[e] = r, rear[idx[r]], 1.0
            e += 1
        else:
            bod[r], sgn[r] = idx[r], 1.0
    # the entries of each body (counting sort), then every pair of rows sharing one
    n = minv.size
    start = np.zeros(n + 1, dtype=np.int64)
    for q in range(ne):
        start[bod[q] + 1] += 1
    for b in range(n):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    ent = np.empty(ne, dtype=np.int64)
    for q in range(ne):
        ent[fill[bod[q]]] = q
        fill[bod[q]] += 1
    bw = 0
    for b in range(n):
        for a in range(start[b], start[b + 1]):
            for c in range(a + 1, start[b + 1]):
                bw = max(bw, abs(rows[ent[c]] - rows[ent[a]]))
    ab = np.zeros((bw + 1, nr))
    for b in range(n):
        for a in range(start[b], start[b + 1]):
            qa = ent[a]
            ab[0, rows[qa]] += minv[b] * sgn[qa] * sgn[qa]
            for c in range(a + 1, start[b + 1]):
                qc = ent[c]
                hi, lo = max(rows[qa], rows[qc]), min(rows[qa], rows[qc])
                ab[hi - lo, lo] += minv[b] * sgn[qc] * sgn[qa]
    return rows, bod, sgn, ab


@njit(cache=True)
def project_speeds(v, rows, bod, sgn, cb, minv):
    """Remove the relative speed across rigid links (``T_R`` as the triplets of :func:`link_band`, the
    factor ``cb`` of :func:`band_cholesky`), momentum-conserving, in place: ``v -= M^-1 T_R^T A^-1 T_R v``.
    Written once, compiled: ``TrainSystem.project_velocities`` and the compiled loop after a lock."""
    nr = cb.shape[1]
    lam = np.zeros(nr)
    for e in range(rows.size):
        lam[rows[e]] += sgn[e] * v[bod[e]]
    band_solve(cb, lam)
    out = np.zeros(v.size)
    for e in range(rows.size):
        out[bod[e]] += sgn[e] * lam[rows[e]]
    for i in range(v.size):
        v[i] -= minv[i] * out[i]


class Links:
    """Rows of rigid links in chain order: ``T_R`` as (row, body, sign) triplets, and
    ``A = T_R M^-1 T_R^T`` in lower band storage (``ab[k, j] = A[j + k, j]``)."""

    def __init__(self, kind, idx, front, rear, minv, n):
        self.kind, self.idx, self.n = kind, idx, n
        self.nr = kind.size
        self.rows, self.bod, self.sgn, self.ab = link_band(np.asarray(kind, dtype=np.int64),
                                                           np.asarray(idx, dtype=np.int64), front, rear, minv)
        self.bw = self.ab.shape[0] - 1

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``T_R x`` for a vector over bodies."""
        out = np.zeros(self.nr)
        np.add.at(out, self.rows, self.sgn * x[self.bod])
        return out

    def apply_T(self, lam: np.ndarray) -> np.ndarray:
        """``T_R^T lam``, a vector over bodies."""
        out = np.zeros(self.n)
        np.add.at(out, self.bod, self.sgn * lam[self.rows])
        return out

    def matvec(self, ab, x):
        y = ab[0] * x
        for k in range(1, ab.shape[0]):
            y[k:] += ab[k, :-k] * x[:-k]
            y[:-k] += ab[k, :-k] * x[k:]
        return y


@njit(cache=True)
def band_cholesky(ab):
    """The lower banded Cholesky factor of ``A`` (``ab[k, j] = A[j + k, j]``), in the same storage
    (``cb[k, j] = L[j + k, j]``, the layout of ``scipy.linalg.cholesky_banded(lower=True)``): the column
    form with its rank-one update of the band below (Golub & Van Loan, *Matrix Computations*, §4.3.5).
    Returns ``(cb, ok)``, ``ok`` False where ``A`` is not positive definite. Written once, compiled: the
    rigid solve of the reference path and the compiled loop's relinking after a lock use it alike."""
    bw = ab.shape[0] - 1
    n = ab.shape[1]
    cb = ab.copy()
    for j in range(n):
        d = cb[0, j]
        if not d > 0.0:
            return cb, False
        d = np.sqrt(d)
        cb[0, j] = d
        kn = min(bw, n - 1 - j)
        for k in range(1, kn + 1):
            cb[k, j] /= d
        for q in range(1, kn + 1):  # A[j+p, j+q] -= L[j+p, j] L[j+q, j], p >= q
            lq = cb[q, j]
            for p in range(q, kn + 1):
                cb[p - q, j + q] -= cb[p, j] * lq
    return cb, True


@njit(cache=True)
def band_solve(cb, r):
    """Solve ``L L^T x = r`` in place, ``L`` from :func:`band_cholesky`: forward then back substitution,
    O(N bw)."""
    bw = cb.shape[0] - 1
    nc = r.size
    for j in range(nc):
        acc = r[j]
        for k in range(1, min(bw, j) + 1):
            acc -= cb[k, j - k] * r[j - k]
        r[j] = acc / cb[0, j]
    for j in range(nc - 1, -1, -1):
        acc = r[j]
        for k in range(1, min(bw, nc - 1 - j) + 1):
            acc -= cb[k, j] * r[j + k]
        r[j] = acc / cb[0, j]


class RigidSolve(Links):
    """Banded Cholesky factor of ``A = T_R M^-1 T_R^T`` for rows in chain order (O(N) solves)."""

    def __init__(self, kind, idx, front, rear, minv, n):
        super().__init__(kind, idx, front, rear, minv, n)
        if self.nr == 0:
            self.cb = np.zeros((1, 0))
            return
        if np.any(self.ab[0] <= 0):
            raise ValueError("a locked connection joins two fixed bodies")
        self.cb, ok = band_cholesky(self.ab)
        if not ok:
            raise np.linalg.LinAlgError("the rigid links' matrix is not positive definite")

    def solve(self, r: np.ndarray) -> np.ndarray:
        if self.nr == 0:
            return np.zeros(0)
        x = np.array(r, dtype=float)
        band_solve(self.cb, x)
        return x


def spanning_links(n: int, fixed: np.ndarray, rigid_conns, held_bodies, front, rear, prefer_frozen=()):
    """Split the locked connections into tree links and cycle-closing ones (to be frozen).

    Ground links (held and fixed bodies) enter the forest first, then the connections, those in
    ``prefer_frozen`` last (so a link frozen before stays frozen while it still closes a cycle)."""
    parent = np.arange(n + 1)  # node n is the ground

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in np.concatenate([np.flatnonzero(fixed), np.asarray(held_bodies, dtype=int)]):
        parent[root(int(i))] = root(n)
    pref = set(int(j) for j in prefer_frozen)
    order = [int(j) for j in rigid_conns if int(j) not in pref] + [int(j) for j in rigid_conns if int(j) in pref]
    tree, cycle = [], []
    for j in order:
        a, b = root(int(front[j])), root(int(rear[j]))
        if a == b:
            cycle.append(j)
        else:
            parent[a] = b
            tree.append(j)
    return np.array(sorted(tree), dtype=np.int64), np.array(sorted(cycle), dtype=np.int64)


def _bound_tolerances(lo: np.ndarray, hi: np.ndarray):
    """How close to a bound a force counts as at it (a guard fires at any excess over the bound)."""
    return (np.where(np.isfinite(lo), 1e-10 * np.abs(lo) + 1e-6, 0.0),
            np.where(np.isfinite(hi), 1e-10 * np.abs(hi) + 1e-6, 0.0))


def select_modes(L: Links, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, ref: np.ndarray,
                 prox: float = 1e-7, max_iter: int = 60):
    """Solve the box LCP of the module docstring for the links ``L``: ``lam`` in ``[lo, hi]``, and the
    side of each link (-1 at ``lo``, 0 inside, +1 at ``hi``). ``ref``: the forces before the event (the
    proximal centre). Each iteration is one banded solve: the links at a bound get identity rows."""
    nr = b.size
    d = L.ab[0]
    eps = prox * d
    Q = L.ab.copy()
    Q[0] += eps
    c = b + eps * ref
    lam = np.clip(ref, lo, hi)
    side = np.full(nr, 2, dtype=np.int64)  # no set yet
    tol_lo, tol_hi = _bound_tolerances(lo, hi)
    fixed = lo >= hi  # an empty interval (a brake not applied): at its bound
    for _ in range(max_iter):
        grad = L.matvec(Q, lam) - c
        trial = lam - grad / d
        # a force within round-off of its bound counts as at it (a guard fires at any excess)
        new = np.where(trial <= lo + tol_lo, -1, np.where(trial >= hi - tol_hi, 1, 0))
        new = np.where(fixed, 1, new)
        if np.array_equal(new, side):
            return lam, side
        side = new
        lam = np.where(side < 0, lo, np.where(side > 0, hi, 0.0))
        F = side == 0
        if F.any():
            lamB = np.where(F, 0.0, lam)
            rhs = np.where(F, c - L.matvec(Q, lamB), lamB)
            QF = Q.copy()  # identity rows and columns for the links at a bound
            QF[0] = np.where(F, Q[0], 1.0)
            for k in range(1, Q.shape[0]):
                QF[k, :-k] = np.where(F[:-k] & F[k:], Q[k, :-k], 0.0)
            lam = sla.solveh_banded(QF, rhs, lower=True)
            lam = np.where(F, lam, lamB)
    # the active-set iteration cycles (rare): a bounded least-squares solve, exact
    return _bvls(L, b, lo, hi, ref, eps)


def select_modes_diagonal(d: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, ref: np.ndarray,
                          prox: float = 1e-7):
    """:func:`select_modes` for links that share no body (ground links of bodies with no locked
    connection between them): ``A`` is the diagonal ``d``, so each link is its own one-row box LCP,
    solved in closed form (the same proximal term and bound tolerances)."""
    eps = prox * d
    lam = (b + eps * ref) / (d + eps)
    tol_lo, tol_hi = _bound_tolerances(lo, hi)
    side = np.where(lam <= lo + tol_lo, -1, np.where(lam >= hi - tol_hi, 1, 0))
    side = np.where(lo >= hi, 1, side).astype(np.int64)
    return np.where(side < 0, lo, np.where(side > 0, hi, lam)), side


def _bvls(L, b, lo, hi, ref, eps):
    from scipy.optimize import lsq_linear

    nr = b.size
    Q = np.diag(L.ab[0] + eps)
    for k in range(1, L.ab.shape[0]):
        i = np.arange(nr - k)
        Q[i + k, i] = Q[i, i + k] = L.ab[k, : nr - k]
    Lc = np.linalg.cholesky(Q)  # min 1/2 x'Qx - c'x  ==  min 1/2 |Lc^T x - Lc^-1 c|^2
    c = b + eps * ref
    rhs = np.linalg.solve(Lc, c)
    lo_ = np.where(np.isfinite(lo), lo, -1e300)
    hi_ = np.where(np.isfinite(hi), hi, 1e300)
    hi_ = np.where(hi_ > lo_, hi_, lo_ + 1e-9 * np.maximum(np.abs(lo_), 1.0))  # bvls needs lo < hi
    lam = np.clip(lsq_linear(Lc.T, rhs, bounds=(lo_, hi_), method="bvls").x, lo, hi)
    g = Q @ lam - c
    tol = 1e-9 * np.maximum(np.abs(hi - lo), 1.0)
    side = np.where(lam <= lo + tol, -1, np.where(lam >= hi - tol, 1, 0))
    side = np.where((side < 0) & (g < 0), 0, side)
    side = np.where((side > 0) & (g > 0), 0, side)
    return lam, side
