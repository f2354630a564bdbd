"""Composition only: settings, store, worker pool, sweep queue, routers under /v1, error handling."""
from __future__ import annotations

import logging
from contextlib import asynccontextmanager

from fastapi import APIRouter, Depends, FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse

from ..settings import Settings
from ..store import Store
from ..sweep_queue import SweepQueue
from ..worker import WorkerPool
from . import errors
from .deps import require_token
from .routes import catalog, health, runs, study, sweeps

log = logging.getLogger("drawbar.service")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        store = Store(settings.data_dir)
        failed, queued = store.recover()
        if failed:
            log.warning("marked %d runs failed that were in flight at the last stop: %s", len(failed), failed)
        pool = WorkerPool(store, settings)
        pool.start(queued)
        app.state.settings, app.state.store, app.state.pool = settings, store, pool
        app.state.sweeps = SweepQueue(store, settings)
        try:
            yield
        finally:
            app.state.sweeps.stop()
            pool.stop()
            store.close()

    app = FastAPI(title="Drawbar", version="1", lifespan=lifespan,
                  description="Longitudinal train dynamics runs, reports and recordings; parameter sweeps.",
                  openapi_url=None, docs_url=None, redoc_url=None)  # served below, behind the token
    app.state.settings = settings
    errors.install(app)
    v1 = APIRouter(prefix="/v1")
    v1.include_router(health.router)
    private = [Depends(require_token)]
    v1.include_router(runs.router, dependencies=private)
    v1.include_router(sweeps.router, dependencies=private)
    v1.include_router(catalog.router, dependencies=private)
    v1.include_router(study.router, dependencies=private)  # /v1/modes, /v1/fit, /v1/compare
    docs = APIRouter(dependencies=private, include_in_schema=False)

    @docs.get("/openapi.json")
    def openapi() -> JSONResponse:
        return JSONResponse(app.openapi())

    @docs.get("/docs")
    def swagger() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url="/v1/openapi.json", title="Drawbar API")

    v1.include_router(docs)
    app.include_router(v1)
    app.add_middleware(errors.BodyLimit, max_bytes=settings.max_body_bytes)
    return app
