"""What a sweep's figures are drawn with: the words of their axes, one marker per series, the
series themselves (dodged at each x) and their intervals as error bars. Shared by the sweep's
figures (launch_scripts/sweep/figures.py) and a kind's own (its ``Outcomes.extra_figures``)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

#: Words for the grid keys the shipped experiments use (axis labels are words with units).
AXIS_WORDS = {
    "faults[0].p": "dropout probability p", "faults[0].radius": "jammer radius (m)", "faults": "faults injected",
    "robots.policy": "method", "corridor.k": "corridor k (2k blocks)", "intruders[0].kind": "intruder kind",
    "intruders[0].v": "intruder speed v_I (m/s)", "intruders[0].policy": "intruder policy",
    "intruders": "intruders (policy × number)", "robots.eta": "η of (6.9)", "robots.law": "navigation law",
    "robots.safety": "safety extension",
    "robots.mu4": "μ4", "robots.sojourn": "sojourn time (s)", "field.speed_fraction": "obstacle speed / robot speed",
    "robots.n": "number of robots", "robots.eps": "ε (m)", "robots.k": "k", "robots.v_max": "robot speed V_R (m/s)",
    "robots.v": "robot speed v (m/s)", "intruders[0].v_max": "intruder speed V_I (m/s)",
    "dt": "time step dt (s)", "duration": "duration (s)", "corridor.R": "sensing radius R (m)",
    "robots.lam": "intrusion rate λ (1/(m² s))",
}

#: One marker per series (with its own colour), so that series stay apart in print and in grey.
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h")

#: Symbols written as matplotlib mathtext in the figures (the report's tables keep them plain).
_TEX = {"v_I": "$v_I$", "V_I": "$V_I$", "V_R": "$V_R$", "d_k": "$d_k$", "μ4": r"$\mu_4$"}


def axis_words(key: str) -> str:
    """A grid key in words: its entry in AXIS_WORDS, else the path's names without its syntax
    (``robots.v_max`` -> ``robots v max``)."""
    if key in AXIS_WORDS:
        return AXIS_WORDS[key]
    words = [p.split("[")[0].replace("_", " ") for p in key.split(".")]
    return " ".join(w for w in words if w) or key


def tex(text: str) -> str:
    """The symbols of _TEX as mathtext where they stand as words (``igd_killed`` stays as it is)."""
    for plain, math_ in _TEX.items():
        text = re.sub(rf"(?<![\w$]){re.escape(plain)}(?![\w$])", lambda _: math_, text)  # noqa: B023 - used at once, in this iteration
    return text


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

    def offsets(self, slots: int) -> list[float]:
        """A horizontal offset per series slot: together they span at most 5 % of the x range and
        a third of the smallest gap between two grid values, centred on the grid value."""
        ps = sorted({self.pos(v) for v in self.xvals})
        span = (ps[-1] - ps[0]) or 1.0
        gap = min((b - a for a, b in zip(ps, ps[1:])), default=span)
        width = min(0.05 * span, gap / 3) if slots > 1 else 0.0
        return [(i - (slots - 1) / 2) * width / max(1, slots - 1) for i in range(slots)]

    def finish(self, ax: Any, ylabel: str) -> None:
        """Ticks at the grid's own values (their words where not numbers), the axis labels, a grid."""
        ax.set_xticks([self.pos(v) for v in self.xvals])
        ax.set_xticklabels([short(v).replace("_", " ") for v in self.xvals], fontsize=8)
        ax.tick_params(axis="y", labelsize=8)
        ps = [self.pos(v) for v in self.xvals]
        pad = 0.06 * ((max(ps) - min(ps)) or 1.0)
        ax.set_xlim(min(ps) - pad, max(ps) + pad)
        ax.set_xlabel(tex(axis_words(self.x)))
        ax.set_ylabel(tex(ylabel))
        ax.grid(alpha=0.3)


def ntxt(g: list[dict[str, Any]], name: str) -> str:
    ns = sorted({int(r[f"{name}_n"]) for r in g if r[f"{name}_n"] == r[f"{name}_n"]})
    if not ns:
        return "n = 0"
    return f"n = {ns[0]}" if len(ns) == 1 else f"n = {ns[0]}–{ns[-1]}"


def err_bars(g: list[dict[str, Any]], name: str) -> list[list[float]]:
    """The interval as error-bar lengths below and above (0 where the metric has no value)."""
    def ok(r: dict[str, Any]) -> bool:
        return all(isinstance(r.get(c), (int, float)) and r[c] == r[c] for c in (name, f"{name}_lo", f"{name}_hi"))
    return [[max(0.0, r[name] - r[f"{name}_lo"]) if ok(r) else 0.0 for r in g],
            [max(0.0, r[f"{name}_hi"] - r[name]) if ok(r) else 0.0 for r in g]]
