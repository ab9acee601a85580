"""The HTML report: content from a real run, self-contained, and rendered by headless Chromium."""
import base64
import json
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser

import pytest
from click.testing import CliRunner

from imubench.cli import main
from imubench.report.html import build_html

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class Page(HTMLParser):
    """Collects text, images, tables (as lists of row texts) and every tag name."""

    def __init__(self):
        super().__init__()
        self.text, self.images, self.tags, self.tables, self._row, self._cell = [], [], [], [], None, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "img":
            self.images.append(a)
        elif tag == "table":
            self.tables.append({"class": a.get("class", ""), "data": a, "rows": []})
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1]["rows"].append(self._row)
            self._row = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def _parse(text):
    p = Page()
    p.feed(text)
    p.all_text = " ".join(" ".join(p.text).split())
    return p


@pytest.fixture
def report(leaky_run):
    run, df = leaky_run
    return run, df, build_html(run, metric="inclination", extra_metrics=("heading",))


def test_report_content(report):
    run, df, text = report
    man = json.loads((run / "manifest.json").read_text())
    page = _parse(text)
    assert "imubench report: run" in page.all_text and man["environment"]["git_commit"] in page.all_text
    assert " ".join(man["command"]) in page.all_text
    assert "numpy " + man["environment"]["packages"]["numpy"] in page.all_text
    est = next(t for t in page.tables if t["class"] == "estimators")
    row = next(r for r in est["rows"] if r[0] == "madgwick9d")
    assert row[1:4] == ["classical", "9D", "yes"]
    assert "Leakage. These results are not test results" in page.all_text
    assert "madgwick on synthetic: 2 trial(s) seen in training or validation (static_tilted_100hz, combined_100hz)" \
        in page.all_text
    assert "Every estimator of this run is causal" in page.all_text
    errors = [t for t in page.tables if t["class"] == "errors"]
    assert [t["data"]["data-metric"] for t in errors] == ["inclination", "heading"]
    head, *rows = errors[0]["rows"]
    col = head.index("gyro")
    value = df.loc[(df.trial == "fast_rotation_200hz") & (df.estimator == "gyro"), "inclination"].iloc[0]
    assert next(r for r in rows if r[0] == "fast_rotation_200hz")[col] == f"{value:.2f}"
    assert next(r for r in rows if r[0] == "combined_100hz")[head.index("madgwick")].endswith("†")
    heading_rows = errors[1]["rows"]
    assert next(r for r in heading_rows if r[0] == "combined_100hz")[col] == "n/a"
    assert "Statistics over trials" in page.all_text and "Paired comparisons" in page.all_text
    assert "No job failed." in page.all_text


def test_report_is_self_contained(report):
    _, _, text = report
    page = _parse(text)
    assert len(page.images) == 4     # boxplot and grouped boxplot, for two metrics
    for img in page.images:
        assert img["src"].startswith("data:image/png;base64,") and img["alt"]
        png = base64.b64decode(img["src"].split(",", 1)[1])
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        w, h = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
        assert w > 300 and h > 200
    assert not [t for t, _ in page.tags if t in ("script", "link", "iframe")]
    assert not re.search(r"""(src|href)=["']?(https?:|//)""", text)


def test_report_html_follows_the_selection(leaky_run, tmp_path):
    """`imubench report --html` shows only the rows --estimators/--trials/--datasets select, as the
    terminal tables do; a selection that matches nothing is an error listing what the run has."""
    run, df = leaky_run
    out = tmp_path / "sel.html"
    res = CliRunner().invoke(main, ["report", str(run), "--html", str(out), "-e", "gyro,acc", "-t", "slow_*",
                                    "-d", "synthetic", "--no-plots"])
    assert res.exit_code == 0, res.output
    page = _parse(out.read_text())
    [errors] = [t for t in page.tables if t["class"] == "errors"]
    head, *rows = errors["rows"]
    assert head == ["Trial", "gyro", "acc"]
    trials = [r[0] for r in rows if r[0] not in ("look-ahead", "gains") and not r[0].startswith("Average")]
    assert trials and all(t.startswith("slow_") for t in trials)
    assert set(trials) == {t for t in df["trial"] if t.startswith("slow_")}
    est = next(t for t in page.tables if t["class"] == "estimators")
    assert [r[0] for r in est["rows"][1:]] == ["gyro", "acc"]
    assert "madgwick" not in page.all_text.split("Failed jobs")[0]
    res = CliRunner().invoke(main, ["report", str(run), "--html", str(out), "-e", "nosuch", "--no-plots"])
    assert res.exit_code == 2 and "no estimator 'nosuch' in the run" in res.output


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI") == "true":
        pytest.fail("Chromium is missing in CI: `make browser` installs the Debian packages chromium, chromium-driver")
    pytest.skip("Chromium not installed (Debian packages chromium, chromium-driver; `make browser` installs them)")


def test_report_renders_in_headless_chromium(leaky_run, tmp_path):
    exe = _chromium()
    run, df = leaky_run
    out = tmp_path / "report.html"
    res = CliRunner().invoke(main, ["report", str(run), "--html", str(out), "--by", "group"])
    assert res.exit_code == 0, res.output
    assert f"html report: {out}" in res.output and "┏" not in res.output   # only the HTML was asked for
    probe = ("<script>window.addEventListener('load',function(){var r=[];for(var i=0;i<document.images.length;i++)"
             "{var m=document.images[i];r.push([m.complete,m.naturalWidth,m.naturalHeight]);}"
             "var p=document.createElement('pre');p.id='probe';p.textContent=JSON.stringify(r);"
             "document.body.appendChild(p);});</script>")
    page = tmp_path / "probe.html"
    page.write_text(out.read_text().replace("</body>", probe + "</body>"))
    cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000",
           "--dump-dom", page.as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    m = re.search(r'<pre id="probe">([^<]*)</pre>', dom.stdout)
    assert m, "the probe script did not run: " + dom.stdout[:500]
    images = json.loads(m.group(1))
    assert len(images) == 2 and all(ok and w > 300 and h > 200 for ok, w, h in images), images
    text = _parse(dom.stdout).all_text
    assert "rotation (3)" in text and "Leakage." in text and "synthetic: inclination error" in text
    shot = tmp_path / "shot.png"
    res = subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile2'}", "--window-size=1200,2000",
                          f"--screenshot={shot}", out.as_uri()], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20000
