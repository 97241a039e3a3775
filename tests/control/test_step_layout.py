"""The horizon problem's step values: declared blocks filled through one object, never a text-keyed dict."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import numpy as np
import pytest

import pareto_shev
from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.horizon import step_layout as sl
from pareto_shev.control.horizon.horizon_problem import step_blocks
from pareto_shev.control.mompc import MompcController
from pareto_shev.control.solvers.solvers import check_layout
from pareto_shev.errors import SolverError
from pareto_shev.model.components.engine_rules import ENGINE_MAX
from pareto_shev.model.components.step_blocks import StepBlock, StepValues
from tests.helpers import with_controller, with_energy_settings

PACKAGE = Path(pareto_shev.__file__).resolve().parent


def _declared_blocks() -> dict[str, StepBlock]:
    out = {}
    for info in pkgutil.walk_packages(pareto_shev.__path__, "pareto_shev."):
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if isinstance(value, StepBlock):
                out[value.name] = value
    return out


def test_no_module_keys_step_values_by_text():
    """No package module names a block by its text outside its declaration (``values["w2"]``, ``"pe_hi" in values``,
    ``values.get("fl")``, ``params["pe_hi"]`` all fail here), and no signature takes the step values as a dict."""
    names = set(_declared_blocks()) | {"pe_hi"}
    assert {"w2", "fl", "engine_max", "ib"} <= names
    found = []
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        declarations = {
            id(node.args[0])
            for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "StepBlock" and node.args
        }
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and node.value in names and id(node) not in declarations:
                found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.value!r}")
            if isinstance(node, ast.arg) and node.arg == "values" and node.annotation is not None:
                if ast.unparse(node.annotation).startswith("dict"):
                    found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} values: dict")
    assert found == []


def test_the_scan_sees_a_text_key():
    """The scan above would see ``values["w2"]`` (a test that cannot fail proves nothing)."""
    tree = ast.parse('values["w2"] = 1.0\n"pe_hi" in values\n')
    constants = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
    assert constants == ["w2", "pe_hi"]


@pytest.mark.parametrize(
    "powertrain, objectives", [("paper", "paper"), ("ddp_shev", "energy"), ("ddp_shev_start_stop", "energy")]
)
def test_the_step_values_lay_out_the_compiled_parameters_in_order(powertrain, objectives):
    """The step values' theta is the compiled problem's parameter vector: the same names, sizes and order as the
    cvxpy Parameters the solver was compiled from, then 1."""
    sc = with_controller(default_scenario().replace(powertrain=powertrain), objectives=objectives)
    sc = with_energy_settings(sc, energy_price_g_per_soc=300.0, price_feedback_per_soc=0.0)
    ctrl = MompcController(sc, backend="dense")
    values, hp = ctrl._values, ctrl.hp
    assert [p.name() for p in hp.param_order] == [b.name for b in values.parameters()]
    check_layout(ctrl.solver.layout, values)
    rng = np.random.default_rng(0)
    offset = 0
    for block, param in zip(values.parameters(), hp.param_order):
        x = rng.normal(size=param.shape) if param.shape else float(rng.normal())
        values[block] = x
        size = block.size(values.horizon)
        assert np.array_equal(values.theta[offset : offset + size], np.atleast_1d(x))
        offset += size
    assert values.theta.size == offset + 1 and values.theta[-1] == 1.0
    blocks = step_blocks(sc)
    assert blocks[: len(sl.COMMON_BLOCKS) - 1] == sl.COMMON_BLOCKS[:-1]  # the plan's current is not a parameter
    assert (ENGINE_MAX in blocks) == (powertrain == "ddp_shev_start_stop")


def test_a_layout_other_than_the_compiled_one_is_refused():
    ctrl = MompcController(default_scenario(), backend="dense")
    reordered = StepValues((sl.SOC_0, *[b for b in ctrl._values.blocks if b is not sl.SOC_0]), ctrl.n)
    with pytest.raises(SolverError, match="not the compiled problem's"):
        check_layout(ctrl.solver.layout, reordered)


def test_step_values_read_only_views_copies_and_declaration_errors():
    a = StepBlock("a", True, "kW", "a per-step value")
    s = StepBlock("s", False, "1", "one value")
    aux = StepBlock("x", True, "A", "read by a contributor", parameter=False)
    values = StepValues((a, s, aux), 3)
    assert values[s] == 0.0 and isinstance(values[s], float)
    values[a] = np.array([1.0, 2.0, 3.0])
    values[s] = 0.5
    values[aux] = 7.0  # broadcast to the block
    assert np.array_equal(values.theta, [1.0, 2.0, 3.0, 0.5, 1.0])  # the aux block is not in theta
    view = values[a]
    with pytest.raises(ValueError):
        view[0] = 9.0  # a block is written by assigning it, never in place
    copy = values.copy()
    copy[a] = np.zeros(3)
    assert np.array_equal(values[a], [1.0, 2.0, 3.0]) and np.array_equal(copy[aux], [7.0] * 3)
    assert values.as_table()["x"].tolist() == [7.0] * 3
    with pytest.raises(ValueError, match="appears twice"):
        StepValues((a, a), 3)
    with pytest.raises(ValueError, match="appears twice"):
        StepValues((a, StepBlock("a", False, "1", "another block of the same name")), 3)
    with pytest.raises(ValueError, match="parameters come before"):
        StepValues((aux, a), 3)
    with pytest.raises(KeyError):
        values[StepBlock("a", True, "kW", "another block of the same name")]  # blocks are compared by identity
