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
        return band_matvec(ab, np.asarray(x, dtype=float))


@njit(cache=True)
def band_matvec(ab, x):
    """``A x`` for a symmetric ``A`` in lower band storage (``ab[k, j] = A[j + k, j]``)."""
    nr = x.size
    y = np.empty(nr)
    for i in range(nr):
        y[i] = ab[0, i] * x[i]
    for k in range(1, ab.shape[0]):
        for i in range(k, nr):
            y[i] += ab[k, i - k] * x[i - k]
        for i in range(nr - k):
            y[i] += ab[k, i] * x[i + k]
    return y


@njit(cache=True)
def body_forces(S, front, rear, n):
    """``-T^T S``: the force of the connections ``S`` on each of the ``n`` bodies, in O(N) (a connection in
    compression, ``S > 0``, pushes its front body forward and its rear body back)."""
    on_front = np.zeros(n)
    on_rear = np.zeros(n)
    for j in range(S.size):  # every connection onto its two bodies
        on_front[front[j]] += S[j]
        on_rear[rear[j]] += S[j]
    return on_front - on_rear


@njit(cache=True)
def free_accelerations(F, S, front, rear, minv):
    """``M^-1 (F - T^T S)``: the bodies' accelerations under the external forces ``F`` and the connection
    forces ``S`` (:func:`body_forces`), the links' right-hand side before any of them holds
    (``TrainSystem.select_links`` and the compiled loop's selection at an unlock,
    :func:`consists.kernel.solver.unlock_selection`)."""
    return minv * (F + body_forces(S, front, rear, F.size))


@njit(cache=True)
def rigid_group(rigid, seeds, front, rear, minv):
    """Mask of the bodies joined to the bodies ``seeds`` (a mask) by the locked connections ``rigid``: the
    closure, by sweeps along the connections and back until none adds a body. A wall (``minv == 0``) is
    in a group but does not join what lies on its two sides. ``TrainSystem._rigid_group`` and the
    compiled loop's selection at an unlock."""
    scope = seeds.copy()
    m = front.size
    grown = True
    while grown:
        grown = False
        for r in range(2 * m):
            j = r if r < m else 2 * m - 1 - r
            if not rigid[j]:
                continue
            f, b = front[j], rear[j]
            if scope[f] and minv[f] > 0 and not scope[b]:
                scope[b] = grown = True
            if scope[b] and minv[b] > 0 and not scope[f]:
                scope[f] = grown = True
    return scope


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


@njit(cache=True, inline="always")
def _at_bound(trial, lo, hi, fixed):
    """The side of each link for a trial force: -1 at (or within round-off of) its lower bound, +1 at its
    upper one (an empty interval, ``fixed``: a brake not applied, at its bound), else 0. A guard fires at
    any excess over a bound, so a force within ``1e-10 |bound| + 1e-6`` N of it counts as at it."""
    nr = trial.size
    side = np.empty(nr, dtype=np.int64)
    for q in range(nr):
        tol_lo = 1e-10 * abs(lo[q]) + 1e-6 if np.isfinite(lo[q]) else 0.0
        tol_hi = 1e-10 * abs(hi[q]) + 1e-6 if np.isfinite(hi[q]) else 0.0
        if fixed[q]:
            side[q] = 1
        elif trial[q] <= lo[q] + tol_lo:
            side[q] = -1
        elif trial[q] >= hi[q] - tol_hi:
            side[q] = 1
        else:
            side[q] = 0
    return side


@njit(cache=True)
def select_modes_band(ab, b, lo, hi, ref, prox, max_iter):
    """The box LCP of the module docstring for links with ``A`` in band storage ``ab``: ``(lam, side,
    converged)``, ``side`` -1 at ``lo``, 0 inside, +1 at ``hi``; ``ref`` the forces before the event (the
    proximal centre, weight ``prox`` of the diagonal). Each iteration is one banded factor and solve: the
    links at a bound get identity rows. Not converged after ``max_iter`` iterations (the active set
    cycles, rare): the caller solves it otherwise. Written once, compiled: :func:`select_modes` (the
    Python loop's selection) and the compiled loop's unlocks."""
    nr = b.size
    bw = ab.shape[0] - 1
    d = ab[0].copy()
    Q = ab.copy()
    c = np.empty(nr)
    lam = np.empty(nr)
    fixed = np.empty(nr, dtype=np.bool_)
    for q in range(nr):
        eps = prox * d[q]
        Q[0, q] += eps
        c[q] = b[q] + eps * ref[q]
        lam[q] = min(max(ref[q], lo[q]), hi[q])
        fixed[q] = lo[q] >= hi[q]
    side = np.full(nr, 2, dtype=np.int64)  # no set yet
    QF = np.empty_like(Q)
    lamB = np.empty(nr)
    trial = np.empty(nr)
    for _ in range(max_iter):
        grad = band_matvec(Q, lam)
        for q in range(nr):
            trial[q] = lam[q] - (grad[q] - c[q]) / d[q]
        new = _at_bound(trial, lo, hi, fixed)
        same = True
        n_free = 0
        for q in range(nr):
            same = same and new[q] == side[q]
            if new[q] == 0:
                n_free += 1
        if same:
            return lam, side, True
        side = new
        for q in range(nr):
            lam[q] = lo[q] if side[q] < 0 else (hi[q] if side[q] > 0 else 0.0)
        if n_free > 0:
            for q in range(nr):
                lamB[q] = 0.0 if side[q] == 0 else lam[q]
            rhs = band_matvec(Q, lamB)
            for q in range(nr):
                rhs[q] = c[q] - rhs[q] if side[q] == 0 else lamB[q]
                QF[0, q] = Q[0, q] if side[q] == 0 else 1.0
            for k in range(1, bw + 1):  # identity rows and columns for the links at a bound
                for q in range(nr):
                    QF[k, q] = Q[k, q] if q + k < nr and side[q] == 0 and side[q + k] == 0 else 0.0
            cf, ok = band_cholesky(QF)
            if not ok:
                return lam, side, False
            band_solve(cf, rhs)
            for q in range(nr):
                lam[q] = rhs[q] if side[q] == 0 else lamB[q]
    return lam, side, False


@njit(cache=True)
def link_selection(kind, idx, front, rear, minv, a_free, lo, hi, ref, prox, max_iter):
    """The mode selection over the links ``(kind, idx)`` (chain order, :func:`chain_rows`) for the free
    accelerations ``a_free`` (:func:`free_accelerations`): ``A`` and ``b = T_R a_free`` (:func:`link_band`),
    then :func:`select_modes_band`. Returns ``(lam, side, acc, converged)``, ``acc = b - A lam`` the links'
    relative accelerations."""
    rows, bod, sgn, ab = link_band(kind, idx, front, rear, minv)
    b = np.zeros(kind.size)
    for e in range(rows.size):
        b[rows[e]] += sgn[e] * a_free[bod[e]]
    lam, side, ok = select_modes_band(ab, b, lo, hi, ref, prox, max_iter)
    acc = b - band_matvec(ab, lam)
    return lam, side, acc, ok


PROX = 1e-7  # the proximal weight, a fraction of each link's diagonal
MAX_ITER = 60  # active-set iterations before the bounded least-squares solve


def select_modes(kind, idx, front, rear, minv, a_free, lo, hi, ref, prox: float = PROX, max_iter: int = MAX_ITER):
    """Solve the box LCP of the module docstring for the links ``(kind, idx)`` (chain order): ``lam`` in
    ``[lo, hi]``, the side of each link (-1 at ``lo``, 0 inside, +1 at ``hi``) and the links' relative
    accelerations. ``ref``: the forces before the event (the proximal centre). :func:`link_selection`,
    and where its iteration cycles a bounded least-squares solve."""
    args = [np.ascontiguousarray(a, dtype=float) for a in (a_free, lo, hi, ref)]
    lam, side, acc, ok = link_selection(kind, idx, front, rear, minv, *args, float(prox), int(max_iter))
    if ok:
        return lam, side, acc
    L = Links(kind, idx, front, rear, minv, minv.size)
    b = L.apply(args[0])
    lam, side = _bvls(L, b, args[1], args[2], args[3], prox * L.ab[0])
    return lam, side, b - L.matvec(L.ab, lam)


@njit(cache=True)
def select_modes_diagonal(d, b, lo, hi, ref, prox=PROX):
    """:func:`select_modes` for links that share no body (ground links of bodies with no locked
    connection between them): ``A`` is the diagonal ``d``, so each link is its own one-row box LCP,
    solved in closed form (the same proximal term and bound tolerances). Compiled: ``TrainSystem.select_links``
    and the compiled loop's brake selection (``consists.kernel.solver.brake_selection``) share it."""
    eps = prox * d
    lam = (b + eps * ref) / (d + eps)
    side = _at_bound(lam, lo, hi, lo >= hi)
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
