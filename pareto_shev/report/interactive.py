"""The interactive front (plotly, offline): hover a run for its weights and KPIs, click it for its
Figures 3 to 5 (``report.run_viewer``). The page loads ``plotly.min.js`` from beside it (the bundle plotly ships), so it
works from ``file://`` with nothing fetched; the PNG figures stay for print.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import plotly.io as pio
from plotly.offline import get_plotlyjs

from pareto_shev.files import write_text
from pareto_shev.report.sweep_figures import AXIS_LABELS, FrontView

HOVER = (
    "weights (%{customdata[1]}, %{customdata[2]}, %{customdata[3]})<br>"
    "J1 %{customdata[4]:.5g}, J2 %{customdata[5]:.5g}<br>"
    "RMS speed error %{customdata[6]:.3f} m/s<br>"
    "fuel %{customdata[7]:.1f} g, equivalent fuel %{customdata[8]:.1f} g<br>"
    "final SOC %{customdata[9]:.3f}<br>"
    "audit: %{customdata[10]}<br>run %{customdata[0]} (click: Figures 3-5)<extra>%{fullData.name}</extra>"
)
CUSTOM = (
    "run_id",
    "alpha1_nominal",
    "alpha2_nominal",
    "alpha3_nominal",
    "J1",
    "J2",
    "rms_speed_error_mps",
    "fuel_g",
    "fuel_equivalent_g",
    "soc_final",
    "audit_flags",
)
CLICK = (
    "var plot = document.getElementById('{plot_id}');"
    "plot.on('plotly_click', function (e) {{ window.location.href = 'run.html?run=' + e.points[0].customdata[0]; }});"
)


def write_plotlyjs(out_dir: Path) -> Path:
    """plotly's bundled plotly.min.js beside the pages (written once)."""
    path = out_dir / "plotly.min.js"
    if not path.exists():
        write_text(path, get_plotlyjs())
    return path


def _custom(rows: pd.DataFrame) -> np.ndarray:
    data = rows.reindex(columns=list(CUSTOM)).copy()
    data["audit_flags"] = data["audit_flags"].fillna("").astype(str).replace("", "clean")
    for c in ("alpha1_nominal", "alpha2_nominal", "alpha3_nominal"):
        data[c] = data[c].map(lambda v: f"{v:.3g}")
    return data.to_numpy(dtype=object)


def front_div(g: FrontView, div_id: str) -> str:
    """One group's runs: front, other admissible runs, flagged runs and inadmissible runs, each a trace."""
    x, y = g.objectives
    rows = g.rows[g.rows.status == "ok"]
    admissible = rows.get("is_admissible", pd.Series(True, index=rows.index)).fillna(False).astype(bool)
    flagged = rows.get("audit_flags", pd.Series("", index=rows.index)).fillna("").astype(str) != ""
    front = rows.get("is_nondominated", pd.Series(False, index=rows.index)).fillna(False).astype(bool)
    groups = (
        ("non-dominated", front, {"color": "#1f77b4", "size": 10, "symbol": "circle"}),
        ("admissible, dominated", admissible & ~front & ~flagged, {"color": "#999999", "size": 7}),
        ("admissible, audit flags", admissible & ~front & flagged, {"color": "#ff7f0e", "size": 9, "symbol": "x"}),
        ("inadmissible (does not drive)", ~admissible, {"color": "#bbbbbb", "size": 7, "symbol": "circle-open"}),
    )
    fig = go.Figure()
    for name, mask, marker in groups:
        sub = rows[mask]
        if sub.empty:
            continue
        fig.add_trace(
            go.Scatter(
                x=sub[x],
                y=sub[y],
                mode="markers",
                name=name,
                marker=marker,
                customdata=_custom(sub),
                hovertemplate=HOVER,
            )
        )
    log_x = (rows[x] > 0).all() and rows[x].max() / max(rows[x].min(), 1e-12) > 50
    fig.update_layout(
        title=html.escape(f"Front of P1, {g.label}"),
        xaxis_title=AXIS_LABELS.get(x, x),
        yaxis_title=AXIS_LABELS.get(y, y),
        xaxis_type="log" if log_x else "linear",
        height=520,
        legend={"orientation": "h", "y": -0.2},
    )
    return pio.to_html(
        fig, include_plotlyjs=False, full_html=False, div_id=div_id, post_script=CLICK.format(plot_id=div_id)
    )
