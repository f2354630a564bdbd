"""All connections of a train: slack, the engaged side, gears in series, grouped by model.

A connection joins a front body ``a`` and a rear body ``b``; its stroke ``d = (x_b - x_a) - (x0_b - x0_a)``
is positive in compression (docs/physics.md §1). It is built from parts in series:

* free slack: a band ``-slack_tension_m <= d <= slack_compression_m`` where the force is zero
  (ElastoGap-like: the force is continuous at first contact and the slack never pulls);
* a *buff* element that acts once the compression side is closed, and a *draft* element for the
  tension side (the same instance for an AAR yoke that compresses one gear either way; different ones
  for side buffers with a screw coupling; none for a compression-only or tension-only connection);
* ``n_series`` identical units in series (a gear at each car end): equal force, strokes add, so each
  unit sees ``u = stroke / n`` and the stored energy is ``n`` times a unit's.

The wrapper owns which side is engaged (mode ``open``, ``buff``, ``draft``); each element owns its own
modes. Every guard of every instance is one entry of a flat vector the integrator root-finds on.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import NEVER, Element, ElementParams, family_of

OPEN, BUFF, DRAFT = 0, 1, -1
_WRAPPER_GUARDS = 2


@dataclass(frozen=True)
class ConnectionSpec:
    """One connection as the builder describes it (SI units)."""

    name: str
    front: int  # body index, 0..n-1 (no ground index: a wall is a body; -1 would pick the last body)
    rear: int
    buff: ElementParams | None
    draft: ElementParams | None
    same_unit: bool = True  # one gear instance serves both sides (AAR yoke), if buff == draft
    n_series: int = 2
    slack_compression_m: float = 0.0
    slack_tension_m: float = 0.0
    initial_side: int = OPEN
    contact_kind: str = "slack"  # 'slack' inside a consist, 'contact' between consists
    coupling_max_mps: float | None = None  # 'contact': automatic couplers couple up to this closing speed
    coupled_slack_m: float = 0.0  # 'contact': the coupling's total free slack once coupled (both ways)


class _Group:
    """The instances of one element model, and which connection side each serves."""

    def __init__(self, cls: type[Element], params, conn, role):
        self.elem = cls(params)
        self.conn = np.asarray(conn, dtype=int)
        self.role = np.asarray(role, dtype=int)  # BUFF, DRAFT or 0 for both sides
        self.z = self.elem.initial_state()
        self.version = -1  # of the cached geometry below
        self.geometry = None


class ConnectionSet:
    """Vectorised force, guard, reset and energy evaluation for all connections of a train."""

    def __init__(self, specs: list[ConnectionSpec]):
        self.specs = specs
        self.m = len(specs)
        self.names = [s.name for s in specs]
        self.scale = np.array([float(s.n_series) for s in specs])
        self.off_c = np.array([s.slack_compression_m for s in specs], dtype=float)
        self.off_t = np.array([s.slack_tension_m for s in specs], dtype=float)
        self.side = np.array([s.initial_side for s in specs], dtype=int)
        self.has_buff = np.array([s.buff is not None for s in specs], dtype=bool)
        self.contact_kind = [s.contact_kind for s in specs]
        # between consists the draft side exists only once the automatic couplers have coupled
        self.has_draft = np.array([s.draft is not None and s.contact_kind != "contact" for s in specs], dtype=bool)
        self.coupling_max = np.array([np.nan if s.coupling_max_mps is None else s.coupling_max_mps for s in specs])
        self.coupled = np.zeros(self.m, dtype=bool)
        self.coupled_slack = np.array([s.coupled_slack_m for s in specs], dtype=float)
        self.version = 0  # counts state changes (resets, restores): cached geometry and modes follow it
        self._modes, self._modes_version = None, None  # mode codes, cached between events
        by_model: dict[str, list] = {}
        # (group key, instance) serving each side of each connection
        self.buff_ref = [None] * self.m
        self.draft_ref = [None] * self.m
        for j, s in enumerate(specs):
            sides = []
            if s.buff is not None and s.draft is not None and s.same_unit and s.buff == s.draft:
                sides.append((s.buff, 0))
            else:
                if s.buff is not None:
                    sides.append((s.buff, BUFF))
                if s.draft is not None:
                    sides.append((s.draft, DRAFT))
            for p, role in sides:
                lst = by_model.setdefault(p.model, [])
                ref = (p.model, len(lst))
                lst.append((p, j, role))
                if role in (0, BUFF):
                    self.buff_ref[j] = ref
                if role in (0, DRAFT):
                    self.draft_ref[j] = ref
        self.groups: dict[str, _Group] = {}
        for model, items in by_model.items():
            self.groups[model] = _Group(family_of(items[0][0]), [i[0] for i in items], [i[1] for i in items], [i[2] for i in items])
        self._keys = list(self.groups)
        # flat guard layout
        self.guard_slices = {}
        start = self.m * _WRAPPER_GUARDS
        for key in self._keys:
            g = self.groups[key]
            n = g.elem.n * g.elem.n_guards
            self.guard_slices[key] = slice(start, start + n)
            start += n
        self.n_guards = start

    # --- evaluation ------------------------------------------------------------------------
    def _geometry(self, g: _Group):
        """Side, activity, offset and rest stroke per instance: they change only at events."""
        if g.version != self.version:
            sgn = self.side[g.conn]
            active = (sgn != OPEN) & ((g.role == 0) | (g.role == sgn))
            off = np.where(sgn > 0, self.off_c[g.conn], -self.off_t[g.conn])
            g.geometry = (sgn, active, off, sgn / self.scale[g.conn], g.elem.rest_stroke(g.z))
            g.version = self.version
        return g.geometry

    def _local(self, g: _Group, d, dd):
        sgn, active, off, fac, rest = self._geometry(g)
        u = np.where(active, fac * (d[g.conn] - off), rest)
        w = np.where(active, fac * dd[g.conn], 0.0)
        return sgn, active, u, w

    def element_strokes(self, key: str, d, dd):
        """``(u, w)`` of every instance of element group ``key``: its own compression coordinate and
        rate at connection strokes ``d`` and rates ``dd`` (the rest stroke where its side is not engaged)."""
        _, _, u, w = self._local(self.groups[key], d, dd)
        return u, w

    def forces(self, d, dd):
        """Compliant forces (signed, N), rigid mask, signed admissible bounds of rigid connections,
        and a cache for :meth:`guards`."""
        S = np.zeros(self.m)
        rigid = np.zeros(self.m, dtype=bool)
        lo = np.full(self.m, -np.inf)
        hi = np.full(self.m, np.inf)
        cache = {}
        for key in self._keys:
            g = self.groups[key]
            sgn, active, u, w = self._local(g, d, dd)
            f = np.maximum(g.elem.force(u, w, g.z), 0.0)  # an element never pulls in its own coordinate
            rg = g.elem.rigid(g.z) & active
            comp = active & ~rg
            S[g.conn[comp]] = sgn[comp] * f[comp]
            if rg.any():
                blo, bhi = g.elem.bounds(u, g.z)
                c = g.conn[rg]
                rigid[c] = True
                s = sgn[rg]
                lo[c] = np.where(s > 0, blo[rg], -bhi[rg])
                hi[c] = np.where(s > 0, bhi[rg], -blo[rg])
            cache[key] = (sgn, active, u, w, f)
        return S, rigid, lo, hi, cache

    def guards(self, d, dd, S, cache) -> np.ndarray:
        out = np.full(self.n_guards, NEVER)
        wr = np.full((self.m, _WRAPPER_GUARDS), NEVER)
        u_act = np.zeros(self.m)
        rest_act = np.zeros(self.m)
        rest_b = np.zeros(self.m)
        rest_d = np.zeros(self.m)
        for key in self._keys:
            g = self.groups[key]
            sgn, active, u, w, f = cache[key]
            rest = g.elem.rest_stroke(g.z)
            u_act[g.conn[active]] = u[active]
            rest_act[g.conn[active]] = rest[active]
            rb = (g.role == 0) | (g.role == BUFF)
            rd = (g.role == 0) | (g.role == DRAFT)
            rest_b[g.conn[rb]] = rest[rb]
            rest_d[g.conn[rd]] = rest[rd]
            fm = np.where(active, sgn * S[g.conn], 0.0)
            gg = g.elem.guards(u, w, fm, g.z)
            gg = np.where(active[:, None], gg, NEVER)
            out[self.guard_slices[key]] = gg.ravel()
        op = self.side == OPEN
        wr[:, 0] = np.where(
            op,
            np.where(self.has_buff, d - self.off_c - self.scale * rest_b, NEVER),
            rest_act - u_act,
        )
        wr[:, 1] = np.where(op & self.has_draft, -d - self.off_t - self.scale * rest_d, NEVER)
        out[: self.m * _WRAPPER_GUARDS] = wr.ravel()
        return out

    # --- events ----------------------------------------------------------------------------
    def owner(self, flat: int) -> tuple[str, int, int]:
        """(group key or '' for the wrapper, instance/connection index, guard column)."""
        if flat < self.m * _WRAPPER_GUARDS:
            return "", flat // _WRAPPER_GUARDS, flat % _WRAPPER_GUARDS
        for key, sl in self.guard_slices.items():
            if sl.start <= flat < sl.stop:
                k = flat - sl.start
                ng = self.groups[key].elem.n_guards
                return key, k // ng, k % ng
        raise IndexError(flat)

    def connection_of(self, flat: int) -> int:
        key, i, _ = self.owner(flat)
        return i if key == "" else int(self.groups[key].conn[i])

    def is_kink(self, flat: int) -> bool:
        """Guard ``flat`` is an element's kink (:meth:`buffers.base.Element.kink`); the wrapper's slack
        guards are not (the engaged side changes)."""
        key, i, k = self.owner(flat)
        if key == "":
            return False
        g = self.groups[key]
        return g.elem.kink(i, k, g.z)

    def reset(self, flat: int, d, dd, S, cache) -> tuple[int, str]:
        """Apply the event behind guard ``flat``; return (connection index, event kind)."""
        self.version += 1  # states change: cached geometry is stale
        key, i, k = self.owner(flat)
        if key == "":
            j = i
            if self.side[j] == OPEN:
                self.side[j] = BUFF if k == 0 else DRAFT
                gk, gi = self.buff_ref[j] if k == 0 else self.draft_ref[j]
                g = self.groups[gk]
                g.elem.engage(gi, g.z)
                if self.contact_kind[j] == "contact":
                    if k == 0 and not self.coupled[j] and self.draft_ref[j] is not None and dd[j] <= self.coupling_max[j]:
                        # docs/physics.md §6 stage 1: the couplers meet and couple. From then on the joint is a
                        # coupling like any other of the train: its free slack spans the stroke band
                        # [off_c - slack, off_c], so the draft side engages once the faces have pulled
                        # the whole slack out again (tension at d = off_c - slack)
                        self.coupled[j], self.has_draft[j] = True, True
                        self.off_t[j] = self.coupled_slack[j] - self.off_c[j]
                        return j, "coupling"
                    if not self.coupled[j]:
                        return j, "contact"
                return j, "slack_closed_buff" if k == 0 else "slack_closed_draft"
            self.side[j] = OPEN
            if self.contact_kind[j] == "contact" and not self.coupled[j]:
                return j, "separation"  # the faces part: nothing holds them together
            return j, "slack_opened"  # a coupling (also a coupled joint between consists) goes slack
        g = self.groups[key]
        sgn, active, u, w, f = cache[key]
        j = int(g.conn[i])
        fm = sgn[i] * S[j]
        kind = g.elem.reset(i, k, float(u[i]), float(w[i]), float(fm), g.z)
        if kind == "shear_off":
            self.sheared_off(j)
        return j, kind

    def sheared_off(self, j: int) -> None:
        """Connection ``j``'s coupler sheared off: pushed back out of the load path, nothing is left to pull
        and it cannot couple again."""
        self.coupled[j], self.has_draft[j], self.coupling_max[j] = False, False, np.nan

    # --- energy, modes, linearisation --------------------------------------------------------
    def stored(self, d, dd) -> np.ndarray:
        E = np.zeros(self.m)
        for key in self._keys:
            g = self.groups[key]
            sgn, active, u, w = self._local(g, d, dd)
            e = g.elem.stored(u, g.z) * self.scale[g.conn]
            np.add.at(E, g.conn, np.where(active, e, 0.0))
        return E

    def gear_stroke(self, d) -> np.ndarray:
        """Travel used by the engaged side (all units in series together), 0 while the slack is open."""
        off = np.where(self.side > 0, self.off_c, -self.off_t)
        return np.where(self.side != OPEN, np.maximum(self.side * (d - off), 0.0), 0.0)

    def mode_codes(self) -> np.ndarray:
        """Per connection: 0 when the slack is open, else side * (1 + element mode code)."""
        if self._modes_version == self.version:
            return self._modes.copy()  # modes change only at events
        out = np.zeros(self.m, dtype=int)
        for key in self._keys:
            g = self.groups[key]
            sgn = self.side[g.conn]
            active = (sgn != OPEN) & ((g.role == 0) | (g.role == sgn))
            out[g.conn[active]] = sgn[active] * (1 + g.z[active, 0].astype(int))
        self._modes, self._modes_version = out, self.version
        return out.copy()

    def rate_dependent(self) -> np.ndarray:
        """Mask of connections with an element whose force depends on the stroke rate (their force
        extrema are not at stroke-rate reversals)."""
        out = np.zeros(self.m, dtype=bool)
        for g in self.groups.values():
            for i, p in enumerate(g.elem.params):
                if not g.elem.is_rate_independent(p):
                    out[g.conn[i]] = True
        return out

    def linear_stiffness(self) -> np.ndarray:
        """Per connection stiffness (N/m) of linear elements in series, for K = T^T k T."""
        k = np.zeros(self.m)
        for key in self._keys:
            g = self.groups[key]
            if not g.elem.linear:
                raise NotImplementedError(f"model {key!r} is not linear: no modal analysis")
            kk = g.elem.stiffness_N_per_m() / self.scale[g.conn]
            k[g.conn] = kk
        return k

    def linear_damping(self) -> np.ndarray:
        """Per connection viscous damping (N s/m) of units in series, for C = T^T c T."""
        c = np.zeros(self.m)
        for key in self._keys:
            g = self.groups[key]
            c[g.conn] = g.elem.damping_Ns_per_m() / self.scale[g.conn]
        return c

    def snapshot(self):
        return (self.side.copy(), {k: g.z.copy() for k, g in self.groups.items()},
                (self.coupled.copy(), self.has_draft.copy(), self.off_t.copy(), self.coupling_max.copy()))

    def restore(self, snap):
        side, zs, (coupled, has_draft, off_t, cmax) = snap
        self.version += 1
        self.coupled[:], self.has_draft[:], self.off_t[:], self.coupling_max[:] = coupled, has_draft, off_t, cmax
        self.side[:] = side
        for k, z in zs.items():
            self.groups[k].z[:] = z
