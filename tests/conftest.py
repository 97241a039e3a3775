from __future__ import annotations

import os
import tempfile

# One thread per test process: the suite runs on both cores as two processes (pytest -n 2), and BLAS
# threads inside each would only fight over the same two cores.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import matplotlib  # noqa: E402
import pytest  # noqa: E402

matplotlib.use("Agg")
# The suite never reads or writes the user's cache: compiled structures go to a fresh folder
# (subprocesses of tests inherit it).
os.environ["PARETO_SHEV_CACHE_DIR"] = tempfile.mkdtemp(prefix="pareto-shev-test-cache-")

from pareto_shev.config.scenario import default_scenario  # noqa: E402
from pareto_shev.simulation.evaluation import run as run_loop  # noqa: E402


@pytest.fixture(scope="session")
def udds_segment_run():
    """The default scenario over the first 300 s of UDDS (two launches, hard accelerations)."""
    return run_loop(default_scenario().replace(duration_s=300))


@pytest.fixture(scope="session")
def us06_run():
    """The default scenario over all of US06 (more power asked than the powertrain has)."""
    return run_loop(default_scenario().replace(cycle="us06"))


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")
