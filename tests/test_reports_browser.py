"""The HTML reports in a real browser (headless Chromium): no JavaScript error, every interactive
plot rendered with a non-zero size, offline (plotly.js is inside the file). Skipped, with the
reason, where no Chromium is installed (.ci/run installs Debian's `chromium` when it can)."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

CHROMIUM = next(
    (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
    None,
)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium on this machine (apt-get install chromium)"
)

# Injected into a copy of the page: collect errors (uncaught exceptions and console.error) from the
# first script on, and after load report the plot containers, their sizes and drawn SVG paths.
_HEAD = (
    "<script>window.__errors=[];window.addEventListener('error',e=>window.__errors.push(String(e.message)));"
    "const __ce=console.error;console.error=(...a)=>{window.__errors.push(a.join(' '));__ce(...a)};</script>"
)
_TAIL = (
    "<script>window.addEventListener('load',()=>setTimeout(()=>{"
    "const d=[...document.querySelectorAll('.js-plotly-plot')];"
    "const info=d.map(x=>{const b=x.getBoundingClientRect();return [x.id,b.width,b.height,"
    "x.querySelectorAll('svg.main-svg path').length]});"
    "const p=document.createElement('pre');p.id='probe';"
    "p.textContent=JSON.stringify({plots:info,errors:window.__errors});document.body.appendChild(p);},500));"
    "</script>"
)


def _probe(page: Path, tmp_path: Path) -> dict:
    html = page.read_text(encoding="utf-8")
    assert "<head>" in html and "</body>" in html
    copy = tmp_path / f"probe-{page.name}"
    copy.write_text(
        html.replace("<head>", "<head>" + _HEAD, 1).replace("</body>", _TAIL + "</body>", 1),
        encoding="utf-8",
    )
    r = subprocess.run(
        [
            CHROMIUM,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--window-size=1200,3000",
            "--virtual-time-budget=10000",
            "--dump-dom",
            copy.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    m = re.search(r'<pre id="probe">(.*?)</pre>', r.stdout, re.S)
    assert m, f"the page did not finish loading in Chromium: {r.stderr[-1500:]}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def _assert_rendered(found: dict, ids: set[str]) -> None:
    assert found["errors"] == [], found["errors"]
    shown = {pid: (w, h, paths) for pid, w, h, paths in found["plots"]}
    assert set(shown) == ids, shown
    for pid, (w, h, paths) in shown.items():
        assert w > 100 and h > 100 and paths > 5, (pid, w, h, paths)


def test_the_probe_sees_a_javascript_error(tmp_path):
    page = tmp_path / "broken.html"
    page.write_text(
        "<!DOCTYPE html><html><head></head><body><script>notAFunction();</script></body></html>"
    )
    found = _probe(page, tmp_path)
    assert found["errors"] and "notAFunction" in found["errors"][0]


def test_pareto_report_renders_without_errors(saved_study, tmp_path):
    out, _ = saved_study
    html = (out / "report.html").read_text(encoding="utf-8")
    assert (
        "<script src=" not in html and "<link " not in html
    )  # offline: plotly.js is inside, nothing to fetch
    _assert_rendered(_probe(out / "report.html", tmp_path), {"pareto-front", "trajectories-rt"})


def test_sweep_report_renders_without_errors(tmp_path, capsys):
    from test_sweep import THREE_LE

    from tradespace.cli import main

    catalog = tmp_path / "small.3le"
    catalog.write_text(THREE_LE)
    assert (
        main(
            [
                "sweep",
                "--catalog",
                str(catalog),
                "--count",
                "2",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(tmp_path / "sw"),
            ]
        )
        == 0
    )
    page = tmp_path / "sw" / "sweep.html"
    assert "VANGUARD" in page.read_text(encoding="utf-8")
    _assert_rendered(_probe(page, tmp_path), {"sweep-targets"})


def test_evaluation_report_renders_without_errors(leo_run, tmp_path):
    _assert_rendered(
        _probe(leo_run / "report.html", tmp_path), {"success-per-bin", "cost-prediction"}
    )
