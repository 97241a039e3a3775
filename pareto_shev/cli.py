"""Command-line interface (typer). Thin: it parses, calls the library, prints."""

from __future__ import annotations

import contextlib
import functools
import warnings
from collections.abc import Callable, Iterator
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

import pareto_shev as ps
from pareto_shev.config.weights import format_weights
from pareto_shev.errors import ConfigError, ParetoShevError
from pareto_shev.files import write_with

app = typer.Typer(
    no_args_is_help=True,
    rich_markup_mode=None,  # help texts are plain: "[nlp]" is an extra's name, not markup
    add_completion=False,
    help="Pareto front exploration and weight tuning of a multi-objective MPC for a series HEV.",
)

F = TypeVar("F", bound=Callable[..., Any])


@app.callback()
def _root() -> None:
    """Pareto front exploration and weight tuning of a multi-objective MPC for a series HEV."""
    warnings.showwarning = _one_line_warning


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    """Warnings (a repaired results table, a one-thread cluster) as one line on stderr."""
    typer.echo(f"warning: {message}", err=True)


def _fail(message: str, code: int) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def domain_errors(func: F) -> F:
    """Turn the library's errors into one line on stderr and an exit code (2 bad input, 1 other)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except ConfigError as exc:
            _fail(str(exc), 2)
        except ParetoShevError as exc:
            _fail(str(exc), 1)
        except KeyboardInterrupt:
            _fail("interrupted", 130)
        except OSError as exc:  # a file system refused: name the file, no traceback
            where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
            _fail(f"{exc.strerror or type(exc).__name__}:{where}", 1)

    return wrapper  # type: ignore[return-value]


ScenarioOpt = Annotated[
    Path | None, typer.Option("--scenario", "-s", help="Scenario TOML file overriding the paper's defaults.")
]
CycleOpt = Annotated[
    str | None, typer.Option("--cycle", "-c", help="Shipped cycle (udds, hwfet, us06, wltc3b) or a CSV path.")
]
WeightsOpt = Annotated[str | None, typer.Option("--weights", "-w", help="Weights a1,a2,a3 (normalised to sum 1).")]
PowertrainOpt = Annotated[
    str | None,
    typer.Option(
        "--powertrain",
        "-p",
        help="Shipped powertrain (paper, ddp_shev, ddp_shev_start_stop), fastsim:NAME, or a powertrain TOML.",
    ),
]
DurationOpt = Annotated[
    float | None, typer.Option("--duration", help="Simulate only the first DURATION seconds of the cycle.")
]


class ControllerKind(StrEnum):
    convex = "convex"
    nmpc = "nmpc"


@contextlib.contextmanager
def _progress(label: str, unit: str) -> Iterator[Callable[..., None]]:
    """A rich progress bar on stderr (done/total, percentage, elapsed, ETA); yields ``update(done, total, ...)``."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn(f"{label}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(unit),
        TaskProgressColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[extra]}"),
    )
    bar = Progress(*columns, console=Console(stderr=True), transient=False)
    task = None

    def update(done: int, total: int, *extra: Any, note: str = "") -> None:
        nonlocal task
        if task is None:  # started with the first unit of work, so that an early error is one line alone
            bar.start()
            task = bar.add_task(label, total=None, extra="")
        bar.update(task, completed=done, total=total, extra=note)

    try:
        yield update
    finally:
        if task is not None:
            bar.stop()


@app.command()
@domain_errors
def run(
    scenario: ScenarioOpt = None,
    powertrain: PowertrainOpt = None,
    cycle: CycleOpt = None,
    weights: WeightsOpt = None,
    duration: DurationOpt = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path("reports/run"),
    figures: Annotated[bool, typer.Option(help="Write the paper's Figures 3-5 as PNG.")] = True,
    controller: Annotated[
        ControllerKind, typer.Option(help="convex (the SCP controller) or nmpc (IPOPT on the exact P2; needs [nlp]).")
    ] = ControllerKind.convex,
) -> None:
    """Run the closed loop once (one weight triple) and write trajectory.csv, summary.json and figures."""

    sc = ps.build_scenario(scenario, cycle=cycle, weights=weights, duration_s=duration, powertrain=powertrain)
    with ps.writing_folder(out):  # checked before the closed loop; removed again if the command fails
        w = sc.weights
        typer.echo(
            f"running {sc.cycle} with weights ({w.alpha1:.3f}, {w.alpha2:.3f}, {w.alpha3:.3f}), "
            f"N = {sc.controller.horizon_steps}, dt = {sc.controller.dt_s} s",
            err=True,
        )
        ctrl = None
        if controller == ControllerKind.nmpc:  # calibrated as the convex controller's run calibrates it
            sc = ps.with_energy_price(sc)
            ctrl = ps.ExactNmpcController(sc)
        with _progress("closed loop", "steps") as update:
            result = ps.run(sc, controller=ctrl, progress=update)
        paths = ps.write_run(result, out)
        if figures:
            ps.write_run_figures(result.trajectory, sc, out)
    s = result.summary
    for note in ps.run_warnings(s):
        typer.echo(f"warning: {note}", err=True)
    typer.echo(
        f"J1 = J_m = {s['J_m']:.4g}  J2 = J_f + J_b = {s['J2']:.4g}  (J_f {s['J_f']:.4g}, J_b {s['J_b']:.4g})\n"
        f"fuel {s['fuel_g']:.2f} g, final SOC {s['soc_final']:.4f}, max |I_b| {s['max_abs_current_a']:.1f} A, "
        f"RMS speed error {s['rms_speed_error_mps']:.3f} m/s, fallbacks {s['fallbacks']}, "
        f"{s['wall_time_s']:.2f} s"
    )
    typer.echo(f"wrote {paths['trajectory'].parent}")
    if result.summary["status"] != "ok":
        _fail(result.summary["message"], 1)


@app.command("scenario")
@domain_errors
def show_scenario(
    scenario: ScenarioOpt = None,
    powertrain: PowertrainOpt = None,
    cycle: CycleOpt = None,
    weights: WeightsOpt = None,
    duration: DurationOpt = None,
) -> None:
    """Print the scenario as run (defaults, then the file, then the options) as a TOML scenario file."""

    sc = ps.build_scenario(scenario, cycle=cycle, weights=weights, duration_s=duration, powertrain=powertrain)
    typer.echo(ps.scenario_to_toml(sc), nl=False)


class Backend(StrEnum):
    loky = "loky"
    dask = "dask"


@app.command()
@domain_errors
def sweep(
    definition: Annotated[
        Path | None,
        typer.Argument(help="Sweep definition TOML (default: sweeps/default.toml, else the same sweep embedded)."),
    ] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Results directory [sweeps/out/NAME].")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Parallel workers (-1: all cores).")] = -1,
    refine: Annotated[int, typer.Option(help="Extra triples placed where the fronts have the largest gaps.")] = 0,
    backend: Annotated[Backend, typer.Option(help="loky (this machine) or dask (a cluster).")] = Backend.loky,
    scheduler: Annotated[
        str | None, typer.Option(help="Dask scheduler address tcp://HOST:PORT (with --backend dask).")
    ] = None,
    retry_failed: Annotated[bool, typer.Option(help="Run again the runs recorded as failed.")] = False,
    prune: Annotated[
        bool, typer.Option(help="Afterwards, delete the stored runs that other code (an older version) made.")
    ] = False,
) -> None:
    """Run one closed loop per weight triple (and cycle, and scenario variant); resumable."""

    sw = ps.resolve_sweep(definition)
    out_dir = out or ps.default_out_dir(sw)
    n_groups = len(sw.groups()) * len(sw.cycles)
    typer.echo(
        f"sweep {sw.name}: {len(sw.weights)} weight triples x {n_groups} front(s), normalisation {sw.normalisation}, "
        f"into {out_dir}",
        err=True,
    )
    with _progress("sweep", "runs") as update:
        runner = ps.SweepRunner(
            sw,
            out_dir,
            jobs=jobs,
            backend=backend.value,
            scheduler=scheduler,
            progress=lambda done, total, eta, stage: update(done, total, note=stage),
            retry_failed=retry_failed,
            waiting=lambda message: typer.echo(message, err=True),
        )
        result = runner.run(refine=refine)
    _print_sweep(result, out_dir, prune)


def _print_sweep(result: Any, out_dir: Path, prune: bool) -> None:
    """The sweep's counts, its fronts' knees and its first failures (and the prune, when asked)."""
    meta = result.meta
    typer.echo(
        f"{meta['runs_ok']} ok, {meta['runs_failed']} failed of {meta['runs_total']} runs "
        f"({meta['runs_executed_this_call']} run now, {meta['runs_reused']} stored runs reused, "
        f"{meta['runs_ignored_other_code']} ignored as made by other code, {meta['runs_rerun_damaged']} re-run "
        f"because their files were damaged) in {meta['elapsed_s']:.1f} s"
    )
    if prune:
        typer.echo(f"pruned {ps.ResultsDir(out_dir).prune()} runs made by other code")
    for key, f in meta["fronts"].items():
        if f.get("front_size"):
            w = f["knee_weights"]
            typer.echo(
                f"front {key}: {f['front_size']} non-dominated, knee at weights {format_weights(*w)} "
                f"{f['objectives'][0]} {f['knee_J1']:.4g} {f['objectives'][1]} {f['knee_J2']:.4g} (RMS speed error "
                f"{f['knee_rms_speed_error_mps']:.3f} m/s, equivalent fuel {f['knee_fuel_equivalent_g']:.1f} g"
                f"{', audit: ' + f['knee_audit_flags'] if f['knee_audit_flags'] else ''}), "
                f"normalised hypervolume {f['hypervolume_normalised']:.4f}"
            )
    failed = result.table[result.table.status == "failed"]
    for _, row in failed.head(5).iterrows():
        typer.echo(f"failed {row.run_id} {format_weights(row.alpha1, row.alpha2, row.alpha3)}: {row.message}", err=True)
    typer.echo(f"wrote {out_dir / 'results.csv'}")


@app.command()
@domain_errors
def pareto(
    results_dir: Annotated[Path, typer.Argument(help="A sweep's results directory.")],
    objectives: Annotated[
        str,
        typer.Option(help="Comma-separated objective columns to minimise, e.g. rms_speed_error_mps,fuel_corrected_g."),
    ] = "J1,J2",
) -> None:
    """Print the non-dominated runs of a sweep (per group and cycle) and write front.csv."""

    cols = tuple(c.strip() for c in objectives.split(",") if c.strip())
    if not cols:
        raise ConfigError(f"objectives: give at least one column, got {objectives!r}")
    front = ps.pareto_front(ps.load_results(results_dir), cols)
    if front.empty:
        typer.echo("no successful run: the front is empty (see results.csv's status and message)", err=True)
    show = ["group", "cycle", "alpha1_nominal", "alpha2_nominal", "alpha3_nominal", *cols]
    show += [c for c in ("fuel_g", "fuel_corrected_g", "soc_final", "rms_speed_error_mps") if c not in cols]
    typer.echo(front[show].to_string(index=False, float_format=lambda x: f"{x:.5g}"))
    path = results_dir / "front.csv"
    write_with(path, lambda tmp: front.to_csv(tmp, index=False, float_format="%.10g"))
    typer.echo(f"wrote {path} ({len(front)} runs)")


TuneDirArg = Annotated[Path, typer.Argument(help="A sweep's results directory (its runs seed the search).")]
SubjectToOpt = Annotated[
    list[str] | None, typer.Option(help='Constraint "KPI<=VALUE" or "KPI>=VALUE" (repeat for several).')
]
TuneCyclesOpt = Annotated[str | None, typer.Option(help="Comma-separated cycles to hold it on [the group's].")]
AggregateOpt = Annotated[str, typer.Option(help="worst or mean of the KPI over the cycles.")]
TuneGroupOpt = Annotated[str | None, typer.Option(help="GROUP:CYCLE whose scenario is tuned [the first].")]
BudgetOpt = Annotated[int, typer.Option(help="Closed-loop runs the search may propose beyond the seeds.")]
JobsOpt = Annotated[int, typer.Option("--jobs", "-j", help="Parallel closed loops (-1: all cores).")]
SeedOpt = Annotated[int, typer.Option(help="Seed of the sampler.")]
SampleAggregateOpt = Annotated[
    str | None, typer.Option(help="A robust sweep's KPI over its samples: mean, cvar90 or worst [mean].")
]
"""The options ``tune`` and ``fit-schedule`` share (one declaration, one help text)."""


@app.command()
@domain_errors
def tune(
    results_dir: TuneDirArg,
    minimise: Annotated[str, typer.Option(help="KPI to minimise, e.g. fuel_equivalent_g.")],
    subject_to: SubjectToOpt = None,
    cycles: TuneCyclesOpt = None,
    aggregate: AggregateOpt = "worst",
    policy: Annotated[
        str, typer.Option(help="fixed (weights held) or schedule (logistic, Shen et al. 2018).")
    ] = "fixed",
    group: TuneGroupOpt = None,
    budget: BudgetOpt = 25,
    jobs: JobsOpt = -1,
    seed: SeedOpt = 0,
    sample_aggregate: SampleAggregateOpt = None,
) -> None:
    """Weights that minimise a KPI subject to KPI bounds (Optuna TPE through the sweep's runner); writes tune.json."""
    names = [c.strip() for c in cycles.split(",")] if cycles is not None else None
    with _progress("tune", "runs") as update:
        doc = ps.tune(
            results_dir,
            minimise=minimise,
            subject_to=subject_to or [],
            cycles=names,
            aggregate=aggregate,
            policy=policy,
            group=group,
            budget=budget,
            jobs=jobs,
            seed=seed,
            sample_aggregate=sample_aggregate,
            progress=lambda done, total, best: update(done, total, note=f"best {best:.5g}"),
        )
    w = doc["weights"]
    typer.echo(
        f"weights ({w[0]:.4g}, {w[1]:.4g}, {w[2]:.4g}): {doc['minimise']} {doc['objective']:.5g} "
        f"({doc['aggregate']} over {', '.join(doc['cycles'])}); binding: {doc['binding_constraint']}; "
        f"{doc['new_runs']} new runs, {doc['runs_evaluated']} evaluated; {doc['stopping_reason']}"
    )
    if "schedule" in doc:
        p, m = doc["schedule"], doc["control_fixed_mean"]
        typer.echo(
            f"schedule: k {p['steepness']:.4g}, e0 {p['midpoint']:.4g}, a1 in [{p['alpha1_low']:.3f}, "
            f"{p['alpha1_high']:.3f}], fuel share {p['fuel_share']:.3f} (the weights above are its mean); control "
            f"at the mean weights held fixed: {doc['minimise']} {m['objective']:.5g}"
        )
    typer.echo(f"wrote {results_dir / doc['file']}")


@app.command("fit-schedule")
@domain_errors
def fit_schedule(
    results_dir: TuneDirArg,
    minimise: Annotated[str, typer.Option(help="KPI to minimise.")] = "fuel_equivalent_g",
    subject_to: SubjectToOpt = None,
    cycles: TuneCyclesOpt = None,
    aggregate: AggregateOpt = "worst",
    group: TuneGroupOpt = None,
    budget: BudgetOpt = 25,
    jobs: JobsOpt = -1,
    seed: SeedOpt = 0,
    sample_aggregate: SampleAggregateOpt = None,
) -> None:
    """Alias of `tune --policy schedule`: a logistic weight schedule (Shen et al. 2018); writes tune_schedule.json.

    Without --subject-to it holds rms_speed_error_mps<=0.10."""
    tune(
        results_dir,
        minimise=minimise,
        subject_to=subject_to or ["rms_speed_error_mps<=0.10"],
        cycles=cycles,
        aggregate=aggregate,
        policy="schedule",
        group=group,
        budget=budget,
        jobs=jobs,
        seed=seed,
        sample_aggregate=sample_aggregate,
    )


@app.command()
@domain_errors
def baselines(
    results_dir: Annotated[Path, typer.Argument(help="A sweep's results directory.")],
) -> None:
    """DP optimum, thermostat and ECMS on the speed of each front's knee run; writes baselines.csv."""

    df = ps.run_baselines(results_dir)
    if df.empty:
        typer.echo("no front has a successful run whose speed the baselines could drive", err=True)
        raise typer.Exit(1)
    cols = ["controller", "cycle", "fuel_g", "fuel_corrected_g", "soc_final", "rms_speed_error_mps", "time_s"]
    typer.echo(df[cols].to_string(index=False, float_format=lambda x: f"{x:.5g}"))
    typer.echo(f"wrote {results_dir / 'baselines.csv'}")


@app.command("out-of-sample")
@domain_errors
def out_of_sample(
    results_dir: Annotated[Path, typer.Argument(help="A robust sweep's results directory.")],
    seed: Annotated[int, typer.Option(help="Seed of the fresh samples (not the sweep's own).")],
    samples: Annotated[int, typer.Option(help="Fresh samples per pick.")] = 16,
    sample_aggregate: Annotated[str, typer.Option(help="The robust pick on: mean, cvar90 or worst.")] = "mean",
    jobs: JobsOpt = -1,
) -> None:
    """Each group's pick on the sweep's samples and its nominal pick, run on fresh samples; writes out_of_sample.csv."""
    with _progress("fresh samples", "runs") as update:
        table = ps.out_of_sample(
            results_dir,
            seed=seed,
            samples=samples,
            how=sample_aggregate,
            jobs=jobs,
            progress=lambda done, total, eta, stage: update(done, total, note=stage),
        )
    cols = ["label", "role", "alpha1", "alpha2", "alpha3"] + [
        f"fresh_{k}_{how}" for k in ("fuel_equivalent_g", "rms_speed_error_mps") for how in ("mean", "cvar90", "worst")
    ]
    typer.echo(table[cols].to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    typer.echo(f"wrote {results_dir / 'out_of_sample.csv'}")


@app.command()
@domain_errors
def life(
    results_dir: Annotated[Path, typer.Argument(help="A sweep's results directory.")],
    jobs: JobsOpt = 1,
    run: Annotated[list[str] | None, typer.Option("--run", help="Only this run id (repeat for more).")] = None,
    bound: Annotated[
        bool, typer.Option("--bound/--no-bound", help="The DP's least fuel at each run's wear (life.csv).")
    ] = True,
    blast: Annotated[
        bool,
        typer.Option(
            "--blast/--no-blast",
            help="BLAST-Lite's capacity after years of each run's daily duty (ageing.csv; `make setup-life`).",
        ),
    ] = False,
) -> None:
    """What each run costs the battery's life: the DP's least fuel at its wear (a Lagrangian bound) in life.csv,
    and with --blast BLAST-Lite's capacity after years of its duty in ageing.csv (docs/battery-life.md)."""
    run_ids = tuple(run or ())
    if bound:
        df = ps.life_bounds(results_dir, jobs=jobs, run_ids=run_ids, progress=lambda m: typer.echo(m, err=True))
        cols = ["run_id", "cycle", "fuel_g", "battery_life_used_ppm", "dp_fuel_bound_at_wear_g", "fuel_above_bound_pct"]
        typer.echo(df[cols].to_string(index=False, float_format=lambda x: f"{x:.5g}"))
        failed = df.message.fillna("").astype(str) != ""
        if failed.any():
            typer.echo(f"not computed for {int(failed.sum())} run(s): {df.message[failed].iloc[0]}", err=True)
        typer.echo(f"wrote {results_dir / 'life.csv'}")
    if blast:
        ag = ps.life_ageing(results_dir, run_ids=run_ids, progress=lambda m: typer.echo(m, err=True))
        cols = ["run_id", "cycle", "blast_capacity_remaining_pct", "blast_calendar_loss_pct", "blast_cycling_loss_pct"]
        typer.echo(ag[cols].to_string(index=False, float_format=lambda x: f"{x:.5g}"))
        typer.echo(f"wrote {results_dir / 'ageing.csv'}")


@app.command("nlp-check")
@domain_errors
def nlp_check(
    scenario: ScenarioOpt = None,
    powertrain: PowertrainOpt = None,
    cycle: CycleOpt = None,
    weights: WeightsOpt = None,
    duration: DurationOpt = None,
    count: Annotated[int, typer.Option(help="Evenly spaced states of the run to check (launches are added).")] = 25,
    until: Annotated[
        int | None, typer.Option(help="Check only states within the first UNTIL seconds of the run [all of it].")
    ] = None,
    enumerate_patterns: Annotated[
        bool,
        typer.Option(
            "--enumerate/--no-enumerate",
            help="Where the engine may switch off: cost every on/off sequence of the horizon at the same states.",
        ),
    ] = True,
    seed: Annotated[
        int | None,
        typer.Option(
            help="Draw COUNT distinct states of the run at random with this seed (no launches added) instead."
        ),
    ] = None,
) -> None:
    """Check the convexified controller against IPOPT on the ORIGINAL nonconvex P2 (needs [nlp]); on maps one
    pattern of map cells at a time, with a search across the cells' edges."""
    import numpy as np

    sc = ps.build_scenario(scenario, cycle=cycle, weights=weights, duration_s=duration, powertrain=powertrain)
    times = ps.check_times(ps.prepare_cycle(sc).speed_mps, count, until, seed)
    typer.echo(f"checking {len(times)} states along {sc.cycle}", err=True)
    gaps = ps.gap_study(sc, times)
    timing = ps.warm_ipopt_times(sc, times)
    for g in gaps:
        grams = "" if np.isnan(g.gap_g) else f" ({g.gap_g:.2e} g)"
        gap = f"gap {g.relative_gap:9.2e}{grams}" if g.converged else "gap   stalled"
        source = "" if g.optimum_source == "ipopt" else f"  optimum from the {g.optimum_source}"
        pattern = f"  engine {g.engine_pattern}" if g.engine_pattern else ""
        typer.echo(
            f"t {g.t:5d} s  v {g.speed_mps:6.2f} m/s  {gap}{pattern}  "
            f"u {g.accel_applied:+.4f} (IPOPT {g.accel_optimal:+.4f}) m/s^2  "
            f"P_b {g.battery_applied_kw:+.4f} (IPOPT {g.battery_optimal_kw:+.4f}) kW  IPOPT: {g.status}"
            f" ({g.patterns} cell patterns){source}"
        )
    ours = np.median([t[1] for t in timing])
    ipopt = np.median([t[2] for t in timing])
    typer.echo(
        ps.gap_summary(gaps) + f"; step time median ours {1e3 * ours:.3f} ms, warm-started IPOPT "
        f"{1e3 * ipopt:.3f} ms ({ipopt / ours:.1f}x)"
    )
    moves = ps.move_summary(gaps)
    beyond = ", ".join(str(t) for t in moves.beyond) or "none"
    typer.echo(
        f"first moves within {moves.max_accel_mps2:.2e} m/s^2 and {moves.max_battery_kw:.2e} kW of the exact "
        f"optimum's at the {moves.states} converged states; beyond 1e-3 at {len(moves.beyond)} (t = {beyond})"
    )
    if enumerate_patterns:
        _print_patterns(sc, times)


def _print_patterns(sc, times: list[int]) -> None:
    """The on/off enumeration at ``times`` (nothing for an engine that cannot stop; a set without on/off terms is
    said in one line)."""
    try:
        checks = ps.pattern_study(sc, times)
    except ps.ConfigError as exc:
        typer.echo(f"on/off enumeration not done: {exc}", err=True)
        return
    if not checks:
        return
    for c in checks:
        typer.echo(
            f"t {c.t:5d} s  applied {c.applied_pattern}  best {c.best_pattern}  gap {c.gap:9.2e} "
            f"({c.gap_g:.3g} g)  {c.patterns} sequences, {c.infeasible} infeasible"
        )
    typer.echo(ps.pattern_summary(checks))


powertrain_app = typer.Typer(
    no_args_is_help=True, rich_markup_mode=None, help="Powertrain files: import a vehicle from another tool."
)
app.add_typer(powertrain_app, name="powertrain")


class Generating(StrEnum):
    fastsim = "fastsim"
    mirrored = "mirrored"


@powertrain_app.command("import-fastsim")
@domain_errors
def import_fastsim(
    vehicle: Annotated[str, typer.Argument(help="A FASTSim vehicle YAML, or fastsim:NAME (shipped in fastsim).")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Powertrain file to write [NAME.toml].")] = None,
    generator_efficiency: Annotated[float, typer.Option(help="Generator efficiency on the engine's shaft.")] = 0.95,
    pack_voltage_v: Annotated[float, typer.Option(help="Constant OCV of the pack [V].")] = 250.0,
    c_rate: Annotated[float, typer.Option(help="C-rate where the resistance gives FASTSim's efficiency.")] = 5.0,
    start_fuel_g: Annotated[float, typer.Option(help="Fuel of one engine start [g] (FASTSim has none).")] = 1.3,
    idle_fuel_w: Annotated[
        float | None, typer.Option(help="Engine fuel power at zero output [W] [FASTSim's pwr_idle_fuel_watts].")
    ] = None,
    generating: Annotated[Generating, typer.Option(help="Motor efficiency generating: FASTSim's rule or |P|.")] = (
        Generating.fastsim
    ),
    overwrite: Annotated[bool, typer.Option(help="Replace an existing --out file.")] = False,
) -> None:
    """Write a FASTSim hybrid as a series-hybrid powertrain file (every number with its FASTSim field)."""
    from pareto_shev.model.files.fastsim_import import FastsimImportOptions

    opts = FastsimImportOptions(
        generator_efficiency=generator_efficiency,
        pack_voltage_v=pack_voltage_v,
        c_rate=c_rate,
        start_fuel_g=start_fuel_g,
        generating=generating.value,
        idle_fuel_w=idle_fuel_w,
    )
    path, imported = ps.import_fastsim(vehicle, out, options=opts, overwrite=overwrite)
    if imported.warning:
        typer.echo(f"warning: {imported.warning}", err=True)
    typer.echo(str(path))


@app.command()
@domain_errors
def report(
    results_dir: Annotated[Path, typer.Argument(help="A sweep's results directory.")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Report directory [reports/NAME].")] = None,
    all_runs: Annotated[
        bool, typer.Option(help="Carry every run's Figures 3-5 (default: the front, the pick and the knee).")
    ] = False,
    sample_aggregate: Annotated[
        str | None,
        typer.Option(help="A robust sweep's fronts and answer on: mean, cvar90 or worst over its samples [mean]."),
    ] = None,
) -> None:
    """Write index.html and PNG figures for a sweep (works offline from file://)."""

    index = ps.build_report(
        results_dir, out or Path("reports") / results_dir.name, all_runs=all_runs, sample_aggregate=sample_aggregate
    )
    typer.echo(str(index.resolve()))


def main() -> None:  # pragma: no cover - entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
