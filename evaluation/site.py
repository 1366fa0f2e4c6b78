"""The results site: every committed board and tune report as static web pages.

    python -m evaluation site [--results results] [--out results/site] [--screenshot PNG]
    stewart-leaderboard site ...                                   (the same)

It finds every ``leaderboard.json`` under ``--results`` (the paper track at the top, the
realistic track in ``realistic/``, any other board in its own folder; run folders are skipped)
and every ``tune/<name>/gains.json``, and writes

* ``index.html``: the boards and the tune reports;
* ``board-<slug>.html`` per board: the sortable table (CIs drawn as bars), the curves (sample
  efficiency with bands, anytime scores, ERT per target, the runtime ECDF) for a chosen subset of
  entries, the per-mission heat map, every run's held-out score (hover for the run) and a per-run
  drill-down (its gains or its policy type, its per-mission costs); a bar switches tracks;
* ``tune-<name>.html`` per tune report: the report itself (requirements, margins, figures);
* ``data/*.js``: each board's ``leaderboard.json`` verbatim as ``window.BOARD = {...};`` (the
  page reads the same JSON the Markdown is made from, so the two cannot disagree; a ``file://``
  page cannot fetch a JSON file, but it can load a script);
* ``assets/``: the page's script and style, and Plotly's own ``plotly.min.js`` from the
  ``plotly`` package (vendored into the site: the pages work offline, opened from disk).

Plotly, because one library draws every chart the site needs (lines with bands, error bars, log
axes, step lines, heat maps, click and hover events) from plain JSON, and its Python package ships
the complete minified bundle, versioned with the package: no CDN, no build step, no npm.
``--screenshot`` renders a board page in headless Chromium (Debian's ``chromium`` and
``chromium-driver``, through Selenium) to a PNG.
"""

from __future__ import annotations

import argparse
import html
import json
import os
import shutil
import sys
from importlib import resources
from pathlib import Path
from urllib.parse import quote

__all__ = ["build_site", "find_boards", "find_tunes", "main"]

ASSETS = resources.files(__package__).joinpath("site_assets")


def find_boards(results: str) -> list[dict]:
    """Every board under ``results``: ``{"slug", "title", "track", "path", "board"}``, the paper
    track first, then the realistic track, then the others by folder."""
    root = Path(results)
    found = []
    for p in sorted(root.rglob("leaderboard.json")):
        rel = p.parent.relative_to(root)
        if "runs" in rel.parts or "site" in rel.parts[:1]:
            continue
        board = _read_board(p)
        prof = board.get("profile") or {}
        train = prof.get("train_env") or {}
        track = "realistic" if prof.get("suite") == "realistic" or train.get("preset") == "realistic" else "paper"
        protocol = (board.get("protocol") or {}).get("protocol") or ("multi" if train.get("distribution") else "single")
        slug = "-".join(rel.parts) or prof.get("name") or "board"
        machine = (board.get("machine") or {}).get("name", "table1")
        title = f"{track} track" + (f", {protocol} protocol" if protocol != "single" else "") + f": profile {prof.get('name', slug)}"
        if machine != "table1":
            title += f", machine {machine}"
        found.append({"slug": slug, "title": title, "track": track, "path": str(p), "board": board,
                      "order": (0 if str(rel) == "." else 1 if track == "realistic" else 2, slug)})  # fmt: skip
    found.sort(key=lambda b: b["order"])
    return found


#: what a board page reads from its leaderboard.json: key -> (JSON type, what it is)
BOARD_KEYS = {"profile": (dict, "the profile"), "protocol": (dict, "the protocol"), "missions": (list, "the missions"),
              "entries": (list, "the ranked entries"), "runs": (list, "every (run, mission) score")}  # fmt: skip
ENTRY_KEYS = ("entry", "rank", "kind", "heldout_normalised", "training_cost")


def _read_board(path: Path) -> dict:
    """A board's JSON, refused with a ValueError naming the file and what is missing or wrong
    unless it holds what a board page reads (an object with a profile, the protocol, the
    missions, the entries and the runs)."""
    try:
        with open(path) as f:
            board = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a readable leaderboard.json ({type(e).__name__}: {e})") from None
    if not isinstance(board, dict):
        raise ValueError(f"{path}: not a leaderboard: expected a JSON object, got a {type(board).__name__}")
    for key, (typ, what) in BOARD_KEYS.items():
        if not isinstance(board.get(key), typ):
            got = "missing" if key not in board else f"a {type(board[key]).__name__}"
            raise ValueError(f"{path}: not a complete leaderboard: {key!r} ({what}) must be a JSON {'object' if typ is dict else 'array'}, got {got}")
    for i, e in enumerate(board["entries"]):
        missing = [k for k in ENTRY_KEYS if not isinstance(e, dict) or k not in e]
        if missing:
            raise ValueError(f"{path}: entries[{i}] lacks {missing}")
    return board


def find_tunes(results: str) -> list[dict]:
    """Every ``tune/<name>/`` report under ``results``: ``{"slug", "dir", "gains", "report"}``."""
    out = []
    for g in sorted(Path(results).glob("tune/*/gains.json")):
        with open(g) as f:
            gains = json.load(f)
        rep = g.parent / "report.md"
        out.append({"slug": g.parent.name, "dir": str(g.parent), "gains": gains, "report": rep.read_text() if rep.exists() else ""})
    return out


def _page(title: str, body: str, nav: str, scripts: list[str] = ()) -> str:
    s = "".join(f'<script src="{html.escape(x)}"></script>\n' for x in scripts)
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)} - stewart-gym results</title>
<link rel="stylesheet" href="assets/site.css">
</head>
<body>
<header class="top"><a class="brand" href="index.html">stewart-gym results</a>{nav}</header>
<main>
{body}
</main>
{s}</body>
</html>
"""


def _nav(boards: list[dict], current: str | None) -> str:
    links = []
    for b in boards:
        cur = ' class="current"' if b["slug"] == current else ""
        slug = html.escape(b["slug"])
        links.append(f'<a href="board-{html.escape(quote(b["slug"]))}.html" data-slug="{slug}"{cur}>{html.escape(b["title"].split(":")[0])} ({slug})</a>')
    links = "".join(links)
    return f'<nav class="tracks" aria-label="tracks">{links}</nav>'


def _board_body(b: dict) -> str:
    bd = b["board"]
    p, pr = bd.get("profile") or {}, bd.get("protocol") or {}
    m = bd.get("machine") or {}
    weights = pr.get("group_weights")
    wtxt = ("; each mission group weighs " + ", ".join(f"{html.escape(g)} {100 * w:.0f} %" for g, w in weights.items())) if weights else ""
    src = pr.get("sources")
    stxt = ("<p class=\"note\">Actuator, sensor and controller from: " + ", ".join(f"{html.escape(k)} {html.escape(v)}" for k, v in src.items()) + ".</p>") if src else ""
    return f"""<h1 id="title">{html.escape(b["title"])}</h1>
<p class="lead">Machine <b>{html.escape(m.get("name", "table1"))}</b>; budget {p.get("budget")} episodes per run, seeds {html.escape(str(p.get("seeds")))};
training task: {html.escape(pr.get("training_task", ""))}. Score: {html.escape(pr.get("score", ""))}. Ranking: {html.escape(pr.get("ranking", ""))}{wtxt}.
CIs: {html.escape(pr.get("ci", ""))}. Click a column to sort, a row for its runs. Source: <code>{html.escape(os.path.relpath(b["path"]))}</code>.</p>
{stxt}
<h2>Board</h2>
<div class="scroll"><table id="board"><thead></thead><tbody></tbody></table></div>
<h2>Curves</h2>
<p class="note">Entries shown in the charts:</p>
<div id="entries"></div>
<div class="grid">
<div class="chart" id="chart-curves"></div>
<div class="chart" id="chart-anytime"></div>
<div class="chart" id="chart-ert"></div>
<div class="chart" id="chart-ecdf"></div>
</div>
<h2>Per mission</h2>
<div class="chart tall" id="chart-heatmap"></div>
<h2>Runs</h2>
<div class="chart" id="chart-runs"></div>
{_pareto_block(bd)}<h2>One run</h2>
<p class="note">Entry <select id="drill-entry" aria-label="entry"></select> seed <select id="drill-seed" aria-label="seed"></select></p>
<div id="drill-body"></div>
"""


def _pareto_block(bd: dict) -> str:
    """The cost-margin chart's place, on a board with a Pareto view."""
    if not bd.get("pareto"):
        return ""
    return ("<h2>Cost against robustness</h2>\n<p class=\"note\">Every run's held-out score against its certified disk margin (hollow: fails the "
            "requirements; stars: fixed entries), and the front of a two-objective NSGA-II search at the board's budget. Click a run for its "
            "gains.</p>\n<div class=\"chart\" id=\"chart-pareto\"></div>\n")


def _markdown(text: str) -> str:
    """A report's Markdown as HTML with no raw HTML passed through (tags in the text are shown as
    text: a machine name cannot add a script) and no link or image to a script URL."""
    import markdown
    from markdown.treeprocessors import Treeprocessor

    class SafeLinks(Treeprocessor):
        def run(self, root):
            for el in root.iter():
                for attr in ("href", "src"):
                    v = el.get(attr)
                    if v is not None and ":" in v.split("/")[0] and not v.lower().startswith(("http:", "https:", "mailto:")):
                        del el.attrib[attr]  # javascript:, data:, vbscript: ... (relative links have no scheme)

    md = markdown.Markdown(extensions=["tables", "fenced_code"])
    md.preprocessors.deregister("html_block")
    md.inlinePatterns.deregister("html")
    md.treeprocessors.register(SafeLinks(md), "safe_links", 0)
    return md.convert(text)


def _tune_body(t: dict, out: Path) -> str:
    g = t["gains"]
    # the report's figures, copied beside the page
    fig_dir = Path(t["dir"]) / "figures"
    rep = t["report"]
    if fig_dir.is_dir():
        dst = out / "tune" / t["slug"] / "figures"
        dst.mkdir(parents=True, exist_ok=True)
        for f in fig_dir.glob("*.png"):
            shutil.copyfile(f, dst / f.name)
        rep = rep.replace("](figures/", f"](tune/{quote(t['slug'])}/figures/")
    fail = g.get("failure")
    head = f'<p class="{"fail" if fail else "pass"}">' + (f"FAILED: {html.escape(fail)}" if fail else "The best rollout completed the task.") + "</p>"
    return f'<h1 id="title">Tune report: {html.escape(t["slug"])}</h1>\n{head}\n<div class="report">{_markdown(rep)}</div>'


def build_site(results: str = "results", out: str | None = None) -> Path:
    """Write the site of the boards and tune reports under ``results`` to ``out`` (default
    ``results/site``); returns the path of ``index.html``."""
    from plotly.offline import get_plotlyjs

    from stewart_env.io import atomic_write

    out_p = Path(out or os.path.join(results, "site"))
    boards, tunes = find_boards(results), find_tunes(results)
    if not boards and not tunes:
        raise ValueError(f"no leaderboard.json and no tune/*/gains.json under {results!r}: nothing to publish")
    (out_p / "assets").mkdir(parents=True, exist_ok=True)
    (out_p / "data").mkdir(exist_ok=True)
    atomic_write(str(out_p / "assets" / "plotly.min.js"), get_plotlyjs().encode())
    for name in ("site.js", "site.css"):
        atomic_write(str(out_p / "assets" / name), ASSETS.joinpath(name).read_bytes())
    for b in boards:
        # the board's JSON file as it is: the page's numbers are the file's numbers
        with open(b["path"], "rb") as f:
            raw = f.read()
        atomic_write(str(out_p / "data" / f"{b['slug']}.js"), b"window.BOARD = " + raw.strip() + b";\n")
        page = _page(b["title"], _board_body(b), _nav(boards, b["slug"]), ["assets/plotly.min.js", f"data/{quote(b['slug'])}.js", "assets/site.js"])
        atomic_write(str(out_p / f"board-{b['slug']}.html"), page.encode())
    for t in tunes:
        atomic_write(str(out_p / f"tune-{t['slug']}.html"), _page(f"tune {t['slug']}", _tune_body(t, out_p), _nav(boards, None)).encode())
    cards = []
    for b in boards:
        e = b["board"]["entries"]
        top = min(e, key=lambda x: x["rank"]) if e else None
        cards.append(f'<div class="card"><h3><a href="board-{html.escape(quote(b["slug"]))}.html">{html.escape(b["title"])}</a></h3>'
                     f'<p>{len(e)} entries; first: <b>{html.escape(top["entry"]) if top else "-"}</b>, held-out IQM '
                     f'{top["heldout_normalised"]["iqm"]["value"]:.3f}.</p><p class="note">{html.escape((b["board"].get("profile") or {}).get("description", ""))}</p></div>'
                     if top else "")  # fmt: skip
    tcards = [f'<div class="card"><h3><a href="tune-{html.escape(quote(t["slug"]))}.html">{html.escape(t["slug"])}</a></h3>'
              f'<p>{html.escape(str(t["gains"].get("agent")))}, {t["gains"].get("episodes_used")} episodes; cost {t["gains"].get("cost", float("nan")):.4g}'
              f'{"; <span class=fail>FAILED</span>" if t["gains"].get("failure") else ""}.</p></div>' for t in tunes]  # fmt: skip
    body = ('<h1 id="title">stewart-gym results</h1><p class="lead">The leaderboards of the benchmark and the reproduction of the paper, '
            "and the tune reports of the shipped machines, from the committed result files.</p>"
            f'<h2>Boards</h2><div class="cards">{"".join(cards)}</div><h2>Tune reports</h2><div class="cards">{"".join(tcards)}</div>')  # fmt: skip
    atomic_write(str(out_p / "index.html"), _page("results", body, _nav(boards, None)).encode())
    return out_p / "index.html"


# ---------------------------------------------------------------------------- a real browser


def chromium_driver(width: int = 1400, height: int = 2200):
    """Headless Chromium (Debian's ``chromium`` and ``chromium-driver``) through Selenium, with
    the browser's console log kept; a missing browser raises RuntimeError saying what to install."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    drv = shutil.which("chromedriver")
    if not exe or not drv:
        raise RuntimeError("headless Chromium is not installed: apt-get install chromium chromium-driver")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = exe
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking",
              "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic", f"--window-size={width},{height}",
              "--allow-file-access-from-files"):  # fmt: skip
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(executable_path=drv), options=opts)


def screenshot(page: str, png: str) -> None:
    """Render ``page`` (a path) in headless Chromium and write ``png``."""
    d = chromium_driver(1400, 1500)
    try:
        d.get(Path(page).resolve().as_uri())
        from selenium.webdriver.support.ui import WebDriverWait

        WebDriverWait(d, 60).until(lambda x: x.execute_script("return document.querySelectorAll('.chart .main-svg').length >= 6"))
        os.makedirs(os.path.dirname(os.path.abspath(png)), exist_ok=True)
        d.save_screenshot(png)
    finally:
        d.quit()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m evaluation site", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default="results", help="the folder of result files (default: results)")
    ap.add_argument("--out", help="where to write the site (default: RESULTS/site)")
    ap.add_argument("--screenshot", metavar="PNG", help="also render the realistic track's board page (else the first board) to PNG")
    a = ap.parse_args(argv)
    try:
        index = build_site(a.results, a.out)
    except (ValueError, OSError, json.JSONDecodeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"error: {e.name or e} is not installed: pip install 'stewart-gym[site]'", file=sys.stderr)
        return 3
    print(f"wrote {index} ({len(find_boards(a.results))} boards, {len(find_tunes(a.results))} tune reports); open it in a browser")
    if a.screenshot:
        boards = find_boards(a.results)
        pick = next((b for b in boards if b["track"] == "realistic"), boards[0] if boards else None)
        if pick is None:
            print("error: no board to screenshot", file=sys.stderr)
            return 2
        try:
            screenshot(str(index.parent / f"board-{pick['slug']}.html"), a.screenshot)
        except RuntimeError as e:
            print(f"error: {e}", file=sys.stderr)
            return 3
        print(f"wrote {a.screenshot}")
    return 0
