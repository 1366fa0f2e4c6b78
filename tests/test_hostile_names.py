"""Names are data: a machine, entry, profile or folder name with markup, quotes, control
characters or TeX math reaches every output as text (TOML, YAML, MATLAB, Markdown, HTML in a real
browser, matplotlib) and runs nothing."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.export import matlab_string
from agents.tune import main as tune_main
from stewart_env.files import tomllib, toml_string
from stewart_env.io import markdown_text, plot_text
from stewart_env.machine import load_machine
from test_site import _errors, _open, browser  # noqa: F401  (the headless-Chromium fixture, shared)

RESULTS = Path(__file__).parent.parent / "results"
#: sets window.__pwned or replaces the page title if any of it runs as markup or script
SCRIPT = "<script>window.__pwned = 1; document.title = 'pwned'</script>"
IMG = '<img src=x onerror="window.__pwned = 2">'
HOSTILE = f"it's \"q\" {SCRIPT}{IMG} $\\frac{{a}}{{$ | `tick` [l](javascript:x) \\ \u00e9"
CONTROL = "a\rb\x01c\x7fd\te\nf"


def test_toml_strings_round_trip_any_name():
    for s in (HOSTILE, CONTROL, "", "\x00", "\u2028", '"""', "\\u0041"):
        assert tomllib.loads(f"x = {toml_string(s)}")["x"] == s


def _decode_matlab(expr: str) -> str:
    """A strict reader of the char-array expressions gains.m may hold: one quoted literal, or
    brackets around quoted literals and char(N) separated by single spaces; anything else fails."""
    lit = r"'(?:[^'\n]|'')*'"
    piece = rf"(?:{lit}|char\(\d+\))"
    if re.fullmatch(lit, expr):
        parts = [expr]
    else:
        m = re.fullmatch(rf"\[({piece}(?: {piece})*)\]", expr)
        assert m, f"not a MATLAB char-array expression: {expr!r}"
        parts = re.findall(piece, m.group(1))
    out = []
    for p in parts:
        out.append(chr(int(p[5:-1])) if p.startswith("char(") else p[1:-1].replace("''", "'"))
    return "".join(out)


def test_matlab_strings_are_valid_char_arrays_of_the_name():
    for s in (HOSTILE, CONTROL, "", "plain"):
        expr = matlab_string(s)
        assert "\n" not in expr and _decode_matlab(expr) == s


def test_markdown_and_plot_text_keep_names_literal():
    from evaluation.site import _markdown

    html = _markdown(f"# Gains for {markdown_text(HOSTILE)}\n\n| a | b |\n| --- | --- |\n| {markdown_text('x|y')} | 1 |\n")
    assert "<script" not in html and "<img" not in html and "href" not in html  # no markup, no link
    assert "<td>x&#124;y</td>" in html  # the table separator stays text in its cell
    assert "\n" not in markdown_text(CONTROL)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.set_title(plot_text(HOSTILE))
    fig.canvas.draw()  # mathtext would raise on "$\frac{a}{$"
    plt.close(fig)


@pytest.fixture(scope="module")
def hostile_tune(tmp_path_factory):
    """stewart-tune on a machine file whose name is hostile: every exported file, and the report."""
    d = tmp_path_factory.mktemp("hostile")
    from importlib import resources

    text = resources.files("stewart_env").joinpath("machines", "table1.toml").read_text()
    text = text.replace('name = "table1"', f"name = {toml_string(HOSTILE + CONTROL)}", 1)
    (d / "hostile.toml").write_text(text)
    out = d / "results" / "tune" / "hostile"
    assert tune_main([str(d / "hostile.toml"), "--budget", "22", "--out", str(out), "--no-progress"]) == 0
    return d, out


def test_every_export_of_a_hostile_machine_reads_back_its_name(hostile_tune):
    _, out = hostile_tune
    name = HOSTILE + CONTROL
    g = json.loads((out / "gains.json").read_text())
    assert g["machine"] == name
    assert tomllib.loads((out / "gains.toml").read_text())["machine"] == name
    assert yaml.safe_load((out / "gains.yaml").read_text())  # parses: the name is in comments only
    m = re.search(r"^machine_name = (.*);$", (out / "gains.m").read_text(), re.M)
    assert m and _decode_matlab(m.group(1)) == name
    rep = (out / "report.md").read_text()
    assert "<script" not in rep and "<img" not in rep
    assert (out / "figures" / "step_response.png").stat().st_size > 10_000  # TeX math in the title did not kill the figure
    machine = load_machine(str(hostile_tune[0] / "hostile.toml"))
    machine.to_file(hostile_tune[0] / "back.toml")
    assert load_machine(str(hostile_tune[0] / "back.toml")).name == name


def _hostile_results(root: Path, tune_out: Path) -> Path:
    """A results folder with the paper board under a hostile folder, profile and entry names,
    and the hostile tune report (its report.md also with raw markup, as an old one could hold)."""
    res = root / "site-results"
    if res.exists():
        shutil.rmtree(res)
    board = json.loads((RESULTS / "leaderboard.json").read_text())
    rename = {e["entry"]: f"{e['entry']}{SCRIPT}" for e in board["entries"]}
    for e in board["entries"]:
        e["entry"] = rename[e["entry"]]
    for r in board["runs"]:
        r["entry"] = rename[r["entry"]]
    board["profile"]["name"] = f"p{IMG}"
    board["profile"]["description"] = SCRIPT
    board["machine"]["name"] = f"m{SCRIPT}"
    folder = res / "evil'<b>x"
    folder.mkdir(parents=True)
    (folder / "leaderboard.json").write_text(json.dumps(board))
    slug = f"t'{IMG}&x"  # a tune folder's name is the page's title and its figures' path
    shutil.copytree(tune_out, res / "tune" / slug)
    rep = res / "tune" / slug / "report.md"
    rep.write_text(rep.read_text() + f"\n\n{SCRIPT}\n\n{IMG} [x](javascript:window.__pwned=3)\n")
    return res


def test_the_site_shows_hostile_names_as_text_in_a_real_browser(hostile_tune, tmp_path, browser):

    pytest.importorskip("markdown")
    root, out = hostile_tune
    res = _hostile_results(tmp_path, out)
    from evaluation.site import build_site

    index = build_site(str(res), str(tmp_path / "site"))
    pages = sorted(index.parent.glob("*.html"))
    assert any(p.name.startswith("board-") for p in pages) and any(p.name.startswith("tune-") for p in pages)
    for p in pages:
        assert "<script>window.__pwned" not in p.read_text()
    drv = browser
    for p in pages:
        log = _open(drv, p)
        assert drv.execute_script("return window.__pwned === undefined"), p.name
        assert drv.title != "pwned" and drv.title.endswith("stewart-gym results"), (p.name, drv.title)
        assert not _errors(log), (p.name, _errors(log))
    # the hostile entry names are on the board page, as text
    board_page = next(p for p in pages if p.name.startswith("board-"))
    _open(drv, board_page)
    assert SCRIPT in drv.execute_script("return document.querySelector('#board tbody').innerText")


def test_site_refuses_malformed_boards_by_name(tmp_path, capsys):
    from evaluation.cli import main

    cases = {"list": [], "no-entries": {"profile": {}, "protocol": {}, "missions": [], "runs": []},
             "no-runs": {"profile": {}, "protocol": {}, "missions": [], "entries": []},
             "bad-entry": {"profile": {}, "protocol": {}, "missions": [], "runs": [], "entries": [{"entry": "x"}]}}  # fmt: skip
    for name, data in cases.items():
        d = tmp_path / name
        d.mkdir()
        (d / "leaderboard.json").write_text(json.dumps(data))
        assert main(["site", "--results", str(d), "--out", str(tmp_path / f"site-{name}")]) == 2
        err = capsys.readouterr().err
        assert "leaderboard.json" in err and "Traceback" not in err, err
    assert np.all([not (tmp_path / f"site-{n}" / "index.html").exists() for n in cases])
