"""Report plots: bars of grounding and grasp success with Wilson 95% whiskers, per method and per session."""

from __future__ import annotations

import matplotlib.colors as mcolors
import matplotlib.image as mpimg
import numpy as np
from typer.testing import CliRunner

from trials import report
from trials.cli import app
from trials.ledger import Ledger

# (method, session, grounded, grasped) x count
TRIALS = [("ogrg", "tue", True, True)] * 6 + [("ogrg", "tue", True, False)] * 2 + [("ogrg", "wed", True, True)] * 4 \
    + [("etrg", "tue", True, False)] * 5 + [("etrg", "wed", False, False)] * 3 + [("etrg", "wed", True, True)] * 2


def rows() -> list[dict]:
    return [{"status": "done", "method": m, "session_id": s, "grounding_correct": g, "grasp_success": k}
            for m, s, g, k in TRIALS]


def whiskers(ax, gid: str) -> list[tuple[float, float]]:
    """(low, high) of each whisker of the bars tagged ``gid``, in the order of the bars."""
    from matplotlib.container import BarContainer

    (container,) = [c for c in ax.containers if isinstance(c, BarContainer) and c.patches[0].get_gid() == gid]
    segments = container.errorbar.lines[2][0].get_segments()
    return [(float(seg[:, 1].min()), float(seg[:, 1].max())) for seg in segments]


def test_the_figure_has_a_bar_and_its_interval_per_group_and_outcome():
    by_method, by_session = report.group_rates(rows(), "method"), report.group_rates(rows(), "session")
    fig = report.figure([("method", by_method), ("session", by_session)])
    axes = fig.get_axes()
    assert [ax.get_title() for ax in axes] == ["success rates by method (Wilson 95% intervals)",
                                               "success rates by session (Wilson 95% intervals)"]
    for ax, groups in zip(axes, (by_method, by_session)):
        assert [t.get_text() for t in ax.get_xticklabels()] == [g.group for g in groups]
        for gid in ("grounding", "grasp"):
            rates = [getattr(g, gid) for g in groups]
            bars = [p for p in ax.patches if p.get_gid() == gid]
            assert [round(b.get_height(), 6) for b in bars] == [round(100 * r.value, 6) for r in rates]
            expected = [(100 * r.interval[0], 100 * r.interval[1]) for r in rates]
            assert np.allclose(whiskers(ax, gid), expected)
    ogrg_grasp = by_method[0].grasp
    assert (ogrg_grasp.successes, ogrg_grasp.n) == (10, 12)
    assert "10/12" in [t.get_text() for t in axes[0].texts]  # k/n under the bar


def test_the_png_shows_both_outcomes_bars(tmp_path):
    png = report.plot(report.group_rates(rows()), tmp_path / "plots" / "rates.png",
                      sessions=report.group_rates(rows(), "session"))
    image = mpimg.imread(png)[..., :3]
    for colour in report.BAR_COLOURS.values():
        rgb = np.array(mcolors.to_rgb(colour))
        assert (np.abs(image - rgb).max(axis=-1) < 0.02).sum() > 500  # the bars are there, in their colours


def test_the_cli_plot_gets_a_panel_per_session_when_the_trials_span_several(tmp_path, monkeypatch):
    ledger = Ledger(tmp_path / "ledger.sqlite")
    for method, session, grounded, grasped in TRIALS:
        trial_id = ledger.start(rig="lab", method=method, instruction="pick it", session_id=session)
        ledger.finish(trial_id, grounding_correct=grounded, grasp_success=grasped)
    drawn: list[list[str]] = []
    real = report.figure
    monkeypatch.setattr(report, "figure", lambda panels: drawn.append([by for by, _ in panels]) or real(panels))
    runner = CliRunner()
    result = runner.invoke(app, ["report", "--plot", str(tmp_path / "all.png"), "--data-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["report", "--by", "session", "--plot", str(tmp_path / "s.png"),
                                 "--data-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert drawn == [["method", "session"], ["session"]]
    assert (tmp_path / "all.png").is_file() and (tmp_path / "s.png").is_file()
