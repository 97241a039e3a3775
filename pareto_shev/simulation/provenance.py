"""What produced a result: versions of the package and the numerical stack."""

from __future__ import annotations

import platform

import numpy as np
import pandas as pd

from pareto_shev._version import __version__


def versions() -> dict[str, str]:
    """Versions of the package, Python and the numerical stack (from the installed metadata: no imports)."""
    return {
        "pareto_shev": __version__,
        "python": platform.python_version(),
        "cvxpy": _installed("cvxpy"),
        "clarabel": _installed("clarabel"),
        "daqp": _installed("daqp"),
        "numpy": np.__version__,
        "pandas": pd.__version__,
    }


def _installed(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:  # pragma: no cover - a core dependency is always installed
        return "unknown"
