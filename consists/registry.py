"""The one place element names are resolved: model names to element classes, catalog names to parameters,
and tables to parameters (the one parser of element parameters).

Nothing registers itself. The model packages (``buffers/``, ``crash/``) are scanned once for the
:class:`~drawbar.buffers.base.Element` subclasses their files define, keyed by ``model``; the catalogs
(``buffers/catalog.py``, ``crash/catalog.py``) are plain data, validated here into parameters. Adding a
draft gear is adding one file with such a subclass to ``buffers/`` (or ``crash/``): nothing to list.
"""
from __future__ import annotations

import importlib
import inspect
import pkgutil
from dataclasses import dataclass, field
from functools import cache
from typing import Any

from pydantic import ValidationError

from drawbar.buffers.base import PARSER, Element, ElementParams

#: the packages whose files define element models
MODEL_PACKAGES = ("drawbar.buffers", "drawbar.crash")
#: the data modules whose ``ENTRIES`` make the catalog, in listing order
CATALOG_MODULES = ("drawbar.buffers.catalog", "drawbar.crash.catalog")


@cache
def models() -> dict[str, type[Element]]:
    """Every element model, by ``model`` name: the concrete subclasses the model packages' files define."""
    found: dict[str, type[Element]] = {}
    for pkg_name in MODEL_PACKAGES:
        pkg = importlib.import_module(pkg_name)
        for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
            mod = importlib.import_module(f"{pkg_name}.{info.name}")
            for obj in vars(mod).values():
                if (isinstance(obj, type) and issubclass(obj, Element) and obj.__module__ == mod.__name__
                        and not inspect.isabstract(obj) and "model" in vars(obj)):
                    if obj.model in found and found[obj.model] is not obj:
                        raise RuntimeError(f"element model {obj.model!r} defined twice: "
                                           f"{found[obj.model].__module__} and {obj.__module__}")
                    found[obj.model] = obj
    return dict(sorted(found.items()))


def model_class(name: Any, where: str = "model") -> type[Element]:
    """The element class of model ``name``; an unknown one: ``ValueError`` naming ``where`` and the known."""
    cls = models().get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError(f"{where}: unknown model {name!r} (known: {', '.join(models())})")
    return cls


@dataclass(frozen=True)
class Unit:
    """A catalog entry with its parameters validated."""

    name: str
    description: str
    params: ElementParams
    source: str
    rated: dict = field(default_factory=dict)


class ParamsError(ValueError):
    """A table that is not valid parameters of its model: the pydantic error, the model's parameter
    class and the path of the table (the scenario loader reports each problem at its field)."""

    def __init__(self, where: str, cls: type[ElementParams], error: ValidationError):
        self.where, self.cls, self.error = where, cls, error
        super().__init__("; ".join(f"{_join(where, _loc(e['loc']))}: {_message(e)}" for e in error.errors()))


def _loc(loc) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc).lstrip(".")


def _join(where: str, loc: str) -> str:
    if not where or not loc:
        return where or loc
    return where + (loc if loc.startswith("[") else "." + loc)


def _message(e: dict) -> str:
    if e["type"] == "missing":
        return "required field is missing"
    msg = e["msg"].removeprefix("Value error, ")
    return msg if e["type"] == "value_error" else f"{msg}, got {e.get('input')!r}"


def element_params(value: Any, where: str = "element") -> ElementParams:
    """The one parser of element parameters: ``value`` is parameters, a table with ``model``, or a catalog
    name. Members of composites (side buffers, series, crash parts) come back here through the
    validation context, so catalog names work at any depth."""
    if isinstance(value, ElementParams):
        return value
    if isinstance(value, str):
        unit = catalog().get(value)
        if unit is None:
            raise ValueError(f"unknown catalog name {value!r} (known: {', '.join(catalog())})")
        return unit.params
    if isinstance(value, dict):
        cls = model_class(value.get("model"), _join(where, "model")).Params
        try:
            return cls.model_validate(value, context={PARSER: element_params})
        except ValidationError as exc:
            raise ParamsError(where, cls, exc) from None
    raise ValueError(f"expected a catalog name or a table with 'model', got {value!r}")


@cache
def catalog() -> dict[str, Unit]:
    """The named units of both catalogs, their parameters validated (a bad entry fails here, at once).
    Entries give tables, never catalog names: a name inside an entry would be looked up while the
    catalog is being built."""
    out: dict[str, Unit] = {}
    for mod_name in CATALOG_MODULES:
        for e in importlib.import_module(mod_name).ENTRIES:
            if e.name in out:
                raise RuntimeError(f"duplicate catalog name {e.name!r} ({mod_name})")
            out[e.name] = Unit(e.name, e.description, _entry_params(e), e.source, dict(e.rated))
    return out


def _entry_params(e) -> ElementParams:
    cls = model_class(e.params.get("model"), f"catalog {e.name}.model").Params
    return cls.model_validate(dict(e.params), context={PARSER: element_params})
