"""The default sweep's answer, as the README quotes it: the pick and the P1 knee of each objective set.

Reads a results directory of ``sweeps/default.toml`` (``make demo`` writes ``sweeps/out/default``) through the
report's own answer (``ps.answer_tables``) and prints it; ``--record`` writes the figures the README quotes into
``docs/figures.json``. Usage::

    python benchmarks/headline_answer.py sweeps/out/default [--record]
"""

from __future__ import annotations

import argparse
import re

import figures  # benchmarks/figures.py (the script's folder is on the path)

import pareto_shev as ps

QUOTED = {  # answer-table column -> (figure suffix, unit)
    "RMS speed error [m/s]": ("rms_mps", "m/s"),
    "fuel_equivalent_g [g]": ("fuel_equivalent_g", "g"),
    "DP gap [%]": ("dp_gap_pct", "%"),
}
ROLES = {"pick": "pick", "knee": "knee"}
RECORDED = {("paper", "pick"), ("paper", "knee"), ("energy", "pick")}
"""The (objective set, role) pairs the README quotes."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results_dir")
    ap.add_argument("--record", action="store_true", help="write the quoted figures into docs/figures.json")
    args = ap.parse_args()
    runs = ps.load_results(args.results_dir).set_index("run_id")
    for label, table in ps.answer_tables(args.results_dir):
        print(label)
        print(table.to_string(index=False))
        found = re.search(r"objectives = (\w+)|, (\w+) objective set", label)  # the report's two label forms
        objective_set = next(g for g in found.groups() if g) if found else label
        for _, row in table.iterrows():
            role = next((short for prefix, short in ROLES.items() if row["run"].startswith(prefix)), None)
            if role is None or not args.record or (objective_set, role) not in RECORDED:
                continue
            for i in (1, 2, 3):
                figures.record(
                    f"default_{objective_set}_{role}_a{i}",
                    round(float(runs.loc[row["run_id"], f"alpha{i}_nominal"]), 6),
                    "",
                    f"default sweep, {label}: the {role}'s weight a{i}",
                    "benchmarks/headline_answer.py --record",
                )
            for column, (suffix, unit) in QUOTED.items():
                figures.record(
                    f"default_{objective_set}_{role}_{suffix}",
                    round(float(row[column]), 6),
                    unit,
                    f"default sweep, {label}: the {role}'s {column}",
                    "benchmarks/headline_answer.py --record",
                )


if __name__ == "__main__":
    main()
