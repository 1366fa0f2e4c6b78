"""The reproduction report: it builds from the code alone (no leaderboard) with every section."""

from evaluation.reproduction import build_report


def test_report_without_leaderboard(tmp_path):
    text = build_report(str(tmp_path / "no-results"), str(tmp_path / "docs"), ga_budget=200)
    for section in ("## Table I", "## Fig. 7", "## Figs. 8-10", "## Fig. 11", "## The GA", "## Verdicts"):
        assert section in text
    assert "b_6 = -118 deg" in text and "order 1e-5" in text
    assert text.count("| holds") + text.count("| does not hold") + text.count("| not assessed") >= 8
    figs = tmp_path / "docs" / "figures"
    for f in ("repro_fig7_workspace.png", "fig8_leg_lengths_repro.png", "fig9_forces_repro.png", "fig10_track_error_repro.png", "repro_fig11_payload.png", "repro_ga_convergence.png"):
        assert (figs / f).stat().st_size > 10_000
