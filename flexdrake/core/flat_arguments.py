"""A compiled kernel's constant arguments packed into flat buffers, so that a call unboxes four arrays, not forty.

numba's dispatcher types and unboxes every argument at every call: measured on this machine, an empty kernel of
61 arguments (50 arrays) costs 3.6 µs a call against 1.0 µs for 14, and the fused sensor's update is one such
call per gauge sample. The arguments that stay the same from call to call (a sensor's matrices, chain, noise
parameters, flags) are therefore packed once, at construction, into one float64, one int64 and one bool buffer,
with `spec`, an (n, 4) int64 table of each slot's [offset, d0, d1, d2] in its buffer; the kernel reads slot k
back as a view (`view1`, `view2`, `view3`: C-contiguous, no copy) or a scalar (`item`), and passes those on to the
kernel it wraps, which is compiled unchanged. The views own nothing, nor do the arrays a kernel takes `borrowed`:
numba then counts no references for them (below), and they are valid only during the call that received the
buffers.

A slot's kind is its buffer and its number of dimensions: "f0"–"f3" (float64 scalar to 3-D), "i0", "i1" (int64),
"b0", "b1" (bool). `pack` checks every value against its slot (one-line errors naming the slot); `unpack` reads
the buffers back with numpy.
"""

from __future__ import annotations

import dataclasses as dc

import numba
import numpy as np
from numba.core import types
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array

__all__ = ["KINDS", "FlatArguments", "borrowed", "empty", "item", "named", "pack", "unpack", "view1", "view2", "view3"]

_DTYPES = {"f": np.float64, "i": np.int64, "b": np.bool_}


@dc.dataclass(frozen=True)
class FlatArguments:
    """The packed constants: the three buffers and the slot table, in the kernels' argument order."""

    floats: np.ndarray
    ints: np.ndarray
    flags: np.ndarray
    spec: np.ndarray

    def arguments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.floats, self.ints, self.flags, self.spec


KINDS = ("f0", "f1", "f2", "f3", "i0", "i1", "b0", "b1")
"""The slot kinds the kernels' views read back (`item`, `view1`, `view2`, `view3`)."""


def pack(slots: tuple[tuple[str, str], ...], values: dict[str, object]) -> FlatArguments:
    """`values[name]` for each (name, kind) of `slots`, packed in that order (kinds: module docstring)."""
    buffers: dict[str, list[np.ndarray]] = {"f": [], "i": [], "b": []}
    sizes = {"f": 0, "i": 0, "b": 0}
    spec = np.zeros((len(slots), 4), dtype=np.int64)
    for k, (name, kind) in enumerate(slots):
        if kind not in KINDS:
            raise ValueError(f"flat_arguments.pack: slot {name} has kind {kind!r}; expected one of {KINDS}")
        if name not in values:
            raise ValueError(f"flat_arguments.pack: no value for slot {name!r}; expected one for every slot")
        buffer, ndim = kind[0], int(kind[1:])
        array = np.asarray(values[name])
        if array.ndim != ndim:
            raise ValueError(f"flat_arguments.pack: {name} has shape {array.shape}; expected {ndim} dimensions")
        if buffer == "i" and not (np.issubdtype(array.dtype, np.integer) and np.can_cast(array.dtype, np.int64)):
            raise ValueError(f"flat_arguments.pack: {name} has dtype {array.dtype}; expected integers (int64)")
        if buffer == "b" and array.dtype != np.bool_:
            raise ValueError(f"flat_arguments.pack: {name} has dtype {array.dtype}; expected bool")
        if buffer == "f" and not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
            raise ValueError(f"flat_arguments.pack: {name} has dtype {array.dtype}; expected real numbers")
        flat = np.ascontiguousarray(array, dtype=_DTYPES[buffer]).ravel()
        spec[k, 0] = sizes[buffer]
        spec[k, 1 : 1 + ndim] = array.shape
        buffers[buffer].append(flat)
        sizes[buffer] += flat.size

    def joined(buffer: str) -> np.ndarray:
        parts = buffers[buffer]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=_DTYPES[buffer])

    return FlatArguments(joined("f"), joined("i"), joined("b"), spec)


def named(slots: tuple[tuple[str, str], ...], values) -> dict[str, object]:
    """{name: value} for `slots` and their `values` in the same order (as many of each)."""
    return dict(zip((name for name, _ in slots), values, strict=True))


def empty(slots: tuple[tuple[str, str], ...]) -> dict[str, np.ndarray]:
    """{name: an array of the slot's kind with no elements} (shape (0, ...)), for slots a kernel never reads in
    some configuration (e.g. a serial chain's when Drake computes the kinematics); array kinds only."""
    out = {}
    for name, kind in slots:
        if kind not in KINDS or kind.endswith("0"):
            raise ValueError(f"flat_arguments.empty: slot {name} has kind {kind!r}; expected an array kind")
        out[name] = np.zeros((0,) * int(kind[1:]), dtype=_DTYPES[kind[0]])
    return out


def unpack(slots: tuple[tuple[str, str], ...], packed: FlatArguments) -> dict[str, object]:
    """{name: value} read back from `packed` with numpy, as the compiled views read it (arrays as copies, scalars as
    Python numbers): the reference the kernels' hand-written slot indices are tested against."""
    buffers = {"f": packed.floats, "i": packed.ints, "b": packed.flags}
    out: dict[str, object] = {}
    for k, (name, kind) in enumerate(slots):
        buffer, ndim = buffers[kind[0]], int(kind[1:])
        start, shape = int(packed.spec[k, 0]), tuple(int(d) for d in packed.spec[k, 1 : 1 + ndim])
        if ndim == 0:
            out[name] = buffer[start].item()
        else:
            out[name] = buffer[start : start + int(np.prod(shape))].reshape(shape).copy()
    return out


@numba.njit(cache=True, inline="always")
def item(buffer, spec, k):
    """Slot k of a scalar kind."""
    return buffer[spec[k, 0]]


@intrinsic
def _element_pointer(typingctx, array, index):
    """A pointer to element `index` of the C-contiguous 1-D `array` (its data + index), holding no reference."""
    if not (isinstance(array, types.Array) and array.ndim == 1 and array.layout == "C"):
        return None
    if not isinstance(index, types.Integer):
        return None

    def codegen(context, builder, signature, arguments):
        data = context.make_array(signature.args[0])(context, builder, arguments[0]).data
        return builder.gep(data, [arguments[1]])

    return types.CPointer(array.dtype)(array, index), codegen


@intrinsic
def borrowed(typingctx, array):
    """`array` without its owner: the same data, shape and strides, no meminfo, so that passing it on or viewing it
    costs no reference counting (below). Valid while the caller's reference lives: for an argument of a kernel
    called from Python, that call. Never return one or keep it beyond the call."""
    if not isinstance(array, types.Array):
        return None

    def codegen(context, builder, signature, arguments):
        source = context.make_array(signature.args[0])(context, builder, arguments[0])
        out = context.make_array(signature.return_type)(context, builder)
        populate_array(
            out, data=source.data, shape=source.shape, strides=source.strides, itemsize=source.itemsize, meminfo=None
        )
        return out._getvalue()

    return array(array), codegen


# The views are `numba.carray`s on the buffer's memory: arrays with no owner (no meminfo), so that making one and
# passing it on costs no reference counting. numba counts the references of every array that has an owner with
# an atomic instruction each time a function receives it or a view of it is made: with slices of the buffers, these
# were ~50 % of the fused sensor's compiled call (perf, warm, at N = 5: `NRT_incref` and `NRT_decref` 49 % of its
# samples). A view is valid for as long as its buffer: the kernel call that received the buffer. A kernel must not
# return one or keep it in anything that outlives the call.
@numba.njit(cache=True, inline="always")
def view1(buffer, spec, k):
    """Slot k of a 1-D kind, as a view (no owner: valid during the call, see above)."""
    return numba.carray(_element_pointer(buffer, spec[k, 0]), (spec[k, 1],))


@numba.njit(cache=True, inline="always")
def view2(buffer, spec, k):
    """Slot k of a 2-D kind, as a C-contiguous view (no owner: valid during the call, see above)."""
    return numba.carray(_element_pointer(buffer, spec[k, 0]), (spec[k, 1], spec[k, 2]))


@numba.njit(cache=True, inline="always")
def view3(buffer, spec, k):
    """Slot k of a 3-D kind, as a C-contiguous view (no owner: valid during the call, see above)."""
    return numba.carray(_element_pointer(buffer, spec[k, 0]), (spec[k, 1], spec[k, 2], spec[k, 3]))
