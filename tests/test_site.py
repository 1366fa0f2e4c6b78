"""The results site: built from the committed result files, checked in a real browser.

The browser tests drive Debian's headless ``chromium`` through Selenium and ``chromium-driver``.
``.ci/run`` installs both and fails when it cannot; on a machine without them these tests are
skipped, except under CI (``CI=true``), where a missing browser fails them."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import pytest

from evaluation.site import build_site, find_boards, find_tunes

RESULTS = Path(__file__).parent.parent / "results"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    build_site(str(RESULTS), str(out))
    return out


def test_the_site_is_built_from_every_committed_board_and_tune_report(site):
    boards, tunes = find_boards(str(RESULTS)), find_tunes(str(RESULTS))
    assert {b["track"] for b in boards} == {"paper", "realistic"} and boards[0]["slug"] == "paper"
    assert len(tunes) >= 3
    for b in boards:
        assert (site / f"board-{b['slug']}.html").is_file()
        # the page's data is the board's JSON file itself, so the page and the Markdown agree
        text = (site / "data" / f"{b['slug']}.js").read_text()
        assert text.startswith("window.BOARD = ") and text.rstrip().endswith(";")
        assert json.loads(text[len("window.BOARD = ") :].rstrip().rstrip(";")) == json.loads(Path(b["path"]).read_text())
    for t in tunes:
        page = (site / f"tune-{t['slug']}.html").read_text()
        assert "<table>" in page and t["slug"] in page
        for img in ("step_response", "circle", "workspace"):
            assert f'src="tune/{t["slug"]}/figures/{img}.png"' in page and (site / "tune" / t["slug"] / "figures" / f"{img}.png").is_file()
    assert (site / "assets" / "plotly.min.js").stat().st_size > 1_000_000  # vendored: the pages work offline
    assert "https://" not in (site / "board-paper.html").read_text().split("<main>")[0]


def test_the_site_command_and_its_errors(tmp_path, capsys):
    from evaluation.cli import main

    assert main(["site", "--results", str(RESULTS), "--out", str(tmp_path / "s")]) == 0
    assert (tmp_path / "s" / "index.html").is_file()
    assert main(["site", "--results", str(tmp_path / "empty"), "--out", str(tmp_path / "t")]) == 2
    assert "nothing to publish" in capsys.readouterr().err


# ---------------------------------------------------------------- in a real browser


@pytest.fixture(scope="module")
def browser():
    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        if os.environ.get("CI"):
            pytest.fail("headless Chromium is missing under CI: .ci/run must install Debian's chromium and chromium-driver")
        pytest.skip("headless Chromium is not installed (apt-get install chromium chromium-driver); CI installs it")
    pytest.importorskip("selenium")
    from evaluation.site import chromium_driver

    d = chromium_driver(1400, 1600)
    yield d
    d.quit()


def _open(d, page: Path) -> list[dict]:
    d.get(page.resolve().as_uri())
    t = time.perf_counter()
    while time.perf_counter() - t < 60:
        if d.execute_script("return document.readyState") == "complete" and (
            "board-" not in page.name or d.execute_script("return document.querySelectorAll('.chart .main-svg').length >= 6")
        ):
            break
        time.sleep(0.2)
    return d.get_log("browser")


def _errors(log: list[dict]) -> list[dict]:
    return [e for e in log if e.get("level") == "SEVERE"]


def _artifacts(tmp_path_factory) -> Path:
    p = Path(os.environ.get("STEWART_GYM_ARTIFACTS") or tmp_path_factory.mktemp("artifacts")) / "site"
    p.mkdir(parents=True, exist_ok=True)
    return p


def _rows(d) -> list[dict]:
    return d.execute_script(
        "return [...document.querySelectorAll('#board tbody tr')].map(tr => Object.fromEntries([...tr.querySelectorAll('td')]"
        ".map(td => [td.dataset.key, {value: td.dataset.value ?? null, lo: td.dataset.ciLow ?? null, hi: td.dataset.ciHigh ?? null, text: td.innerText.trim()}])))"
    )


def test_every_page_loads_without_console_errors(site, browser):
    pages = [site / "index.html", *sorted(site.glob("board-*.html")), *sorted(site.glob("tune-*.html"))]
    assert len(pages) >= 6
    for p in pages:
        errs = _errors(_open(browser, p))
        assert errs == [], (p.name, errs)


@pytest.mark.parametrize("slug", ["paper", "realistic"])
def test_the_board_table_is_the_boards_json_number_for_number(site, browser, slug):
    board = json.loads((site / "data" / f"{slug}.js").read_text()[len("window.BOARD = ") :].rstrip().rstrip(";"))
    _open(browser, site / f"board-{slug}.html")
    rows = _rows(browser)
    assert len(rows) == len(board["entries"])
    by = {e["entry"]: e for e in board["entries"]}
    for r in rows:
        e = by[r["entry"]["text"]]
        want = {"rank": (e["rank"], 0), "budget": (e["budget"], 0), "episodes": (e["episodes_used"], 0), "failures": (e["failures"], 0),
                "wall": (e["wall_time_s"], 1), "heldout": (e["heldout_normalised"]["iqm"], 3), "training": (e["training_cost"]["iqm"], 4)}  # fmt: skip
        for g, ci in (e.get("groups") or {}).items():
            want[f"group:{g}"] = (ci, 3)
        if e.get("static_sag") is not None:
            want["sag"] = (e["static_sag"], 4)
        for k, (v, digits) in want.items():
            cell = r[k]
            if isinstance(v, dict):  # a value with its CI: all three, exactly, and as shown
                assert (float(cell["value"]), float(cell["lo"]), float(cell["hi"])) == (v["value"], v["ci_low"], v["ci_high"]), (slug, e["entry"], k)
                assert cell["text"] == f"{v['value']:.{digits}f} [{v['ci_low']:.{digits}f}, {v['ci_high']:.{digits}f}]", (slug, e["entry"], k)
            else:
                assert float(cell["value"]) == v and cell["text"] == f"{v:.{digits}f}", (slug, e["entry"], k, cell)
        assert r["kind"]["text"] == e["kind"] and r["returns"]["text"] == e["returns"]


def test_sorting_charts_drill_down_and_switching_tracks(site, browser, tmp_path_factory):
    d = browser
    assert _errors(_open(d, site / "board-realistic.html")) == []
    board = json.loads((site / "data" / "realistic.js").read_text()[len("window.BOARD = ") :].rstrip().rstrip(";"))
    ranked = [e["entry"] for e in sorted(board["entries"], key=lambda e: e["rank"])]
    assert [r["entry"]["text"] for r in _rows(d)] == ranked
    # sorting: by training-task cost, ascending then descending; by entry name
    d.find_element("css selector", 'th[data-key="training"]').click()
    by_train = [e["entry"] for e in sorted(board["entries"], key=lambda e: (e["training_cost"]["iqm"]["value"], e["rank"]))]
    assert [r["entry"]["text"] for r in _rows(d)] == by_train != ranked
    assert d.find_element("css selector", 'th[data-key="training"]').get_attribute("aria-sort") == "ascending"
    d.find_element("css selector", 'th[data-key="training"]').click()
    assert [r["entry"]["text"] for r in _rows(d)][0] == max(board["entries"], key=lambda e: e["training_cost"]["iqm"]["value"])["entry"]
    d.find_element("css selector", 'th[data-key="entry"]').click()
    assert [r["entry"]["text"] for r in _rows(d)] == sorted(ranked)
    # every chart has drawn data
    assert board.get("pareto"), "the realistic board has the cost-margin view (pareto = true)"
    for cid in ("chart-curves", "chart-anytime", "chart-ert", "chart-ecdf", "chart-heatmap", "chart-runs", "chart-pareto"):
        n = d.execute_script(f"const g = document.getElementById('{cid}'); return g.data ? g.data.filter(t => (t.y || t.z || []).length).length : 0")
        assert n > 0, cid
        assert d.execute_script(f"return document.querySelectorAll('#{cid} .main-svg').length") >= 1, cid
    # the cost-margin chart: one trace per entry with runs, and the front's two halves, the board's numbers
    traces = d.execute_script("return document.getElementById('chart-pareto').data.map(t => [t.name, t.x, t.y])")
    pv = board["pareto"]
    fronts = {name: (x, y) for name, x, y in traces if "eps" in name or "NSGA-II" in name}
    assert len(fronts) == 2
    eps = sorted((p for p in pv["front"] if p["method"] == "epsilon"), key=lambda p: p["disk_margin"])
    x, y = next(v for k, v in fronts.items() if "eps" in k)
    assert x == [p["disk_margin"] for p in eps] and y == [p["heldout"] for p in eps]
    runs = {name: (x, y) for name, x, y in traces if name in {e["entry"] for e in board["entries"]}}
    assert sum(len(x) for x, _ in runs.values()) == len(pv["runs"])
    # choosing entries changes what the curves show
    before = d.execute_script("return document.getElementById('chart-curves').data.length")
    d.find_element("css selector", f'#entries input[value="{ranked[-1]}"]').click()
    assert d.execute_script("return document.getElementById('chart-curves').data.length") != before or board["entries"][-1]["kind"] != "learner"
    # the drill-down shows one run's gains (or its policy type) and its per-mission costs
    d.find_element("css selector", f'#board tbody tr[data-entry="{ranked[0]}"]').click()
    text = d.find_element("id", "drill-body").text
    assert ranked[0] in text and ("Kp (N/m)" in text) and board["missions"][1]["name"] in text
    shots = _artifacts(tmp_path_factory)
    d.save_screenshot(str(shots / "board-realistic.png"))
    assert (shots / "board-realistic.png").stat().st_size > 50_000
    # switching tracks: the nav bar goes to the paper board, whose table is that board's
    d.find_element("css selector", 'nav.tracks a[data-slug="paper"]').click()
    time.sleep(0.5)
    _open(d, Path(d.current_url.removeprefix("file://")))
    assert "paper track" in d.find_element("id", "title").text
    paper = json.loads((site / "data" / "paper.js").read_text()[len("window.BOARD = ") :].rstrip().rstrip(";"))
    assert len(_rows(d)) == len(paper["entries"])
    d.save_screenshot(str(shots / "board-paper.png"))
