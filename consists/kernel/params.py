"""A lowered train's constant arrays, and the arrays its resets change, each as one compiled object passed
to compiled code as a single pointer.

:func:`consists.kernel.lower.lower` makes the train's constants as a tuple of 57 arrays and sizes (the
order of :data:`FIELDS`). numba passes a tuple by value: every call flattens all its members into
arguments, and every variable holding it is a copy of all of them. Measured on this code (numba 0.68,
2026-12-25): a function making 40 calls with a 60-array tuple took 19 s to compile, 2.6 s with this
object instead; the event loop, which passes the constants to some 30 calls, was the largest share of
the kernel's compile time.

So compiled code gets the constants as a numba ``StructRef`` (a reference to one allocated record of
these fields), read by attribute: ``P.ik``; the same for the arrays the resets change (``D.z``,
``D.side``: :data:`STATE_FIELDS`, remade by :func:`make_state` where the rigid links change). Their
fields are read without the reference count wherever the function is compiled without numba's runtime (``_nrt=False``: the evaluation's hot functions, see
:func:`consists.kernel.rhs.evaluate_into`), and with it elsewhere, as any borrowed value. Two rules
follow:

* a function compiled with ``_nrt=False`` is never called from Python with this object (its wrapper
  would leave the object counted once more at each call, never freed): Python calls an ordinary
  compiled function that calls it (:func:`consists.kernel.rhs.evaluate_from_python`);
* with ``NUMBA_DISABLE_JIT=1`` (plain Python, for debugging) the object is a named tuple with the same
  attribute names, so the same source runs.
"""
from __future__ import annotations

from collections import namedtuple

from numba import njit, types
from numba.core import cgutils, config
from numba.core.datamodel import default_manager, models
from numba.core.imputils import impl_ret_borrowed, lower_getattr_generic
from numba.core.runtime.nrtdynmod import _meminfo_struct_type
from numba.core.typing.templates import AttributeTemplate, infer_getattr
from numba.experimental.jitclass.base import imp_dtor
from numba.experimental.structref import StructRefProxy, define_boxing
from numba.extending import intrinsic

FIELDS = (
    "n", "m", "ny", "n_conn_guards", "ik", "pf", "tx", "ty", "front", "rear", "x0d", "scale", "off_c",
    "has_buff", "minv", "ext_pos", "res", "br_body", "br_par", "br_mu", "mu_x", "mu_y", "ra", "rd", "rT",
    "gr", "gr_off", "gr_starts", "gr_vals", "cu", "cu_off", "cu_starts", "cu_vals", "gmap", "buff_inst",
    "draft_inst", "tr_body", "tr_par", "tr_tab", "db_body", "db_tab", "cx", "cy",
    "a_vol", "a_jc", "a_jp", "a_vc", "a_vp", "a_tc", "a_tp", "a_dc", "a_dp", "a_lc", "a_la", "a_rt", "br_air", "q0",
)
"""The constants' names, in the order of the tuple that :func:`consists.kernel.lower.lower` makes (its
comments say what each is)."""

STATE_FIELDS = ("z", "side", "off_t", "has_draft", "held", "bdir", "rk", "ri", "cb", "fz_j", "fz_f", "tr_seg",
                "db_seg", "a_vseg", "a_vmode", "a_vent", "a_dist")
"""The names of the arrays the resets change (``CompiledSystem.sync`` says what each is), the same way."""


class _Record(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class TrainParamsType(_Record):
    """The numba type of a train's constants (one field per name of :data:`FIELDS`)."""


class TrainStateType(_Record):
    """The numba type of the arrays the resets change (one field per name of :data:`STATE_FIELDS`)."""


class TrainParams(StructRefProxy):
    """A train's constants as Python holds them (made by :func:`make_params`; opaque to Python)."""


class TrainState(StructRefProxy):
    """The arrays the resets change, as Python holds them (made by :func:`make_state`; opaque to Python)."""


def _payload(context, builder, typ, value):
    """The record of fields behind a value of one of these types, found from its meminfo without numba's
    runtime (``NRT_MemInfo``: reference count, destructor, its argument, data pointer, size), so that a
    function compiled with ``_nrt=False`` reads it too."""
    meminfo = cgutils.create_struct_proxy(typ)(context, builder, value=value).meminfo
    info = builder.bitcast(meminfo, _meminfo_struct_type.as_pointer())
    data = builder.load(cgutils.gep(builder, info, 0, 3))
    record = typ.get_data_type()
    ptr = builder.bitcast(data, context.data_model_manager[record].get_value_type().as_pointer())
    return cgutils.create_struct_proxy(record)(context, builder, ref=ptr)


def _register(typ, proxy):
    """The data model, boxing and field reads of one record type."""
    default_manager.register(typ, models.StructRefModel)
    define_boxing(typ, proxy)

    @infer_getattr
    class _Fields(AttributeTemplate):
        key = typ

        def generic_resolve(self, ty, attr):
            return ty.field_dict.get(attr)

    @lower_getattr_generic(typ)
    def _field(context, builder, ty, value, attr):
        """``P.<field>``: a borrowed value (counted up only where the runtime is on, as numba's own)."""
        return impl_ret_borrowed(context, builder, ty.field_dict[attr],
                                 getattr(_payload(context, builder, ty, value), attr))


_register(TrainParamsType, TrainParams)
_register(TrainStateType, TrainState)


def _new_record(context, builder, inst_type, names, types_, values):
    """Allocate a record of ``inst_type`` and store the members of the tuple ``values`` into it."""
    record = context.data_model_manager[inst_type.get_data_type()].get_value_type()
    size = context.get_constant(types.uintp, context.get_abi_sizeof(record))
    meminfo = context.nrt.meminfo_alloc_dtor(builder, size, imp_dtor(context, builder.module, inst_type))
    inst = context.make_helper(builder, inst_type)
    inst.meminfo = meminfo
    value = inst._getvalue()
    payload = _payload(context, builder, inst_type, value)
    for i, (name, ty) in enumerate(zip(names, types_)):
        member = builder.extract_value(values, i)
        context.nrt.incref(builder, ty, member)  # (the record holds its own reference; the destructor drops it)
        setattr(payload, name, member)
    return value


def _builder(record_type, names):
    """An intrinsic making a new ``record_type`` from a tuple of its fields, in the order of ``names``."""

    @intrinsic
    def build(typingctx, values):
        inst_type = record_type(list(zip(names, values.types)))

        def codegen(context, builder, sig, args):
            return _new_record(context, builder, inst_type, names, values.types, args[0])

        return inst_type(values), codegen

    return build


_build = _builder(TrainParamsType, FIELDS)
_build_state = _builder(TrainStateType, STATE_FIELDS)


@njit(cache=True)
def _make(values):
    return _build(values)


_Plain = namedtuple("TrainParamsPlain", FIELDS)
_PlainState = namedtuple("TrainStatePlain", STATE_FIELDS)


def plain(values: tuple):
    """A train's constants ``values`` (the tuple of :func:`consists.kernel.lower.lower`) as a named tuple of
    the fields of :data:`FIELDS`, for Python to read."""
    if len(values) != len(FIELDS):
        raise ValueError(f"a lowered train has {len(FIELDS)} constants, got {len(values)}")
    return _Plain(*values)


def make_params(constants):
    """The compiled object of a train's constants (the named tuple of :func:`plain`); that named tuple itself
    when numba's JIT is disabled."""
    if config.DISABLE_JIT:
        return constants
    return _make(tuple(constants))


@njit(cache=True, inline="always")
def fields(P):
    """All the constants, in the order of :data:`FIELDS` (for a function that reads most of them)."""
    return (P.n, P.m, P.ny, P.n_conn_guards, P.ik, P.pf, P.tx, P.ty, P.front, P.rear, P.x0d, P.scale, P.off_c,
            P.has_buff, P.minv, P.ext_pos, P.res, P.br_body, P.br_par, P.br_mu, P.mu_x, P.mu_y, P.ra, P.rd, P.rT,
            P.gr, P.gr_off, P.gr_starts, P.gr_vals, P.cu, P.cu_off, P.cu_starts, P.cu_vals, P.gmap, P.buff_inst,
            P.draft_inst, P.tr_body, P.tr_par, P.tr_tab, P.db_body, P.db_tab, P.cx, P.cy,
            P.a_vol, P.a_jc, P.a_jp, P.a_vc, P.a_vp, P.a_tc, P.a_tp, P.a_dc, P.a_dp, P.a_lc, P.a_la, P.a_rt, P.br_air,
            P.q0)


def plain_state(values: tuple):
    """The arrays the resets change, ``values`` in the order of :data:`STATE_FIELDS`, as a named tuple."""
    if len(values) != len(STATE_FIELDS):
        raise ValueError(f"a train's state has {len(STATE_FIELDS)} arrays, got {len(values)}")
    return _PlainState(*values)


if config.DISABLE_JIT:
    def make_state(values):
        """The named tuple of :func:`plain_state` (numba's JIT disabled)."""
        return _PlainState(*values)
else:
    @njit(cache=True)
    def make_state(values):
        """The compiled object of the arrays the resets change (``values``: in the order of
        :data:`STATE_FIELDS`); also made in compiled code, where the rigid links change."""
        return _build_state(values)


@njit(cache=True, inline="always")
def state_fields(D):
    """All the arrays of the state ``D``, in the order of :data:`STATE_FIELDS`."""
    return (D.z, D.side, D.off_t, D.has_draft, D.held, D.bdir, D.rk, D.ri, D.cb, D.fz_j, D.fz_f, D.tr_seg,
            D.db_seg, D.a_vseg, D.a_vmode, D.a_vent, D.a_dist)
