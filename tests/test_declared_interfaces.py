"""Declare, don't probe: the controller, the simulation and the studies ask components and objective sets for
their terms, never what they are, and read the horizon's decisions by name, never by offset."""

from __future__ import annotations

import ast
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pareto_shev"
LAYERS = ("control", "simulation", "studies")
PROBES = ("affine", "has_envelope", "soc_independent")
COMPONENT_TYPES = {
    "AffineGenset",
    "PolynomialGenset",
    "TabulatedGenset",
    "ConstantEfficiencyMotor",
    "MappedMotor",
    "PowerCurveMotor",
    "ConstantBattery",
    "TabulatedBattery",
    "PhysicalRoadLoad",
    "CoastDownRoadLoad",
}
SET_NAMES = {"paper", "energy"}
OFFSETS = re.compile(r"\b6\s*\*\s*(n|hp\.horizon|self\.n|horizon)\b|par\[\s*\d+\s*\+\s*\d*\s*\*?\s*n")
KNOWN_REMAINING: set[tuple[str, str]] = set()
"""Probes still to be turned into declarations (none left); a new probe fails the test."""


def sources():
    for layer in LAYERS:
        for path in sorted((PACKAGE / layer).rglob("*.py")):
            yield path.relative_to(PACKAGE).as_posix(), path.read_text()


def test_no_capability_probe_or_isinstance_on_a_component():
    found = set()
    for name, text in sources():
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Attribute) and node.attr in PROBES:
                found.add((name, node.attr))
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "isinstance" and len(node.args) == 2:
                kinds = node.args[1]
                names = {getattr(k, "id", None) for k in getattr(kinds, "elts", [kinds])}
                found |= {(name, f"isinstance {k}") for k in names & COMPONENT_TYPES}
    assert found == KNOWN_REMAINING, sorted(found - KNOWN_REMAINING) or sorted(KNOWN_REMAINING - found)


def test_no_comparison_with_an_objective_set_name():
    found = []
    for name, text in sources():
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Compare) and re.search(r"objective|\bsets\b", ast.unparse(node)):
                for side in (node.left, *node.comparators):
                    values = side.elts if isinstance(side, (ast.Set, ast.Tuple, ast.List)) else [side]
                    if any(isinstance(v, ast.Constant) and v.value in SET_NAMES for v in values):
                        found.append((name, node.lineno))
    assert not found, found


def test_no_offset_arithmetic_on_the_horizon():
    found = [(name, m.group(0)) for name, text in sources() for m in OFFSETS.finditer(text)]
    assert not found, found


MAX_FUNCTION_LINES = 60


def test_every_function_of_the_package_is_at_most_60_lines():
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append((path.relative_to(PACKAGE).as_posix(), node.name, lines))
    assert not long, long


def test_the_powertrain_is_resolved_from_a_scenario_at_one_place():
    """``powertrain_of`` is called by ``resolve_case`` alone; every other layer takes the resolved case."""
    calls = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for func in ast.walk(tree):
            if not isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(func):
                if (
                    isinstance(node, ast.Call)
                    and getattr(node.func, "id", getattr(node.func, "attr", None)) == "powertrain_of"
                ):
                    calls.append((path.relative_to(PACKAGE).as_posix(), func.name))
    assert calls == [("model/scenario_powertrain.py", "resolve_case")], calls


def test_one_run_resolves_its_powertrain_once(monkeypatch):
    """A sweep's run (``execute_run``) and ``run`` of a scenario each resolve the powertrain once, whatever
    builds on it below (controller, plant, pricing, audit, DP KPI, start-stop planner)."""
    from pareto_shev.config.scenario import default_scenario
    from pareto_shev.config.weights import Weights
    from pareto_shev.model import scenario_powertrain
    from pareto_shev.simulation.energy_value import with_energy_price
    from pareto_shev.simulation.evaluation import run
    from pareto_shev.studies.runner import execute_run, make_spec
    from tests.helpers import with_controller

    count = {"n": 0}
    real = scenario_powertrain.powertrain_of

    def counted(scenario):
        count["n"] += 1
        return real(scenario)

    base = with_controller(
        default_scenario().replace(
            powertrain="ddp_shev_start_stop", soc_initial=0.6, duration_s=30.0, weights=Weights(0.5, 0.5, 0.0)
        ),
        objectives="energy",
        soc_ref=0.6,
    )
    spec = make_spec(0, with_energy_price(base), Weights(0.5, 0.5, 0.0), "test")
    monkeypatch.setattr(scenario_powertrain, "powertrain_of", counted)
    record, _ = execute_run(spec)
    assert record["status"] == "ok", record.get("message")
    assert count["n"] == 1
    count["n"] = 0
    assert run(base).ok
    assert count["n"] == 1


def test_every_parameter_and_component_checks_its_numbers_with_the_one_validator():
    """No ``__post_init__`` of a component (model) or a parameter set (config) tests finiteness itself: each calls
    ``config.checks.check_number`` (directly or through its table's helper), so a bad value reads the same whatever
    built the object."""
    own_checks = []
    for path in sorted((PACKAGE / "model").rglob("*.py")) + sorted((PACKAGE / "config").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and node.name == "__post_init__":
                for sub in ast.walk(node):
                    if isinstance(sub, ast.Attribute) and sub.attr in ("isfinite", "isnan"):
                        own_checks.append(f"{path.relative_to(PACKAGE)}:{sub.lineno}")
    assert own_checks == []


RULE_TYPES = {"AlwaysOn", "StartStop"}
RULE_PROBE = re.compile(r"len\([^()]*\.states\)")


def rule_probes(text: str) -> list[str]:
    """Where code asks an engine rule what kind it is: the number of its states, an isinstance on a rule type, or
    a rule type built to compare against."""
    found = [m.group(0) for m in RULE_PROBE.finditer(text)]
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            args = node.args[1:] if node.func.id == "isinstance" else []
            names = {a.id for arg in args for a in ast.walk(arg) if isinstance(a, ast.Name)}
            if names & RULE_TYPES:
                found.append(f"isinstance on {sorted(names & RULE_TYPES)}")
            if node.func.id in RULE_TYPES:
                found.append(f"{node.func.id}()")
    return found


def test_no_caller_asks_an_engine_rule_what_kind_it_is():
    """Callers get what a rule does through ``EngineRule.choose`` (``RuleCases``); the rules' own module and the
    powertrain (whose default rule is ``AlwaysOn``) and its file reader are where the kinds are named."""
    owners = {"model/components/engine_rules.py", "model/powertrain.py", "model/files/powertrain_file.py"}
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        name = path.relative_to(PACKAGE).as_posix()
        if name not in owners:
            found += [(name, probe) for probe in rule_probes(path.read_text())]
    assert not found, found
    assert rule_probes("if len(pt.engine.states) == 1:\n    pass\n") == ["len(pt.engine.states)"]
    assert rule_probes("x = isinstance(r, StartStop)\ny = AlwaysOn()\n") == [
        "isinstance on ['StartStop']",
        "AlwaysOn()",
    ]
