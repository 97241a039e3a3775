"""One page that draws any run of the report from compact data: ``run.html?run=RUN_ID``.

Each run the report carries has ``runs/RUN_ID.js``: its series at 1 Hz rounded to four significant
digits, assigned to ``window.RUN`` (a script file, not JSON, so that the page works from ``file://``
where browsers refuse to fetch). The viewer loads the one asked for and draws the paper's Figures 3 to
5 with plotly. By default the report carries the runs that matter (the front, the pick, the knee);
``all_runs`` carries every run.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
import pandas as pd

SERIES = (
    ("ref_position_m", "reference distance", 1, 0.001), ("position_m", "distance", 1, 0.001),
    ("ref_speed_mps", "reference speed", 2, 1.0), ("speed_mps", "speed", 2, 1.0),
    ("power_request_kw", "P_r", 3, 1.0), ("battery_power_kw", "P_b", 3, 1.0), ("engine_power_kw", "P_e", 3, 1.0),
    ("brake_power_kw", "friction", 3, 1.0), ("soc", "SOC", 4, 1.0), ("fuel_rate_gps", "fuel rate", 5, 1.0),
)  # fmt: skip
"""(column, name, subplot row, scale): distance in km."""

VIEWER = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>pareto-shev run</title>
<style>body { font-family: system-ui, sans-serif; margin: 1em 2em; color: #222; } #plot { height: 1100px; }</style>
<script src="plotly.min.js"></script></head>
<body><p><a href="index.html">back to the report</a></p><h1 id="title">run</h1><div id="plot"></div>
<script>
var id = new URLSearchParams(window.location.search).get("run") || "";
var s = document.createElement("script");
s.src = "runs/" + encodeURIComponent(id) + ".js";
s.onload = function () {
  var r = window.RUN;
  document.getElementById("title").textContent = r.title;
  var axes = ["distance [km]", "speed [m/s]", "power [kW]", "SOC [-]", "fuel rate [g/s]"];
  var traces = r.series.map(function (x) {
    return {x: r.time, y: x.values, name: x.name, mode: "lines", line: {width: 1}, xaxis: "x",
            yaxis: "y" + (x.row > 1 ? x.row : "")};
  });
  var layout = {grid: {rows: 5, columns: 1, pattern: "coupled"}, height: 1100, xaxis: {title: "time [s]"}};
  axes.forEach(function (a, i) { layout["yaxis" + (i ? i + 1 : "")] = {title: a}; });
  Plotly.newPlot("plot", traces, layout);
};
s.onerror = function () {
  document.getElementById("title").textContent = "Run " + id + " is not in this report (it carries the front, " +
    "the pick and the knee; pareto-shev report --all-runs carries every run).";
};
document.body.appendChild(s);
</script></body></html>
"""


def _rounded(values: np.ndarray) -> list[float | None]:
    out = []
    for v in values:
        out.append(None if not np.isfinite(v) else float(f"{v:.4g}"))
    return out


def write_run_data(traj: pd.DataFrame, run_id: str, title: str, out_dir: Path) -> Path:
    """``runs/RUN_ID.js`` for the viewer."""
    doc = {
        "title": title,
        "time": _rounded(traj.time_s.to_numpy(float)),
        "series": [{"name": name, "row": row, "values": _rounded(traj[col].to_numpy(float) * scale)}
                   for col, name, row, scale in SERIES if col in traj],  # fmt: skip
    }
    path = out_dir / "runs" / f"{run_id}.js"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("window.RUN = " + json.dumps(doc, separators=(",", ":")) + ";\n")
    return path


def write_viewer(out_dir: Path) -> Path:
    path = out_dir / "run.html"
    path.write_text(VIEWER)
    return path


def viewer_link(run_id: str) -> str:
    return f"run.html?run={html.escape(run_id)}"
