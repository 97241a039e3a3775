"""One page that draws any run of the report from compact data: ``run.html?run=RUN_ID``.

Each run the report carries has ``runs/RUN_ID.js``: its series at 1 Hz, each quantised to 16 bits over
its own range (a resolution of 1/65534 of the range: far below a pixel) and base64-encoded, assigned to
``window.RUN`` (a script file, not JSON, so that the page works from ``file://``
where browsers refuse to fetch). The viewer loads the one asked for and draws the paper's Figures 3 to
5 with plotly. By default the report carries the runs that matter (the front, the pick, the knee);
``all_runs`` carries every run.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pandas as pd

from pareto_shev.files import write_text

REFERENCE = (("ref_position_m", "reference distance", 1, 0.001), ("ref_speed_mps", "reference speed", 2, 1.0))
"""The reference, the same for every run of a group: stored once per group (``runs/reference_N.js``)."""
SERIES = (
    ("position_m", "distance", 1, 0.001),
    ("speed_mps", "speed", 2, 1.0),
    ("power_request_kw", "P_r", 3, 1.0),
    ("battery_power_kw", "P_b", 3, 1.0),
    ("engine_power_kw", "P_e", 3, 1.0),
    ("brake_power_kw", "friction", 3, 1.0),
    ("soc", "SOC", 4, 1.0),
    ("fuel_rate_gps", "fuel rate", 5, 1.0),
)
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
  var ref = document.createElement("script");
  ref.src = "runs/" + window.RUN.reference + ".js";
  ref.onload = draw;
  document.body.appendChild(ref);
};
function draw() {
  var r = window.RUN;
  r.series = window.REFERENCE.series.concat(r.series);
  document.getElementById("title").textContent = r.title;
  var time = []; for (var k = 0; k < r.n; k++) { time.push(k * r.dt); }
  r.series.forEach(function (x) {
    var raw = atob(x.b64), q = new Int16Array(raw.length / 2), bytes = new Uint8Array(raw.length);
    for (var k = 0; k < raw.length; k++) { bytes[k] = raw.charCodeAt(k); }
    q = new Int16Array(bytes.buffer);
    x.values = Array.from(q, function (v) { return v === -32768 ? null : x.offset + x.scale * v; });
  });
  r.time = time;
  var axes = ["distance [km]", "speed [m/s]", "power [kW]", "SOC [-]", "fuel rate [g/s]"];
  var traces = r.series.map(function (x) {
    return {x: r.time, y: x.values, name: x.name, mode: "lines", line: {width: 1}, xaxis: "x",
            yaxis: "y" + (x.row > 1 ? x.row : "")};
  });
  var layout = {grid: {rows: 5, columns: 1, pattern: "coupled"}, height: 1100, xaxis: {title: "time [s]"}};
  axes.forEach(function (a, i) { layout["yaxis" + (i ? i + 1 : "")] = {title: a}; });
  if (r.engine_on) {  // an engine that can stop: its running periods as a band over every panel
    layout.shapes = r.engine_on.map(function (p) {
      return {type: "rect", xref: "x", yref: "paper", x0: p[0], x1: p[1], y0: 0, y1: 1, layer: "below",
              fillcolor: "rgba(255, 160, 0, 0.13)", line: {width: 0}};
    });
    document.getElementById("title").textContent += " (shaded: engine on)";
  }
  Plotly.newPlot("plot", traces, layout);
}
s.onerror = function () {
  document.getElementById("title").textContent = "Run " + id + " is not in this report (it carries the front, " +
    "the pick and the knee; pareto-shev report --all-runs carries every run).";
};
document.body.appendChild(s);
</script></body></html>
"""


def quantised(values: np.ndarray) -> dict[str, float | str]:
    """``values`` as int16 over their range (NaN as -32768), little-endian, base64: offset + scale * q."""
    finite = values[np.isfinite(values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 0.0)
    scale = (hi - lo) / 65534.0 if hi > lo else 1.0
    mid = 0.5 * (lo + hi)
    q = np.where(np.isfinite(values), np.round((np.nan_to_num(values) - mid) / scale), -32768).astype("<i2")
    return {"offset": mid, "scale": scale, "b64": base64.b64encode(q.tobytes()).decode()}


def _series(traj: pd.DataFrame, spec: tuple) -> list[dict]:
    return [
        {"name": name, "row": row, **quantised(traj[col].to_numpy(float) * scale)}
        for col, name, row, scale in spec
        if col in traj
    ]


def _script(path: Path, variable: str, doc: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, f"window.{variable} = " + json.dumps(doc, separators=(",", ":")) + ";\n")
    return path


def write_run_data(traj: pd.DataFrame, run_id: str, title: str, out_dir: Path, reference: str) -> Path:
    """``runs/RUN_ID.js`` for the viewer; ``reference`` names its group's reference file (:func:`write_reference`)."""
    t = traj.time_s.to_numpy(float)
    doc = {
        "title": title,
        "n": int(t.size),
        "dt": float(t[1] - t[0]) if t.size > 1 else 1.0,
        "reference": reference,
        "series": _series(traj, SERIES),
    }
    periods = engine_on_periods(traj)
    if periods is not None:
        doc["engine_on"] = periods
    return _script(out_dir / "runs" / f"{run_id}.js", "RUN", doc)


def engine_on_periods(traj: pd.DataFrame) -> list[list[float]] | None:
    """[start, end] [s] of each period the engine ran, or None where it never stopped (an always-on engine, or a
    trajectory without the column): then there is no band to draw."""
    if "engine_on" not in traj:
        return None
    on = traj["engine_on"].iloc[:-1].fillna(False).to_numpy(bool)
    if on.all():
        return None
    t = traj.time_s.to_numpy(float)
    edges = np.flatnonzero(np.diff(np.concatenate(([False], on, [False])).astype(int)))
    return [[float(t[a]), float(t[b])] for a, b in zip(edges[::2], edges[1::2])]


def write_reference(traj: pd.DataFrame, name: str, out_dir: Path) -> Path:
    """``runs/NAME.js``: a group's reference distance and speed (any of its runs' trajectory holds them)."""
    return _script(out_dir / "runs" / f"{name}.js", "REFERENCE", {"series": _series(traj, REFERENCE)})


def write_viewer(out_dir: Path) -> Path:
    path = out_dir / "run.html"
    write_text(path, VIEWER)
    return path
