"""A lowered train's constant arrays as one compiled object, passed to compiled code as a single pointer.

:func:`consists.kernel.lower.lower` makes the train's constants as a tuple of 57 arrays and sizes (the
order of :data:`FIELDS`). numba passes a tuple by value: every call flattens all its members into
arguments, and every variable holding it is a copy of all of them. Measured on this code (numba 0.68,
2026-12-25): a function making 40 calls with a 60-array tuple took 19 s to compile, 2.6 s with this
object instead; the event loop, which passes the constants to some 30 calls, was the largest share of
the kernel's compile time.

So compiled code gets the constants as a numba ``StructRef`` (a reference to one allocated record of
these fields), read by attribute: ``P.ik``. Its fields are read without the reference count wherever
the function is compiled without numba's runtime (``_nrt=False``: the evaluation's hot functions, see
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


class TrainParamsType(types.StructRef):
    """The numba type of a train's constants (one field per name of :data:`FIELDS`)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class TrainParams(StructRefProxy):
    """A train's constants as Python holds them (made by :func:`make_params`; opaque to Python)."""


default_manager.register(TrainParamsType, models.StructRefModel)
define_boxing(TrainParamsType, TrainParams)


@infer_getattr
class _Fields(AttributeTemplate):
    key = TrainParamsType

    def generic_resolve(self, typ, attr):
        return typ.field_dict.get(attr)


def _payload(context, builder, typ, value):
    """The record of fields behind a ``TrainParamsType`` value, found from its meminfo without numba's
    runtime (``NRT_MemInfo``: reference count, destructor, its argument, data pointer, size), so that a
    function compiled with ``_nrt=False`` reads it too."""
    meminfo = cgutils.create_struct_proxy(typ)(context, builder, value=value).meminfo
    info = builder.bitcast(meminfo, _meminfo_struct_type.as_pointer())
    data = builder.load(cgutils.gep(builder, info, 0, 3))
    record = typ.get_data_type()
    ptr = builder.bitcast(data, context.data_model_manager[record].get_value_type().as_pointer())
    return cgutils.create_struct_proxy(record)(context, builder, ref=ptr)


@lower_getattr_generic(TrainParamsType)
def _field(context, builder, typ, value, attr):
    """``P.<field>``: a borrowed value (counted up only where the runtime is on, as numba's own)."""
    return impl_ret_borrowed(context, builder, typ.field_dict[attr], getattr(_payload(context, builder, typ, value),
                                                                              attr))


@intrinsic
def _build(typingctx, values):
    """A new ``TrainParamsType`` holding ``values`` (a tuple in the order of :data:`FIELDS`)."""
    inst_type = TrainParamsType(list(zip(FIELDS, values.types)))

    def codegen(context, builder, sig, args):
        record = context.data_model_manager[inst_type.get_data_type()].get_value_type()
        size = context.get_constant(types.uintp, context.get_abi_sizeof(record))
        meminfo = context.nrt.meminfo_alloc_dtor(builder, size, imp_dtor(context, builder.module, inst_type))
        inst = context.make_helper(builder, inst_type)
        inst.meminfo = meminfo
        value = inst._getvalue()
        payload = _payload(context, builder, inst_type, value)
        for i, (name, ty) in enumerate(zip(FIELDS, values.types)):
            member = builder.extract_value(args[0], i)
            context.nrt.incref(builder, ty, member)  # (the record holds its own reference; the destructor drops it)
            setattr(payload, name, member)
        return value

    return inst_type(values), codegen


@njit(cache=True)
def _make(values):
    return _build(values)


_Plain = namedtuple("TrainParamsPlain", FIELDS)


def plain(values: tuple):
    """A train's constants ``values`` (the tuple of :func:`consists.kernel.lower.lower`) as a named tuple of
    the fields of :data:`FIELDS`, for Python to read."""
    if len(values) != len(FIELDS):
        raise ValueError(f"a lowered train has {len(FIELDS)} constants, got {len(values)}")
    return _Plain(*values)


def make_params(values: tuple):
    """The compiled object of a train's constants ``values`` (the tuple of :func:`consists.kernel.lower.lower`);
    the named tuple of :func:`plain` when numba's JIT is disabled."""
    fields_ = plain(values)
    if config.DISABLE_JIT:
        return fields_
    return _make(tuple(fields_))


@njit(cache=True, inline="always")
def fields(P):
    """All the constants, in the order of :data:`FIELDS` (for a function that reads most of them)."""
    return (P.n, P.m, P.ny, P.n_conn_guards, P.ik, P.pf, P.tx, P.ty, P.front, P.rear, P.x0d, P.scale, P.off_c,
            P.has_buff, P.minv, P.ext_pos, P.res, P.br_body, P.br_par, P.br_mu, P.mu_x, P.mu_y, P.ra, P.rd, P.rT,
            P.gr, P.gr_off, P.gr_starts, P.gr_vals, P.cu, P.cu_off, P.cu_starts, P.cu_vals, P.gmap, P.buff_inst,
            P.draft_inst, P.tr_body, P.tr_par, P.tr_tab, P.db_body, P.db_tab, P.cx, P.cy,
            P.a_vol, P.a_jc, P.a_jp, P.a_vc, P.a_vp, P.a_tc, P.a_tp, P.a_dc, P.a_dp, P.a_lc, P.a_la, P.a_rt, P.br_air,
            P.q0)
