"""Compare the run folders of a study: what changed between gear A and gear B, a slack change, ...

Reads only what runs wrote (``summary.json``, ``energy_budget.csv``, ``run.mcap``): per connection the
peak tension and compression, the maximum stroke and the stored and dissipated energy of every run,
and their differences to the first run (the reference). Runs of different trains are refused unless
``align`` says how to match connections: ``"index"`` (by position from the head, over the connections
all runs have) or ``"name"`` (by connection name, over the names all runs share).

``compare(...)`` returns a :class:`Comparison` (pandas DataFrames); :func:`write_compare` writes
``compare.csv`` and a self-contained ``compare.html`` (envelopes along the train overlaid, force-time
of the most changed coupling overlaid from the recordings, energy accounts and, for collisions, the
interface energy budgets side by side).
"""
from __future__ import annotations

import base64
import html
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .files import write_atomic

#: per-connection quantities compared (summary.json ``connections[]`` keys)
QUANTITIES = ("max_tension_N", "max_compression_N", "max_gear_travel_m", "stored_J", "dissipated_J")
ENERGY_KEYS = ("initial_kinetic_J", "final_kinetic_J", "stored_J", "dissipated_J", "external_work_J",
               "balance_error_J")
ALIGN_CHOICES = ("index", "name")


class CompareError(ValueError):
    """Runs that cannot be compared (missing files, different trains without ``align``)."""


@dataclass
class RunData:
    """What one run folder holds, as read by :func:`load_run`."""

    path: Path
    label: str
    summary: dict
    connections: pd.DataFrame  # one row per connection, front to rear
    budget: pd.DataFrame | None  # energy_budget.csv (collisions), or None

    @property
    def names(self) -> list[str]:
        return list(self.connections["connection"])


def load_run(path: str | os.PathLike, label: str | None = None) -> RunData:
    """Read a run folder written by ``drawbar run`` / the run store."""
    p = Path(path)
    sj = p / "summary.json"
    if not sj.is_file():
        raise CompareError(f"{p}: not a run folder (no summary.json)")
    try:
        doc = json.loads(sj.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise CompareError(f"{sj}: not valid JSON ({exc})") from None
    conns = doc.get("connections")
    if not isinstance(conns, list):
        raise CompareError(f"{sj}: expected a 'connections' list, got {type(conns).__name__}")
    rows = []
    extra = {c.get("connection"): c for c in (doc.get("coupler_forces") or {}).get("connections", [])}
    for c in conns:
        if "max_stroke_m" in c and "max_gear_travel_m" not in c:  # a run folder written before 2026-12-16
            c = {**c, "max_gear_travel_m": c["max_stroke_m"]}
        missing = [q for q in ("name", "index", *QUANTITIES) if q not in c]
        if missing:
            raise CompareError(f"{sj}: connections[{c.get('index', '?')}] lacks {missing}")
        row = {"connection": c["name"], "index": int(c["index"])}
        row.update({q: float(c[q]) for q in QUANTITIES})
        row["distance_from_head_m"] = (extra.get(c["name"]) or {}).get("distance_from_head_m", np.nan)
        rows.append(row)
    df = pd.DataFrame(rows, columns=["connection", "index", "distance_from_head_m", *QUANTITIES])
    budget = None
    if (p / "energy_budget.csv").is_file():
        budget = pd.read_csv(p / "energy_budget.csv")
    return RunData(p, label or p.name, doc, df, budget)


@dataclass
class Comparison:
    """The comparison of runs; the first run is the reference of every difference."""

    runs: list[RunData]
    align: str | None
    matched: pd.DataFrame  # per aligned connection: its index and name in every run
    table: pd.DataFrame  # long: connection (reference name), index, quantity, one column per run, deltas
    energy: pd.DataFrame  # energy account: rows = ENERGY_KEYS, one column per run, deltas
    budgets: pd.DataFrame | None  # collisions: interface stored/dissipated, one column per run
    most_changed: str | None  # reference name of the connection with the largest relative change
    notes: list[str] = field(default_factory=list)

    @property
    def labels(self) -> list[str]:
        return [r.label for r in self.runs]

    def wide(self, quantity: str) -> pd.DataFrame:
        """Connection x run table of one quantity (e.g. ``'max_compression_N'``)."""
        if quantity not in QUANTITIES:
            raise KeyError(f"quantity: expected one of {QUANTITIES}, got {quantity!r}")
        t = self.table[self.table["quantity"] == quantity]
        return t.set_index("connection")[self.labels]

    def differences(self) -> pd.DataFrame:
        """Connection x (quantity, run) of differences to the reference run."""
        cols = [f"delta[{lab}]" for lab in self.labels[1:]]
        return self.table.pivot(index="connection", columns="quantity", values=cols).reindex(
            self.matched["connection"])

    def max_abs_difference(self) -> float:
        cols = [f"delta[{lab}]" for lab in self.labels[1:]]
        return float(np.nanmax(np.abs(self.table[cols].to_numpy()))) if cols else 0.0


def _unique_labels(runs: list[RunData]) -> None:
    seen: dict[str, int] = {}
    for r in runs:
        if r.label in seen:
            seen[r.label] += 1
            r.label = f"{r.label}#{seen[r.label]}"
        else:
            seen[r.label] = 1


def _match(runs: list[RunData], align: str | None) -> tuple[pd.DataFrame, list[str]]:
    notes = []
    ref = runs[0]
    same = all(r.names == ref.names for r in runs[1:])
    if align is None:
        if not same:
            diff = [r.label for r in runs[1:] if r.names != ref.names]
            raise CompareError(
                f"runs of different trains: {', '.join(diff)} do not have the connections of {ref.label} "
                f"({len(ref.names)} connections, first {ref.names[:1]}); give --align index (match by position "
                f"from the head) or --align name (match by connection name)")
        align = "index"
    if align not in ALIGN_CHOICES:
        raise CompareError(f"align: expected one of {ALIGN_CHOICES}, got {align!r}")
    if align == "index":
        n = min(len(r.names) for r in runs)
        if any(len(r.names) != n for r in runs):
            notes.append(f"matched by index from the head: the first {n} connections of every run")
        rows = {"connection": ref.names[:n], "index": list(range(n))}
        for r in runs:
            rows[f"index[{r.label}]"] = list(range(n))
            rows[f"name[{r.label}]"] = r.names[:n]
    else:
        common = [nm for nm in ref.names if all(nm in r.names for r in runs[1:])]
        if not common:
            raise CompareError("align name: the runs share no connection name")
        if len(common) < max(len(r.names) for r in runs):
            notes.append(f"matched by name: {len(common)} connections all runs share")
        rows = {"connection": common, "index": [ref.names.index(nm) for nm in common]}
        for r in runs:
            rows[f"index[{r.label}]"] = [r.names.index(nm) for nm in common]
            rows[f"name[{r.label}]"] = common
    if not rows["connection"]:
        raise CompareError("no connection to compare")
    return pd.DataFrame(rows), notes


def compare(runs, align: str | None = None, labels: list[str] | None = None) -> Comparison:
    """Compare run folders (paths or :class:`RunData`); the first is the reference."""
    if len(runs) < 2:
        raise CompareError(f"compare needs at least two runs, got {len(runs)}")
    if labels is not None and len(labels) != len(runs):
        raise CompareError(f"labels: expected {len(runs)} (one per run), got {len(labels)}")
    runs = [r if isinstance(r, RunData) else load_run(r, labels[i] if labels else None) for i, r in enumerate(runs)]
    _unique_labels(runs)
    matched, notes = _match(runs, align)
    incomplete = [r.label for r in runs if r.summary.get("status") != "complete"]
    if incomplete:
        notes.append(f"incomplete runs: {', '.join(incomplete)} (their peaks cover only the simulated time)")
    ref = runs[0]
    recs = []
    for q in QUANTITIES:
        block = {"connection": matched["connection"], "index": matched["index"],
                 "distance_from_head_m": ref.connections["distance_from_head_m"].to_numpy()[matched["index"]],
                 "quantity": q}
        vals = {r.label: r.connections[q].to_numpy()[matched[f"index[{r.label}]"].to_numpy()] for r in runs}
        block.update(vals)
        for r in runs[1:]:
            d = vals[r.label] - vals[ref.label]
            block[f"delta[{r.label}]"] = d
            with np.errstate(divide="ignore", invalid="ignore"):
                block[f"rel_delta[{r.label}]"] = np.where(vals[ref.label] != 0, d / np.abs(vals[ref.label]),
                                                          np.where(d == 0, 0.0, np.inf))
        recs.append(pd.DataFrame(block))
    table = pd.concat(recs, ignore_index=True)
    # the most changed coupling: largest change of a peak force, relative to the largest peak of the study
    forces = table[table["quantity"].isin(["max_tension_N", "max_compression_N"])]
    dcols = [f"delta[{r.label}]" for r in runs[1:]]
    scale = max(float(np.nanmax(np.abs(forces[[r.label for r in runs]].to_numpy()))), 1e-300)
    change = np.nanmax(np.abs(forces[dcols].to_numpy()), axis=1) / scale
    most = str(forces["connection"].iloc[int(np.argmax(change))]) if change.size and change.max() > 0 else None
    en = {"quantity": list(ENERGY_KEYS)}
    for r in runs:
        e = r.summary.get("energy") or {}
        en[r.label] = [float(e.get(k, np.nan)) for k in ENERGY_KEYS]
    for r in runs[1:]:
        en[f"delta[{r.label}]"] = np.array(en[r.label]) - np.array(en[ref.label])
    energy = pd.DataFrame(en)
    return Comparison(runs, align, matched, table, energy, _budgets(runs, matched), most, notes)


def _budgets(runs: list[RunData], matched: pd.DataFrame) -> pd.DataFrame | None:
    """Interface energies of collision runs side by side (stored and dissipated per interface)."""
    if not all(r.budget is not None for r in runs):
        return None
    ref = runs[0]
    rows = []
    for _, m in matched.iterrows():
        for kind in ("stored_J", "dissipated_J"):
            row = {"interface": m["connection"], "energy": kind}
            for r in runs:
                b = r.budget[(r.budget["section"] == "interface") & (r.budget["interface"] == m[f"name[{r.label}]"])]
                row[r.label] = float(b[kind].iloc[0]) if len(b) else np.nan
            for r in runs[1:]:
                row[f"delta[{r.label}]"] = row[r.label] - row[ref.label]
            rows.append(row)
    return pd.DataFrame(rows)


# --- files ------------------------------------------------------------------------------------------
def _force_time(cmp: Comparison) -> dict[str, pd.Series]:
    """Force history of the most changed coupling per run (from run.mcap), when recorded."""
    out = {}
    if cmp.most_changed is None:
        return out
    try:
        from .mcap_reader import read_run
    except ImportError:
        return out
    row = cmp.matched[cmp.matched["connection"] == cmp.most_changed].iloc[0]
    for r in cmp.runs:
        f = r.path / "run.mcap"
        if not f.is_file():
            continue
        try:
            wide = read_run(f).wide("connections", "force_N")
        except Exception as exc:  # a recording this reader cannot parse: the plot is left out, said so
            cmp.notes.append(f"{r.label}: run.mcap not readable ({type(exc).__name__}: {exc}); no force-time")
            continue
        name = row[f"name[{r.label}]"]
        if name in wide.columns:
            out[r.label] = wide[name]
    return out


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _plots(cmp: Comparison, force_time: dict) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plots = []
    fig, ax = plt.subplots(figsize=(9, 4))
    x = cmp.matched["index"].to_numpy() + 1
    for r in cmp.runs:
        c = cmp.wide("max_compression_N")[r.label].to_numpy() / 1e3
        t = cmp.wide("max_tension_N")[r.label].to_numpy() / 1e3
        (line,) = ax.plot(x, c, marker=".", label=f"{r.label} compression")
        ax.plot(x, -t, marker=".", ls="--", color=line.get_color(), label=f"{r.label} tension")
    ax.axhline(0, color="grey", lw=0.5)
    ax.set_xlabel("connection from the head")
    ax.set_ylabel("peak force, kN (compression +, tension -)")
    ax.legend(fontsize=7)
    plots.append(("Force envelopes along the train", _png(fig)))
    if force_time:
        fig, ax = plt.subplots(figsize=(9, 3.5))
        for lab, s in force_time.items():
            ax.plot(s.index, s.to_numpy() / 1e3, label=lab)
        ax.set_xlabel("t, s")
        ax.set_ylabel("force, kN (compression +)")
        ax.set_title(cmp.most_changed)
        ax.legend(fontsize=7)
        plots.append((f"Force-time of the most changed coupling ({cmp.most_changed})", _png(fig)))
    if cmp.budgets is not None:
        fig, ax = plt.subplots(figsize=(9, 3.5))
        d = cmp.budgets[cmp.budgets["energy"] == "dissipated_J"]
        n = len(cmp.runs)
        pos = np.arange(len(d))
        for k, r in enumerate(cmp.runs):
            ax.bar(pos + (k - (n - 1) / 2) * 0.8 / n, d[r.label] / 1e3, width=0.8 / n, label=r.label)
        ax.set_xticks(pos, [str(i + 1) for i in range(len(d))])
        ax.set_xlabel("interface from the head")
        ax.set_ylabel("dissipated, kJ")
        ax.legend(fontsize=7)
        plots.append(("Collision energy budgets: dissipated energy per interface", _png(fig)))
    return plots


def _table_html(df: pd.DataFrame) -> str:
    return df.to_html(index=False, float_format=lambda v: f"{v:.6g}", na_rep="", border=0)


def write_compare(cmp: Comparison, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``compare.csv`` (the long table) and ``compare.html`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "compare.csv", cmp.table.to_csv(index=False))
    ft = _force_time(cmp)  # before the notes are written: it may add one
    parts = [f"<h1>Comparison of {len(cmp.runs)} runs</h1>",
             "<p>Reference (first run): " + html.escape(cmp.labels[0]) + ". Differences are run minus reference. "
             "Forces are magnitudes (N), strokes in m, energies in J.</p><ul>"]
    for r in cmp.runs:
        parts.append(f"<li>{html.escape(r.label)}: {html.escape(str(r.path))} — scenario "
                     f"{html.escape(str(r.summary.get('scenario')))}, status {html.escape(str(r.summary.get('status')))}</li>")
    parts.append("</ul>")
    for n in cmp.notes:
        parts.append(f"<p><b>Note:</b> {html.escape(n)}</p>")
    parts.append(f"<p>Largest difference of any compared value: {cmp.max_abs_difference():.6g}; most changed "
                 f"coupling: {html.escape(str(cmp.most_changed))}</p>")
    for title, png in _plots(cmp, ft):
        parts.append(f"<h2>{html.escape(title)}</h2><img src='data:image/png;base64,{png}'>")
    parts.append("<h2>Energy account</h2>" + _table_html(cmp.energy))
    if cmp.budgets is not None:
        parts.append("<h2>Collision energy budgets per interface</h2>" + _table_html(cmp.budgets))
    parts.append("<h2>Per connection</h2>" + _table_html(cmp.table))
    doc = ("<!doctype html><html><head><meta charset='utf-8'><title>Drawbar comparison</title><style>"
           "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;font-size:12px}"
           "td,th{padding:2px 6px;border-bottom:1px solid #ddd;text-align:right}</style></head><body>"
           + "\n".join(parts) + "</body></html>")
    write_atomic(out / "compare.html", doc)
    return {"compare.csv": out / "compare.csv", "compare.html": out / "compare.html"}
