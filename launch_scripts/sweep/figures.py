"""A sweep's figures: each kind's plotted metrics against the plot's x, one series per combination
of the other grid keys, with the 95 % intervals of stats.csv and n in the legend."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launch_scripts.sweep import table as T
from launch_scripts.sweep.experiment import Experiment

#: (metric, file, y label) per kind; a second metric after "+" is drawn dashed, without interval.
FIGURES: dict[str, list[tuple[str, str, str]]] = {
    "intercept": [("escape_rate", "escape_rate.png", "escape rate (95 % Wilson CI)"),
                  ("min_margin", "margin.png", "mean minimum margin, m (95 % t CI)")],
    "igd": [("detection_rate", "detection_rate.png", "detection rate (95 % Wilson CI)")],
    "nav": [("collision_rate+reach_rate", "collisions.png", "share of runs (collision: 95 % Wilson CI)")],
}

#: Words for the grid keys the shipped experiments use (axis labels are words with units).
AXIS_WORDS = {
    "faults[0].p": "dropout probability p", "faults[0].radius": "jammer radius (m)", "faults": "faults",
    "robots.policy": "method", "corridor.k": "corridor k (2k blocks)", "intruders[0].kind": "intruder kind",
    "intruders[0].v": "intruder speed v_I (m/s)", "intruders[0].policy": "intruder policy",
    "intruders": "intruders", "robots.eta": "η of (6.9)", "robots.law": "law", "robots.safety": "safety extension",
    "robots.mu4": "μ4", "robots.sojourn": "sojourn time (s)", "field.speed_fraction": "obstacle speed / robot speed",
}


def axis_words(key: str) -> str:
    return AXIS_WORDS.get(key, key)


def short(v: Any) -> str:
    """A grid value in a few words: lists of intruders by policy, lists of faults by kind."""
    if not isinstance(v, list):
        return str(v)
    if not v:
        return "none"
    if not all(isinstance(x, dict) for x in v):
        return str(v)
    if all("policy" in x for x in v):
        pols = [str(x["policy"]) for x in v]
        return pols[0] + (f" ×{len(pols)}" if len(pols) > 1 else "") if len(set(pols)) == 1 else " + ".join(pols)
    if all("kind" in x for x in v):
        return " + ".join(f"{x['kind']} {x.get('node', '')}".strip() for x in v)
    return f"{len(v)} items"


@dataclass
class Series:
    """The x key, its grid values, and one series (sorted by x) per combination of the other keys."""

    x: str
    xvals: list[Any]
    numeric: bool
    groups: dict[str, list[dict[str, Any]]]

    def pos(self, v: Any) -> float:
        return float(v) if self.numeric else float(next(k for k, w in enumerate(self.xvals) if w == v))

    def finish(self, ax: Any, ylabel: str) -> None:
        if not self.numeric:
            ax.set_xticks(range(len(self.xvals)))
            ax.set_xticklabels([short(v) for v in self.xvals], fontsize=7)
        else:  # ticks at the grid's own values
            ax.set_xticks([float(v) for v in self.xvals])
            ax.set_xticklabels([short(v) for v in self.xvals], fontsize=7)
        ax.set_xlabel(axis_words(self.x))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)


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
        label = ", ".join(f"{axis_words(k)} = {short(pt[k])}" for k in others) or ex.name
        sr.groups.setdefault(label, []).append({**st, "_x": pt[x]})
    for g in sr.groups.values():
        g.sort(key=lambda r: sr.pos(r["_x"]))
    return sr


def write_figures(sd: Path, ex: Experiment, kind: str, stats: list[dict[str, Any]],
                  exact: dict[str, float] | None = None) -> list[Path]:
    """The kind's figures. ``exact``: point (JSON) -> the headline's exact value, drawn as a cross."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sr = series(ex, stats)
    if sr is None:
        return []
    made = []
    n_groups = max(1, len(sr.groups))
    span = (max(sr.pos(v) for v in sr.xvals) - min(sr.pos(v) for v in sr.xvals)) or 1.0
    for spec, fname, ylabel in FIGURES[kind]:
        name, _, second = spec.partition("+")
        m = T.metric(kind, name)
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for gi, (label, g) in enumerate(sr.groups.items()):
            # series at the same x are offset a little so that none hides another
            off = (gi - (n_groups - 1) / 2) * 0.012 * span
            xs = [sr.pos(r["_x"]) + off for r in g]
            ys = [r[name] for r in g]
            err = [[max(0.0, r[name] - r[f"{name}_lo"]) if r[name] == r[name] else 0.0 for r in g],
                   [max(0.0, r[f"{name}_hi"] - r[name]) if r[name] == r[name] else 0.0 for r in g]]
            ns = sorted({int(r[f"{name}_n"]) for r in g})
            ntxt = f"n = {ns[0]}" if len(ns) == 1 else f"n = {ns[0]}–{ns[-1]}"
            line = ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, label=f"{m.label}, {label} ({ntxt})")
            ex_pts = [(x, exact[r["point"]]) for x, r in zip(xs, g) if exact and r["point"] in exact and m.headline]
            if ex_pts:
                ax.plot([p[0] for p in ex_pts], [p[1] for p in ex_pts], marker="x", linestyle="none", markersize=9,
                        color=line[0].get_color(), label="× exact over the appearance time" if gi == 0 else "_nolegend_")
            if second:
                m2 = T.metric(kind, second)
                ax.plot(xs, [r[second] for r in g], marker="s", linestyle="--", color=line[0].get_color(),
                        label=f"{m2.label}, {label}")
        if name == "min_margin":
            ax.axhline(0.0, color="k", linewidth=0.8)
        if m.kind == "rate":
            ax.set_ylim(-0.03, 1.03)
        sr.finish(ax, ylabel)
        ax.set_title(ex.name)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(sd / fname, dpi=110)
        plt.close(fig)
        made.append(sd / fname)
    if kind == "igd":
        made += _modes_figure(sd, sr, plt)
    return made


def _modes_figure(sd: Path, sr: Series, plt: Any) -> list[Path]:
    """The share of epochs in each game mode, for the series that play IGD."""
    playing = {lb: g for lb, g in sr.groups.items()
               if any((r["coop_share"] or 0) + (r["noncoop_share"] or 0) > 0 for r in g if r["coop_share"] == r["coop_share"])}
    if not playing:
        return []
    fig, axs = plt.subplots(1, len(playing), figsize=(4.2 * len(playing), 3.6), squeeze=False)
    for ax, (label, g) in zip(axs[0], playing.items()):
        xs = [sr.pos(r["_x"]) for r in g]
        for col, name in (("coop_share", "coop"), ("noncoop_share", "non-coop"), ("absent_share", "absent")):
            ax.plot(xs, [r[col] for r in g], marker="o", label=name)
        sr.finish(ax, "share of epochs")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(label, fontsize=8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(sd / "modes.png", dpi=110)
    plt.close(fig)
    return [sd / "modes.png"]
