"""Simulations in worker processes, supervised from a thread of the service (never the event loop).

``WorkerPool`` keeps ``settings.workers`` long-lived processes; each takes one run at a time over a
pipe and reports progress ``(t_sim, t_end)`` and its end. A bounded queue of waiting runs refuses
new ones when full (:class:`QueueFull`, the API answers 429). A run that exceeds the wall-time limit,
or is cancelled, is stopped by ending its worker process; a fresh worker takes its place. Only the
supervisor thread (and the request handlers, for queued runs) write the store: workers write artifacts.
"""
from __future__ import annotations

import collections
import logging
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass

from .store import ACTIVE, CANCELLED, COMPLETE, FAILED, INCOMPLETE, Store

log = logging.getLogger("drawbar.service")

_CTX = mp.get_context("spawn")


class QueueFull(RuntimeError):
    pass


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when the service process ends, also when it is killed (SIGKILL)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True).start()


def _worker_main(conn, parent_pid: int, write_rrd: bool) -> None:
    """Loop of one worker process: receive (run_id, text, format, out_dir), run it, report."""
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service stops workers itself
    from drawbar.consists.scenario import ScenarioError, parse_text, validate

    from .runner import run_to_dir, warm_up

    warm_up()
    conn.send(("ready",))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        run_id, text, fmt, out_dir = job
        last = [0.0]

        def progress(t, t_end, run_id=run_id):
            last[0] = float(t)
            conn.send(("progress", run_id, float(t)))

        try:
            sc = validate(parse_text(text, fmt))
            doc = run_to_dir(sc, text, out_dir, progress, rrd=write_rrd)
            conn.send(("done", run_id, doc["status"], doc.get("reason") or None, float(doc["t_end_s"])))
        except ScenarioError as exc:
            conn.send(("error", run_id, f"invalid scenario: {exc}", last[0]))
        except Exception as exc:  # reported to the client as a message, the traceback stays in the log
            log.exception("run %s failed", run_id)
            conn.send(("error", run_id, f"run failed: {type(exc).__name__}: {exc}", last[0]))


@dataclass
class _Slot:
    process: object = None
    conn: object = None
    ready: bool = False
    run_id: str | None = None
    started: float = 0.0
    stop_reason: tuple[str, str] | None = None  # (status, reason) once asked to stop


class WorkerPool:
    def __init__(self, store: Store, settings):
        self.store = store
        self.settings = settings
        self._queue: collections.deque[str] = collections.deque()
        self._lock = threading.Lock()
        self._stop_requests: dict[str, tuple[str, str, threading.Event]] = {}
        self._slots = [_Slot() for _ in range(settings.workers)]
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        self._stopping = False
        self._thread: threading.Thread | None = None

    # ---- called from request handlers ---------------------------------------------------------------
    def start(self, queued: list[str] = ()) -> None:
        self._queue.extend(queued)
        self._thread = threading.Thread(target=self._supervise, name="drawbar-supervisor", daemon=True)
        self._thread.start()

    def submit(self, create) -> object:
        """``create()`` makes the run record (only if there is room) and returns it; the run is queued."""
        with self._lock:
            if len(self._queue) >= self.settings.queue_size:
                raise QueueFull(f"{len(self._queue)} runs are waiting (limit {self.settings.queue_size})")
            rec = create()
            self._queue.append(rec.id)
        self._wake()
        return rec

    def queued(self) -> int:
        return len(self._queue)

    def busy(self) -> int:
        return sum(1 for s in self._slots if s.run_id is not None)

    def cancel(self, run_id: str, reason: str = "cancelled on request", status: str = CANCELLED,
               wait_s: float = 0.0) -> bool:
        """Stop a queued or running run; True if it was active. With ``wait_s``, wait until its worker ended."""
        with self._lock:
            if run_id in self._queue:
                self._queue.remove(run_id)
                self.store.finish(run_id, status, reason)
                return True
            running = any(s.run_id == run_id for s in self._slots)
            if not running:
                return False
            done = threading.Event()
            self._stop_requests[run_id] = (status, reason, done)
            self.store.finish(run_id, status, reason)
        self._wake()
        if wait_s > 0:
            done.wait(wait_s)
        return True

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stopping = True
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout_s)

    # ---- supervisor thread ---------------------------------------------------------------------------
    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    def _spawn(self, slot: _Slot) -> None:
        parent, child = _CTX.Pipe()
        p = _CTX.Process(target=_worker_main, args=(child, os.getpid(), self.settings.write_rrd),
                         name="drawbar-worker", daemon=True)
        p.start()
        child.close()
        slot.process, slot.conn, slot.ready, slot.run_id = p, parent, False, None
        slot.stop_reason = None

    def _kill(self, slot: _Slot) -> None:
        p = slot.process
        if p is not None and p.is_alive():
            p.kill()
        if p is not None:
            p.join(5)
        try:
            slot.conn.close()
        except OSError:
            pass

    def _settle_killed(self, run_id: str, status: str = FAILED, reason: str | None = None) -> None:
        """After the worker of ``run_id`` has ended: make record and folder agree. A folder the worker
        swapped in whole just before it ended makes the record (if still active) complete or incomplete;
        a run recorded failed or cancelled keeps no artifacts."""
        from .runner import clean_staging, clear_folder, folder_status

        d = self.store.run_dir(run_id)
        try:
            clean_staging(d)
            rec = self.store.get_run(run_id)
            published = folder_status(d) if (d / "summary.json").is_file() else None
            if rec.status in ACTIVE and published in (COMPLETE, INCOMPLETE):
                self.store.finish(run_id, published, None if published == COMPLETE else
                                  "ended as the service stopped (see summary.json)")
            elif rec.status in ACTIVE:
                clear_folder(d)
                self.store.finish(run_id, status, reason)
            elif rec.status in (FAILED, CANCELLED):
                clear_folder(d)
        except Exception:  # noqa: BLE001  (a vanished record or folder: nothing left to agree)
            log.exception("tidying run %s after its worker ended", run_id)

    def _end_run(self, slot: _Slot) -> None:
        """A running run's worker was stopped or died: tidy its folder, free the slot, start a new worker."""
        run_id = slot.run_id
        self._kill(slot)
        if run_id is not None:
            self._drain(slot)
            self._settle_killed(run_id)
            req = self._stop_requests.pop(run_id, None)
            if req is not None:
                req[2].set()
        if not self._stopping:
            self._spawn(slot)

    def _dispatch(self) -> None:
        for slot in self._slots:
            if not slot.ready or slot.run_id is not None:
                continue
            while True:
                with self._lock:
                    if not self._queue:
                        return
                    run_id = self._queue.popleft()
                    ok = self.store.mark_running(run_id)
                    if ok:
                        slot.run_id, slot.started = run_id, time.monotonic()
                if not ok:
                    continue  # cancelled or deleted meanwhile
                try:
                    rec = self.store.get_run(run_id)
                    slot.conn.send((run_id, rec.scenario_text, rec.scenario_format, str(self.store.run_dir(run_id))))
                except Exception as exc:  # noqa: BLE001  (a vanished record, a broken pipe)
                    self.store.finish(run_id, FAILED, f"could not start the run: {type(exc).__name__}")
                    self._end_run(slot)
                break

    def _drain(self, slot: _Slot) -> None:
        """Handle what an ended worker sent before it ended (a 'done' of a run that did finish)."""
        run_id = slot.run_id
        try:
            while slot.conn.poll():
                self._handle(slot, slot.conn.recv())
        except (EOFError, OSError):
            pass
        slot.run_id = run_id  # the caller still tidies this run

    def _handle(self, slot: _Slot, msg) -> None:
        kind = msg[0]
        if kind == "ready":
            slot.ready = True
            return
        run_id = msg[1]
        if run_id != slot.run_id:
            return
        if kind == "progress":
            self.store.set_progress(run_id, msg[2])
            return
        if kind == "done":
            status = COMPLETE if msg[2] == "complete" else INCOMPLETE
            self.store.finish(run_id, status, msg[3] if status == INCOMPLETE else None, t_sim_s=msg[4])
        elif kind == "error":
            self.store.finish(run_id, FAILED, msg[2], t_sim_s=msg[3])
        slot.run_id = None

    def _supervise(self) -> None:
        for slot in self._slots:
            self._spawn(slot)
        while not self._stopping:
            try:
                self._step()
            except Exception:  # the supervisor must survive anything a single run does
                log.exception("supervisor step failed")
                time.sleep(0.1)
        # in-flight runs first: their workers end before their records are written, so no worker can
        # publish a folder after its run was recorded failed
        for slot in self._slots:
            if slot.run_id is not None:
                run_id = slot.run_id
                self._kill(slot)
                self._drain(slot)
                self._settle_killed(run_id, FAILED, "the service shut down while this run was computing")
                slot.run_id = None
            else:
                try:
                    slot.conn.send(None)
                except OSError:
                    pass
        for slot in self._slots:
            slot.process.join(1.0)
            self._kill(slot)

    def _step(self) -> None:
        self._dispatch()
        waitables = [self._wake_r]
        for s in self._slots:
            waitables += [s.conn, s.process.sentinel]
        ready = mpc.wait(waitables, timeout=0.25)
        if self._wake_r in ready:
            try:
                os.read(self._wake_r, 4096)
            except BlockingIOError:
                pass
        for slot in self._slots:
            try:
                while slot.conn.poll():
                    self._handle(slot, slot.conn.recv())
            except (EOFError, OSError):
                pass
            if not slot.process.is_alive():
                if slot.run_id is not None:
                    self.store.finish(slot.run_id, FAILED,
                                      f"the worker process ended unexpectedly (exit code {slot.process.exitcode})")
                self._end_run(slot)
        now = time.monotonic()
        with self._lock:
            stops = dict(self._stop_requests)
            running = {s.run_id for s in self._slots}
            for run_id in [r for r in stops if r not in running]:  # ended on its own meanwhile
                self._stop_requests.pop(run_id)[2].set()
        for slot in self._slots:
            if slot.run_id is None:
                continue
            if slot.run_id in stops:
                self._end_run(slot)
            elif now - slot.started > self.settings.max_wall_s:
                self.store.finish(slot.run_id, FAILED,
                                  f"wall-time limit of {self.settings.max_wall_s:g} s exceeded; the run was stopped")
                self._end_run(slot)
