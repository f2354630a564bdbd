"""A sweep's folder: the table as CSV, a plot of the outputs, an HTML page, the spec, one folder per point."""
from __future__ import annotations

import base64
import html
import io
import json
import os
from pathlib import Path
from drawbar.logs.files import write_atomic

from .sweep_spec import SweepSpec


def point_dir(out_dir, i: int) -> Path:
    """The folder of point ``i`` (its ``summary.json``, and its run artifacts when asked for)."""
    return Path(out_dir) / "points" / f"{i:05d}"


def plot(table, spec: SweepSpec) -> bytes | None:
    """Each numeric output against the first axis, one line per combination of the other axes (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    x = spec.axes[0].path
    if not pd.api.types.is_numeric_dtype(table[x]):
        return None
    outs = [o for o in spec.outputs if pd.api.types.is_numeric_dtype(table[o]) and table[o].notna().any()][:6]
    if not outs:
        return None
    others = [a.path for a in spec.axes[1:]] if spec.mode == "grid" else []
    fig, axs = plt.subplots(len(outs), 1, figsize=(7, 2.6 * len(outs)), squeeze=False)
    groups = table.groupby(others, sort=True) if others else [((), table)]
    for ax, o in zip(axs[:, 0], outs):
        for key, g in list(groups)[:12]:
            key = key if isinstance(key, tuple) else (key,)
            label = ", ".join(f"{p} = {v:g}" if isinstance(v, (int, float)) else f"{p} = {v}"
                              for p, v in zip(others, key))
            g = g.sort_values(x)
            ax.plot(g[x], g[o], marker="o", ms=3, label=label or None)
        ax.set_ylabel(o)
        ax.grid(True, alpha=0.3)
        if others:
            ax.legend(fontsize=7)
    axs[-1, 0].set_xlabel(x)
    fig.suptitle(spec.name)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def page(spec: SweepSpec, table, png: bytes | None) -> str:
    """The sweep's ``report.html``: a line of counts, the plot inline, the table."""
    img = (f'<img alt="outputs against {html.escape(spec.axes[0].path)}" '
           f'src="data:image/png;base64,{base64.b64encode(png).decode()}">') if png else ""
    failed = int((table["status"] != "complete").sum()) if "status" in table else 0
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(spec.name)}</title>"
            "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;font-size:12px}"
            "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}</style></head><body>"
            f"<h1>Sweep: {html.escape(spec.name)}</h1>"
            f"<p>{len(table)} points ({spec.mode} over {', '.join(html.escape(a.path) for a in spec.axes)}); "
            f"{failed} not complete.</p>{img}<h2>Table</h2>"
            f"{table.to_html(index=False, na_rep='', float_format=lambda v: f'{v:.6g}')}</body></html>")


def write_outputs(out_dir: str | os.PathLike, spec: SweepSpec, table, docs: list[dict]) -> dict[str, Path]:
    """``sweep.csv``, ``sweep.png`` (if there is something to plot), ``report.html``, ``spec.json`` and
    ``points/NNNNN/summary.json``; every file written to a temporary name and renamed."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for i, d in enumerate(docs):
        pdir = point_dir(out, i)
        pdir.mkdir(parents=True, exist_ok=True)
        if not (pdir / "summary.json").is_file():  # a point run with artifacts wrote its own
            write_atomic(pdir / "summary.json", json.dumps(d, indent=2, allow_nan=True).encode())
    write_atomic(out / "spec.json", spec.model_dump_json(indent=2).encode())
    paths["spec.json"] = out / "spec.json"
    write_atomic(out / "sweep.csv", table.to_csv(index=False).encode())
    paths["sweep.csv"] = out / "sweep.csv"
    png = plot(table, spec)
    if png is not None:
        write_atomic(out / "sweep.png", png)
        paths["sweep.png"] = out / "sweep.png"
    write_atomic(out / "report.html", page(spec, table, png).encode())
    paths["report.html"] = out / "report.html"
    return paths
