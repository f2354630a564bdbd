"""The service's sweep queue: submitted sweeps run one after another from a background thread."""
from __future__ import annotations

import collections
import json
import logging
import threading

from drawbar.consists.scenario import ScenarioError

from . import limits
from .sweep_engine import Cluster, run_sweep
from .sweep_spec import SweepSpec, parse_spec
from .worker import QueueFull

log = logging.getLogger("drawbar.service")


class SweepQueue:
    """Sweeps submitted to the service, run one after another from a background thread on one Dask
    client (a local cluster started on first use, or the configured scheduler)."""

    def __init__(self, store, settings, max_waiting: int = 8):
        self.store, self.settings, self.max_waiting = store, settings, max_waiting
        self._queue: collections.deque[str] = collections.deque(store.queued_sweeps())  # queued before a restart
        self._cv = threading.Condition()
        self._cancel: set[str] = set()
        self._cluster: Cluster | None = None
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name="drawbar-sweeps", daemon=True)
        self._thread.start()

    def submit(self, spec: SweepSpec):
        with self._cv:
            if len(self._queue) >= self.max_waiting:
                raise QueueFull(f"{len(self._queue)} sweeps are waiting (limit {self.max_waiting})")
            rec = self.store.create_sweep(spec.name, spec.n_points(), json.loads(spec.model_dump_json()))
            self._queue.append(rec.id)
            self._cv.notify()
        return rec

    def cancel(self, sweep_id: str) -> bool:
        with self._cv:
            if sweep_id in self._queue:
                self._queue.remove(sweep_id)
                self.store.update_sweep(sweep_id, status="cancelled", error="cancelled on request")
                return True
            rec = self.store.get_sweep(sweep_id)
            if rec.status == "running":
                self._cancel.add(sweep_id)
                return True
            return False

    def stop(self) -> None:
        with self._cv:
            self._stopping = True
            self._cv.notify()
        self._thread.join(10)
        if self._cluster is not None:
            self._cluster.close()

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._queue and not self._stopping:
                    self._cv.wait()
                if self._stopping:
                    return
                sid = self._queue.popleft()
            try:
                self._run(sid)
            except InterruptedError:
                self.store.update_sweep(sid, status="cancelled", error="cancelled on request")
            except ScenarioError as exc:
                self.store.update_sweep(sid, status="failed", error=f"invalid sweep: {exc}")
            except Exception as exc:  # noqa: BLE001  (reported as the sweep's error, traceback in the log)
                log.exception("sweep %s failed", sid)
                self.store.update_sweep(sid, status="failed", error=f"{type(exc).__name__}: {exc}")
            finally:
                self._cancel.discard(sid)

    def _run(self, sid: str) -> None:
        """One queued sweep from its stored spec to its folder and final status."""
        rec = self.store.get_sweep(sid)
        spec = parse_spec(json.loads(rec.spec_json))
        self.store.update_sweep(sid, status="running")
        if self._cluster is None:
            self._cluster = Cluster(self.settings.dask_scheduler, self.settings.sweep_workers)
        table = run_sweep(spec, self.store.sweep_dir(sid), client=self._cluster.client,
                          max_points=self.settings.max_sweep_points,
                          check=lambda sc: limits.problems(sc, self.settings),
                          progress=lambda done, n: self.store.update_sweep(sid, n_done=done),
                          should_stop=lambda: sid in self._cancel or self._stopping)
        bad = int((table["status"] != "complete").sum()) if "status" in table else 0
        self.store.update_sweep(sid, status="complete" if bad == 0 else "incomplete",
                                error=f"{bad} of {len(table)} points did not complete" if bad else None)
