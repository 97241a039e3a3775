from __future__ import annotations

import html
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from pareto_shev.analysis.fronts import pareto_front
from pareto_shev.cli import app
from pareto_shev.config.weights import format_weights
from pareto_shev.report.html_report import build_report
from pareto_shev.studies.sweep import SweepRunner
from pareto_shev.studies.sweep_definition import sweep_from_dict

TINY = {"name": "tiny", "cycles": ["udds"], "duration_s": 40, "weights": {"source": "lattice", "step": 0.5}}
SECTIONS = ("answer", "flagged", "study", "front", "weights", "objectives", "runs", "table", "provenance")


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.ids, self.rows = [], set(), 0
        self._in_front = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a["src"])
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "table" and a.get("id") == "front":
            self._in_front = True
        if tag == "tr" and self._in_front:
            self.rows += 1

    def handle_endtag(self, tag):
        if tag == "table":
            self._in_front = False


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    SweepRunner(sweep_from_dict(TINY), out, jobs=1).run()
    return out


def test_report_sections_images_and_table(sweep_dir, tmp_path):
    index = build_report(sweep_dir, tmp_path / "rep")
    parser = _Collect()
    parser.feed(index.read_text())
    assert set(SECTIONS) <= parser.ids
    assert parser.imgs, "no images"
    for src in parser.imgs:
        assert not re.match(r"^[a-z]+://", src), "images must be local files"
        assert (index.parent / src).stat().st_size > 5000
    table = pd.read_csv(sweep_dir / "results.csv")
    assert parser.rows - 1 == len(pareto_front(table))
    text = index.read_text()
    assert 'id="answer_0"' in text and "knee of P1 (J1, J2)" in text and "All 6 runs succeeded" in text
    from pareto_shev.report.answer import pick_row
    from pareto_shev.report.sweep_figures import front_views as _views
    from pareto_shev.studies.results_dir import ResultsDir

    rd = ResultsDir(sweep_dir)
    (view,) = _views(rd.load_results(), rd.group_labels())
    assert ("Pick (" in text) == (pick_row(view) is not None)  # the report says what the answer rule finds
    assert ("there is no pick" in text) == (pick_row(view) is None)
    # the answer table comes first: before the interactive front, the figures and the front table
    assert text.index('id="answer_0"') < text.index('id="interactive"') < text.index('id="front"')


def test_report_gives_the_picks_battery_life_and_a_fuel_life_plane(sweep_dir, tmp_path):
    from pareto_shev.report.answer import pick_row
    from pareto_shev.report.sweep_figures import front_views as _views
    from pareto_shev.studies.results_dir import ResultsDir

    text = build_report(sweep_dir, tmp_path / "rep").read_text()
    assert 'id="life"' in text and (tmp_path / "rep" / "life.png").stat().st_size > 5000
    rd = ResultsDir(sweep_dir)
    (view,) = _views(rd.load_results(), rd.group_labels())
    pick = pick_row(view)
    if pick is not None:
        assert f"Its battery uses {pick.battery_life_used_ppm:.1f} ppm of the pack's cycle life" in html.unescape(text)
        assert f"last {pick.battery_life_km:,.0f} km of this cycle" in text


def test_report_with_failed_runs(tmp_path, monkeypatch):
    import pareto_shev.studies.runner as cl
    from pareto_shev.errors import SolverError

    real = cl.run

    def flaky(case, **kwargs):  # the worker hands run its resolved case
        if case.scenario.weights.alpha3 == 1.0:
            raise SolverError("synthetic failure")
        return real(case, **kwargs)

    monkeypatch.setattr(cl, "run", flaky)
    SweepRunner(sweep_from_dict(TINY), tmp_path / "s", jobs=1).run()
    index = build_report(tmp_path / "s", tmp_path / "rep")
    text = index.read_text()
    assert "1 of 6 runs failed" in text and "synthetic failure" in text


def test_cli_report(sweep_dir, tmp_path):
    res = CliRunner().invoke(app, ["report", str(sweep_dir), "--out", str(tmp_path / "r")])
    assert res.exit_code == 0, res.output
    assert res.output.strip().endswith("index.html")
    bad = CliRunner().invoke(app, ["report", str(tmp_path / "nothing")])
    assert bad.exit_code == 2 and "results.csv" in bad.output


def _dump_dom(browser: str, page: Path, profile: Path, budget_ms: int) -> str:
    """The DOM of ``page`` after ``budget_ms`` of virtual time in headless Chromium."""
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", f"--user-data-dir={profile}"]
    return subprocess.run(
        [browser, *flags, f"--virtual-time-budget={budget_ms}", "--dump-dom", page.as_uri()],
        capture_output=True,
        text=True,
        timeout=180,
    ).stdout


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


_PROBE_HEAD = (
    "<script>window.__errors = [];"
    "window.addEventListener('error', function (e) { window.__errors.push(String(e.message || e.type)); }, true);"
    "window.addEventListener('unhandledrejection', function (e) { window.__errors.push('rejection'); });"
    "(function () { var orig = console.error; console.error = function () {"
    " window.__errors.push(Array.from(arguments).join(' ')); orig.apply(console, arguments); }; })();</script>"
)
_PROBE_BODY = (
    "<script>window.addEventListener('load', function () { setTimeout(function () {"
    "var imgs = Array.from(document.images);"
    "var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); }).length;"
    "var t = document.getElementById('answer_0');"
    "var row = t ? Array.from(t.querySelectorAll('tbody tr')[0].cells).map(function (c) {"
    " return c.textContent.trim(); }).join('|') : 'NONE';"
    "var top = t ? Math.round(t.getBoundingClientRect().top) : -1;"
    "document.title = 'IMAGES ' + imgs.length + ' BAD ' + bad + ' ERRORS ' + window.__errors.length"
    " + ' TOP ' + top + ' HEIGHT ' + window.innerHeight + ' ROW ' + row + ' END';"
    "}, 500); });</script>"
)
_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1280,800",
    "--enable-logging=stderr",
    "--v=0",
]


def _probe(browser: str, page: Path, profile: Path, query: str = "") -> tuple[re.Match, str]:
    """Load ``page`` (a copy with the probe scripts) in headless Chromium; the probe's title and the log."""
    probe = page.parent / ("probe_" + page.name)
    html = page.read_text().replace("<head>", "<head>" + _PROBE_HEAD, 1).replace("</body>", _PROBE_BODY + "</body>")
    probe.write_text(html)
    dom = subprocess.run(
        [
            browser,
            *_FLAGS,
            f"--user-data-dir={profile}",
            "--virtual-time-budget=8000",
            "--dump-dom",
            probe.as_uri() + query,
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    m = re.search(
        r"<title>IMAGES (\d+) BAD (\d+) ERRORS (\d+) TOP (-?\d+) HEIGHT (\d+) ROW (.*?) END</title>", dom.stdout, re.S
    )
    assert m, dom.stderr[-2000:]
    return m, dom.stderr


def _console_errors(log: str) -> list[str]:
    """Chromium's log lines for the page's console errors and uncaught exceptions."""
    return [line for line in log.splitlines() if "CONSOLE" in line and ("Uncaught" in line or "Error" in line)]


def test_report_renders_in_headless_chromium(sweep_dir, tmp_path):
    """The page opens in headless Chromium with no console error, every image decodes, and the answer
    table is on the first screen and holds the pick the results table gives by the report's rule."""
    browser = _chromium()
    if browser is None:
        pytest.skip("SKIPPED: Chromium is not installed (apt-get install chromium); the browser check did not run")
    index = build_report(sweep_dir, tmp_path / "rep")
    m, log = _probe(browser, index, tmp_path / "profile")
    images, bad, errors, top, height, row = int(m[1]), int(m[2]), int(m[3]), int(m[4]), int(m[5]), m[6]
    assert images > 5 and bad == 0
    assert errors == 0 and not _console_errors(log), _console_errors(log)
    assert 0 <= top < height, f"the answer table starts at {top} px, below the first screen ({height} px)"
    table = pd.read_csv(sweep_dir / "results.csv")
    ok = table[(table.status == "ok") & table.is_admissible]
    pool = ok[(ok.rms_speed_error_mps <= ok.rms_speed_error_mps.min() + 0.10) & ok.audit_flags.isna()]
    pick = pool.sort_values("fuel_equivalent_g").iloc[0]
    cells = row.split("|")
    assert cells[0] == "pick" and cells[-1] == pick.run_id
    assert cells[1] == format_weights(pick.alpha1_nominal, pick.alpha2_nominal, pick.alpha3_nominal)
    assert float(cells[2]) == pytest.approx(pick.rms_speed_error_mps, abs=5e-4)  # shown to 1 mm/s (DISPLAY_DIGITS)
    # the run viewer draws the pick from its compact data, also without a console error
    viewer = index.parent / "run.html"
    m, log = _probe(browser, viewer, tmp_path / "profile2", f"?run={pick.run_id}")
    assert int(m[3]) == 0 and not _console_errors(log), _console_errors(log)
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            browser,
            *_FLAGS,
            f"--user-data-dir={tmp_path / 'profile3'}",
            "--window-size=1200,2400",
            f"--screenshot={shot}",
            index.as_uri(),
        ],
        capture_output=True,
        timeout=120,
    )
    from matplotlib.image import imread

    img = imread(shot)
    assert img.shape[0] > 1000 and img[..., :3].std() > 0.05, "the screenshot is blank"


def test_readme_main_command_is_sweep_then_report():
    makefile = (Path(__file__).resolve().parents[2] / "Makefile").read_text()
    demo = makefile.split("demo:")[1].split("\n\n")[0]
    assert "pareto-shev sweep" in demo and "pareto-shev report" in demo


HOSTILE = "<img src=x onerror=document.title=42>"


def test_hostile_text_reaches_the_page_as_text(tmp_path, monkeypatch):
    """Sweep name, cycle file name, a run's failure message: rendered as text, never as markup."""
    import pareto_shev.studies.runner as runner
    from pareto_shev.errors import SolverError

    cycle = tmp_path / f"c{HOSTILE}.csv"
    udds = pd.read_csv(Path(__file__).resolve().parents[2] / "pareto_shev/model/cycle_data/udds.csv")
    udds.iloc[:41].to_csv(cycle, index=False)
    real = runner.run

    def flaky(scenario, **kwargs):
        if scenario.weights.as_tuple() == (0.5, 0.5, 0.0):
            raise SolverError(f"synthetic {HOSTILE} failure")
        return real(scenario, **kwargs)

    monkeypatch.setattr(runner, "run", flaky)
    definition = {**TINY, "name": "n<b>bold<i>", "cycles": [str(cycle)]}  # names have no spaces or slashes
    out = tmp_path / "sweep"
    SweepRunner(sweep_from_dict(definition), out, jobs=1).run()
    index = build_report(out, tmp_path / "rep")
    page = index.read_text()
    assert "<img src=x" not in page and "<b>bold" not in page
    assert "n&lt;b&gt;bold&lt;i&gt;" in page
    assert page.count("&lt;img src=x onerror=document.title=42&gt;") >= 3  # cycle label (several places), message
    browser = _chromium()
    if browser is None:
        pytest.skip("SKIPPED: Chromium is not installed; the escaped text was checked in the HTML only")
    dom = _dump_dom(browser, index, tmp_path / "p", 3000)
    title = re.search(r"<title>(.*?)</title>", dom, re.S).group(1)
    assert title == "pareto-shev report: n&lt;b&gt;bold&lt;i&gt;"  # an executed onerror would have set it to 42
    assert HOSTILE.replace("<", "&lt;").replace(">", "&gt;") in dom and '<img src="x"' not in dom


def test_report_says_when_the_knee_games_its_objective(tmp_path):
    """On 300 s of UDDS the paper's knee region brakes and re-accelerates at cruise (t = 236..262 s)."""
    triples = [[0.9, 0, 0.1], [0.1, 0, 0.9], [0.05, 0, 0.95], [0.03, 0, 0.97]]
    weights = {"source": "list", "triples": triples}
    definition = {"name": "gaming", "cycles": ["udds"], "duration_s": 300, "weights": weights}
    out = tmp_path / "sweep"
    res = SweepRunner(sweep_from_dict(definition), out, jobs=1).run()
    knee = res.meta["fronts"]["0:udds"]
    assert knee["knee_weights"] == [0.05, 0.0, 0.95] and "reversals" in knee["knee_audit_flags"]
    reference = res.meta["cycle_energy"]["0:udds"]
    assert 0 < reference["fuel_charge_sustaining_g"] and reference["price_g_per_soc"] > 0
    ok = res.table[res.table.status == "ok"]
    loss = ok.fuel_equivalent_g - ok.dp_fuel_charge_sustaining_g
    assert (loss > -0.01 * ok.fuel_equivalent_g).all()  # no run beats the DP by more than its resolution
    # the drivable cycle asks at least as much as the smoother traces the controllers drive, within 2 %
    assert (ok.dp_fuel_charge_sustaining_g > 0.98 * reference["fuel_charge_sustaining_g"]).all()
    text = build_report(out, tmp_path / "rep").read_text()
    assert 'id="fuel_split"' in text
    assert "The knee is flagged (" in text and "do not take it" in text
    # the pick, found here from the table by the report's stated rule: least equivalent fuel among the
    # admissible runs with no audit flag that track within 0.1 m/s RMS of the group's best
    table = pd.read_csv(out / "results.csv")
    admissible = table[(table.status == "ok") & table.is_admissible]
    bound = admissible.rms_speed_error_mps.min() + 0.10
    pool = admissible[(admissible.rms_speed_error_mps <= bound) & admissible.audit_flags.isna()]
    pick = pool.sort_values("fuel_equivalent_g").iloc[0]
    expected = format_weights(pick.alpha1_nominal, pick.alpha2_nominal, pick.alpha3_nominal)
    assert f"Pick {expected}:" in text and f"(RMS &lt;= {bound:.3f} m/s)" in text


def test_interactive_front_renders_one_marker_per_run(sweep_dir, tmp_path):
    browser = _chromium()
    index = build_report(sweep_dir, tmp_path / "rep")
    table = pd.read_csv(sweep_dir / "results.csv")
    ok = table[table.status == "ok"]
    page = index.read_text()
    assert 'src="plotly.min.js"' in page and "cdn.plot.ly" not in page and "https://" not in page.split("<body")[0]
    carried = set(table[table.is_nondominated].run_id)  # the front's runs (and the pick and knee) are carried
    assert carried and all((index.parent / "runs" / f"{r}.js").is_file() for r in carried)
    assert 'src="plotly.min.js"' in (index.parent / "run.html").read_text()
    if browser is None:
        pytest.skip("SKIPPED: Chromium is not installed; the page's files were checked, not its rendering")
    dom = _dump_dom(browser, index, tmp_path / "p", 10000)
    section = dom[dom.index('id="interactive"') : dom.index('id="front"')]
    assert len(re.findall(r'<path class="point[ "]', section)) == len(ok), "one plotly marker per successful run"
