"""core.flat_arguments: constants packed into flat buffers and read back by a compiled kernel and by numpy
(`unpack`); the packed kernels' parameter lists. (The packed kernels against the kernels they wrap, call by call:
tests/systems/test_link_sensor.py and tests/control/test_hybrid_controller.py, `tests.flat_kernels.checked`.)"""

import inspect

import numba
import numpy as np
import pytest
from numba.core import types
from numba.extending import intrinsic

from flexdrake.core import _packed_kernel
from flexdrake.core.flat_arguments import borrowed, empty, item, named, pack, unpack, view1, view2, view3

SLOTS = (("flag", "b0"), ("cube", "f3"), ("index", "i1"), ("matrix", "f2"), ("mask", "b1"), ("count", "i0"),
         ("empty", "f2"), ("scale", "f0"), ("vector", "f1"))  # fmt: skip


@numba.njit
def _read_back(floats, ints, flags, spec):
    return (item(flags, spec, 0), view3(floats, spec, 1).copy(), view1(ints, spec, 2).copy(),
            view2(floats, spec, 3).copy(), view1(flags, spec, 4).copy(), item(ints, spec, 5),
            view2(floats, spec, 6).copy(), item(floats, spec, 7), view1(floats, spec, 8).copy())  # fmt: skip


def _values(rng) -> dict:
    return {
        "flag": True,
        "cube": rng.normal(size=(2, 3, 4)),
        "index": np.array([3, -1, 7]),
        "matrix": np.asfortranarray(rng.normal(size=(3, 5))),  # any memory order: read back by index
        "mask": np.array([True, False, True]),
        "count": 4,
        "empty": np.zeros((6, 0)),
        "scale": np.inf,
        "vector": rng.normal(size=7),
    }


def test_every_kind_reads_back_exactly():
    """The compiled views and numpy's `unpack` give every value back, bit for bit and in its shape."""
    values = _values(np.random.default_rng(0))
    packed = pack(SLOTS, values)
    compiled = dict(zip((name for name, _ in SLOTS), _read_back(*packed.arguments()), strict=True))
    for name, _ in SLOTS:
        for got in (compiled[name], unpack(SLOTS, packed)[name]):
            np.testing.assert_array_equal(got, values[name], err_msg=name)
            assert np.shape(got) == np.shape(values[name]), name


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("matrix", np.zeros(3), r"matrix has shape \(3,\); expected 2 dimensions"),
        ("index", np.array([1.5]), r"index has dtype float64; expected integers"),
        ("mask", np.array([1, 0]), r"mask has dtype int64; expected bool"),
        ("vector", np.array(["a"]), r"vector has dtype <U1; expected real numbers"),
        ("index", np.array([2**63 + 5], dtype=np.uint64), r"index has dtype uint64; expected integers \(int64\)"),
    ],
)
def test_a_value_of_the_wrong_kind_is_named(name, value, message):
    values = {**_values(np.random.default_rng(0)), name: value}
    with pytest.raises(ValueError, match=message):
        pack(SLOTS, values)


def test_an_unknown_kind_or_a_missing_value_is_named():
    values = _values(np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"slot cube has kind 'f4'; expected one of \('f0'"):
        pack((("cube", "f4"),), values)
    with pytest.raises(ValueError, match=r"no value for slot 'other'"):
        pack((("other", "f1"),), values)


def _parameters(kernel) -> list[str]:
    return list(inspect.signature(getattr(kernel, "py_func", kernel)).parameters)


def test_sensor_constants_are_sensor_step_parameters_in_order():
    """`sensor_step_flat` passes `SENSOR_CONSTANTS` and its own per-call arguments on in `sensor_step`'s order:
    together they are exactly `sensor_step`'s parameters."""
    step = _parameters(_packed_kernel.sensor_step)
    flat = _parameters(_packed_kernel.sensor_step_flat)
    constants = [name for name, _ in _packed_kernel.SENSOR_CONSTANTS]
    assert constants == [name for name in step if name in constants]
    per_call = [name for name in flat if name not in ("floats", "ints", "flags", "spec")]
    assert sorted(per_call + constants) == sorted(step)
    assert per_call == [name for name in step if name not in constants]


def test_named_and_empty_slots():
    """`named` pairs slots with values in order (as many of each); `empty` gives each array slot no elements of
    its kind, which packs and reads back as such; a scalar slot has no empty value."""
    assert named(SLOTS[:2], (True, 1.0)) == {"flag": True, "cube": 1.0}
    with pytest.raises(ValueError):
        named(SLOTS[:2], (True,))
    arrays = tuple(slot for slot in SLOTS if not slot[1].endswith("0"))
    values = empty(arrays)
    for name, kind in arrays:
        assert values[name].shape == (0,) * int(kind[1]) and values[name].dtype.kind == kind[0], name
    back = unpack(arrays, pack(arrays, values))
    assert all(back[name].size == 0 for name, _ in arrays)
    with pytest.raises(ValueError, match=r"slot flag has kind 'b0'; expected an array kind"):
        empty(SLOTS[:1])


@intrinsic
def _has_owner(typingctx, array):
    """Whether a compiled array has an owner (a meminfo, whose reference count numba updates atomically)."""

    def codegen(context, builder, signature, arguments):
        meminfo = context.make_array(signature.args[0])(context, builder, arguments[0]).meminfo
        return builder.icmp_unsigned("!=", meminfo, meminfo.type(None))

    return types.boolean(array), codegen


@numba.njit
def _owners(floats, ints, flags, spec, argument):
    """(owner of: a new array, an argument, a slice of it, each view kind, the argument borrowed, a slice of that)."""
    borrowed_argument = borrowed(argument)
    return (
        _has_owner(np.empty(3)), _has_owner(argument), _has_owner(argument[1:]), _has_owner(view1(floats, spec, 8)),
        _has_owner(view2(floats, spec, 3)), _has_owner(view3(floats, spec, 1)), _has_owner(view1(ints, spec, 2)),
        _has_owner(view1(flags, spec, 4)), _has_owner(borrowed_argument), _has_owner(borrowed_argument[1:]),
    )  # fmt: skip


def test_views_and_borrowed_arrays_own_nothing():
    """The views of the packed buffers and `borrowed` arrays have no owner (so passing them on costs no reference
    counting), unlike new arrays, arguments and their slices."""
    packed = pack(SLOTS, _values(np.random.default_rng(0)))
    owners = _owners(*packed.arguments(), np.arange(4.0))
    assert owners == (True, True, True, False, False, False, False, False, False, False)


@numba.njit
def _write_through(array, value):
    view = borrowed(array)
    total = 0.0
    for index in np.ndindex(view.shape):
        total += view[index]
        view[index] = value
    return total


@pytest.mark.parametrize("layout", ["C", "F", "strided", "3-D"])
def test_a_borrowed_array_is_the_same_memory(layout):
    """A borrowed array reads and writes the caller's memory in its own shape, order and strides."""
    base = np.random.default_rng(1).normal(size=(4, 6))
    array = {"C": base, "F": np.asfortranarray(base), "strided": base[::2, 1::3], "3-D": base.reshape(2, 3, 4)}[layout]
    expected = array.sum()
    # numpy's pairwise sum and the loop's running sum of the same n numbers: each within n·ε·Σ|x| of the exact sum
    bound = 2 * array.size * np.finfo(float).eps * np.abs(array).sum()
    outside = base.copy()
    if layout == "strided":  # the elements outside the slice stay
        outside[::2, 1::3] = 7.0
    assert abs(_write_through(array, 7.0) - expected) <= bound
    np.testing.assert_array_equal(array, 7.0)
    if layout == "strided":
        np.testing.assert_array_equal(base, outside)


def test_views_write_into_the_buffer():
    """A compiled write through a view lands in its slot of the buffer (the views are the buffers' memory)."""
    packed = pack(SLOTS, _values(np.random.default_rng(0)))

    @numba.njit
    def write(floats, spec):
        view2(floats, spec, 3)[1, 2] = 42.0

    write(packed.floats, packed.spec)
    assert unpack(SLOTS, packed)["matrix"][1, 2] == 42.0
