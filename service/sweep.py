"""Parameter sweeps: a base scenario plus parameter axes, one run per point on Dask distributed.

The public face of the sweep modules, split by concern:

* ``sweep_paths`` — the field-path grammar (``consists[1].speed_kmh``), read and write;
* ``sweep_spec`` — the spec schema (axes, grid or list, outputs), its points, spec files;
* ``sweep_engine`` — one run per point on a Dask client, the table of outputs;
* ``sweep_html`` — the sweep's folder: ``sweep.csv``, ``sweep.png``, ``report.html``, ``spec.json``;
* ``sweep_queue`` — the HTTP service's queue thread (imported by the service only).

The summary table has one row per point: the axis values, then the chosen outputs (docs/api.md).
"""
from __future__ import annotations

from .sweep_engine import Cluster, compute, row, run_point, run_sweep
from .sweep_html import plot, point_dir, write_outputs
from .sweep_paths import lookup, parse_path, set_path
from .sweep_spec import (AGGREGATES, DEFAULT_OUTPUTS, Axis, SweepError, SweepSpec, get_path, load_spec_file,
                         parse_spec, point_docs, points)

_set = set_path  # the name drawbar/_scenario_edit.py imports
_Cluster = Cluster  # the name bench/run.py imports

__all__ = ["AGGREGATES", "DEFAULT_OUTPUTS", "Axis", "Cluster", "SweepError", "SweepSpec",
           "compute", "get_path", "load_spec_file", "lookup", "parse_path", "parse_spec", "plot", "point_dir",
           "point_docs", "points", "row", "run_point", "run_sweep", "set_path", "write_outputs"]

