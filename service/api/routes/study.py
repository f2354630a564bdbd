"""Study tools over HTTP: modes of a scenario, a gear fitted to a loop, a comparison of stored runs.

The comparison is kept as an entry of the run store's folder (``<data_dir>/compares/<id>/``:
``compare.csv``, ``compare.html``, ``compare.json``); modes and fits are answered directly.
"""
from __future__ import annotations

import json
import uuid
from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Path
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field

from drawbar.consists.scenario import ScenarioError
from drawbar.logs._common import json_safe
from drawbar.logs.files import write_atomic

from ...store import ID_PATTERN, ID_RE, check_id
from ..deps import SettingsDep, StoreDep
from ..schemas import MEDIA, ErrorBody

router = APIRouter(tags=["study"])
ERRORS = {404: {"model": ErrorBody}, 422: {"model": ErrorBody}}
MAX_FIT_SAMPLES = 20_000
FIT_WALL_S = 30.0  # a fit request is answered in the request thread: bounded (and by max_wall_s)
COMPARE_ARTIFACTS = ("compare.csv", "compare.html", "compare.json")




class ModesRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    scenario: dict[str, Any] = Field(description="a scenario document (docs/scenarios.md)")
    stiffness: Literal["loading", "locked"] = "loading"
    side: Literal["buff", "draft"] = "buff"
    stroke_m: float = Field(0.0, ge=0, le=1, description="linearise about this element stroke")


@router.post("/modes", responses=ERRORS, summary="natural frequencies and mode shapes of a scenario's consist")
def modes(body: ModesRequest, settings: SettingsDep) -> dict:
    from drawbar.consists.modal import natural_modes

    from ...intake import accept

    _, system = accept(body.scenario, settings)
    try:
        r = natural_modes(system, body.stiffness, body.side, body.stroke_m)
    except (ValueError, NotImplementedError, ArithmeticError) as exc:  # a bad option, an element without a tangent
        raise ScenarioError([("stiffness", str(exc))]) from None
    return json_safe(r.to_dict())


class FitRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    model: Literal["friction_real", "rubber", "hydraulic", "spring"]
    stroke_m: list[float] = Field(min_length=10, max_length=MAX_FIT_SAMPLES, description="gear stroke, compression +")
    force_N: list[float] = Field(min_length=10, max_length=MAX_FIT_SAMPLES)
    t_s: list[float] | None = Field(None, max_length=MAX_FIT_SAMPLES, description="sample times (timed record)")
    stroke_rate_mps: list[float] | None = Field(None, max_length=MAX_FIT_SAMPLES)
    fixed: dict[str, float] = Field(default_factory=dict, description="parameters held at these values")
    n_knots: int = Field(4, ge=2, le=20, description="friction_real: table points per curve")
    name: str = Field("fitted", pattern=r"^[A-Za-z0-9_-]{1,64}$", description="gear name of the TOML block")
    quasi_static_rate_mps: float = Field(0.05, gt=0, le=10)


@router.post("/fit", responses=ERRORS, summary="fit a draft-gear model to a measured force-stroke loop")
def fit(body: FitRequest, settings: SettingsDep) -> dict:
    from drawbar.buffers.fit import FitError, MeasuredLoop, fit as _fit

    try:
        loop = MeasuredLoop.from_arrays(body.stroke_m, body.force_N, body.t_s, body.stroke_rate_mps, "",
                                        body.quasi_static_rate_mps)
        r = _fit(loop, body.model, dict(body.fixed), body.n_knots, max_wall_s=min(FIT_WALL_S, settings.max_wall_s))
    except FitError as exc:
        raise ScenarioError(exc.problems) from None
    doc = r.to_dict()
    doc["toml"] = r.toml_block(body.name)
    doc["fitted_force_N"] = [float(v) for v in r.fitted_force_N]
    return json_safe(doc)


class CompareRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    run_ids: list[Annotated[str, Field(pattern=ID_PATTERN)]] = Field(min_length=2, max_length=20,
                                                                     description="stored runs; the first is the reference")
    align: Literal["index", "name"] | None = None
    labels: list[str] | None = Field(None, description="one label per run (default: the run ids)")


@router.post("/compare", responses=ERRORS, summary="compare stored runs; the result is kept as a store entry")
def compare(body: CompareRequest, store: StoreDep) -> dict:
    from drawbar.logs.compare import CompareError, compare as _compare, write_compare

    dirs = []
    for rid in body.run_ids:
        rec = store.get_run(rid)  # NotFound -> 404
        if rec.status not in ("complete", "incomplete"):
            raise ScenarioError([("run_ids", f"run {rid} is {rec.status}: nothing to compare yet")])
        dirs.append(store.run_dir(rid))
    try:
        cmp = _compare(dirs, align=body.align, labels=body.labels or list(body.run_ids))
    except CompareError as exc:
        raise ScenarioError([("run_ids", str(exc))]) from None
    cid = uuid.uuid4().hex
    out = store.root / "compares" / cid
    write_compare(cmp, out)
    doc = {"id": cid, "runs": cmp.labels, "align": cmp.align, "most_changed": cmp.most_changed,
           "max_abs_difference": cmp.max_abs_difference(), "notes": cmp.notes,
           "connections": json.loads(cmp.table.to_json(orient="records")),
           "energy": json.loads(cmp.energy.to_json(orient="records")),
           "budgets": None if cmp.budgets is None else json.loads(cmp.budgets.to_json(orient="records")),
           "artifacts": list(COMPARE_ARTIFACTS)}
    write_atomic(out / "compare.json", json.dumps(json_safe(doc), indent=2))
    return json_safe(doc)


@router.get("/compare/{compare_id}/{artifact}", responses=ERRORS, summary="a file of a stored comparison")
def compare_artifact(compare_id: Annotated[str, Path(pattern=ID_PATTERN)],
                     artifact: Literal["compare.csv", "compare.html", "compare.json"], store: StoreDep):
    if not ID_RE.fullmatch(compare_id):
        raise HTTPException(404, "no such comparison")
    f = store.root / "compares" / check_id(compare_id) / artifact
    if not f.is_file():
        raise HTTPException(404, "no such comparison")
    return FileResponse(f, media_type=MEDIA[f.suffix])
