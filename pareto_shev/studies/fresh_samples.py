"""A robust sweep's weights judged on fresh samples: one group of the same definition, its distributions drawn again
from another seed, for given weight triples only (an out-of-sample check of a pick tuned on the sweep's own samples;
``report.robust_view.out_of_sample`` chooses the picks and compares them).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from pareto_shev.config.weights import Weights
from pareto_shev.errors import ConfigError
from pareto_shev.studies.results_dir import ResultsDir, parse_group_key
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict


def fresh_sample_definition(
    results_dir: str | Path, group_key: str, triples: list[Weights], seed: int, samples: int
) -> dict[str, Any]:
    """The robust sweep's stored definition narrowed to the group ``group_key`` (its varied fields fixed at the
    group's values, its one cycle), with ``triples`` as its weights and its samples drawn from ``seed``.

    Raises
    ------
    ConfigError
        For a sweep without samples, a group it does not have, or a seed equal to the sweep's own (the samples would
        not be fresh).
    """
    meta = ResultsDir(results_dir).meta()
    definition = copy.deepcopy(dict(meta.get("definition") or {}))
    robustness = dict(definition.get("robustness") or {})
    if not robustness:
        raise ConfigError(f"out_of_sample: the sweep in {results_dir} has no samples ([robustness])")
    if seed == robustness.get("seed", 0):
        raise ConfigError(f"out_of_sample.seed: {seed!r} is the sweep's own seed: give another for fresh samples")
    group, cycle = parse_group_key(group_key)
    groups = meta.get("groups") or [{}]
    if not 0 <= group < len(groups):
        raise ConfigError(f"out_of_sample.group: {group_key!r} is not a group of the sweep in {results_dir}")
    scenario = definition.setdefault("scenario", {})
    for dotted, value in groups[group].items():
        table = scenario
        *parents, name = dotted.split(".")
        for part in parents:
            table = table.setdefault(part, {})
        table[name] = value
    definition["name"] = f"{definition.get('name', 'sweep')}_seed{seed}"
    definition["cycles"] = [cycle]
    definition["weights"] = {"source": "list", "triples": [list(w.as_tuple()) for w in triples]}
    definition["robustness"] = {**robustness, "seed": seed, "samples": samples}
    return definition


def run_fresh_samples(
    results_dir: str | Path,
    group_key: str,
    triples: list[Weights],
    *,
    seed: int,
    samples: int,
    jobs: int = -1,
    progress: Callable[[int, int, float, str], None] | None = None,
) -> pd.DataFrame:
    """Run ``triples`` of one group on fresh samples into ``RESULTS_DIR/fresh_seedSEED/GROUP_CYCLE`` (resumable like
    any sweep); its table."""
    definition = fresh_sample_definition(results_dir, group_key, triples, seed, samples)
    sweep = sweep_from_dict(definition, definition["name"])
    # a cycle may be a path: the folder's name keeps only safe characters, so it stays inside fresh_seedSEED
    out = Path(results_dir) / f"fresh_seed{seed}" / re.sub(r"[^A-Za-z0-9_.-]", "_", group_key)
    return SweepRunner(sweep, out, jobs=jobs, progress=progress).run().table
