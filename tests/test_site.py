"""stage=site: reports/index.html and index.md from the committed reports.

The page is built from a copy of the committed ``reports/`` (and a small data root), then checked
as a reader meets it: every local image and link resolves, every in-page anchor exists, every
verdict of every system's metrics.json is on it; and rendered in headless Chromium, where every
image must load (a screenshot is taken). Without Chromium the browser test skips, unless
``DIFFGP_REQUIRE_BROWSER=1`` (CI sets it) makes that a failure.
"""

from __future__ import annotations

import json
import os
import shutil
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from conftest import ROOT, assert_one_error_line, run_main

from pipeline.report_html import render_section

CHROMIUM = os.environ.get("DIFFGP_CHROMIUM", "/usr/bin/chromium")
SYSTEMS = sorted(p.parent.name for p in (ROOT / "reports").glob("*/report.md"))


class Targets(HTMLParser):
    """Every src / href, every id, and the page's text."""

    def __init__(self):
        super().__init__()
        self.targets: list[str] = []
        self.ids: set[str] = set()
        self.images = 0
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.images += tag == "img"
        self.targets += [attrs[a] for a in ("src", "href") if attrs.get(a)]
        if "id" in attrs:
            self.ids.add(attrs["id"])

    def handle_data(self, data):
        self.text.append(data)


def build_site(tmp_path: Path) -> tuple[Path, Path]:
    """The site of a copy of the committed reports, with a data root where pendulum has a stage
    folder and a recording (so those links exist) and the other systems have nothing."""
    reports, data = tmp_path / "reports", tmp_path / "data"
    shutil.copytree(ROOT / "reports", reports, ignore=shutil.ignore_patterns("index.*"))
    (data / "pendulum" / "collect").mkdir(parents=True)
    (data / "pendulum" / "collect" / "swingup.parquet").write_bytes(b"stand-in")
    (data / "pendulum" / "recordings").mkdir()
    (data / "pendulum" / "recordings" / "closed_loop.rrd").write_bytes(b"stand-in")
    result = run_main("stage=site", f"paths.reports={reports}", f"paths.data={data}")
    assert result.code == 0, result
    return reports, data


def parsed(path: Path) -> Targets:
    page = Targets()
    page.feed(path.read_text())
    return page


def test_every_image_link_and_anchor_resolves_and_every_verdict_is_shown(tmp_path):
    reports, data = build_site(tmp_path)
    page = parsed(reports / "index.html")
    local = [t for t in page.targets if not urlsplit(t).scheme]
    assert local, "no local targets at all"
    for target in local:
        if target.startswith("#"):
            assert target[1:] in page.ids, f"anchor {target} has no element"
        else:
            assert (reports / unquote(target)).exists(), f"{target} does not resolve from {reports}"
    assert not [t for t in page.targets if urlsplit(t).scheme not in ("", "http", "https")]
    # Every figure of every report is on the page, and every section of each report has an anchor.
    figures = sum((ROOT / "reports" / s / "report.md").read_text().count("![") for s in SYSTEMS)
    assert page.images == figures > 0
    assert set(SYSTEMS) <= page.ids
    text = " ".join(" ".join(page.text).split())
    for system in SYSTEMS:
        title = (ROOT / "reports" / system / "report.md").read_text().splitlines()[0].removeprefix("# ")
        assert title in text
        for row in json.loads((ROOT / "reports" / system / "metrics.json").read_text()).get("where_gp_helps", {}).values():
            assert " ".join(row["task"].split()) in text and row["verdict"] in text
    # Links to artifacts only where they exist: pendulum's collect folder and recording here.
    md = (reports / "index.md").read_text()
    assert "[collect](../data/pendulum/collect)" in md
    assert "[closed_loop.rrd](../data/pendulum/recordings/closed_loop.rrd)" in md
    assert "none under" in md and "../data/segway_sim" not in md


def test_the_page_is_self_contained_and_reproducible(tmp_path):
    reports, data = build_site(tmp_path)
    html = (reports / "index.html").read_bytes()
    assert b"<link" not in html and b"<script" not in html and b"@import" not in html
    assert run_main("stage=site", f"paths.reports={reports}", f"paths.data={data}").code == 0
    assert (reports / "index.html").read_bytes() == html


def test_render_section_shifts_headings_prefixes_ids_and_relative_targets():
    markdown = ("# Title\n\n## Goal reaching\n\ntext [doc](notes/a.md) [web](https://example.org/x) [top](#t)\n\n"
                "## Goal reaching\n\n![fig](fig.png)\n\n<script>alert(1)</script>\n\n| a \\| b | c |\n|---|---|\n| 1 | 2 |\n")
    html, found = render_section(markdown, "sys")
    assert found == [(2, "sys-title", "Title"), (3, "sys-goal-reaching", "Goal reaching"),
                     (3, "sys-goal-reaching-2", "Goal reaching")]
    assert '<h2 id="sys-title">' in html and '<h3 id="sys-goal-reaching-2">' in html and "<h1" not in html
    assert 'src="sys/fig.png"' in html and 'href="sys/notes/a.md"' in html
    assert 'href="https://example.org/x"' in html and 'href="#t"' in html
    assert "<script>" not in html and "&lt;script&gt;" in html  # raw HTML is shown, not run
    assert "<th>a | b</th>" in html  # an escaped pipe stays in its cell


def test_a_report_without_metrics_is_one_error_line_and_nothing_is_written(tmp_path):
    reports = tmp_path / "reports"
    (reports / "pendulum").mkdir(parents=True)
    (reports / "pendulum" / "report.md").write_text("# Pendulum\n")
    result = run_main("stage=site", f"paths.reports={reports}", f"paths.data={tmp_path / 'data'}")
    assert result.code == 2
    line = assert_one_error_line(result.stderr)
    assert "pendulum/metrics.json" in line and "missing" in line
    assert sorted(p.name for p in reports.iterdir()) == ["pendulum"]


def _browser_or_skip() -> str:
    if Path(CHROMIUM).is_file():
        return CHROMIUM
    if os.environ.get("DIFFGP_REQUIRE_BROWSER") == "1":
        pytest.fail(f"DIFFGP_REQUIRE_BROWSER=1 but no Chromium at {CHROMIUM} (set DIFFGP_CHROMIUM)")
    pytest.skip(f"no Chromium at {CHROMIUM} (set DIFFGP_CHROMIUM; CI requires it)")


def test_the_page_renders_in_headless_chromium_with_every_image_loaded(tmp_path):
    executable = _browser_or_skip()
    from playwright.sync_api import sync_playwright

    reports, _ = build_site(tmp_path)
    requested: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=executable, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"])
        try:
            tab = browser.new_page(viewport={"width": 1400, "height": 900})
            tab.on("request", lambda request: requested.append(request.url))
            tab.goto((reports / "index.html").as_uri(), wait_until="load")
            images = tab.evaluate("""() => Array.from(document.images).map(
                img => ({src: img.getAttribute('src'), ok: img.complete && img.naturalWidth > 0,
                         shown: img.getBoundingClientRect().width}))""")
            shot = tmp_path / "index.png"
            tab.screenshot(path=str(shot), full_page=True)
            height = tab.evaluate("() => document.documentElement.scrollHeight")
        finally:
            browser.close()
    assert images and [i["src"] for i in images if not i["ok"]] == []
    assert all(i["shown"] > 100 for i in images), images  # laid out at a readable width
    assert all(url.startswith("file://") for url in requested), [u for u in requested if not u.startswith("file://")]
    assert shot.stat().st_size > 50_000 and height > 5_000
