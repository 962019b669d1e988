"""A sweep's figures: each kind's plotted metrics against the plot's x, one series per combination
of the other grid keys, with the 95 % intervals of stats.csv and n in the legend.

Series at the same x are dodged (a small horizontal offset each) and each has its own colour and
marker, so that no point or interval hides another; margin figures draw the line at 0 (intercepted
at or above) and, where the sweep's scenarios give ε, the line at ε (a robot on the crossing).
The legend sits below the axes, where it covers no data.

    python -m launch_scripts.sweep.figures SWEEP_DIR...

redraws a sweep directory's figures from its stats.csv (and its exact/ and cfg/ files where it has
them) without running or recomputing anything.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.outcomes import of as outcomes
from launch_scripts.outcomes.plot import MARKERS, Series, axis_words, err_bars, ntxt, short, tex
from launch_scripts.sweep import table as T
from launch_scripts.sweep.experiment import Experiment
from picket.config import load


def series(ex: Experiment, stats: list[dict[str, Any]]) -> Series | None:
    keys = list(ex.grid)
    if not keys:
        return None
    x = ex.plot.x or keys[0]
    others = [k for k in keys if k != x]
    xvals = ex.grid[x]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xvals)
    sr = Series(x, xvals, numeric, {})
    for st in stats:
        pt = json.loads(st["point"])
        label = ", ".join(f"{axis_words(k)} = {short(pt[k])}" for k in others) or "all runs"
        sr.groups.setdefault(label, []).append({**st, "_x": pt[x]})
    for g in sr.groups.values():
        g.sort(key=lambda r: sr.pos(r["_x"]))
    return sr


def _draw(ax: Any, sr: Series, kind: str, names: list[str], exact: dict[str, float] | None) -> None:
    """Every (metric, series) pair at its own dodge slot; series by colour and marker, metrics by
    line style (the second dashed, open markers); the exact headline as a cross at its series' x."""
    offs = sr.offsets(len(names) * len(sr.groups))
    one = len(names) == 1
    for j, name in enumerate(names):
        m = T.metric(kind, name)
        for gi, (label, g) in enumerate(sr.groups.items()):
            xs = [sr.pos(r["_x"]) + offs[j * len(sr.groups) + gi] for r in g]
            color, marker = f"C{gi % 10}", MARKERS[gi % len(MARKERS)]
            what = label if one else (m.label if label == "all runs" else f"{m.label}, {label}")
            ax.errorbar(xs, [r[name] for r in g], yerr=err_bars(g, name), color=color, marker=marker, capsize=3,
                        markersize=6, linestyle="-" if j == 0 else "--", mfc=color if j == 0 else "white",
                        label=tex(f"{what} ({ntxt(g, name)})"))
            pts = [(x, exact[r["point"]]) for x, r in zip(xs, g) if exact and m.headline and r["point"] in exact]
            if pts:
                ax.plot(*zip(*pts), marker="x", linestyle="none", markersize=10, mew=1.6, color=color,
                        label="_nolegend_", zorder=4)
    if exact and any(T.metric(kind, n).headline for n in names):
        ax.plot([], [], marker="x", linestyle="none", markersize=10, mew=1.6, color="0.2",
                label="exact expectation over the appearance time (in its series' colour)")


def _reference_lines(ax: Any, eps: list[float]) -> None:
    """The margin's two lines: 0 (intercepted at or above, escaped below) and ε, its ceiling."""
    ax.axhline(0.0, color="k", linewidth=1.0, label="margin 0: intercepted at or above, escaped below", zorder=1)
    for e in eps:
        ax.axhline(e, color="0.35", linestyle=":", linewidth=1.2, zorder=1,
                   label=f"margin ε = {e:g} m: a robot on the crossing point (the most it can be)")


def _legend(fig: Any, ax: Any, title: str) -> None:
    """Below the axes (outside the data), one column, the interval named in its title."""
    handles, labels = ax.get_legend_handles_labels()
    order = sorted(range(len(handles)), key=lambda i: labels[i].startswith("margin"))  # the data first
    handles, labels = [handles[i] for i in order], [labels[i] for i in order]
    fig.legend(handles, labels, loc="outside lower center", fontsize=8, title=title, title_fontsize=8,
               frameon=False)


def interval_words(kind: str, names: list[str]) -> str:
    ms = [T.metric(kind, n) for n in names]
    what = {"rate": "95 % Wilson interval", "mean": "95 % Student t interval of the mean"}
    ws = sorted({what[m.kind] for m in ms})
    return f"bars: {' / '.join(ws)}; n: runs where the metric is defined, per point"


def metric_figure(sr: Series, ex: Experiment, kind: str, spec: str, ylabel: str, title: str,
                  exact: dict[str, float] | None = None, eps: list[float] | None = None,
                  tag: str | None = None) -> Any:
    """One figure of a kind's metric (``a+b``: two metrics) against the plot's x; the figure is
    returned open (the caller saves and closes it)."""
    import matplotlib  # noqa: PLC0415 - matplotlib: only to draw (~0.4 s)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib: only to draw (~0.4 s)

    names = spec.split("+")
    entries = len(names) * len(sr.groups) + (1 if exact else 0) + (1 + len(eps or []) if "min_margin" in names else 0)
    fig, ax = plt.subplots(figsize=(6.4, 3.9 + 0.2 * entries), layout="constrained")
    _draw(ax, sr, kind, names, exact)
    if "min_margin" in names:
        _reference_lines(ax, eps or [])
    if all(T.metric(kind, n).kind == "rate" for n in names):
        ax.set_ylim(-0.04, 1.04)
    sr.finish(ax, ylabel)
    fig.suptitle(tex(f"{title} against {axis_words(sr.x).split(' (')[0]}"), fontsize=10)
    ax.set_title(f"sweep {tag or ex.name}", fontsize=8, color="0.35")
    _legend(fig, ax, interval_words(kind, names))
    return fig


def write_figures(sd: Path, ex: Experiment, kind: str, stats: list[dict[str, Any]],
                  exact: dict[str, float] | None = None, eps: list[float] | None = None,
                  tag: str | None = None) -> list[Path]:
    """The kind's figures. ``exact``: point (JSON) -> the headline's exact value, drawn as a cross;
    ``eps``: the ε of the margin figure (default: read from the sweep's cfg/ files); ``tag``: the
    sweep's name in the figures (default: the experiment's)."""
    import matplotlib  # noqa: PLC0415 - matplotlib: only to draw (~0.4 s)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib: only to draw (~0.4 s)

    sr = series(ex, stats)
    if sr is None:
        return []
    if eps is None:
        eps = sorted(set(eps_by_point(Path(sd)).values()))
    made = []
    oc = outcomes(kind)
    for spec, fname, ylabel, title in oc.figures:
        fig = metric_figure(sr, ex, kind, spec, ylabel, title, exact, eps, tag)
        fig.savefig(Path(sd) / fname, dpi=110)
        plt.close(fig)
        made.append(Path(sd) / fname)
    if oc.extra_figures is not None:
        made += oc.extra_figures(Path(sd), sr, plt, tag or ex.name)
    return made


# --------------------------------------------------------------------------- redrawing a sweep directory


def read_stats(path: Path, grid: list[str]) -> list[dict[str, Any]]:
    """stats.csv with its numbers as floats (nan where empty); the grid values and point as written."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        line: dict[str, Any] = {}
        for k, v in r.items():
            if k in grid or k == "point":
                line[k] = v
                continue
            try:
                line[k] = float(v) if v != "" else math.nan
            except ValueError:
                line[k] = v
        out.append(line)
    return out


def eps_by_point(sd: Path) -> dict[str, float]:
    """Point (JSON) -> the robots' ε of its scenario, from the sweep's manifest and cfg/ files
    (empty where the sweep has none)."""
    try:
        man = json.loads((Path(sd) / "manifest.json").read_text())
        out = {}
        for p in man.get("points") or []:
            cfg = json.loads((Path(sd) / p["cfg"]).read_text())
            e = (cfg.get("robots") or {}).get("eps")
            if isinstance(e, (int, float)):
                out[json.dumps(p["point"], sort_keys=True)] = float(e)
        return out
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def exact_by_point(sd: Path) -> dict[str, float]:
    """Point (JSON) -> its cached exact headline (exact/<cfg key>.json, written by the report)."""
    try:
        man = json.loads((Path(sd) / "manifest.json").read_text())
    except (OSError, ValueError):
        return {}
    out = {}
    for p in man.get("points") or []:
        try:
            e = json.loads((Path(sd) / "exact" / f"{p['cfg_key']}.json").read_text())
        except (OSError, ValueError, KeyError):
            continue
        if e.get("exact"):
            out[json.dumps(p["point"], sort_keys=True)] = float(e["p_detect"])
    return out


def redraw(sd: Path) -> list[Path]:
    """A sweep directory's figures again, from its manifest.json, stats.csv, exact/ and cfg/ (no
    run, no statistic recomputed); the figures name the sweep by its directory."""
    sd = Path(sd)
    man = json.loads((sd / "manifest.json").read_text())
    ex = load(Experiment, man["effective"])
    stats = read_stats(sd / "stats.csv", list(ex.grid))
    return write_figures(sd, ex, man["kind"], stats, exact_by_point(sd) or None, tag=sd.name)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m launch_scripts.sweep.figures",
                                 description="redraw sweep directories' figures from their stats.csv")
    ap.add_argument("sweep_dir", nargs="+")
    a = ap.parse_args(argv)
    for d in a.sweep_dir:
        if not (Path(d) / "stats.csv").is_file() or not (Path(d) / "manifest.json").is_file():
            print(f"picket: error: {d} has no stats.csv and manifest.json (run picket report first)", file=sys.stderr)
            return exits.BAD_INPUT
        for p in redraw(Path(d)):
            print(p)
    return exits.OK


if __name__ == "__main__":
    sys.exit(main())
