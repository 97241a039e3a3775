"""What produced a result: versions of the package and the numerical stack."""

from __future__ import annotations

import platform

import numpy as np
import pandas as pd

from pareto_shev._version import __version__


def versions() -> dict[str, str]:
    """Versions of the package, Python and the numerical stack."""
    import clarabel
    import cvxpy

    return {
        "pareto_shev": __version__,
        "python": platform.python_version(),
        "cvxpy": cvxpy.__version__,
        "clarabel": getattr(clarabel, "__version__", "unknown"),
        "numpy": np.__version__,
        "pandas": pd.__version__,
    }
