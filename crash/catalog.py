"""Crash-energy units of the catalog, with the sources of their numbers: data, as in ``buffers/catalog.py``
(parameters as tables; ``consists/registry.py`` validates them and joins both lists).

Typical figures from docs/data-sources.md §3 (not normative; "verify" where the source says so). The
generic multiple-unit ends below are *illustrative designs* sized with these figures, not products.
"""
from __future__ import annotations

from drawbar.buffers.catalog import CatalogEntry

TUBE = {"model": "deformation_tube", "crush_force_N": 1.2e6, "elastic_stiffness_N_per_m": 400e6,
        "crush_stroke_m": 0.20, "k_solid_N_per_m": 300e6}
# reversible gear in front of the tube: bottoms at 0.8 MN after 80 mm, below the tube force
GEAR = {"model": "spring", "k_N_per_m": 10e6, "travel_m": 0.08, "k_solid_N_per_m": 300e6}
STACK = {"model": "coupler_stack", "gear": GEAR, "tube": TUBE, "shear_force_N": 1.6e6}
# coupler stroke up to shear-off: gear 80 mm + tube 200 mm + elastic/solid ~ 6 mm; anticlimbers 40 mm behind
_STACK_STROKE = 0.08 + 1.2e6 / 400e6 + 0.20 + 0.4e6 / 300e6 + (1.6e6 - 0.8e6) / 300e6
AC_GAP = round(_STACK_STROKE + 0.04, 3)
CAB_ZONE = {"model": "crumple_zone", "crush_m": [0.02, 0.05, 0.60, 0.65, 0.90],
            "force_N": [3.0e6, 2.5e6, 2.5e6, 5.0e6, 5.0e6], "survival_stiffness_N_per_m": 300e6}
INNER_ZONE = {"model": "crumple_zone", "crush_m": [0.015, 0.04, 0.30], "force_N": [2.2e6, 1.8e6, 1.8e6],
              "survival_stiffness_N_per_m": 300e6}
OBSTACLE_15T = {"model": "crumple_zone", "crush_m": [0.7, 1.5], "force_N": [4.5e6, 3.0e6],
                "survival_stiffness_N_per_m": 300e6}

_COUPLER_SRC = ("tube 1.2 MN x 200 mm = 240 kJ: Oleo deformation tubes (published vendor figure); shear-off 1.6 MN: "
                "not found in sources, chosen inside the 1.2..2 MN of docs/physics.md §6 and above the tube force (Scharfenberg "
                "Type 10 compression 1.5 MN, vendor brochure) - verify; gear 10 MN/m x 80 mm illustrative")

ENTRIES: list[CatalogEntry] = [
    CatalogEntry(
        name="deformation-tube-1.2MN", description="Deformation tube, 1.2 MN over 200 mm (240 kJ)",
        params=TUBE, source="Oleo 'Deformation tubes' (docs/data-sources.md 3.2, published vendor figure); "
                            "elastic stiffness 400 MN/m illustrative",
        rated={"max_force_N": 1.2e6, "travel_m": 0.20, "capacity_J": 240e3}),
    CatalogEntry(
        name="shear-off-1.6MN", description="Coupler shear-off bracket releasing at 1.6 MN",
        params={"model": "shear_off", "shear_force_N": 1.6e6, "stiffness_N_per_m": 500e6},
        source="release force not found (docs/data-sources.md 3.2: must exceed the coupler's service compression, "
               "e.g. > 1.5 MN for Scharfenberg Type 10): recalled-verify",
        rated={"max_force_N": 1.6e6}),
    CatalogEntry(
        name="coupler-stack-emu", description="Coupler energy absorber: rubber gear + 1.2 MN tube + 1.6 MN shear-off",
        params=STACK, source=_COUPLER_SRC,
        rated={"max_force_N": 1.6e6, "travel_m": 0.28, "capacity_J": 240e3 + 0.5 * 0.8e6 * 0.08}),
    CatalogEntry(
        name="crumple-zone-cab", description="Cab-end crumple zone: 3.0 MN initial peak, 2.5 MN plateau to 0.6 m, "
                                             "5 MN second stage to 0.9 m (about 2.8 MJ)",
        params=CAB_ZONE,
        source="plateau 2-3 MN over 600 mm: RailwayNews 'Sacrificial safety' (secondary); 0.5..1+ MJ per zone: "
               "docs/physics.md §6, docs/data-sources.md 3.3 (recalled-verify); second stage sized for the 15 t "
               "obstacle peak (4.5 MN) - illustrative",
        rated={"travel_m": 0.90, "capacity_J": 2.8e6}),
    CatalogEntry(
        name="crumple-zone-inner", description="Inner-end crumple zone: 2.2 MN peak, 1.8 MN plateau to 0.3 m (~0.54 MJ)",
        params=INNER_ZONE, source="docs/physics.md §6, docs/data-sources.md 3.3: 1.5..3 MN plateau, 0.5..1+ MJ per zone "
                                 "(recalled-verify); illustrative",
        rated={"travel_m": 0.30, "capacity_J": 0.54e6}),
    CatalogEntry(
        name="anticlimber-cab", description=f"Anticlimber {AC_GAP * 1e3:.0f} mm behind the coupler face, cab crumple zone behind",
        params={"model": "anticlimber", "gap_m": AC_GAP, "structure": CAB_ZONE},
        source="gap = coupler stroke to shear-off + 40 mm after push-back (docs/physics.md §6: a few tens of millimetres); illustrative"),
    CatalogEntry(
        name="emu-cab-end", description="Multiple-unit cab end: coupler stack in parallel with anticlimber + cab crumple zone",
        params={"model": "parallel", "parts": [STACK, {"model": "anticlimber", "gap_m": AC_GAP, "structure": CAB_ZONE}]},
        source=_COUPLER_SRC + "; crumple zone: see crumple-zone-cab"),
    CatalogEntry(
        name="emu-inner-end", description="Multiple-unit inner end: coupler stack in parallel with anticlimber + inner zone",
        params={"model": "parallel", "parts": [STACK, {"model": "anticlimber", "gap_m": AC_GAP,
                                                        "structure": INNER_ZONE}]},
        source=_COUPLER_SRC + "; crumple zone: see crumple-zone-inner"),
    CatalogEntry(
        name="wagon-80t-side-buffers", description="80 t freight wagon side-buffer pair, linear to 1.18 MN at 105 mm",
        params={"model": "side_buffers", "n_parallel": 2,
                "buffer": {"model": "spring", "k_N_per_m": 0.59e6 / 0.105, "travel_m": 0.105, "k_solid_N_per_m": 100e6}},
        source="0 -> 1.18 MN at 105 mm for the pair: sflabbe/railway-impact-simulator data/en15227/interfaces.yaml "
               "('EN15227-inspired, not compliance', secondary code); 105 mm stroke EN 15551 abstract; solid "
               "stiffness per buffer illustrative",
        rated={"travel_m": 0.105, "max_force_N": 1.18e6}),
    CatalogEntry(
        name="obstacle-15t-deformable", description="15 t deformable obstacle (heavy road vehicle): 4.5 MN at 0.7 m, "
                                                    "3.0 MN at 1.5 m",
        params=OBSTACLE_15T,
        source="sflabbe/railway-impact-simulator data/en15227/interfaces.yaml 'min curve' (secondary code); the "
               "standard's annex curve was not found - verify",
        rated={"travel_m": 1.5}),
]
