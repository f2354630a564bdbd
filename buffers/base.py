"""The element protocol: what every draft gear, buffer and crash element provides.

An element class is a *vectorised family*: one object holds N instances of the same model, with its
parameters stacked in arrays, so that a 150-wagon train costs a few numpy operations per force
evaluation, not 150 Python calls.

Coordinates. An element works in its own compression coordinate ``u >= 0`` (m) with rate ``w = du/dt``
and returns a force magnitude ``f >= 0`` (N) that resists ``u``. The generic connection wrapper
(:mod:`buffers.connection`) maps the connection stroke onto ``u`` (slack, the side that is engaged,
two gears in series) and gives the force its sign, like Modelica's ``PartialCompliant`` fixes the sign
convention once so that an element only supplies ``f(s_rel, v_rel)``.

Modes. Each instance is in a mode (``z[:, 0]``, an integer code) which is either

* *compliant*: ``force(u, w, z)`` gives the force; or
* *rigid* (a locked friction gear, a stuck wedge pack, a rigid-plastic element after reversal): the
  element does not move (``w = 0``) and carries whatever force the train imposes, which the integrator
  computes as a constraint force ``f``. The element states the admissible interval ``bounds(u, z)``;
  when the constraint force leaves it, a guard fires and ``reset`` unlocks the element.

Events. ``guards(u, w, f, z)`` returns one column per possible event; an event happens when a guard
crosses zero from below (``<= 0`` while the mode is valid). The integrator locates the crossing in time,
then calls ``reset(i, k, ...)`` which changes ``z[i]`` and returns the event's kind.

Energy. ``stored(u, z)`` is the recoverable elastic energy (J). The integrator integrates the work done
on every connection; dissipated energy = work - stored, and must never decrease.

Hooks. The methods of :class:`Element` are the whole protocol: abstract ones every model writes, the
others with a default a model overrides when it needs to (``is_rate_independent``, ``describe``,
``rest_stroke``, ``engage``, ``can_lock``, ...). Nothing outside this list is looked up on an element.

Adding a model is adding one file with a subclass to ``buffers/`` or ``crash/``: the one registry
(``consists/registry.py``) finds it there by its ``model`` name. Its force and guards are written once,
as a compiled function of one instance in that file, which the family's ``force`` and ``guards`` run over
its instances (:class:`buffers.jit.KernelFamily`) and the compiled train kernel calls directly
(docs/architecture.md, "One implementation of a model's force and guards"). Its reset (the mode machine)
is a compiled function of one instance in that file too, returning an event code of the model's own
``EVENT_KINDS``: the family's ``reset`` calls it, and so do the tree of the composites and the compiled
loop (``buffers.tree.leaf_reset``, ``tree_reset``).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Annotated, ClassVar, Mapping, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Strict, ValidationInfo
from pydantic_core import core_schema

from .jit import njit

#: a number in a parameter schema: an int or a float, never a bool or a numeric string (no coercion)
Num = Annotated[float, Strict()]
#: a whole number in a parameter schema (a bool or 2.0 is refused)
Count = Annotated[int, Strict()]


@dataclass(frozen=True)
class AtMostOrInf:
    """Upper bound ``le`` of a field where ``inf`` has a documented meaning (no solid stop, rigid-plastic,
    no breaking load): finite values beyond ``le`` are refused, ``inf`` is not."""

    le: float

    def __get_pydantic_core_schema__(self, source, handler):
        return core_schema.no_info_after_validator_function(self._check, handler(source))

    def _check(self, v: float) -> float:
        if v != math.inf and v > self.le:
            raise ValueError(f"must be <= {self.le:g} (or inf), got {v:g}")
        return v


#: a number that may be ``inf`` (with its meaning in the field's description) or at most ``le``
def NumOrInf(le: float):  # noqa: N802  (a type factory)
    return Annotated[float, Strict(), AtMostOrInf(le)]


def typical(lo: float, hi: float) -> dict:
    """``json_schema_extra`` of a field: the usual range; ``validate`` warns outside it (no refusal)."""
    return {"typical": [lo, hi]}


class ElementParams(BaseModel):
    """Base of every element's parameter schema: units in field names, unknown keys refused, numbers
    finite unless a field allows ``inf`` as a documented meaning (no solid stop, rigid, ...)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    model: str
    #: the element family these parameters are for (set once, when that class is defined)
    family: ClassVar[type["Element"]]


def family_of(p: ElementParams) -> type["Element"]:
    """The element class of parameters ``p`` (a parameter object always knows its model's class)."""
    return type(p).family


def check_level(p: ElementParams, where: str, below: int, what: str) -> ElementParams:
    """A composite's member ``p`` must nest below level ``below`` (:attr:`Element.level`), else a clear
    error naming the field (the compiled tree, ``buffers.tree``, has a fixed depth)."""
    if family_of(p).level >= below:
        raise ValueError(f"{where}: {what}, got a {p.model!r}")
    return p


#: key of the validation context that carries the parser of element tables and catalog names
PARSER = "element_params"


def parse_member(value, where: str, info: ValidationInfo | None) -> ElementParams:
    """A composite's member field (``before`` validator): parameters are kept; a table with ``model``
    or a catalog name goes to the one parser of element parameters, which the loader hands down in
    the validation context (``consists.registry.element_params``): names are resolved there only."""
    if isinstance(value, ElementParams):
        return value
    parser = (info.context or {}).get(PARSER) if info is not None else None
    if parser is None:
        raise ValueError(f"{where}: a table or catalog name needs the loader's parser "
                         f"(drawbar.consists.registry.element_params), got {value!r}")
    return parser(value, where)


class Element(ABC):
    """N instances of one connection-element model (see module docstring for the contract).

    ``n_state``, ``n_guards`` and ``mode_names`` belong to a family: a plain model gives them as class
    attributes, a composite computes them from its members in ``__init__``."""

    model: ClassVar[str]  # the name scenario files use, e.g. 'spring'
    Params: ClassVar[type[ElementParams]]
    mode_names: Mapping[int, str]  # mode code (z[:, 0]) -> name, shown in logs
    n_guards: int
    n_state: int = 1  # columns of z; column 0 is the mode
    linear: ClassVar[bool] = False  # True if stiffness_N_per_m() gives a linear spring
    #: nesting level of a composite (buffers.tree): 0 a plain model, 1 a part (anticlimber, side-buffer
    #: pair), 2 a node (parallel paths), 3 an instance (series); a member's level must be below its own
    level: ClassVar[int] = 0

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "Params" in vars(cls):
            cls.Params.family = cls

    def __init__(self, params: Sequence[ElementParams]):
        self.params = list(params)
        self.n = len(self.params)

    @classmethod
    def examples(cls) -> list[ElementParams]:
        """Typical parameter sets the shared element harness runs (every model must give some)."""
        raise NotImplementedError(f"{cls.__name__} gives no examples for the element harness")

    @classmethod
    def is_rate_independent(cls, p: ElementParams) -> bool:
        """True if the force of parameters ``p`` depends only on stroke and mode, not on the stroke rate
        (its extrema are then at stroke-rate reversals). Default False: the integrator samples more."""
        return False

    def col(self, name: str) -> np.ndarray:
        """Stack one parameter of all instances into an array."""
        return np.array([getattr(p, name) for p in self.params], dtype=float)

    # --- state -----------------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        """State of unloaded instances at rest (u = 0)."""
        return np.zeros((self.n, self.n_state))

    def engage(self, i: int, z: np.ndarray) -> None:
        """Instance ``i`` starts to be loaded from rest (its connection closed the slack)."""
        z[i] = self.initial_state()[i]

    def rest_stroke(self, z: np.ndarray) -> np.ndarray:
        """Stroke at which the force is back to zero (a permanent set for plastic elements)."""
        return np.zeros(self.n)

    # --- mechanics -------------------------------------------------------------------------
    @abstractmethod
    def force(self, u: np.ndarray, w: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Force magnitude (N) of compliant instances; anything for rigid ones (ignored)."""

    def rigid(self, z: np.ndarray) -> np.ndarray:
        """Mask of instances in a rigid (locked) mode."""
        return np.zeros(self.n, dtype=bool)

    def bounds(self, u: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Admissible force interval of rigid instances."""
        return np.zeros(self.n), np.full(self.n, np.inf)

    def can_lock(self) -> np.ndarray:
        """Mask of instances that have a rigid mode at all (default none): only theirs are asked, in the
        compiled train's evaluation, whether they are rigid now."""
        return np.zeros(self.n, dtype=bool)

    @abstractmethod
    def guards(self, u: np.ndarray, w: np.ndarray, f: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(N, n_guards) event functions; an event fires when one crosses zero upwards."""

    @abstractmethod
    def reset(self, i: int, k: int, u: float, w: float, f: float, z: np.ndarray) -> str:
        """Apply the mode switch of guard ``k`` to instance ``i`` (edit ``z[i]``); return the event kind."""

    def kink(self, i: int, k: int, z: np.ndarray) -> bool:
        """Guard ``k`` of instance ``i`` (in its present mode ``z[i]``) marks a kink, not a jump: the
        force is continuous there and the reset only relabels the mode, the force beyond it being the
        same function of the state. The integrator then locates the event and logs it without ending
        the step (docs/architecture.md, "Kinks and jumps"). Default False: every event restarts."""
        return False

    @abstractmethod
    def stored(self, u: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Recoverable elastic energy (J)."""

    def stiffness_N_per_m(self) -> np.ndarray:
        """Linearised stiffness for modal analysis (only for ``linear`` models)."""
        raise NotImplementedError(f"{self.model} is not a linear element")

    def damping_Ns_per_m(self) -> np.ndarray:
        """Linear viscous damping for ``C = T^T c T`` (0 unless the model has a viscous term)."""
        return np.zeros(self.n)

    def locked_stiffness_N_per_m(self) -> np.ndarray | None:
        """Stiffness of a locked branch (friction gears) for the modes' ``locked`` option, ``inf`` for a
        rigid lock; None (default): no locked branch, the loading tangent stands."""
        return None

    def describe(self, u: np.ndarray, z: np.ndarray) -> list[list[dict]]:
        """Per instance its parts ``{part, kind, stored_J, dissipated_J, ...}`` for the energy budget.

        Default: one part, its stored energy and ``dissipated_J = None`` (not known here: the budget gives
        it the remainder of the integrated work). Crash elements report crush; composites open up."""
        st = self.stored(u, z)
        return [[{"part": self.model, "kind": self.model, "stored_J": float(st[i]), "dissipated_J": None}]
                for i in range(self.n)]


NEVER = -1.0  # a guard value for 'this event cannot happen in the current mode'


SOLID_STOP_BOTTOMING, SOLID_STOP_RELEASED = 6, 7  # event codes of solid_stop_reset
SOLID_STOP_EVENTS = {SOLID_STOP_BOTTOMING: "bottoming", SOLID_STOP_RELEASED: "solid_released"}


@njit(cache=True, inline="always")
def solid_stop_reset(z, i, zo):
    """The bottoming guard of a two-mode model (0 working, 1 solid beyond the travel) fired: it goes solid,
    or leaves the solid stop (edits ``z[i, zo]``); returns the event's code (:data:`SOLID_STOP_EVENTS`).
    The families' ``reset`` and the compiled tree and loop (``buffers.tree.leaf_reset``) call it."""
    if z[i, zo] == 1:
        z[i, zo] = 0
        return SOLID_STOP_RELEASED
    z[i, zo] = 1
    return SOLID_STOP_BOTTOMING


class SolidStopModes:
    """Mixin for models with two modes, 0 (working) and 1 (solid beyond the travel): the reset of the
    bottoming guard (:func:`solid_stop_reset`; the guard itself is the model's compiled function). Put
    it before ``Element`` in the bases."""

    n_guards = 1

    def reset(self, i, k, u, w, f, z):
        return SOLID_STOP_EVENTS[solid_stop_reset(z, int(i), 0)]
