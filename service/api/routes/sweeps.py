"""Sweeps: a base scenario and parameter axes, one run per point on Dask; table, report, plot."""
from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query, Response
from fastapi.responses import FileResponse

from ... import limits
from ...store import ID_PATTERN, SweepRecord
from ...sweep_spec import SweepSpec, point_docs
from ..deps import SettingsDep, StoreDep, SweepsDep
from ..schemas import MEDIA, ErrorBody, SweepArtifact, SweepList, SweepStatus, iso

router = APIRouter(prefix="/sweeps", tags=["sweeps"])

SweepId = Annotated[str, Path(pattern=ID_PATTERN, description="sweep id (32 hex digits)")]
ERRORS = {404: {"model": ErrorBody}, 422: {"model": ErrorBody}}


def status_of(rec: SweepRecord, store) -> SweepStatus:
    d = store.sweep_dir(rec.id)
    return SweepStatus(id=rec.id, name=rec.name, status=rec.status, created_at=iso(rec.created_s),
                       finished_at=iso(rec.finished_s), n_points=rec.n_points, n_done=rec.n_done, error=rec.error,
                       artifacts=[a.value for a in SweepArtifact if (d / a.value).is_file()])


@router.post("", status_code=202, response_model=SweepStatus, summary="submit a sweep",
             responses={**ERRORS, 413: {"model": ErrorBody}, 429: {"model": ErrorBody}})
def submit(spec: SweepSpec, store: StoreDep, sweeps: SweepsDep, settings: SettingsDep,
           response: Response) -> SweepStatus:
    point_docs(spec, settings.max_sweep_points, lambda sc: limits.problems(sc, settings))  # 422 before queueing
    rec = sweeps.submit(spec)
    response.headers["Location"] = f"/v1/sweeps/{rec.id}"
    return status_of(rec, store)


@router.get("", response_model=SweepList, summary="list sweeps, oldest first")
def list_sweeps(store: StoreDep, limit: Annotated[int, Query(ge=1, le=1000)] = 100,
                offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> SweepList:
    recs, total = store.list_sweeps(limit, offset)
    return SweepList(items=[status_of(r, store) for r in recs], total=total, limit=limit, offset=offset)


@router.get("/{sweep_id}", response_model=SweepStatus, summary="status of a sweep", responses=ERRORS)
def get_sweep(sweep_id: SweepId, store: StoreDep) -> SweepStatus:
    return status_of(store.get_sweep(sweep_id), store)


@router.get("/{sweep_id}/artifacts/{name}", summary="sweep.csv, report.html, sweep.png or spec.json",
            responses=ERRORS, response_class=FileResponse)
def get_artifact(sweep_id: SweepId, name: SweepArtifact, store: StoreDep):
    rec = store.get_sweep(sweep_id)
    path = store.sweep_dir(sweep_id) / name.value
    if not path.is_file():
        why = (f"the sweep is {rec.status}" if rec.status in ("queued", "running", "failed", "cancelled")
               else "nothing to show for this sweep")
        raise HTTPException(404, f"sweep {sweep_id} has no {name.value}: {why}")
    return FileResponse(path, media_type=MEDIA.get(path.suffix, "application/octet-stream"))


@router.post("/{sweep_id}/cancel", response_model=SweepStatus, summary="cancel a sweep",
             responses={**ERRORS, 409: {"model": ErrorBody}})
def cancel(sweep_id: SweepId, store: StoreDep, sweeps: SweepsDep) -> SweepStatus:
    store.get_sweep(sweep_id)
    if not sweeps.cancel(sweep_id):
        raise HTTPException(409, f"sweep {sweep_id} has already ended ({store.get_sweep(sweep_id).status})")
    return status_of(store.get_sweep(sweep_id), store)
