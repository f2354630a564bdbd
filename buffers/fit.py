"""Calibrate a draft-gear model to a measured force-stroke loop (drop test, quasi-static press).

The model is driven through the element protocol (:mod:`buffers.base`) over the measured stroke
history: at each sample the family gives ``force(u, w, z)``, its guards are checked, and a guard that
crossed zero upwards since the previous sample is reset at the crossing (linear interpolation between
the two samples), so the mode machine (reversal, transition, bottoming) runs as in a simulation.
``scipy.optimize.least_squares`` (trust-region reflective, with bounds) minimises the force residual
over the loop; the bounds are read from the model's pydantic parameter schema (``gt``/``ge``/``lt``/``le``).
The finite-difference Jacobian evaluates the nominal and every perturbed parameter set as *one*
vectorised family (one instance per set), so one pass over the record serves a whole Jacobian.

Free parameters per model (the others keep their schema defaults, or what ``fixed`` gives):

* ``spring``: ``k_N_per_m``, ``preload_N`` (+ ``c_Ns_per_m`` when the record is timed);
* ``rubber``: power-law curve through the record's largest stroke, ``power_force_N``,
  ``power_exponent``, ``absorption_ratio`` (+ ``damping_s_per_m`` when timed);
* ``hydraulic``: ``c_Ns2_per_m2``, ``preload_N``, ``spring_k_N_per_m`` (mechanical return spring);
  needs a timed record (the orifice force depends on the stroke rate);
* ``friction_real``: loading and unloading forces at ``n_knots`` equally spaced strokes (fitted as
  non-negative increments, so the tables rise, and the unloading curve clipped under the loading
  curve, as the schema requires) and ``k_lock_N_per_m``, locked-stiffness transition.

Fit error: RMS force residual (N) and the loop energy error, ``∮F du`` of the fitted against the
measured loop (trapezoid over the samples).
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .base import ElementParams, family_of
from .curves import max_slope
from .friction_real import FrictionRealParams
from .hydraulic import HydraulicParams
from .rubber import RubberParams
from .spring import SpringParams

#: the models a measured loop can be fitted to, and their parameter classes
FIT_PARAMS: dict[str, type[ElementParams]] = {"friction_real": FrictionRealParams, "rubber": RubberParams,
                                               "hydraulic": HydraulicParams, "spring": SpringParams}
FIT_MODELS = tuple(FIT_PARAMS)
DEFAULT_QUASI_STATIC_RATE_MPS = 0.05


class FitError(ValueError):
    """Bad input to a fit: ``problems`` lists (field path, message)."""

    def __init__(self, problems: list[tuple[str, str]]):
        self.problems = problems
        super().__init__("; ".join(f"{p}: {m}" if p else m for p, m in problems))


# --- the measured record ---------------------------------------------------------------------------
@dataclass
class MeasuredLoop:
    """A force-stroke record of one gear unit; compression positive (SI)."""

    stroke_m: np.ndarray
    force_N: np.ndarray
    rate_mps: np.ndarray  # measured, from time, or a nominal quasi-static rate
    timed: bool  # True if the rate comes from the record (time or rate column)
    source: str = ""

    @classmethod
    def from_arrays(cls, stroke_m, force_N, t_s=None, rate_mps=None, source: str = "",
                    quasi_static_rate_mps: float = DEFAULT_QUASI_STATIC_RATE_MPS) -> "MeasuredLoop":
        u = np.asarray(stroke_m, dtype=float)
        f = np.asarray(force_N, dtype=float)
        problems = []
        if u.ndim != 1 or u.size < 10:
            problems.append(("stroke_m", f"expected at least 10 samples, got {u.size}"))
        if f.shape != u.shape:
            problems.append(("force_N", f"expected {u.size} samples (one per stroke), got {f.size}"))
        if problems:
            raise FitError(problems)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(f))):
            raise FitError([("stroke_m/force_N", "expected finite numbers, got NaN or inf")])
        if u.max() <= 0:
            raise FitError([("stroke_m", f"expected a compression stroke > 0, got max {u.max():.6g} m")])
        if u.min() < -1e-3 * u.max():
            raise FitError([("stroke_m", f"expected strokes >= 0 (gear compression), got min {u.min():.6g} m")])
        u = np.maximum(u, 0.0)
        if rate_mps is not None:
            w = np.asarray(rate_mps, dtype=float)
            if w.shape != u.shape or not np.all(np.isfinite(w)):
                raise FitError([("stroke_rate_mps", f"expected {u.size} finite samples")])
            timed = True
        elif t_s is not None:
            t = np.asarray(t_s, dtype=float)
            if t.shape != u.shape or np.any(np.diff(t) <= 0):
                raise FitError([("t_s", "expected one strictly increasing time per sample")])
            w, timed = np.gradient(u, t), True
        else:
            # quasi-static record: a pseudo time along the travelled stroke at a nominal speed
            if not quasi_static_rate_mps > 0:
                raise FitError([("quasi_static_rate_mps", f"expected > 0, got {quasi_static_rate_mps}")])
            s = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(u)))])
            t = s / quasi_static_rate_mps
            keep = np.concatenate([[True], np.diff(t) > 0])
            w = np.zeros_like(u)
            w[keep] = np.gradient(u[keep], t[keep]) if keep.sum() > 2 else 0.0
            timed = False
        return cls(u, f, w, timed, source)

    @classmethod
    def read_csv(cls, path: str | Path, quasi_static_rate_mps: float = DEFAULT_QUASI_STATIC_RATE_MPS) -> "MeasuredLoop":
        """CSV with a header row: ``stroke_m``, ``force_N`` and optionally ``t_s`` or ``stroke_rate_mps``
        (``stroke_mm`` / ``force_kN`` are converted). Lines starting with ``#`` are comments; the
        ``# source:`` comment is kept."""
        path = Path(path)
        if not path.is_file():
            raise FitError([(str(path), "no such file")])
        rows, source, header = [], [], None
        with path.open(newline="", encoding="utf-8") as fh:
            for line_no, row in enumerate(csv.reader(fh), start=1):
                if not row or not "".join(row).strip():
                    continue
                if row[0].lstrip().startswith("#"):
                    text = ",".join(row).lstrip("# ").strip()
                    if text.lower().startswith("source:"):
                        source.append(text[7:].strip())
                    continue
                if header is None:
                    header = [h.strip() for h in row]
                    continue
                try:
                    rows.append([float(v) for v in row])
                except ValueError:
                    raise FitError([(f"{path.name}:{line_no}", f"expected numbers, got {row}")]) from None
                if len(rows[-1]) != len(header):
                    raise FitError([(f"{path.name}:{line_no}", f"expected {len(header)} columns, got {len(row)}")])
        if header is None or not rows:
            raise FitError([(str(path), "expected a header row and data rows")])
        data = np.array(rows)
        col = {h: data[:, i] for i, h in enumerate(header)}
        scale = {"stroke_m": ("stroke_m", 1.0), "stroke_mm": ("stroke_m", 1e-3), "force_N": ("force_N", 1.0),
                 "force_kN": ("force_N", 1e3), "t_s": ("t_s", 1.0), "stroke_rate_mps": ("stroke_rate_mps", 1.0)}
        got = {}
        for h, v in col.items():
            if h not in scale:
                raise FitError([(f"{path.name}: column {h!r}", f"expected one of {sorted(scale)}")])
            name, fac = scale[h]
            got[name] = v * fac
        for need in ("stroke_m", "force_N"):
            if need not in got:
                raise FitError([(path.name, f"missing column {need} (or its mm/kN form); got {header}")])
        return cls.from_arrays(got["stroke_m"], got["force_N"], got.get("t_s"), got.get("stroke_rate_mps"),
                               " ".join(source), quasi_static_rate_mps)


# --- driving an element family over a stroke history ---------------------------------------------
def drive(params: list[ElementParams], stroke_m: np.ndarray, rate_mps: np.ndarray, max_resets: int = 4) -> np.ndarray:
    """Force history (n_samples, n_instances) of instances ``params`` (one model) over one stroke history."""
    models = {p.model for p in params}
    if len(models) != 1:
        raise ValueError(f"drive: one model per family, got {sorted(models)}")
    elem = family_of(params[0])(params)
    n = elem.n
    z = elem.initial_state()
    if np.any(elem.rigid(z)):
        raise FitError([("model", f"{elem.model} starts in a rigid mode: its force is not a function of the stroke")])
    out = np.empty((stroke_m.size, n))
    u_prev = w_prev = g_prev = None
    for s in range(stroke_m.size):
        u = np.full(n, stroke_m[s])
        w = np.full(n, rate_mps[s])
        f = elem.force(u, w, z)
        g = elem.guards(u, w, f, z)
        for _ in range(max_resets):
            fired = np.argwhere(g > 0)
            if fired.size == 0:
                break
            for i in np.unique(fired[:, 0]):
                ks = fired[fired[:, 0] == i, 1]
                uc, wc, fc = u[i], w[i], f[i]
                if g_prev is not None and np.all(g_prev[i, ks] <= 0):
                    # the earliest crossing between the two samples (guards linear in between), reset there
                    frac = g_prev[i, ks] / (g_prev[i, ks] - g[i, ks])
                    k, a = int(ks[np.argmin(frac)]), float(np.min(frac))
                    uc = u_prev[i] + a * (u[i] - u_prev[i])
                    wc = w_prev[i] + a * (w[i] - w_prev[i])
                else:  # a cascade at the same sample: the guard furthest past zero
                    k = int(ks[np.argmax(g[i, ks])])
                elem.reset(int(i), k, float(uc), float(wc), float(fc), z)
            f = elem.force(u, w, z)
            g = elem.guards(u, w, f, z)
            g_prev = None  # after a reset the previous guard values belong to another mode
        out[s] = f
        u_prev, w_prev, g_prev = u, w, g
    return out


def loop_energy_J(u: np.ndarray, f: np.ndarray) -> float:
    """``∮ F du`` over the samples (trapezoid): the energy a loop absorbs."""
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(u)))


# --- parameter specs -----------------------------------------------------------------------------------
def schema_bounds(Params: type[ElementParams], name: str) -> tuple[float, float]:
    """(lower, upper) of a numeric field from its pydantic constraints; open bounds nudged inside."""
    lo, hi = -np.inf, np.inf
    for c in Params.model_fields[name].metadata:
        if getattr(c, "gt", None) is not None:
            lo = max(lo, float(c.gt) + max(abs(float(c.gt)) * 1e-9, 1e-12))
        if getattr(c, "ge", None) is not None:
            lo = max(lo, float(c.ge))
        if getattr(c, "lt", None) is not None:
            hi = min(hi, float(c.lt) - max(abs(float(c.lt)) * 1e-9, 1e-12))
        if getattr(c, "le", None) is not None:
            hi = min(hi, float(c.le))
    return lo, hi


@dataclass
class FitSpec:
    """The free parameters of one model: names, bounds, start, and the map to a parameter set."""

    model: str
    names: list[str]
    x0: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    build: Callable[[np.ndarray], ElementParams]
    values: Callable[[np.ndarray], dict]  # reported parameter values (as they go into the TOML block)


def _scalar_spec(model, Params, names, x0, fixed, extra):
    lo, hi = zip(*(schema_bounds(Params, n) for n in names))
    lo, hi = np.array(lo), np.array(hi)
    x0 = np.clip(np.asarray(x0, float), np.where(np.isfinite(lo), lo + 1e-6 * np.abs(lo) + 1e-12, -np.inf),
                 np.where(np.isfinite(hi), hi - 1e-6 * np.abs(hi) - 1e-12, np.inf))

    def build(x):
        return Params(**extra, **fixed, **dict(zip(names, (float(v) for v in x))))

    return FitSpec(model, list(names), x0, lo, hi, build, lambda x: dict(zip(names, (float(v) for v in x))))


def _branch_force(loop: MeasuredLoop, x: np.ndarray, loading: bool) -> np.ndarray:
    """Median measured force near each stroke ``x`` on the loading (w > 0) or unloading branch."""
    sel = loop.rate_mps > 0 if loading else loop.rate_mps < 0
    if sel.sum() < 2:
        sel = np.ones(loop.stroke_m.size, dtype=bool)
    u, f = loop.stroke_m[sel], loop.force_N[sel]
    half = 0.5 * (x[1] - x[0])
    out = []
    for xi in x:
        near = np.abs(u - xi) <= half
        out.append(np.median(f[near]) if near.any() else np.interp(xi, *zip(*sorted(zip(u, f)))))
    return np.maximum.accumulate(np.maximum(np.array(out), 0.0))


def fit_spec(model: str, loop: MeasuredLoop, fixed: dict | None = None, n_knots: int = 4) -> FitSpec:
    """The free parameters, bounds and start of ``model`` for ``loop``."""
    if model not in FIT_MODELS:
        raise FitError([("model", f"expected one of {', '.join(FIT_MODELS)}, got {model!r}")])
    fixed = dict(fixed or {})
    Params = FIT_PARAMS[model]
    for k in fixed:
        if k not in Params.model_fields:
            raise FitError([(f"fixed.{k}", f"not a parameter of {model}; expected one of {sorted(Params.model_fields)}")])
    u, f, w = loop.stroke_m, loop.force_N, loop.rate_mps
    umax, fmax = float(u.max()), float(f.max())
    if not fmax > 0:
        raise FitError([("force_N", f"expected compression forces > 0, got max {fmax:.6g} N")])
    travel = fixed.pop("travel_m", umax * 1.002)

    def free(names):
        return [n for n in names if n not in fixed]

    if model == "spring":
        names = free(["k_N_per_m", "preload_N"] + (["c_Ns_per_m"] if loop.timed else []))
        k0, f00 = np.polyfit(u, f, 1)
        start = {"k_N_per_m": max(k0, fmax / umax * 0.1), "preload_N": max(f00, 0.01 * fmax), "c_Ns_per_m": 1e3}
        return _scalar_spec(model, Params, names, [start[n] for n in names], fixed, {"travel_m": travel})
    if model == "rubber":
        names = free(["power_force_N", "power_exponent", "absorption_ratio"] + (["damping_s_per_m"] if loop.timed else []))
        start = {"power_force_N": fmax, "power_exponent": 2.5, "absorption_ratio": 0.3, "damping_s_per_m": 0.1}
        extra = {"curve": "power", "power_stroke_m": travel, "travel_m": travel}
        return _scalar_spec(model, Params, names, [start[n] for n in names], fixed, extra)
    if model == "hydraulic":
        if not loop.timed:
            raise FitError([("record", "a hydraulic unit's force depends on the stroke rate: give t_s or "
                                       "stroke_rate_mps columns")])
        names = free(["c_Ns2_per_m2", "preload_N", "spring_k_N_per_m"])
        ret = w < 0
        if ret.sum() > 3:
            k0, f00 = np.polyfit(u[ret], f[ret], 1)
        else:
            k0, f00 = fmax / umax * 0.1, 0.05 * fmax
        spring = f00 + k0 * u
        comp = w > 0.1 * max(w.max(), 1e-12)
        c0 = float(np.median((f[comp] - spring[comp]) / w[comp] ** 2)) if comp.any() else 1e5
        start = {"c_Ns2_per_m2": max(c0, 1.0), "preload_N": max(f00, 0.01 * fmax), "spring_k_N_per_m": max(k0, 0.0)}
        return _scalar_spec(model, Params, names, [start[n] for n in names], fixed,
                            {"spring": "mechanical", "travel_m": travel})
    # friction_real: knot forces as non-negative increments, then k_lock
    if n_knots < 2:
        raise FitError([("n_knots", f"expected >= 2, got {n_knots}")])
    x = np.linspace(0.0, travel, n_knots + 1)
    fl0 = _branch_force(loop, x, True)
    fu0 = np.minimum(_branch_force(loop, x, False), fl0)
    fl0[0] = fu0[0] = 0.0
    dl, du = np.diff(fl0), np.diff(fu0)
    k0 = fixed.pop("k_lock_N_per_m", None)
    slope = max(max_slope(x, fl0), 1.0)
    names = ([f"loading_force_N[{i}]" for i in range(1, n_knots + 1)]
             + [f"unloading_force_N[{i}]" for i in range(1, n_knots + 1)] + ([] if k0 is not None else ["k_lock_N_per_m"]))
    x0 = np.concatenate([np.maximum(dl, 1e-3 * fmax), np.maximum(du, 1e-3 * fmax), [] if k0 is not None else [3 * slope]])
    lo = np.concatenate([np.zeros(2 * n_knots), [] if k0 is not None else [schema_bounds(Params, "k_lock_N_per_m")[0]]])
    hi = np.full(lo.size, np.inf)
    xs = [round(float(v), 9) for v in x]

    def tables(p):
        fl = np.concatenate([[0.0], np.cumsum(p[:n_knots])])
        fu = np.minimum(np.concatenate([[0.0], np.cumsum(p[n_knots:2 * n_knots])]), fl)
        kl = float(k0) if k0 is not None else float(p[2 * n_knots])
        # the schema asks k_lock above every slope of the curves: hold it just above the steepest
        kl = max(kl, 1.001 * max(max_slope(x, fl), max_slope(x, fu), 1.0))
        return fl, fu, kl

    def build(p):
        fl, fu, kl = tables(p)
        return Params(**fixed, loading_stroke_m=xs, loading_force_N=[float(v) for v in fl], unloading_stroke_m=xs,
                      unloading_force_N=[float(v) for v in fu], k_lock_N_per_m=kl, transition="locked_stiffness")

    def values(p):
        fl, fu, kl = tables(p)
        out = {f"loading_force_N[{i}]": float(fl[i]) for i in range(1, n_knots + 1)}
        out.update({f"unloading_force_N[{i}]": float(fu[i]) for i in range(1, n_knots + 1)})
        out["k_lock_N_per_m"] = kl
        return out

    return FitSpec(model, names, x0, lo, hi, build, values)


# --- the fit --------------------------------------------------------------------------------------------
@dataclass
class FitResult:
    model: str
    params: ElementParams
    values: dict  # fitted free parameters (table knots by index)
    names: list[str]
    rms_force_N: float
    max_abs_force_N: float
    loop_energy_measured_J: float
    loop_energy_fitted_J: float
    fitted_force_N: np.ndarray
    initial_rms_force_N: float
    loop: MeasuredLoop
    nfev: int
    message: str
    notes: list[str] = field(default_factory=list)

    @property
    def loop_energy_error(self) -> float:
        """Relative error of the fitted loop's absorbed energy."""
        m = self.loop_energy_measured_J
        return (self.loop_energy_fitted_J - m) / abs(m) if m != 0 else math.nan

    def toml_block(self, name: str = "fitted") -> str:
        return toml_block(self.params, name)

    def to_dict(self) -> dict:
        return {"model": self.model, "params": self.params.model_dump(), "fitted": self.values,
                "rms_force_N": self.rms_force_N, "max_abs_force_N": self.max_abs_force_N,
                "rms_relative_to_peak": self.rms_force_N / max(float(np.max(np.abs(self.loop.force_N))), 1e-300),
                "loop_energy_measured_J": self.loop_energy_measured_J,
                "loop_energy_fitted_J": self.loop_energy_fitted_J, "loop_energy_error": self.loop_energy_error,
                "initial_rms_force_N": self.initial_rms_force_N, "n_samples": int(self.loop.stroke_m.size),
                "timed_record": self.loop.timed, "source": self.loop.source, "nfev": self.nfev,
                "optimizer": self.message, "notes": self.notes}


class _OutOfTime(Exception):
    pass


def fit(loop: MeasuredLoop, model: str, fixed: dict | None = None, n_knots: int = 4, max_nfev: int = 200,
        max_wall_s: float | None = None) -> FitResult:
    """Least-squares fit of ``model`` to ``loop`` (see module docstring); ``max_wall_s`` bounds the time
    spent (a :class:`FitError` beyond)."""
    from scipy.optimize import least_squares  # here: buffers/__init__ imports every module of the package

    spec = fit_spec(model, loop, fixed, n_knots)
    u, w, fm = loop.stroke_m, loop.rate_mps, loop.force_N
    scale_f = max(float(np.max(np.abs(fm))), 1e-300)
    xs = np.maximum(np.abs(spec.x0), 1e-6 * np.maximum(np.abs(spec.x0).max(), 1.0))
    cache: dict = {}
    deadline = None if max_wall_s is None else time.monotonic() + max_wall_s

    def family(x_list):
        try:
            return [spec.build(x) for x in x_list]
        except ValueError:  # a parameter set the schema refuses (pydantic ValidationError is a ValueError)
            return None

    def evaluate(p):
        key = p.tobytes()
        if key in cache:
            return cache[key]
        if deadline is not None and time.monotonic() > deadline:
            raise _OutOfTime
        x = p * xs
        h = 1e-6 * np.maximum(np.abs(p), 1.0)
        sets = [x] + [x + np.eye(p.size)[j] * h[j] * xs[j] for j in range(p.size)]
        # perturbed sets stepped inside the bounds (backwards at an upper bound)
        for j in range(p.size):
            if sets[j + 1][j] > spec.hi[j]:
                sets[j + 1][j] = x[j] - h[j] * xs[j]
        fam = family(sets)
        if fam is None:
            r = np.full(u.size, 10.0)
            J = np.zeros((u.size, p.size))
        else:
            F = drive(fam, u, w)
            r = (F[:, 0] - fm) / scale_f
            J = np.empty((u.size, p.size))
            for j in range(p.size):
                dx = (sets[j + 1][j] - x[j]) / xs[j]
                J[:, j] = (F[:, j + 1] - F[:, 0]) / scale_f / dx
        cache.clear()
        cache[key] = (r, J)
        return r, J

    p0 = spec.x0 / xs
    try:
        r0, _ = evaluate(p0)
        res = least_squares(lambda p: evaluate(p)[0], p0, jac=lambda p: evaluate(p)[1],
                            bounds=(spec.lo / xs, spec.hi / xs), method="trf", max_nfev=max_nfev,
                            x_scale=1.0, xtol=1e-10, ftol=1e-12, gtol=1e-10)
        x = res.x * xs
        params = spec.build(x)
    except ValueError as exc:  # residuals not finite, or a parameter set the schema refuses
        raise FitError([("record", f"{model} cannot be fitted to this record: {exc}")]) from None
    except _OutOfTime:
        raise FitError([("record", f"the {model} fit did not finish within {max_wall_s:g} s "
                                   f"({loop.stroke_m.size} samples); give fewer samples or fewer knots")]) from None
    ff = drive([params], u, w)[:, 0]
    resid = ff - fm
    notes = []
    def near(v, bound):
        return np.isfinite(bound) and abs(v - bound) <= 1e-6 * max(abs(bound), abs(v), 1e-9)

    at = [n for n, v, a, b in zip(spec.names, x, spec.lo, spec.hi) if "[" not in n and (near(v, a) or near(v, b))]
    if at:
        notes.append(f"at a bound of the parameter schema: {', '.join(at)} (the model cannot follow the record "
                     "there; consider another model)")
    if not loop.timed:
        notes.append("quasi-static record (no time or rate column): driven at a nominal stroke rate; rate "
                     "terms are not fitted")
    return FitResult(model, params, spec.values(x), spec.names, float(np.sqrt(np.mean(resid**2))),
                     float(np.max(np.abs(resid))), loop_energy_J(u, fm), loop_energy_J(u, ff), ff,
                     float(np.sqrt(np.mean(r0**2))) * scale_f, loop, int(res.nfev), str(res.message), notes)


# --- the [gears.NAME] block ------------------------------------------------------------------------
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(float(f"{v:.9g}"))
    return str(v)


def toml_block(params: ElementParams, name: str) -> str:
    """A ``[gears.NAME]`` table of ``params`` (defaults left out), ready to paste into a scenario."""
    if not name or not all(c.isalnum() or c in "_-" for c in name):
        raise FitError([("name", f"expected a bare TOML key (letters, digits, _ -), got {name!r}")])
    d = params.model_dump(exclude_defaults=True)
    lines = [f"[gears.{name}]", f"model = {_toml_value(params.model)}"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in d.items() if k != "model" and v is not None]
    return "\n".join(lines) + "\n"
