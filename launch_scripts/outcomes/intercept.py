"""The intercepting kind's outcomes (Ch. 3-6): crossings, escapes and margins, the premises
(3.7)/(4.9), (5.10)/(5.22) and (C) at t0, and W(t)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from launch_scripts.outcomes import Outcomes
from launch_scripts.outcomes.free import Free, box
from launch_scripts.outcomes.metric import Metric, flag, num, when

COLUMNS = ("crossings", "escapes", "intercepted", "min_margin", "condition_holds", "W_t0", "W_rose",
           "W_rises", "W_climb", "max_H", "max_H_holds", "C_holds", "C_worst")


def row(s: dict[str, Any]) -> dict[str, Any]:
    cr = s.get("crossings") or []
    conds = s.get("condition_t0") or [{}]
    cond = dict(conds[0])  # several intruders: a condition holds when it holds for each
    if len(conds) > 1:
        for key in ("holds", "max_H_holds", "C_holds"):
            if key in cond:
                cond[key] = all(c.get(key) for c in conds)
        cond["W_t0"] = max(c.get("W_t0", -math.inf) for c in conds)
    return {"crossings": len(cr), "escapes": s.get("escapes"), "intercepted": s.get("intercepted"),
            "min_margin": min(c["margin"] for c in cr) if cr else "",
            "condition_holds": cond.get("holds", ""), "W_t0": cond.get("W_t0", ""),
            "W_rose": s.get("W_rose"), "W_rises": sum(int(w.get("rises") or 0) for w in s.get("W") or []),
            "W_climb": max((float(w.get("climb") or 0.0) for w in s.get("W") or []), default=""),
            "max_H": cond.get("max_H", ""), "max_H_holds": cond.get("max_H_holds", ""),
            "C_holds": cond.get("C_holds", ""), "C_worst": cond.get("C_worst", "")}


def _crossed(r: dict[str, Any]) -> bool:
    return (num(r.get("crossings")) or 0) > 0


def _escaped(r: dict[str, Any]) -> bool:
    return (num(r.get("escapes")) or 0) > 0


def _escaped_when(col: str) -> Any:
    return when(lambda r: _crossed(r) and flag(r[col]) is True, _escaped)


METRICS = (
    Metric("escape_rate", "escape rate", "rate", when(_crossed, _escaped), -1, headline=True, verdict=True),
    Metric("min_margin", "mean minimum margin", "mean", when(_crossed, lambda r: num(r["min_margin"])), +1, unit="m"),
    Metric("condition_share", "runs where (3.7)/(4.9) (ring: (5.10)) holds at t0", "rate",
           when(_crossed, lambda r: flag(r["condition_holds"]))),
    Metric("escape_rate_when_holds", "escape rate when (3.7)/(4.9) holds (ring: (5.10))", "rate",
           _escaped_when("condition_holds"), -1, verdict=True),
    Metric("escape_rate_when_max_H_holds", "escape rate when (5.22) holds", "rate",
           _escaped_when("max_H_holds"), -1, verdict=True),
    Metric("C_share", "runs where (C) holds at t0", "rate", when(_crossed, lambda r: flag(r["C_holds"]))),
    Metric("escape_rate_when_C_holds", "escape rate when (C) holds", "rate", _escaped_when("C_holds"), -1,
           verdict=True),
    Metric("W_rose_rate", "runs where W rose", "rate", lambda r: flag(r["W_rose"])),
)


def brief(s: dict[str, Any]) -> str:
    return f"{len(s.get('crossings') or [])} crossings, {s.get('escapes')} escapes"


def robustness(r: dict[str, Any], sc: Any) -> float:
    """The smallest crossing margin (m); ε when nobody crossed."""
    cr = r.get("crossings") or []
    return min(c["margin"] for c in cr) if cr else float(sc.robots.eps)


def premise(r: dict[str, Any], sc: Any) -> tuple[float, str]:
    """(margin, equation): >= 0 when the premise holds at t0."""
    conds = r.get("condition_t0") or []
    eps = float(sc.robots.eps)
    if sc.siege:
        return eps - max(c["max_H"] for c in conds), "(5.22)"
    if sc.robots.law == "cell_guard":
        return eps - max(c["C_worst"] for c in conds), "(C)"
    return min(eps - c["W_t0"] for c in conds), "(3.7)" if sc.robots.k == 1 else "(4.9)"


def free(path: str, sc: Any) -> Any:
    """robots.start searched on S and intruders[j].start in R; None for any other field."""
    if path == "robots.start":
        return _robot_starts(sc)
    if path.startswith("intruders[") and path.endswith("].start"):
        return _intruder_start(path, sc)
    return None


def _robot_starts(sc: Any) -> Any:
    """robots.start on S (Ch. 3–6): n arc lengths, sorted; on the siege ring each group on its half."""
    L = sc.build_curve().length
    n = sc.robots.n
    halves = [(0.0, L / 2, sc.m1), (L / 2, L, n - sc.m1)] if sc.siege else [(0.0, L, n)]

    def dec(u: np.ndarray) -> Any:
        out, i = [], 0
        for a, b, k in halves:
            out += sorted(float(a + x * (b - a)) for x in np.clip(u[i:i + k], 0, 1))
            i += k
        return out

    def enc(v: Any) -> np.ndarray:
        out, i = [], 0
        for a, b, k in halves:
            out += [(x - a) / (b - a) for x in v[i:i + k]]
            i += k
        return np.clip(np.asarray(out), 0, 1)

    return Free("robots.start", n, dec, enc)


def _intruder_start(path: str, sc: Any) -> Any:
    """intruders[j].start in R (Ch. 3–6): the disk by polar coordinates, a polygon by its bounding
    box (points outside R are not valid scenarios: penalised)."""
    rg = sc.region
    if rg.kind == "disk":
        c, r = np.asarray(rg.center, float), rg.radius * (1 - 1e-9)

        def dec(u: np.ndarray) -> Any:
            u = np.clip(u, 0, 1)
            p = c + r * math.sqrt(u[0]) * np.array([math.cos(2 * math.pi * u[1]), math.sin(2 * math.pi * u[1])])
            return [float(p[0]), float(p[1])]

        def enc(v: Any) -> np.ndarray:
            d = np.asarray(v, float) - c
            return np.asarray([min(1.0, float(d @ d) / r ** 2), (math.atan2(d[1], d[0]) / (2 * math.pi)) % 1.0])

        return Free(path, 2, dec, enc)
    vs = np.asarray(rg.vertices, float)
    return Free(path, 2, *box(vs.min(axis=0), vs.max(axis=0)))


OUTCOMES = Outcomes(
    COLUMNS, row, METRICS,
    shown=("escape_rate", "min_margin", "escape_rate_when_holds", "escape_rate_when_max_H_holds", "C_share",
           "escape_rate_when_C_holds", "W_rose_rate"),
    figures=(("escape_rate", "escape_rate.png", "escape rate (fraction of runs)", "escape rate"),
             ("min_margin", "margin.png", "mean minimum margin ε − d_k (m)", "mean minimum margin ε − d_k")),
    brief=brief, robustness=robustness, premise=premise, free=free, aliases={"escaped": _escaped})
