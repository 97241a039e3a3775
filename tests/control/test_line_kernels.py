"""The compiled drivetrain-line coefficients (``control.horizon.line_kernels``) are their numpy reference to the last
bit: the controller's linearisation, every solve; compiled, they must not move a run."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.control.horizon import line_kernels

N = 6
finite = st.floats(-1e4, 1e4, allow_subnormal=False)
row = st.lists(st.one_of(finite, st.sampled_from([0.0, -0.0])), min_size=N, max_size=N).map(np.array)


@settings(max_examples=150, deadline=None)
@given(st.lists(row, min_size=7, max_size=7), finite, finite)
def test_bound_line_is_its_numpy_reference(rows, wu, wv):
    fast = line_kernels.bound_line(*rows, wu, wv)
    for a, b in zip(fast, line_kernels.bound_line_numpy(*rows, wu, wv), strict=True):
        np.testing.assert_array_equal(a, b)
