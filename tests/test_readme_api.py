"""The README's Python API example, run as written on 60 s of each cycle in a temporary directory."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python API") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_api_example_runs(tmp_path, monkeypatch):
    code = readme_example()
    assert "import pareto_shev as ps" in code and "from pareto_shev." not in code
    code = code.replace("ps.default_scenario()", "ps.default_scenario().replace(duration_s=60)")
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "smoke.toml").write_text((ROOT / "sweeps" / "smoke.toml").read_text())
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["result"].ok and namespace["table"].shape[0] == 61
    assert len(namespace["front"]) >= 1
    assert (tmp_path / "sweeps/out/smoke/tune_schedule.json").is_file() and namespace["tuned"]["weights"]
    assert (tmp_path / "sweeps/out/smoke/baselines.csv").is_file()
    assert namespace["page"].is_file()
    assert namespace["realistic"].ok and namespace["realistic"].summary["fuel_equivalent_g"] > 0


def test_readme_is_a_short_guide_linking_every_docs_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    links = set(re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text))
    for page in (ROOT / "docs").glob("*.md"):
        assert f"docs/{page.name}" in links, f"README does not link docs/{page.name}"
    for link in links:
        if not link.startswith("http"):
            assert (ROOT / link).exists(), f"README links {link}, which does not exist"


def test_docs_pages_link_only_to_what_exists():
    for page in (ROOT / "docs").glob("*.md"):
        for link in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if not link.startswith("http"):
                assert (page.parent / link).exists(), f"{page.name} links {link}, which does not exist"


def test_the_readmes_scenario_and_sweep_examples_load():
    """The README's TOML examples are valid as written: the scenario file and the sweep definition."""
    import tomllib

    import pareto_shev as ps

    scenario_text, sweep_text = re.findall(r"```toml\n(.*?)```", (ROOT / "README.md").read_text(), re.S)[:2]
    sc = ps.scenario_from_dict(tomllib.loads(scenario_text))
    assert sc.cycle == "us06" and sc.controller.objectives == "energy"
    assert sc.controller.set_settings("energy").soc_floor_weight == 1.0e4
    sweep = ps.sweep_from_dict(tomllib.loads(sweep_text))
    assert len(sweep.groups()) == 2
