"""The sweep figures (launch_scripts/sweep/figures.py) on a tiny hand-made stats table: words with
units on the axes, two series at the same x dodged apart with their own markers (error bars
included), the margin figure's lines at 0 and at ε, and a sweep directory redrawn from its files."""

from __future__ import annotations

import json
from dataclasses import asdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
from matplotlib.container import ErrorbarContainer  # noqa: E402

from launch_scripts.outcomes import of as outcomes  # noqa: E402
from launch_scripts.sweep import figures as F  # noqa: E402
from launch_scripts.sweep import table as T  # noqa: E402
from launch_scripts.sweep.experiment import Experiment, PlotSpec  # noqa: E402

GRID = {"faults[0].p": [0.0, 0.5], "intruders[0].policy": ["dash", "prober"]}
EX = Experiment(name="tiny", scenario="x.toml", grid=GRID, plot=PlotSpec(x="faults[0].p"))
SPECS = {f[0]: f for f in outcomes("intercept").figures}


def _point(p: float, pol: str) -> dict:
    return {"faults[0].p": p, "intruders[0].policy": pol}


def _stats() -> list[dict]:
    """Both series have the same values at every x: only the dodge keeps them apart."""
    out = []
    for p in GRID["faults[0].p"]:
        for pol in GRID["intruders[0].policy"]:
            out.append({"faults[0].p": p, "intruders[0].policy": pol,
                        "point": json.dumps(_point(p, pol), sort_keys=True), "runs": 10, "failed": 0,
                        "escape_rate_n": 10, "escape_rate_k": 3, "escape_rate": 0.3, "escape_rate_lo": 0.1,
                        "escape_rate_hi": 0.6, "min_margin_n": 10, "min_margin": -0.1, "min_margin_lo": -0.3,
                        "min_margin_hi": 0.1})
    return out


@pytest.fixture
def figure():
    figs = []

    def make(metric: str, eps: list[float] | None = None):
        spec, _, ylabel, title = SPECS[metric]
        fig = F.metric_figure(F.series(EX, _stats()), EX, "intercept", spec, ylabel, title, eps=eps)
        figs.append(fig)
        return fig, fig.axes[0]

    yield make
    for f in figs:
        plt.close(f)


def _series(ax) -> list[ErrorbarContainer]:
    return [c for c in ax.containers if isinstance(c, ErrorbarContainer)]


def test_axis_labels_and_legend_are_words_with_n(figure):
    fig, ax = figure("escape_rate")
    xl = ax.get_xlabel()
    assert xl == "dropout probability p" and "[" not in xl and "." not in xl
    assert "[" not in ax.get_ylabel() and "escape rate" in ax.get_ylabel()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert len(labels) == 2 and all("n = 10" in t and "[" not in t and "policy = " in t for t in labels)
    assert "95 % Wilson" in fig.legends[0].get_title().get_text()
    for key in ("robots.n", "intruders[1].v_max", "faults[2].node"):  # no entry: still no path syntax
        assert "[" not in F.axis_words(key) and "." not in F.axis_words(key)


def test_two_series_at_the_same_x_are_dodged_and_marked(figure):
    _, ax = figure("escape_rate")
    a, b = _series(ax)
    xa, xb = list(a.lines[0].get_xdata()), list(b.lines[0].get_xdata())
    assert all(u != v for u, v in zip(xa, xb))
    for grid_x, u, v in zip(GRID["faults[0].p"], xa, xb):  # apart, yet each near its own grid value
        assert abs(u - grid_x) < 0.1 and abs(v - grid_x) < 0.1
    bars_a = sorted(seg[0][0] for seg in a.lines[2][0].get_segments())
    bars_b = sorted(seg[0][0] for seg in b.lines[2][0].get_segments())
    assert all(u != v for u, v in zip(bars_a, bars_b))  # the error bars too
    assert a.lines[0].get_marker() != b.lines[0].get_marker()
    assert a.lines[0].get_color() != b.lines[0].get_color()


def test_margin_figure_has_the_lines_at_zero_and_eps(figure):
    _, ax = figure("min_margin", eps=[0.5])

    def hline(y: float):
        return [ln for ln in ax.get_lines() if list(ln.get_xdata()) == [0, 1] and list(ln.get_ydata()) == [y, y]]

    assert hline(0.0) and "margin 0" in hline(0.0)[0].get_label()
    assert hline(0.5) and "ε = 0.5 m" in hline(0.5)[0].get_label()
    _, ax_rate = figure("escape_rate", eps=[0.5])
    assert not [ln for ln in ax_rate.get_lines() if list(ln.get_xdata()) == [0, 1]]  # a rate has neither


def test_a_sweep_directory_is_redrawn_from_its_files(tmp_path):
    """manifest.json, stats.csv and cfg/ (ε) as the report leaves them: the figures, no run."""
    points = []
    for i, point in enumerate(_point(p, pol) for p in GRID["faults[0].p"] for pol in GRID["intruders[0].policy"]):
        (tmp_path / "cfg").mkdir(exist_ok=True)
        (tmp_path / "cfg" / f"k{i}.json").write_text(json.dumps({"robots": {"eps": 0.5}}))
        points.append({"cfg": f"cfg/k{i}.json", "cfg_key": f"k{i}", "point": point})
    eff = {**asdict(EX), "plot": {"x": "faults[0].p"}}
    (tmp_path / "manifest.json").write_text(json.dumps({"effective": eff, "kind": "intercept", "points": points}))
    T.write_csv(tmp_path / "stats.csv", _stats(), T.stats_columns("intercept", list(GRID)))
    assert F.eps_by_point(tmp_path) == {json.dumps(p["point"], sort_keys=True): 0.5 for p in points}
    made = F.redraw(tmp_path)
    assert sorted(p.name for p in made) == ["escape_rate.png", "margin.png"]
    assert all(p.stat().st_size > 0 for p in made)
