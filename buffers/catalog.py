"""Named units a scenario refers to by name, with cited typical data (docs/data-sources.md).

Typical figures from open sources, not normative values; each entry says where its numbers come from.
The entries are data: each unit's parameters are a table as a scenario file writes it (``model`` and
its fields), validated where names are resolved (``consists/registry.py``), so this file imports no
model. ``ENTRIES`` is read there, with the crash units of ``crash/catalog.py``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping


@dataclass(frozen=True)
class CatalogEntry:
    """One named unit: its parameters as a table (``{"model": ..., ...}``), where they come from and its
    rated data (e.g. ``capacity_J``, ``max_force_N``, ``travel_m``)."""

    name: str
    description: str
    params: Mapping[str, Any]
    source: str
    rated: dict = field(default_factory=dict)


ENTRIES: list[CatalogEntry] = [
    CatalogEntry(
        name="russian-friction-theoretical",
        description="Elastic-friction absorber as a theoretical two-line characteristic (preload omitted)",
        params={"model": "friction_theoretical", "kL_N_per_m": 25.7e6, "kU_N_per_m": 2.85e6, "travel_m": 0.11,
                "k_solid_N_per_m": 250e6},
        source="loading 25.7 MN/m, unloading 2.85 MN/m, locked 250 MN/m: open LTD code maisvendoo/train "
               "(docs/physics.md §2, docs/data-sources.md); travel 110 mm typical",
        rated={"travel_m": 0.11},
    ),
    CatalogEntry(
        name="mt2-theoretical",
        description="Chinese MT-2 friction draft gear approximated by the theoretical characteristic",
        params={"model": "friction_theoretical", "kL_N_per_m": 2.27e6 / 0.083, "eta": 0.8, "travel_m": 0.083,
                "k_solid_N_per_m": 200e6},
        source="MT-2: max force <= 2.27 MN, capacity >= 50 kJ, travel 83 mm, absorption >= 80 % (vendor data, "
               "docs/data-sources.md); straight loading line through 2.27 MN at 83 mm",
        rated={"capacity_J": 50e3, "max_force_N": 2.27e6, "travel_m": 0.083},
    ),
    CatalogEntry(
        name="spring-buffer-1MN",
        description="Generic coil-spring buffer, 1 MN at 100 mm",
        params={"model": "spring", "k_N_per_m": 10e6, "travel_m": 0.10, "k_solid_N_per_m": 200e6},
        source="illustrative linear spring buffer (docs/physics.md §3.1); not a specific product",
        rated={"travel_m": 0.10, "max_force_N": 1.0e6},
    ),
]


# --- draft-gear library (issue 3): figures from docs/data-sources.md, per car end unless stated -------
def _area(x, f) -> float:
    return float(sum(0.5 * (f[k] + f[k + 1]) * (x[k + 1] - x[k]) for k in range(len(x) - 1)))


# FastSim's standard AAR gear curve is for a whole connection: 11.9 mm free slack, then two gears in
# series. Per gear: subtract the slack and halve the strokes at equal force; the slack belongs to the
# consist (slack_m = 0.0119). Locked stiffness as used there, 49.6 MN/m per connection = 99.2 MN/m per
# gear (two in series).
_AAR_SLACK = 0.0119
_aar_xl = [round((x - _AAR_SLACK) / 2, 6) for x in (0.0119, 0.0188, 0.0495, 0.1255)]
_aar_xu = [round((x - _AAR_SLACK) / 2, 6) for x in (0.0119, 0.0188, 0.1194)]
_aar_fl = [0.0, 120e3, 681e3, 1352e3]
_aar_fu = [0.0, 120e3, 284e3]
ENTRIES.append(CatalogEntry(
    name="aar-standard-friction",
    description="Standard AAR freight friction draft gear, real characteristic (locked-stiffness transition), "
                "per gear; use with 11.9 mm coupler slack per connection",
    params={"model": "friction_real", "loading_stroke_m": _aar_xl, "loading_force_N": _aar_fl,
            "unloading_stroke_m": _aar_xu, "unloading_force_N": _aar_fu, "k_lock_N_per_m": 99.2e6,
            "k_solid_N_per_m": 200e6},
    source="per-connection curve of the GE LTD code defineCouplers (FastSim port, H. K. Mathews): loading "
           "x = 0, 11.9, 18.8, 49.5, 125.5 mm -> 0, 0, 120, 681, 1352 kN, unloading x = 0, 11.9, 18.8, 119.4 mm "
           "-> 0, 0, 120, 284 kN, K_lock 49.6 MN/m (docs/data-sources.md 1.1, secondary (code)); converted to one "
           "gear: slack removed, strokes halved, K_lock doubled",
    rated={"travel_m": _aar_xl[-1], "max_force_N": 1352e3, "capacity_J": _area(_aar_xl, _aar_fl)},
))

# TF-880 class: progressive loading through the published rating point (2.52 MN at 74.4 mm, 61.7 kJ):
# F = F_r (u/u_r)^n with F_r u_r / (n + 1) = 61.7 kJ gives n = 2.04; tabulated to 80 mm.
_tf_n = 2.52e6 * 0.0744 / 61.7e3 - 1.0
_tf_x = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.0744, 0.08]
_tf_fl = [round(2.52e6 * (x / 0.0744) ** _tf_n, 0) for x in _tf_x]
_tf_eta = 0.8
ENTRIES.append(CatalogEntry(
    name="tf880-class",
    description="High-capacity AAR M-901E class friction-elastomer gear (TF-880 class), real characteristic",
    params={"model": "friction_real", "loading_stroke_m": _tf_x, "loading_force_N": _tf_fl,
            "unloading_stroke_m": _tf_x, "unloading_force_N": [round((1 - _tf_eta) * f, 0) for f in _tf_fl],
            "k_lock_N_per_m": 99.2e6, "k_solid_N_per_m": 300e6},
    source="Miner TF-880 rating: 61.7 kJ at 74.4 mm and 2.52 MN; maximum 80.0 mm (minerent.com, docs/data-sources.md "
           "1.1, published); curve shape F ~ u^2.04 fitted to the rating point (our assumption); unloading = 20 % "
           "of loading, i.e. absorption 80 % as the MT-2 of the same class (vendor, >= 80 %); K_lock as "
           "aar-standard-friction",
    rated={"travel_m": 0.080, "max_force_N": 2.52e6, "capacity_J": 61.7e3},
))

ENTRIES.append(CatalogEntry(
    name="rubber-pad-generic",
    description="Generic rubber pad draft gear: power-law loading (n = 2.5), 35 % absorption",
    params={"model": "rubber", "curve": "power", "power_force_N": 1.5e6, "power_stroke_m": 0.07,
            "power_exponent": 2.5, "absorption_ratio": 0.35, "transition_speed_mps": 0.02, "damping_s_per_m": 0.1,
            "travel_m": 0.07},
    source="illustrative: curve form and absorption ratio from the ranges of docs/physics.md §3.4 (n ~ 2..3, "
           "absorption 0.25..0.45); force and travel not from a product (HM-1/HM-2 data not found, "
           "docs/data-sources.md 1.2)",
    rated={"travel_m": 0.07, "max_force_N": 1.5e6, "capacity_J": 1.5e6 * 0.07 / 3.5},
))

# EOCC: 15 in travel, metering pin laid out for a near-constant force in a reference 10 mph impact of
# an effective mass of 50 t (two 100 t cars) stopping at 350 mm: A_o(u) = sqrt(q v(u)^2 / F) with
# v^2 = v0^2 (1 - u/0.35), closed to 1e-5 m^2 at the design stroke; oil 870 kg/m3, Cd 0.65, 127 mm bore.
_eo_L, _eo_mu, _eo_v, _eo_Ap, _eo_d = 0.381, 50e3, 4.47, 0.0127, 0.35
_eo_F = 0.5 * _eo_mu * _eo_v**2 / _eo_d
_eo_q = 870.0 * _eo_Ap**3 / (2 * 0.65**2)
_eo_x = [0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.32, 0.34, _eo_d, _eo_L]
_eo_a = [max(float(f"{(_eo_q * _eo_v**2 * max(1 - x / _eo_d, 0.0) / _eo_F) ** 0.5:.3g}"), 1e-5) for x in _eo_x]
ENTRIES.append(CatalogEntry(
    name="eocc-hydraulic",
    description="Hydraulic end-of-car cushioning unit, 381 mm (15 in) travel, metering pin, gas return spring",
    params={"model": "hydraulic", "piston_area_m2": _eo_Ap, "metering_stroke_m": _eo_x, "metering_area_m2": _eo_a,
            "discharge_coefficient": 0.65, "oil_density_kg_per_m3": 870.0, "spring": "gas", "preload_N": 4.4e3,
            "gas_column_m": 1.0, "polytropic_index": 1.3, "travel_m": _eo_L, "k_solid_N_per_m": 200e6},
    source="travel 381 mm (ASF-Keystone manual via Trains.com forum, secondary); return force ~4.4 kN (GE LTD "
           "code, secondary); hydraulic buffers raise the safe impact speed to ~4.5 m/s (Railway Gazette 1957, "
           "published abstract) - docs/data-sources.md 1.4. Bore, orifice areas and gas column are an "
           "illustrative design (near-constant 1.43 MN at 10 mph, 50 t effective mass); the M-921B 445 kN "
           "breakout preload is not modelled",
    rated={"travel_m": _eo_L, "max_force_N": _eo_F},
))

# EN 15551 side buffers: a pair per car end. Each buffer an elastomer buffer with power law n = 2 sized
# so that the work to full stroke equals the category energy.
for _cat, _e in (("A", 30e3), ("B", 50e3), ("C", 70e3)):
    _fr = 3 * _e / 0.105
    ENTRIES.append(CatalogEntry(
        name=f"en15551-{_cat.lower()}",
        description=f"Side-buffer pair, EN 15551 energy category {_cat} (>= {_e / 1e3:.0f} kJ per buffer), 105 mm stroke",
        params={"model": "side_buffers", "n_parallel": 2,
                "buffer": {"model": "rubber", "curve": "power", "power_force_N": round(_fr, 0),
                           "power_stroke_m": 0.105, "power_exponent": 2.0, "absorption_ratio": 0.4,
                           "travel_m": 0.105, "k_solid_N_per_m": 300e6}},
        source=f"category energy {_e / 1e3:.0f} kJ per buffer (RailwayNews EN 15551 guide, secondary) and stroke 105 mm "
               "(EN 15551 abstract, published) - docs/data-sources.md 1.5; not normative. Curve form F ~ u^2 and "
               "absorption ratio 0.4 are assumptions (end-of-stroke forces not found)",
        rated={"travel_m": 0.105, "max_force_N": 2 * _fr, "capacity_J": 2 * _e},
    ))

ENTRIES.append(CatalogEntry(
    name="screw-coupling-uic",
    description="UIC screw coupling with draw gear, per car end (two ends make one coupling)",
    params={"model": "screw_coupling", "draw_gear_k_N_per_m": 8e6, "draw_gear_preload_N": 30e3,
            "draw_gear_travel_m": 0.06, "link_k_N_per_m": 150e6, "breaking_load_N": 850e3},
    source="breaking load 850 kN: UIC 826 lower class (RailwayNews guide, secondary; EN 15566 categories 1.0/1.2/1.5 MN) "
           "- docs/data-sources.md 1.5; draw-gear spring rate, preload, travel and link stiffness not found: "
           "illustrative values",
    rated={"max_force_N": 850e3, "travel_m": 0.06},
))
