"""The catalog of named units, and the scenario schema."""
from __future__ import annotations

from fastapi import APIRouter

from drawbar.logs._common import json_safe

router = APIRouter(tags=["catalog"])




@router.get("/catalog", summary="the named units (draft gears, buffers, crash elements) with their data")
def catalog() -> dict:
    from drawbar.consists.registry import catalog as units

    return {n: json_safe({"description": e.description, "model": e.params.model, "params": e.params.model_dump(),
                        "rated": dict(e.rated), "source": e.source}) for n, e in units().items()}


@router.get("/scenario-schema", summary="JSON schema of a scenario document")
def scenario_schema() -> dict:
    from drawbar.consists.scenario import Scenario

    return Scenario.model_json_schema()
