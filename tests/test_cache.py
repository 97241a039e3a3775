"""The one cache scheme: keys from content, runs tied to the code that made them.

The truth for a cached structure is the same scenario run alone in a fresh process with no disk
cache: a sweep whose groups differ only in a constant of the cost (Q, S, R, P) or of the model (the
mass) must give those numbers in one worker, whatever ran before.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pareto_shev.cache import (
    ENTRIES_FOLDER,
    CacheWarning,
    MemoryCache,
    canonical,
    code_fingerprint,
    content_key,
    load_arrays,
    save_arrays,
)
from pareto_shev.config.objective_settings import EnergySettings
from pareto_shev.config.parameters import Battery, ControllerSettings, Engine, Vehicle
from pareto_shev.config.scenario import default_scenario
from pareto_shev.control.horizon.horizon_problem import structure_key
from pareto_shev.studies.runner import CONTROLLERS, cached_controller
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
PARTS = {
    "vehicle": Vehicle,
    "engine": Engine,
    "battery": Battery,
    "controller": ControllerSettings,
    "controller.energy": EnergySettings,
}


def _part(sc, part):
    return sc.controller.set_settings("energy") if part == "controller.energy" else getattr(sc, part)


def _with_part(sc, part, obj):
    if part == "controller.energy":
        return sc.replace(controller=sc.controller.with_set_settings("energy", obj))
    return sc.replace(**{part: obj})


def numeric_fields():
    out = []
    for part, cls in PARTS.items():
        for f in dataclasses.fields(cls):
            value = getattr(_part(default_scenario(), part), f.name)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                out.append((part, f.name))
    return out


def perturbed(part: str, name: str, factor: float):
    sc = default_scenario()
    obj = _part(sc, part)
    value = getattr(obj, name)
    if isinstance(value, int):
        new = value + 1
    elif value == 0:
        new = 1e-12 * max(factor, 1.0)
    else:
        new = math.nextafter(value, math.inf) if factor == 0 else value * (1 + 1e-12 * factor)
    try:
        return _with_part(sc, part, dataclasses.replace(obj, **{name: new}))
    except ValueError:  # at a bound of its validity (a fraction of exactly 1): perturb downwards
        new = math.nextafter(value, -math.inf)
        return _with_part(sc, part, dataclasses.replace(obj, **{name: new}))


@pytest.mark.parametrize(("part", "name"), numeric_fields())
@settings(max_examples=5, deadline=None)
@given(factor=st.sampled_from([0.0, 1.0, 1e3, 1e6]))
def test_perturbing_any_numeric_field_changes_every_structure_key(part, name, factor):
    base, moved = default_scenario(), perturbed(part, name, factor)
    assert getattr(_part(moved, part), name) != getattr(_part(base, part), name)
    assert structure_key(moved) != structure_key(base)
    exclude = ("weights", "cycle")
    assert CONTROLLERS.key(moved.parts(exclude=exclude)) != CONTROLLERS.key(base.parts(exclude=exclude))


def test_keys_see_every_bit_and_the_code():
    assert content_key("k", 0.1) != content_key("k", math.nextafter(0.1, 1))
    big = np.zeros((200, 200))
    other = big.copy()
    other[137, 59] = 1e-300  # invisible in any printed form of the matrix
    assert content_key("k", big) != content_key("k", other)
    assert content_key("k", {"a": 1, "b": 2}) == content_key("k", {"b": 2, "a": 1})
    assert content_key("a", 1) != content_key("b", 1)
    with pytest.raises(TypeError):
        canonical(object())
    other = subprocess.run(
        [sys.executable, "-c", "from pareto_shev.cache import code_fingerprint as f; print(f())"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert len(code_fingerprint()) == 16 and other.stdout.strip() == code_fingerprint()  # the same in every process


def test_memory_cache_is_bounded_and_least_recently_used_goes_first():
    cache: MemoryCache[int] = MemoryCache("t", size=2)
    cache.put("a", 1)
    cache.put("b", 2)
    assert cache.get("a") == 1  # a is now the most recent
    cache.put("c", 3)
    assert cache.get("b") is None and cache.get("a") == 1 and cache.get("c") == 3 and len(cache) == 2


def test_disk_store_is_open_format_and_a_damaged_entry_is_discarded_and_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("PARETO_SHEV_CACHE_DIR", str(tmp_path))
    name = "x-" + "ab" * 20
    save_arrays(name, {"a": np.arange(3.0)}, {"n": 3})
    folder = tmp_path / ENTRIES_FOLDER
    assert (folder / "CACHEDIR.TAG").read_text().startswith("Signature: 8a477f597d28d172789f06886806bc55")
    arrays, meta = load_arrays(name)
    assert meta == {"n": 3} and arrays["a"].tolist() == [0.0, 1.0, 2.0]
    good = (folder / f"{name}.npz").read_bytes()
    truncated, flipped = good[: len(good) // 2], bytearray(good)
    flipped[len(good) // 2] ^= 0x01
    for damaged in (b"garbage", truncated, bytes(flipped)):
        save_arrays(name, {"a": np.arange(3.0)}, {"n": 3})
        (folder / f"{name}.npz").write_bytes(damaged)
        with pytest.warns(CacheWarning, match="discarded damaged entry"):
            assert load_arrays(name) is None
        assert not (folder / f"{name}.npz").exists() and not (folder / f"{name}.json").exists()
    monkeypatch.setenv("PARETO_SHEV_CACHE_DIR", "")
    assert save_arrays("y-" + "0" * 16, {"a": np.zeros(1)}, {}) is None and load_arrays("y-" + "0" * 16) is None
    with pytest.raises(ValueError, match="cache entry name"):
        save_arrays("../x", {}, {})


def test_a_damaged_dense_structure_on_disk_is_rebuilt_and_the_run_is_unchanged(tmp_path):
    """A truncated compiled structure in the cache: the next run warns once, compiles again, replaces the entry
    and gives the same run as a fresh cache (a subprocess each, so nothing comes from memory)."""
    script = (
        "import json, sys; from pareto_shev.config.scenario import default_scenario;"
        "from pareto_shev.simulation.evaluation import run;"
        "r = run(default_scenario().replace(duration_s=15), energy_kpi=False);"
        "print(json.dumps(r.summary['fuel_g']))"
    )
    env = {**os.environ, "PARETO_SHEV_CACHE_DIR": str(tmp_path)}

    def once() -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)

    first = once()
    assert first.returncode == 0, first.stderr
    entries = sorted((tmp_path / ENTRIES_FOLDER).glob("dense-*.npz"))
    assert entries
    for p in entries:
        p.write_bytes(p.read_bytes()[:-200])
    second = once()
    assert second.returncode == 0, second.stderr
    assert "discarded damaged entry" in second.stderr and second.stdout == first.stdout
    third = once()  # the entry was replaced: no warning any more
    assert third.returncode == 0 and "discarded" not in third.stderr and third.stdout == first.stdout


def test_disk_store_is_bounded_and_trims_only_its_own_entries(tmp_path, monkeypatch):
    from pareto_shev.cache import trim_disk

    monkeypatch.setenv("PARETO_SHEV_CACHE_DIR", str(tmp_path))
    (tmp_path / "notes.txt").write_text("mine")
    os.utime(tmp_path / "notes.txt", (0, 0))
    folder = tmp_path / ENTRIES_FOLDER
    folder.mkdir()
    names = [f"k-{i:016x}.npz" for i in range(5)]
    for i, name in enumerate(names):
        p = folder / name
        p.write_bytes(b"0" * 1000)
        os.utime(p, (i + 10, i + 10))
    for other in ("big.bin", "k-zz.npz", "notes.json"):
        (folder / other).write_bytes(b"0" * 5000)
        os.utime(folder / other, (1, 1))
    trim_disk(folder, limit_bytes=2500)
    assert sorted(p.name for p in folder.iterdir()) == sorted(["big.bin", "k-zz.npz", "notes.json", *names[3:]])
    save_arrays("k-" + "f" * 16, {"a": np.zeros(10)}, {})  # a write trims too, and never the root's files
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_the_controller_cache_gives_each_cost_its_own_controller():
    sc = default_scenario()
    a = cached_controller(sc)
    b = cached_controller(sc.replace(controller=dataclasses.replace(sc.controller, q_speed_per_mps2=7.0)))
    assert a is not b and a.solver.structure is not b.solver.structure
    assert cached_controller(sc) is a


FRESH = """
import json, sys
import numpy as np
from pareto_shev.config.scenario import scenario_from_dict
from pareto_shev.simulation.evaluation import run as run_loop
sc = scenario_from_dict(json.loads(sys.argv[1]))
s = run_loop(sc, energy_kpi=False).summary
print(json.dumps({k: s[k] for k in sys.argv[2].split(",")}))
"""
COMPARED = (
    "J_m",
    "J_f",
    "J_b",
    "fuel_g",
    "rms_speed_error_mps",
    "soc_final",
    "final_position_error_m",
    "max_abs_current_a",
    "battery_life_used_ppm",
)


def test_a_sweep_over_cost_and_model_constants_in_one_worker_equals_each_run_alone(tmp_path):
    """The issue's case (Q on speed and position varied together, a sweep run in one process) plus S, R,
    P, the mass, an energy-set setting, the wear price and a powertrain file's field, each varied in a sweep of its
    own, all in this process after one another."""
    definitions = [
        {"scenario": {"controller": {"q_speed_per_mps2": [1.0, 7.0], "q_position_per_m2": [1.0, 3.0]}}},
        {"scenario": {"controller": {"s_accel": [1.0, 4.0]}}},
        {"scenario": {"controller": {"r_fuel_per_g2": [5.0, 50.0]}}},
        {"scenario": {"controller": {"p_soc": [300.0, 30.0]}}},
        {"scenario": {"vehicle": {"mass_kg": [1405.0, 1700.0]}}},
        {
            "scenario": {
                "controller": {
                    "objectives": "energy",  # an objective set's own settings ([controller.energy])
                    "energy": {"energy_price_g_per_soc": 900.0, "effort_weight_min": [0.1, 0.6]},
                }
            }
        },
        {  # the wear price (0 is the scenario above at effort_weight_min 0.1)
            "scenario": {
                "controller": {
                    "objectives": "energy",
                    "energy": {"energy_price_g_per_soc": 900.0, "wear_price_g_per_ppm": [0.0, 2.0]},
                }
            }
        },
        {  # a field of the powertrain file (the loaded file is cached by its content and the fields)
            "scenario": {"powertrain": "ddp_shev", "powertrain_fields": {"battery.current_max_a": [216.0, 60.0]}}
        },
        {  # what the controller does not know: its compiled problem and its engine plan are keyed without it
            "scenario": {
                "powertrain": "ddp_shev_start_stop",
                "soc_initial": 0.6,
                "controller": {"objectives": "energy", "soc_ref": 0.6},
                "plant": {"mass_factor": [1.0, 1.1]},
                "measurement": {"soc_bias": [0.0, 0.02]},
            }
        },
    ]
    records = {}
    for i, extra in enumerate(definitions):
        d = sweep_from_dict(
            {
                "name": f"k{i}",
                "cycles": ["udds"],
                "duration_s": 60,
                "weights": {"source": "list", "triples": [[0.5, 0.25, 0.25]]},
                **extra,
            }
        )
        result = SweepRunner(d, tmp_path / f"k{i}", jobs=1, energy_kpi=False).run()
        scenarios = result.meta["group_scenarios"]
        for _, row in result.table.iterrows():
            sc = dict(scenarios[f"{row.group}:udds"], weights=[row.alpha1, row.alpha2, row.alpha3])
            records[json.dumps(sc, sort_keys=True)] = row
    assert len(records) == 17  # distinct scenarios (the default one and the unpriced energy one recur)
    env = {**os.environ, "PARETO_SHEV_CACHE_DIR": ""}  # fresh: no disk cache either
    procs = {}
    pending = list(records)
    while pending or procs:
        while pending and len(procs) < 2:
            key = pending.pop()
            procs[key] = subprocess.Popen(
                [sys.executable, "-c", FRESH, key, ",".join(COMPARED)],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        key, proc = next(iter(procs.items()))
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        alone = json.loads(out)
        row = records[key]
        for k in COMPARED:
            assert row[k] == pytest.approx(alone[k], rel=1e-9, abs=1e-9), (key, k)
        del procs[key]


def test_a_source_edit_makes_stored_runs_not_reused(tmp_path):
    copy = tmp_path / "pkg"
    shutil.copytree(ROOT / "pareto_shev", copy / "pareto_shev", ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "out"
    code = (
        "import json, sys\n"
        "from pareto_shev.studies.sweep import SweepRunner\n"
        "from pareto_shev.studies.sweep_definition import sweep_from_dict\n"
        "d = sweep_from_dict({'name': 't', 'cycles': ['udds'], 'duration_s': 8,"
        " 'weights': {'source': 'lattice', 'step': 1.0}})\n"
        "m = SweepRunner(d, sys.argv[1], jobs=1, energy_kpi=False).run().meta\n"
        "print(json.dumps({k: m[k] for k in ('runs_executed_this_call', 'runs_reused', 'runs_ignored_other_code')}))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(copy)}

    def sweep() -> dict:
        done = subprocess.run(
            [sys.executable, "-c", code, str(out)], env=env, capture_output=True, text=True, check=True, cwd=tmp_path
        )
        return json.loads(done.stdout)

    assert sweep() == {"runs_executed_this_call": 3, "runs_reused": 0, "runs_ignored_other_code": 0}
    mod = copy / "pareto_shev" / "model" / "components" / "vehicle.py"
    mod.write_text(mod.read_text() + "\n# one line more\n")
    assert sweep() == {"runs_executed_this_call": 3, "runs_reused": 0, "runs_ignored_other_code": 3}
    assert len(list((out / "runs").glob("*.json"))) == 6  # the old records stay until pruned
