"""The dense backend (condensed QP, DAQP) against cvxpy's own data and against the Clarabel path."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

from pareto_shev.cache import ENTRIES_FOLDER, CacheWarning
from pareto_shev.config.scenario import default_scenario
from pareto_shev.config.weights import Weights
from pareto_shev.control.interface import Observation
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.solvers.condensed_qp import DAQP_INF, DenseDaqpSolver
from pareto_shev.control.solvers.solvers import FastClarabelSolver, _theta
from pareto_shev.control.weight_policies import LogisticSchedule
from pareto_shev.model.components.step_blocks import StepValues
from pareto_shev.model.cycles import load_cycle
from pareto_shev.simulation.energy_value import with_energy_price
from pareto_shev.simulation.evaluation import run as run_loop
from tests.helpers import with_controller

TIGHT = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "tol_ktratio": 1e-12, "max_iter": 500}
"""Clarabel where its answer is as exact as DAQP's (its default 1e-8 leaves 1e-2 along flat directions)."""


def scenario(objectives: str, cycle: str | None = None, **changes):
    sc = with_controller(default_scenario(), objectives=objectives, **changes)
    return with_energy_price(sc, load_cycle(cycle) if cycle else None)


def random_values(hp, rng) -> StepValues:
    values = StepValues(hp.blocks, hp.horizon)
    for block in values.parameters():
        values[block] = rng.uniform(0.1, 1.0, block.shape(hp.horizon)) if block.per_step else rng.uniform(0.1, 1.0)
    return values


@pytest.mark.parametrize("objectives", ["paper", "energy"])
def test_condensed_problem_equals_cvxpy_data_at_random_parameters(objectives):
    ctrl = MompcController(scenario(objectives), backend="dense")
    solver, hp = ctrl.solver, ctrl.hp
    rng = np.random.default_rng(3)
    for _ in range(3):
        values = random_values(hp, rng)
        for block, p in hp.params.items():
            p.value = values[block]
        data, _, _ = hp.problem.get_problem_data(cp.CLARABEL)  # cvxpy's own data, not the compiled map
        P = sp.csc_matrix(data["P"]).toarray()
        P = np.triu(P) + np.triu(P, 1).T
        A, b, q, n_eq = sp.csc_matrix(data["A"]).toarray(), data["b"], data["c"], data["dims"].zero
        H, f, G, upper, lower, T_d, t_d = solver.condense(_theta(solver.layout, values))
        lay, n_f = solver.lay, solver.lay.free.size
        for _ in range(4):
            z = rng.normal(size=n_f)
            x = np.empty(lay.n_x)
            x[lay.free] = z
            x[solver._dep] = T_d @ z + t_d
            assert np.allclose(A[:n_eq] @ x, b[:n_eq], atol=1e-9)  # the dependent decisions solve E x = e
            # the cost up to a constant: compare the difference between z and 0
            x0 = np.empty(lay.n_x)
            x0[lay.free] = 0.0
            x0[solver._dep] = t_d
            full = 0.5 * x @ P @ x + q @ x - (0.5 * x0 @ P @ x0 + q @ x0)
            assert np.isclose(0.5 * z @ H @ z + f @ z, full, rtol=1e-9, atol=1e-9)
            # every inequality row of cvxpy's data is one of the condensed bounds
            slack = b[n_eq:] - A[n_eq:] @ x  # >= 0 where feasible
            general = G @ z
            rows = lay.upper_rows - n_eq
            assert np.allclose(upper[n_f:] - general, slack[rows], atol=1e-8)
            two = lay.lower_rows >= 0
            assert np.allclose((general - lower[n_f:])[two], slack[lay.lower_rows[two] - n_eq], atol=1e-8)
            assert np.all(lower[n_f:][~two] == -DAQP_INF)
        covered = set(lay.upper_rows) | set(lay.lower_rows[lay.lower_rows >= 0])
        simple = (upper[:n_f] < DAQP_INF).sum() + (lower[:n_f] > -DAQP_INF).sum()
        assert len(covered) + simple == A.shape[0] - n_eq  # no inequality row lost


@pytest.mark.parametrize(
    "objectives, weights", [("paper", (1 / 3, 1 / 3, 1 / 3)), ("energy", (1 / 3, 1 / 3, 1 / 3)), ("energy", (0, 1, 0))]
)
def test_daqp_answer_is_feasible_and_no_worse_than_tight_clarabel(objectives, weights):
    sc = scenario(objectives).replace(duration_s=120, weights=Weights(*weights))
    ctrl = MompcController(sc, backend="fast")
    dense = DenseDaqpSolver(ctrl.hp)
    reference = FastClarabelSolver(ctrl.hp, **TIGHT)
    inner = ctrl.solver.solve
    checked = []

    def both(values):
        out = inner(values)
        d, r = dense.solve(values), reference.solve(values)
        assert d.ok and r.ok
        for block, p in ctrl.hp.params.items():
            p.value = values[block]
        costs = []
        for z in (d.z, r.z):
            ctrl.hp.z.value = z
            costs.append(ctrl.hp.problem.objective.value)
            worst = max(float(np.max(np.abs(np.atleast_1d(c.violation())))) for c in ctrl.hp.problem.constraints)
            assert worst < 1e-7
        assert costs[0] <= costs[1] + 1e-9 * max(1.0, abs(costs[1]))
        checked.append(np.max(np.abs(d.z - r.z)))
        return out

    ctrl.solver.solve = both
    run_loop(sc, controller=ctrl, energy_kpi=False)
    assert len(checked) > 100
    assert np.median(checked) < 1e-6


def closed_loop(sc, backend, policy=None):
    ctrl = MompcController(sc, backend=backend)
    if backend == "fast":
        ctrl.solver = FastClarabelSolver(ctrl.hp, **TIGHT)
    return run_loop(sc, controller=ctrl, policy=policy, energy_kpi=False)


def assert_agree(a, b, moves: float = 1e-4):
    for key in ("J1", "J2", "J_m", "J_f", "J_b"):
        assert abs(a.summary[key] - b.summary[key]) <= 1e-6 * max(abs(a.summary[key]), 1e-9), key
    for col in ("accel_cmd_mps2", "battery_power_kw"):
        diff = np.abs(a.trajectory[col].to_numpy()[:-1] - b.trajectory[col].to_numpy()[:-1])
        assert diff.max() <= moves, col
    assert a.trajectory.fallback.sum() == b.trajectory.fallback.sum() == 0


@pytest.mark.parametrize(
    ("cycle", "objectives"),
    [
        ("us06", "energy"),  # the hardest (braking at the current limit); the others run with make test-all
        pytest.param("udds", "paper", marks=pytest.mark.slow),
        pytest.param("udds", "energy", marks=pytest.mark.slow),
        pytest.param("us06", "paper", marks=pytest.mark.slow),
    ],
)
def test_whole_cycle_closed_loop_agrees_with_clarabel(cycle, objectives):
    sc = scenario(objectives, cycle)
    cyc = load_cycle(cycle)
    dense = run_loop(sc, cycle=cyc, controller=MompcController(sc, backend="dense"), energy_kpi=False)
    ref_ctrl = MompcController(sc, backend="fast")
    ref_ctrl.solver = FastClarabelSolver(ref_ctrl.hp, **TIGHT)
    ref = run_loop(sc, cycle=cyc, controller=ref_ctrl, energy_kpi=False)
    assert_agree(dense, ref)


CORNERS = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (0.05, 0.9, 0.05)]


@pytest.mark.parametrize(
    "objectives, weights",
    [("paper", w) for w in CORNERS] + [("energy", w) for w in CORNERS if w != (0, 1, 0)],
)
def test_corner_weights_agree(objectives, weights):
    # Energy set at a1 = 0 (the vehicle has no reason to drive): its closed loop amplifies 1e-12
    # differences in the plan's flat tail into 1 % of J1 from the first launch on, so that corner
    # is checked step by step instead (test_daqp_answer_is_feasible_and_no_worse_than_tight_clarabel).
    sc = scenario(objectives).replace(duration_s=150, weights=Weights(*weights))
    assert_agree(closed_loop(sc, "dense"), closed_loop(sc, "fast"))


def test_friction_branch_and_time_varying_weights_agree():
    # US06's hard braking saturates regeneration (the friction branch); the schedule moves the weights every step
    sc = scenario("paper", "us06")
    cyc = load_cycle("us06")
    policy = LogisticSchedule(steepness=2.0, midpoint=0.5, alpha1_low=0.05, alpha1_high=0.9, fuel_share=0.3)
    runs = []
    for backend in ("dense", "fast"):
        ctrl = MompcController(sc, backend=backend)
        if backend == "fast":
            ctrl.solver = FastClarabelSolver(ctrl.hp, **TIGHT)
        runs.append(run_loop(sc.replace(duration_s=250), cycle=cyc, controller=ctrl, policy=policy, energy_kpi=False))
    assert (runs[0].trajectory.brake_power_kw < -1.0).sum() > 5
    assert runs[0].trajectory.alpha1.iloc[:-1].nunique() > 20
    assert_agree(*runs)


def test_semidefinite_hessian_is_handed_to_clarabel_and_counted():
    sc = with_controller(default_scenario().replace(duration_s=60), r_fuel_per_g2=0.0, p_soc=0.0)
    ctrl = MompcController(sc, backend="dense")
    run = run_loop(sc, controller=ctrl, energy_kpi=False)
    assert ctrl.solver.semidefinite_solves > 0
    assert np.isfinite(run.summary["J1"]) and run.trajectory.fallback.sum() == 0
    ref = closed_loop(sc, "fast")
    assert abs(run.summary["J1"] - ref.summary["J1"]) <= 1e-6 * ref.summary["J1"]


def test_infeasible_step_falls_back_and_says_why():
    sc = default_scenario()
    ctrl = MompcController(sc, backend="dense")
    ctrl.reset()
    vd = np.full(sc.controller.horizon_steps + 1, 10.0)
    # SOC far below its floor: no battery power within the current limits can bring it back in one step
    obs = Observation(
        speed_mps=10.0, position_error_m=0.0, soc=sc.battery.soc_min - 0.2, ref_speed_mps=vd, grade=np.zeros_like(vd)
    )
    decision = ctrl.step(obs)
    assert decision.fallback and decision.status.startswith("daqp_exitflag_")
    again = ctrl.step(obs)  # the fallback leaves a usable plan behind
    assert again.fallback


def same_run(a, b) -> bool:
    return a.trajectory.drop(columns="solve_time_s").equals(b.trajectory.drop(columns="solve_time_s"))


def test_disk_cache_gives_the_same_controller_and_survives_a_damaged_file(tmp_path, monkeypatch):
    from pareto_shev.control.solvers import condensed_qp

    monkeypatch.setenv("PARETO_SHEV_CACHE_DIR", str(tmp_path))
    folder = tmp_path / ENTRIES_FOLDER
    sc = default_scenario().replace(duration_s=60)
    condensed_qp.STRUCTURES.clear()
    first = run_loop(sc, controller=MompcController(sc, backend="dense"), energy_kpi=False)
    files = list(folder.glob("dense-*.npz"))
    assert len(files) == 1 and files[0].with_suffix(".json").is_file()
    assert not list(folder.glob("*.pkl"))  # open formats only
    condensed_qp.STRUCTURES.clear()  # as a new process would

    ctrl = MompcController(sc, backend="dense")
    monkeypatch.setattr(ctrl, "_hp", None)
    again = run_loop(sc, controller=ctrl, energy_kpi=False)
    assert ctrl._hp is None  # loaded from disk: no cvxpy problem was built
    assert same_run(again, first)
    files[0].write_bytes(b"not an npz")
    condensed_qp.STRUCTURES.clear()
    with pytest.warns(CacheWarning, match="discarded damaged entry"):
        third = run_loop(sc, controller=MompcController(sc, backend="dense"), energy_kpi=False)
    assert same_run(third, first)
    with np.load(files[0], allow_pickle=False) as data:  # rewritten, readable without pickle
        assert "cond.M.data" in data.files

    # a different structure (another horizon) is another file
    condensed_qp.STRUCTURES.clear()
    MompcController(with_controller(sc, horizon_steps=8), backend="dense")
    assert len(list(folder.glob("dense-*.npz"))) == 2


def test_a_run_with_the_structure_on_disk_never_imports_cvxpy(tmp_path):
    import os
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from pareto_shev.config.scenario import default_scenario\n"
        "from pareto_shev.simulation.evaluation import run as run_loop\n"
        "r = run_loop(default_scenario().replace(duration_s=20), energy_kpi=False)\n"
        "print(r.ok, 'cvxpy' in sys.modules)\n"
    )
    env = {**os.environ, "PARETO_SHEV_CACHE_DIR": str(tmp_path)}
    runs = [
        subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        for _ in range(2)
    ]
    assert runs[0].stdout.split() == ["True", "True"]  # compiled (and cached) through cvxpy
    assert runs[1].stdout.split() == ["True", "False"]  # loaded from disk
