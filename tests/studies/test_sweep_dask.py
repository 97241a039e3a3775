"""The sweep engine on a Dask cluster (joblib's dask backend), against a LocalCluster started here."""

from __future__ import annotations

import pandas as pd
import pytest

distributed = pytest.importorskip("distributed")

from pareto_shev.studies.sweep import SweepRunner  # noqa: E402
from pareto_shev.studies.sweep_definition import sweep_from_dict  # noqa: E402

TINY = {"name": "tiny", "cycles": ["udds"], "duration_s": 30, "weights": {"source": "lattice", "step": 0.5}}


def test_dask_backend_matches_local(tmp_path):
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        d = sweep_from_dict(TINY)
        on_dask = SweepRunner(d, tmp_path / "dask", backend="dask", scheduler=cluster.scheduler_address).run()
    finally:
        cluster.close()
    local = SweepRunner(d, tmp_path / "local", jobs=1).run()
    cols = ["run_id", "J1", "J2", "fuel_g", "is_nondominated"]
    pd.testing.assert_frame_equal(
        on_dask.table[cols].sort_values("run_id").reset_index(drop=True),
        local.table[cols].sort_values("run_id").reset_index(drop=True),
    )
    assert (tmp_path / "dask" / "runs").is_dir() and len(list((tmp_path / "dask" / "runs").glob("*.json"))) == 6
