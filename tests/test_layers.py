"""The package's layers: each module imports only from its own layer or the ones before it, and no
import cycle exists inside the package (imports inside functions count too)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "pareto_shev"
LAYERS = ("config", "model", "control", "simulation", "analysis", "baselines", "studies", "report")
"""In order; ``_version``, ``errors``, ``files`` and ``cache`` come before all of them, ``cli`` and
``__init__`` after."""


def layer_of(module: str) -> int:
    parts = module.split(".")
    if parts[0] != "pareto_shev":
        raise ValueError(module)
    if len(parts) == 1:
        return len(LAYERS) + 1  # the public API
    head = parts[1]
    if head in ("_version", "errors", "files", "cache"):
        return 0
    if head == "cli":
        return len(LAYERS) + 1
    return LAYERS.index(head) + 1


def modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def imports_of(path: Path, known: set[str]) -> set[str]:
    """Every pareto_shev module ``path`` imports, wherever the import statement stands."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("pareto_shev")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pareto_shev"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                found.add(sub if sub in known else node.module)
    return found


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {m: imports_of(p, known) - {m} for m, p in mods.items()}


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(edges.get(m, ())):
            if state.get(n) == 1:
                return stack[stack.index(n) :] + [n]
            if n not in state and (c := visit(n)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_every_module_is_in_a_layer():
    for m in modules():
        layer_of(m)  # raises for a module outside the known layers


def test_imports_follow_the_layer_order():
    bad = [
        f"{m} (layer {layer_of(m)}) imports {n} (layer {layer_of(n)})"
        for m, deps in graph().items()
        for n in deps
        if layer_of(n) > layer_of(m)
    ]
    assert not bad, "\n".join(bad)


SUB_LAYERS = {
    "control": ("horizon", "solvers", "dp", "exact", "engine"),
    "model": ("components", "files"),
}
"""Within a layer, its sub-packages in order: the horizon QP, its solvers, the DPs, the exact problem, the engine
planners (that use them all); the components, then the powertrain files that build them. A sub-package imports no
later one; the modules directly in the layer (the MOMPC, the powertrain) may import any."""


def sub_layer_of(module: str) -> int | None:
    parts = module.split(".")
    order = SUB_LAYERS.get(parts[1]) if len(parts) > 2 else None
    if order is None or parts[2] not in order or len(parts) == 3 and not module_is_package(module):
        return None
    return order.index(parts[2])


def module_is_package(module: str) -> bool:
    return modules()[module].name == "__init__.py"


def test_sub_packages_follow_their_order():
    bad = [
        f"{m} imports {n}"
        for m, deps in graph().items()
        if (here := sub_layer_of(m)) is not None
        for n in deps
        if n.split(".")[1] == m.split(".")[1] and (there := sub_layer_of(n)) is not None and there > here
    ]
    assert not bad, "\n".join(bad)
    assert sub_layer_of("pareto_shev.control.engine.engine_miqp") > sub_layer_of("pareto_shev.control.horizon.layout")
    assert sub_layer_of("pareto_shev.control.mompc") is None


def test_components_stand_alone():
    """A component (``model.components``) imports nothing else of the model: the powertrain is built from them."""
    bad = [
        f"{m} imports {n}"
        for m, deps in graph().items()
        if m.startswith("pareto_shev.model.components")
        for n in deps
        if n.startswith("pareto_shev.model.") and not n.startswith("pareto_shev.model.components")
    ]
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    assert find_cycle(graph()) is None


def test_the_checks_can_fail():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert layer_of("pareto_shev.model.plant") < layer_of("pareto_shev.control.mompc")
    with pytest.raises(ValueError):
        layer_of("pareto_shev.unknown_layer.x")


def test_public_api_resolves():
    import pareto_shev as ps

    for name in ps.__all__:
        assert getattr(ps, name) is not None
    with pytest.raises(AttributeError):
        ps.no_such_name  # noqa: B018


def test_importing_the_package_keeps_the_matplotlib_backend(tmp_path):
    import subprocess
    import sys

    code = (
        "import matplotlib; matplotlib.use('svg'); import pareto_shev as ps; "
        "import pareto_shev.report.html_report, pareto_shev.report.run_figures, pareto_shev.studies.tune; "
        "print(matplotlib.get_backend())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "svg"
