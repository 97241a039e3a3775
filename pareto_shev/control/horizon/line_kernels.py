"""The horizon problem's drivetrain lines as QP coefficients, compiled (numba): the energy set's
``line_values`` without numpy's per-call overhead (27 array operations for 10 points, every solve), the same
operations in the same order as its array path (:func:`bound_line_numpy`, which a test holds equal to the
last bit). The paper set's one branch line stays in numpy: its lines are numbers for constant efficiencies,
and making them arrays for a kernel costs more than the kernel saves.

Each line is P_el ~ s P_w / 1000 + icpt + g dw along the plan, with P_w = wheel0 + dp_du u + dp_dv ev [W]
and the motor speed's change dw = w0 + wu u + wv ev [rad/s]: its coefficients (constant, in u, in ev) [kW].
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def bound_line(
    s: np.ndarray,
    icpt: np.ndarray,
    g: np.ndarray,
    wheel0: np.ndarray,
    dp_du: np.ndarray,
    dp_dv: np.ndarray,
    w0: np.ndarray,
    wu: float,
    wv: float,
) -> tuple:
    """(constant, u, ev) coefficients of one line [kW]."""
    n = s.size
    c0, cu, cv = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        c0[k] = s[k] / 1000.0 * wheel0[k] + icpt[k] + g[k] * w0[k]
        cu[k] = s[k] / 1000.0 * dp_du[k] + g[k] * wu
        cv[k] = s[k] / 1000.0 * dp_dv[k] + g[k] * wv
    return c0, cu, cv


def bound_line_numpy(
    s: np.ndarray,
    icpt: np.ndarray,
    g: np.ndarray,
    wheel0: np.ndarray,
    dp_du: np.ndarray,
    dp_dv: np.ndarray,
    w0: np.ndarray,
    wu: float,
    wv: float,
) -> tuple:
    """:func:`bound_line` in numpy (its reference)."""
    return s / 1000.0 * wheel0 + icpt + g * w0, s / 1000.0 * dp_du + g * wu, s / 1000.0 * dp_dv + g * wv
