"""Command-line interface (typer). Thin: it parses, calls the library, prints."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from pareto_shev.errors import ConfigError, ParetoShevError

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    help="Pareto front exploration and weight tuning of a multi-objective MPC for a series HEV.",
)

F = TypeVar("F", bound=Callable[..., Any])


@app.callback()
def _root() -> None:
    """Pareto front exploration and weight tuning of a multi-objective MPC for a series HEV."""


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

    return wrapper  # type: ignore[return-value]


ScenarioOpt = Annotated[
    Path | None, typer.Option("--scenario", "-s", help="Scenario TOML file overriding the paper's defaults.")
]
CycleOpt = Annotated[
    str | None, typer.Option("--cycle", "-c", help="Shipped cycle (udds, hwfet, us06, wltc3b) or a CSV path.")
]
WeightsOpt = Annotated[str | None, typer.Option("--weights", "-w", help="Weights a1,a2,a3 (normalised to sum 1).")]
DurationOpt = Annotated[
    float | None, typer.Option("--duration", help="Simulate only the first DURATION seconds of the cycle.")
]


def _progress_printer(label: str) -> Callable[[int, int], None]:
    state = {"last": -1}
    interactive = sys.stderr.isatty()

    def report(done: int, total: int) -> None:
        pct = int(100 * done / max(total, 1))
        if pct == state["last"] or (not interactive and pct % 10 and done != total):
            return
        state["last"] = pct
        end = "\n" if done == total or not interactive else "\r"
        typer.echo(f"{label}: step {done}/{total} ({pct}%)", err=True, nl=False)
        typer.echo(end, err=True, nl=False)

    return report


@app.command()
@domain_errors
def run(
    scenario: ScenarioOpt = None,
    cycle: CycleOpt = None,
    weights: WeightsOpt = None,
    duration: DurationOpt = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path("reports/run"),
    figures: Annotated[bool, typer.Option(help="Write the paper's Figures 3-5 as PNG.")] = True,
) -> None:
    """Run the closed loop once (one weight triple) and write trajectory.csv, summary.json and figures."""
    from pareto_shev.api import build_scenario
    from pareto_shev.closed_loop import simulate
    from pareto_shev.figures import write_run_figures
    from pareto_shev.run_io import write_run

    sc = build_scenario(scenario, cycle=cycle, weights=weights, duration_s=duration)
    w = sc.weights
    typer.echo(
        f"running {sc.cycle} with weights ({w.alpha1:.3f}, {w.alpha2:.3f}, {w.alpha3:.3f}), "
        f"N = {sc.controller.horizon_steps}, dt = {sc.controller.dt_s} s",
        err=True,
    )
    result = simulate(sc, progress=_progress_printer("closed loop"))
    paths = write_run(result, out)
    if figures:
        write_run_figures(result.trajectory, sc, out)
    s = result.summary
    typer.echo(
        f"J1 = J_m = {s['J_m']:.4g}  J2 = J_f + J_b = {s['J2']:.4g}  (J_f {s['J_f']:.4g}, J_b {s['J_b']:.4g})\n"
        f"fuel {s['fuel_g']:.2f} g, final SOC {s['soc_final']:.4f}, max |I_b| {s['max_abs_current_a']:.1f} A, "
        f"RMS speed error {s['rms_speed_error_mps']:.3f} m/s, fallbacks {s['fallbacks']}, "
        f"{s['wall_time_s']:.2f} s"
    )
    typer.echo(f"wrote {paths['trajectory'].parent}")
    if result.summary["status"] != "ok":
        _fail(result.summary["message"], 1)


def main() -> None:  # pragma: no cover - entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
