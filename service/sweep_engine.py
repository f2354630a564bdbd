"""Running a sweep: one run per point on Dask distributed, collected into one table.

Points run on a local Dask cluster by default or on an existing scheduler when its address is given,
so a study that outgrows the machine moves to a cluster without code changes (the workers need
drawbar installed).
"""
from __future__ import annotations

import json
import logging
import os
from typing import Callable

from drawbar.consists.scenario import validate

from .sweep_html import point_dir, write_outputs
from .sweep_spec import SweepSpec, get_path, parse_spec, point_docs


def run_point(doc: dict, out_dir: str | None = None) -> dict:
    """One point: validate, simulate, summary (runs on a Dask worker; errors come back as a status).
    With ``out_dir`` the point writes its artifacts there through :func:`service.runner.run_to_dir`."""
    from drawbar.consists.run import simulate, summary

    try:
        sc = validate(doc)
        text = json.dumps(doc)
        if out_dir is not None:
            from .runner import run_to_dir

            return run_to_dir(sc, text, out_dir, rrd=False)
        result, system, _ = simulate(sc, text)
        return summary(result, system, sc)
    except Exception as exc:  # noqa: BLE001  (one failed point must not lose the sweep)
        return {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}


def row(pt: tuple, spec: SweepSpec, doc: dict, index: int) -> dict:
    """One table row: the point's index, its axis values, then the chosen outputs of its summary."""
    r: dict = {"point": index}
    for a, v in zip(spec.axes, pt):
        r[a.path] = v
    for o in spec.outputs:
        r[o] = get_path(doc, o)
    return r


class Cluster:
    """A Dask client on the scheduler at ``address``, or on a fresh local cluster."""

    def __init__(self, address: str | None = None, n_workers: int = 2):
        from dask.distributed import Client, LocalCluster

        self.cluster = None
        if address:
            self.client = Client(address, timeout="30s")
        else:
            self.cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                        dashboard_address=":0", silence_logs=logging.ERROR)  # any free port: two sweeps at once do not collide on 8787
            self.client = Client(self.cluster)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def compute(spec: SweepSpec, client, max_points: int | None = None, check=None,
            progress: Callable[[int, int], None] | None = None, should_stop: Callable[[], bool] | None = None,
            artifacts_dir: str | os.PathLike | None = None):
    """Run every point on ``client``; returns (table DataFrame, list of summaries by point).

    With ``artifacts_dir`` every point writes its run artifacts (MCAP, reports) into
    ``artifacts_dir/points/NNNNN`` from the worker, which then must see that folder (a shared file
    system on a real cluster)."""
    import pandas as pd
    from dask.distributed import as_completed

    pts = point_docs(spec, max_points, check)
    dirs = [str(point_dir(artifacts_dir, i)) if artifacts_dir is not None else None for i in range(len(pts))]
    futures = client.map(run_point, [d for _, d in pts], dirs, pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    docs: list[dict | None] = [None] * len(pts)
    done = 0
    for fut in as_completed(futures):
        docs[index[fut.key]] = fut.result()
        done += 1
        if progress is not None:
            progress(done, len(pts))
        if should_stop is not None and should_stop():
            client.cancel(futures)
            raise InterruptedError("sweep cancelled")
    rows = [row(pt, spec, d, i) for i, ((pt, _), d) in enumerate(zip(pts, docs))]
    return pd.DataFrame(rows), docs


def run_sweep(spec: SweepSpec | dict, out_dir: str | os.PathLike | None = None, scheduler: str | None = None,
              n_workers: int = 2, client=None, max_points: int | None = None, check=None, progress=None,
              should_stop=None, artifacts: bool = False):
    """Run a sweep and (with ``out_dir``) write its outputs; returns the table (a DataFrame).

    Uses ``client`` if given, else connects to ``scheduler`` or starts a local cluster of ``n_workers``
    processes for the duration of the call. ``artifacts``: every point also writes its run artifacts
    (``run.mcap``, reports) into ``out_dir/points/NNNNN`` (see :func:`compute`).
    """
    if artifacts and out_dir is None:
        raise ValueError("artifacts=True needs out_dir")
    if isinstance(spec, dict):
        spec = parse_spec(spec)
    own = None
    if client is None:
        own = Cluster(scheduler, n_workers)
        client = own.client
    try:
        table, docs = compute(spec, client, max_points, check, progress, should_stop,
                              artifacts_dir=out_dir if artifacts else None)
    finally:
        if own is not None:
            own.close()
    if out_dir is not None:
        write_outputs(out_dir, spec, table, docs)
    return table
