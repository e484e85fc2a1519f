"""A packed kernel (`*_flat`) checked, call by call in a running system, against the kernel it wraps called with
the constants read back by `core.flat_arguments.unpack` (numpy): the hand-written slot indices of the flat kernels
are right if every output is bitwise the same."""

from __future__ import annotations

import inspect

import numpy as np

from flexdrake.core.flat_arguments import FlatArguments, unpack

_BUFFERS = ("floats", "ints", "flags", "spec")


def _parameters(kernel) -> list[str]:
    return list(inspect.signature(getattr(kernel, "py_func", kernel)).parameters)


def checked(flat, reference, slots, outputs: tuple[str, ...], calls: list):
    """A stand-in for `flat` that also calls `reference` on copies of the `outputs` (arrays written in place) and
    asserts the same outputs and return value; appends to `calls` per call."""
    flat_names, reference_names = _parameters(flat), _parameters(reference)

    def call(*args):
        given = dict(zip(flat_names, args, strict=True))
        named = unpack(slots, FlatArguments(*(given[name] for name in _BUFFERS)))
        named.update({name: value for name, value in given.items() if name not in _BUFFERS})
        expected = {name: np.array(named[name], copy=True) for name in outputs}
        expected_result = reference(*(expected.get(name, named.get(name)) for name in reference_names))
        result = flat(*args)
        for name in outputs:
            np.testing.assert_array_equal(given[name], expected[name], err_msg=name)
        np.testing.assert_equal(result, expected_result)
        calls.append(result)
        return result

    return call
