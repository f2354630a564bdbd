"""Runs: submit (JSON or a TOML/JSON file), status with progress, list and filter, artifacts, cancel, delete."""
from __future__ import annotations

import json
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, File, Form, Path, Query, Request, Response, UploadFile
from fastapi.responses import FileResponse

from drawbar.consists.scenario import ScenarioError, decode, parse_text

from ...intake import accept, queue_run
from ...runner import ARTIFACTS
from ...store import ACTIVE, ID_PATTERN, STATUSES, RunRecord
from ..deps import PoolDep, SettingsDep, StoreDep
from ..schemas import MEDIA, ErrorBody, Progress, RunArtifact, RunList, RunStatus, RunSubmit, ValidateResult, iso

router = APIRouter(prefix="/runs", tags=["runs"])

RunId = Annotated[str, Path(pattern=ID_PATTERN, description="run id (32 hex digits)")]
ERRORS = {404: {"model": ErrorBody}, 422: {"model": ErrorBody}}


async def scenario_body(request: Request) -> dict:
    """The ``scenario`` of a JSON request body ``{"scenario": {...}}``, read here rather than by FastAPI
    so that a body that is not UTF-8, not JSON or nested too deeply gets a 422 with its problems."""
    text = decode(await request.body(), "the request body")
    body = parse_text(text, "json")
    probs = [(f"body.{k}", "unknown key") for k in body if k != "scenario"]  # request paths as FastAPI's
    if "scenario" not in body:
        probs.append(("body.scenario", "required field is missing"))
    elif not isinstance(body["scenario"], dict):
        probs.append(("body.scenario", f"a scenario must be an object, got {type(body['scenario']).__name__}"))
    if probs:
        raise ScenarioError(probs)
    return body["scenario"]


ScenarioBody = Annotated[dict, Depends(scenario_body)]
_BODY_DOC = {"requestBody": {"required": True, "content": {"application/json": {
    "schema": RunSubmit.model_json_schema()}}}}


def status_of(rec: RunRecord, store) -> RunStatus:
    d = store.run_dir(rec.id)
    t_end = rec.t_end_s
    frac = min(max(rec.t_sim_s / t_end, 0.0), 1.0) if t_end > 0 else 0.0
    return RunStatus(id=rec.id, name=rec.name, status=rec.status, created_at=iso(rec.created_s),
                     started_at=iso(rec.started_s), finished_at=iso(rec.finished_s),
                     progress=Progress(t_sim_s=rec.t_sim_s, t_end_s=t_end, fraction=frac), error=rec.error,
                     artifacts=[a for a in ARTIFACTS if (d / a).is_file()])


def _submit(sc, text: str, fmt: str, store, pool) -> RunStatus:
    return status_of(queue_run(sc, text, fmt, store, pool), store)


@router.post("", status_code=202, response_model=RunStatus, summary="submit a run (scenario as JSON)",
             responses={**ERRORS, 413: {"model": ErrorBody}, 429: {"model": ErrorBody}}, openapi_extra=_BODY_DOC)
def submit(scenario: ScenarioBody, store: StoreDep, pool: PoolDep, settings: SettingsDep,
           response: Response) -> RunStatus:
    sc, _ = accept(scenario, settings)
    st = _submit(sc, json.dumps(scenario), "json", store, pool)  # 'Infinity' where a field allows inf
    response.headers["Location"] = f"/v1/runs/{st.id}"
    return st


@router.post("/file", status_code=202, response_model=RunStatus, summary="submit a run (a TOML or JSON file upload)",
             responses={**ERRORS, 413: {"model": ErrorBody}, 429: {"model": ErrorBody}})
def submit_file(store: StoreDep, pool: PoolDep, settings: SettingsDep, response: Response,
                file: Annotated[UploadFile, File(description="the scenario file (its name is not used)")],
                format: Annotated[Literal["toml", "json"], Form()] = "toml") -> RunStatus:
    text = decode(file.file.read(), "the scenario file")
    sc, _ = accept(parse_text(text, format), settings)
    st = _submit(sc, text, format, store, pool)
    response.headers["Location"] = f"/v1/runs/{st.id}"
    return st


@router.post("/validate", response_model=ValidateResult, summary="check a scenario without running it",
             responses=ERRORS, openapi_extra=_BODY_DOC)
def validate_only(scenario: ScenarioBody, settings: SettingsDep) -> ValidateResult:
    sc, system = accept(scenario, settings)
    return ValidateResult(valid=True, vehicles=system.n, connections=system.m, t_end_s=sc.run.t_end_s)


@router.get("", response_model=RunList, summary="list runs, oldest first, filtered by status or name")
def list_runs(store: StoreDep,
              status: Annotated[Literal[STATUSES] | None, Query()] = None,  # type: ignore[valid-type]
              name: Annotated[str | None, Query(max_length=200, description="part of the scenario name")] = None,
              limit: Annotated[int, Query(ge=1, le=1000)] = 100,
              offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> RunList:
    recs, total = store.list_runs(status, name, limit, offset)
    return RunList(items=[status_of(r, store) for r in recs], total=total, limit=limit, offset=offset)


@router.get("/{run_id}", response_model=RunStatus, summary="status and progress of a run", responses=ERRORS)
def get_run(run_id: RunId, store: StoreDep) -> RunStatus:
    return status_of(store.get_run(run_id), store)


def _artifact(store, run_id: str, name: str) -> FileResponse:
    rec = store.get_run(run_id)
    path = store.run_dir(run_id) / name  # name is one of the fixed artifact names
    if not path.is_file():
        if rec.status in ACTIVE:
            why = f"the run is {rec.status}; artifacts appear when it ends"
        elif rec.status in ("failed", "cancelled"):
            why = f"the run {rec.status}" + (f": {rec.error}" if rec.error else "")
        else:
            why = "this kind of artifact is not produced for this run (case or installed writers)"
        from fastapi import HTTPException

        raise HTTPException(404, f"run {run_id} has no {name}: {why}")
    ext = path.suffix
    return FileResponse(path, media_type=MEDIA.get(ext, "application/octet-stream"),
                        filename=name if ext in (".mcap", ".rrd") else None)


@router.get("/{run_id}/summary", summary="summary.json of a run", responses=ERRORS,
            response_class=FileResponse)
def get_summary(run_id: RunId, store: StoreDep):
    return _artifact(store, run_id, "summary.json")


@router.get("/{run_id}/artifacts/{name}", summary="one artifact of a run", responses=ERRORS,
            response_class=FileResponse)
def get_artifact(run_id: RunId, name: RunArtifact, store: StoreDep):
    return _artifact(store, run_id, name.value)


@router.post("/{run_id}/cancel", response_model=RunStatus, summary="cancel a queued or running run",
             responses={**ERRORS, 409: {"model": ErrorBody}})
def cancel(run_id: RunId, store: StoreDep, pool: PoolDep) -> RunStatus:
    rec = store.get_run(run_id)
    if rec.status not in ACTIVE or not pool.cancel(run_id, wait_s=10):
        rec = store.get_run(run_id)
        if rec.status not in ACTIVE:
            from fastapi import HTTPException

            raise HTTPException(409, f"run {run_id} has already ended ({rec.status})")
    return status_of(store.get_run(run_id), store)


@router.delete("/{run_id}", status_code=204, summary="delete a run and its artifacts (cancels it first)",
               responses=ERRORS)
def delete(run_id: RunId, store: StoreDep, pool: PoolDep) -> Response:
    rec = store.get_run(run_id)
    if rec.status in ACTIVE:
        pool.cancel(run_id, reason="deleted on request", wait_s=10)
    store.delete_run(run_id)
    return Response(status_code=204)
