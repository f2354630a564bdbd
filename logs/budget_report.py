"""Energy-budget outputs of a collision run, from the ``energy_budget`` section of ``summary.json``
(computed by :func:`crash.budget.energy_budget`, engine floor; put into the summary by
``logs.report.build_summary``): ``energy_budget.csv`` and the HTML section of ``report.html`` (where KE0
went, energy per interface, force-crush plots, crush per zone, deceleration pulses).
"""
from __future__ import annotations

import base64
import csv
import io
from pathlib import Path

import numpy as np

from drawbar.logs._common import fig_section as _fig_section, gear_stroke, html_table as _table, run_meta
from drawbar.logs.files import write_atomic


def budget_csv(b: dict) -> str:
    cols = ["section", "interface", "side", "unit", "part", "kind", "stored_J", "dissipated_J", "crush_m",
            "available_m", "beyond_m", "value"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for key in ("initial_kinetic_J", "final_kinetic_J", "external_work_J", "balance_error_J"):
        w.writerow({"section": key.removesuffix("_J"), "value": b[key]})
    for x in b["external"]:
        w.writerow({"section": "external", "part": x["name"], "value": x["work_J"]})
    for itf in b["interfaces"]:
        w.writerow({"section": "interface", "interface": itf["interface"], "stored_J": itf["stored_J"],
                    "dissipated_J": itf["dissipated_J"], "value": itf["work_J"]})
        for p in itf["elements"]:
            w.writerow(dict(p, section="element", interface=itf["interface"]))
    for c in b["cars"] or []:
        w.writerow({"section": "car_mean_decel_g", "part": c["car"], "value": c["mean_decel_g"]})
        w.writerow({"section": "car_peak_decel_g", "part": c["car"], "value": c["peak_decel_g"]})
    return buf.getvalue()


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def budget_html(b: dict, history=None) -> str:
    """Self-contained HTML section: where KE0 went (one partition bar), energy per interface, force-crush
    plots of the gear/crash stroke, crush used against available per zone, each car's deceleration pulse."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    ke0 = max(b["initial_kinetic_J"], 1.0)
    itfs = [i for i in b["interfaces"] if i["work_J"] > 1e-6 * ke0]
    parts = []
    # where KE0 went: one bar, dissipated per element kind, stored, kinetic left, external work
    shares: dict[str, float] = {}
    for i in b["interfaces"]:
        for p in i["elements"]:
            shares[f"{p['kind']} dissipated"] = shares.get(f"{p['kind']} dissipated", 0.0) + (p["dissipated_J"] or 0.0)
    shares["stored (elastic)"] = b["stored_J"]
    shares["kinetic left"] = b["final_kinetic_J"]
    shares["external work (resistance, brakes)"] = -b["external_work_J"]
    shares = {k: v for k, v in shares.items() if abs(v) > 1e-4 * ke0}
    fig, ax = plt.subplots(figsize=(9, 1.9))
    left = 0.0
    for k, v in shares.items():
        ax.barh([0], [100 * v / ke0], left=left, label=f"{k} {v / 1e3:.1f} kJ")
        left += 100 * v / ke0
    ax.set_xlim(0, max(100.0, left))
    ax.set_yticks([])
    ax.set_xlabel(f"% of KE0 = {b['initial_kinetic_J'] / 1e3:.1f} kJ")
    if ax.get_legend_handles_labels()[0]:  # no labelled line (e.g. a single vehicle)
        ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.5))
    parts.append(_fig_section("ke-partition", "Where the initial kinetic energy went",
                              "One bar is KE0; each segment is what an element kind dissipated, what stays stored, "
                              "the kinetic energy left and the work of the external forces.", _png(fig)))
    plt.close(fig)
    if itfs:
        kinds = sorted({p["kind"] for i in itfs for p in i["elements"]})
        fig, ax = plt.subplots(figsize=(min(max(6, 0.6 * len(itfs) + 3), 10), 3.6))
        x = np.arange(len(itfs))
        bottom = np.zeros(len(itfs))
        for k in kinds:
            val = np.array([sum((p["dissipated_J"] or 0.0) for p in i["elements"] if p["kind"] == k) for i in itfs]) / 1e3
            ax.bar(x, val, bottom=bottom, label=f"{k} dissipated")
            bottom += val
        st = np.array([i["stored_J"] for i in itfs]) / 1e3
        ax.bar(x, st, bottom=bottom, label="stored (elastic)", color="lightgrey")
        ax.set_xticks(x, [i["interface"] for i in itfs], rotation=45, ha="right", fontsize=7)
        ax.set_ylabel("energy (kJ)")
        ax.set_title(f"Energy per interface (KE0 = {b['initial_kinetic_J'] / 1e3:.1f} kJ)")
        if ax.get_legend_handles_labels()[0]:  # no labelled line (e.g. a single vehicle)
            ax.legend(fontsize=7)
        parts.append(_fig_section("energy-per-interface", "Energy per interface",
                                  "What each interface absorbed, split by element kind.", _png(fig)))
        plt.close(fig)
    if history is not None and hasattr(history, "loop") and history.array("t").size > 1 and itfs:
        worst = sorted(itfs, key=lambda i: -i["work_J"])[:4]
        fig, axes = plt.subplots(1, len(worst), figsize=(min(2.5 * len(worst), 10), 2.8), squeeze=False)
        for ax, itf in zip(axes[0], worst):
            _, dd, ff = history.loop(itf["index"])
            off_c, off_t = run_meta(history).connection_slack_m[itf["index"]]
            dd = gear_stroke(dd, off_c, off_t)
            ax.plot(dd * 1e3, ff / 1e6, lw=0.8)
            ax.set_title(itf["interface"], fontsize=7)
            ax.set_xlabel("stroke (mm), gap excluded", fontsize=8)
            ax.tick_params(labelsize=7)
        axes[0][0].set_ylabel("force (MN)")
        parts.append(_fig_section("force-crush", "Force-crush of the interfaces",
                                  "Force against the stroke of the interface's elements (the initial gap taken out).", _png(fig)))
        plt.close(fig)
    if b["zones"]:
        z = b["zones"]
        fig, ax = plt.subplots(figsize=(9, max(2.0, 0.22 * len(z) + 1)))
        y = np.arange(len(z))
        ax.barh(y, [q["available_m"] * 1e3 for q in z], color="lightgrey", label="available")
        ax.barh(y, [q["crush_m"] * 1e3 for q in z], color="tab:orange", label="used")
        ax.set_yticks(y, [f"{q['vehicle']} {q['part']} ({q['side']})" for q in z], fontsize=6)
        ax.invert_yaxis()
        ax.set_xlabel("crush (mm)")
        if ax.get_legend_handles_labels()[0]:  # no labelled line (e.g. a single vehicle)
            ax.legend(fontsize=7)
        parts.append(_fig_section("crush", "Crush used against crush available",
                                  "Per crush zone (vehicle, part, side); an orange bar past its grey bar is crush beyond the zone.",
                                  _png(fig)))
        plt.close(fig)
    cars = [c for c in (b["cars"] or []) if c.get("assessed", True)]
    if cars and history is not None and hasattr(history, "array") and history.array("t").size > 2:
        t, v = history.array("t"), history.array("v")
        a = np.gradient(v, t, axis=0) / 9.80665
        names = list(run_meta(history).body_names)
        fig, ax = plt.subplots(figsize=(9, 3.4))
        for c in cars[:8]:
            i = names.index(c["car"])
            ax.plot(t, -a[:, i], lw=0.8, label=f"{c['car']} (mean {c['mean_decel_g']:.2f} g)")
        ax.axhline(5.0, color="tab:red", ls="--", lw=1, label="5 g")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("deceleration (g)")
        if ax.get_legend_handles_labels()[0]:  # no labelled line (e.g. a single vehicle)
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        parts.append(_fig_section("decel-pulse", "Deceleration pulse of each car",
                                  "Each car's deceleration in g against time, from the logged speeds; the mean over "
                                  "the pulse is the EN 15227-style 5 g criterion.", _png(fig)))
        plt.close(fig)
    zrows = [dict(q, crush_mm=q["crush_m"] * 1e3, avail_mm=q["available_m"] * 1e3, used=100 * q["used_fraction"],
                  beyond_mm=q["beyond_m"] * 1e3) for q in b["zones"]]
    zt = _table(zrows, [("interface", "interface", None), ("vehicle", "vehicle", None), ("side", "side", None),
                        ("zone", "part", None), ("crush (mm)", "crush_mm", "{:.1f}"), ("available (mm)", "avail_mm", "{:.1f}"),
                        ("used (%)", "used", "{:.0f}"), ("beyond (mm)", "beyond_mm", "{:.1f}")])
    crows = [dict(c, verdict="pass" if c["passes_5g"] else "FAIL") for c in (b["cars"] or [])]
    ct = _table(crows, [("car", "car", None), ("mean (g)", "mean_decel_g", "{:.2f}"), ("peak (g)", "peak_decel_g", "{:.2f}"),
                        ("pulse from (s)", "pulse_start_s", "{:.3f}"), ("to (s)", "pulse_end_s", "{:.3f}"),
                        ("5 g", "verdict", None)])
    flags = ", ".join(f"{k.replace('_', ' ')}: {'yes' if v else 'NO'}" for k, v in b["flags"].items())
    return (
        '<section id="energy-budget"><h2>Energy budget</h2>'
        f"<p>KE0 {b['initial_kinetic_J'] / 1e3:.1f} kJ, final KE {b['final_kinetic_J'] / 1e3:.1f} kJ, stored "
        f"{b['stored_J'] / 1e3:.1f} kJ, dissipated {b['dissipated_J'] / 1e3:.1f} kJ, external {b['external_work_J'] / 1e3:.1f} kJ; "
        f"balance error {b['balance_error_J']:.2f} J ({100 * b['balance_error_fraction_of_KE0']:.2g} % of KE0).</p>"
        f"<p>{flags}. {b['criteria']}.</p>" + "".join(parts)
        + "<h3>Crush per zone</h3>" + zt
        + "<h3>Deceleration per car (collision pulse)</h3>" + ct + "</section>"
    )


def write_energy_budget(out_dir, summary_doc: dict) -> None:
    """``energy_budget.csv`` from the summary's ``energy_budget`` section (a collision run's)."""
    write_atomic(Path(out_dir) / "energy_budget.csv", budget_csv(summary_doc["energy_budget"]))
