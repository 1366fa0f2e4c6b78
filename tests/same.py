"""``assert_same``: two environments' returns equal to the last bit, used only by the tests."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest


def assert_same(a: Any, b: Any) -> None:
    """``a`` is ``b`` to the last bit: dicts with the same keys in the same order, arrays of the
    same dtype and shape, other values of the same type and equal (NaN equal to NaN)."""
    assert type(a) is type(b), (type(a), type(b))
    if isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, (a.dtype, b.dtype, a.shape, b.shape)
        if a.dtype == object:
            for x, y in zip(a.ravel(), b.ravel()):
                assert_same(x, y)
        else:
            np.testing.assert_array_equal(a, b)
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    elif not (a == b or (a != a and b != b)):
        pytest.fail(f"{a!r} != {b!r}")
