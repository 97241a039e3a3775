"""One polynomial per table cell (the exact problem's cell model, ``control.exact.exact_cells``) against the tables'
own interpolation: the same value at every point of the cell, the outer cells held constant, mirrored maps
equal to reading at |y|."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.model.components.tables import (
    Table1D,
    Table2D,
    axis_cell,
    axis_cell_bounds,
    bilinear_cell_coefficients,
    line_cell_coefficients,
    mirrored_grid,
    mirrored_line,
)
from pareto_shev.model.files.powertrain_file import load_powertrain

MAP = load_powertrain("ddp_shev").motor.efficiency
LINE = Table1D((0.1, 0.3, 0.35, 0.9), (3.2, 3.3, 3.31, 3.45))


@settings(max_examples=300, deadline=None)
@given(x=st.floats(-100.0, 1000.0), y=st.floats(-50.0, 400.0))
def test_a_cells_polynomial_is_the_bilinear_map_in_that_cell(x, y):
    cell = (axis_cell(MAP.x, x), axis_cell(MAP.y, y))
    (xl, xh), (yl, yh) = axis_cell_bounds(MAP.x, cell[0]), axis_cell_bounds(MAP.y, cell[1])
    assert xl <= x <= xh and yl <= y <= yh
    a, b, c, d = bilinear_cell_coefficients(MAP, cell)
    assert a + b * x + c * y + d * x * y == pytest.approx(MAP(x, y), rel=1e-12, abs=1e-12)


def test_a_cells_polynomial_holds_on_the_whole_closed_cell_and_not_beyond():
    """At the cell's corners too (a point on a grid line belongs to two cells, both polynomials give its value);
    beyond the cell the polynomial is an extrapolation, not the map."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        cell = (int(rng.integers(0, len(MAP.x) + 1)), int(rng.integers(0, len(MAP.y) + 1)))
        (xl, xh), (yl, yh) = axis_cell_bounds(MAP.x, cell[0]), axis_cell_bounds(MAP.y, cell[1])
        xl, xh = max(xl, -50.0), min(xh, 1000.0)
        yl, yh = max(yl, -20.0), min(yh, 350.0)
        a, b, c, d = bilinear_cell_coefficients(MAP, cell)
        for x in (xl, xh, 0.5 * (xl + xh)):
            for y in (yl, yh, 0.3 * yl + 0.7 * yh):
                assert a + b * x + c * y + d * x * y == pytest.approx(MAP(x, y), rel=1e-12, abs=1e-12)
    a, b, c, d = bilinear_cell_coefficients(MAP, (3, 2))
    x, y = 0.5 * (MAP.x[2] + MAP.x[3]), MAP.y[2] + 10.0  # one cell above in torque: the map bends there
    assert abs(a + b * x + c * y + d * x * y - MAP(x, y)) > 1e-4


def test_outer_cells_hold_the_table_constant_and_lines_are_linear_per_cell():
    a, b, c, d = bilinear_cell_coefficients(MAP, (len(MAP.x), 3))
    assert b == 0.0 and d == 0.0
    for cell in range(len(LINE.x) + 1):
        lo, hi = axis_cell_bounds(LINE.x, cell)
        a, b = line_cell_coefficients(LINE, cell)
        for x in np.linspace(max(lo, -1.0), min(hi, 2.0), 7):
            assert a + b * x == pytest.approx(LINE(float(x)), rel=1e-13)
    assert line_cell_coefficients(LINE, 0)[1] == 0.0 and line_cell_coefficients(LINE, len(LINE.x))[1] == 0.0
    assert axis_cell(LINE.x, 0.3) == 2 and axis_cell_bounds(LINE.x, 2) == (0.3, 0.35)  # on a line: the cell above


def test_mirrored_tables_read_signed_inputs_as_their_magnitude():
    m = mirrored_grid(MAP)
    assert m.y[0] == -MAP.y[-1] and 0.0 in m.y and len(m.y) == 2 * len(MAP.y) - 1
    for x, y in [(100.0, -45.0), (500.0, -299.0), (700.0, 12.5), (30.0, -400.0)]:
        assert m(x, y) == pytest.approx(MAP(x, abs(y)), rel=1e-13)
    shifted = Table2D((0.0, 1.0), (5.0, 10.0), ((0.8, 0.9), (0.85, 0.95)))  # no torque 0 in the grid
    assert mirrored_grid(shifted)(0.5, -7.0) == pytest.approx(shifted(0.5, 7.0), rel=1e-13)
    assert mirrored_grid(shifted)(0.5, 1.0) == pytest.approx(shifted(0.5, 1.0), rel=1e-13)
    assert mirrored_line(LINE)(-0.32) == pytest.approx(LINE(0.32), rel=1e-13)
