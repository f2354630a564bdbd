"""Typed settings of the HTTP service: bind address, tokens, store location and limits.

Read from an optional TOML file (top-level keys named like the fields) and then from environment
variables ``DRAWBAR_<FIELD>`` (``DRAWBAR_TOKENS`` is a comma-separated list), later sources winning.
"""
from __future__ import annotations

import ipaddress
import os
import tomllib
from pathlib import Path
from typing import Mapping

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from drawbar.consists.scenario import MAX_VEHICLES

ENV_PREFIX = "DRAWBAR_"


class SettingsError(ValueError):
    """Invalid service configuration (message names the setting)."""


class Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    host: str = Field("127.0.0.1", description="bind address; beyond loopback a token is required")
    port: int = Field(8000, ge=0, le=65535)
    data_dir: Path = Field(Path("drawbar-data"), description="SQLite store and per-run artifact folders")
    tokens: tuple[str, ...] = Field((), description="accepted bearer tokens; empty: no authentication")

    max_body_bytes: int = Field(1_000_000, ge=1024, description="largest request body (413 beyond)")
    max_vehicles: int = Field(500, ge=1, le=MAX_VEHICLES,
                              description="vehicles per scenario (at most the scenario format's own cap)")
    max_t_end_s: float = Field(600.0, gt=0, description="simulated time per run")
    max_output_rate_hz: float = Field(5000.0, gt=0, description="logged sample rate per run")
    max_wall_s: float = Field(600.0, gt=0, description="wall-time limit per run; the worker is stopped beyond")

    workers: int = Field(2, ge=1, le=256, description="worker processes running simulations")
    queue_size: int = Field(32, ge=1, description="runs waiting for a worker; a full queue answers 429")
    retry_after_s: int = Field(5, ge=1, description="Retry-After of a 429")
    write_rrd: bool = Field(True, description="write run.rrd (Rerun) for API runs")

    dask_scheduler: str | None = Field(None, description="address of an existing Dask scheduler for sweeps")
    sweep_workers: int = Field(2, ge=1, description="processes of the local Dask cluster")
    max_sweep_points: int = Field(2000, ge=1)

    @field_validator("tokens")
    @classmethod
    def _tokens(cls, v):
        for t in v:
            if len(t) < 16:
                raise ValueError("every token must have at least 16 characters")
        return v

    @property
    def loopback(self) -> bool:
        return is_loopback(self.host)

    def check_bind(self) -> None:
        """Refuse to serve beyond loopback without authentication."""
        if not self.loopback and not self.tokens:
            raise SettingsError(f"host {self.host!r} is not a loopback address: configure at least one token "
                                f"(tokens = [...] in the config file or {ENV_PREFIX}TOKENS)")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _from_env(env: Mapping[str, str]) -> dict:
    out: dict = {}
    for name in Settings.model_fields:
        key = ENV_PREFIX + name.upper()
        if key in env:
            raw = env[key]
            out[name] = tuple(t.strip() for t in raw.split(",") if t.strip()) if name == "tokens" else raw
    return out


def load_settings(config: str | Path | None = None, env: Mapping[str, str] | None = None, **overrides) -> Settings:
    """Settings from a TOML file, then the environment, then explicit ``overrides`` (None ignored)."""
    data: dict = {}
    if config is not None:
        try:
            data.update(tomllib.loads(Path(config).read_text(encoding="utf-8")))
        except OSError as exc:
            raise SettingsError(f"cannot read config file {str(config)!r}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise SettingsError(f"config file {str(config)!r} is not valid TOML: {exc}") from None
    data.update(_from_env(os.environ if env is None else env))
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return Settings.model_validate(data)
    except ValidationError as exc:
        msgs = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise SettingsError(f"invalid settings: {msgs}") from None
