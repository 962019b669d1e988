"""The tables of ``picket radio-study`` (launch_scripts/studies/radio_study.py): per loss p, the injected
and the real arm side by side, with intervals (picket/stats.py), and the real links' statistics."""

from __future__ import annotations

import math
from typing import Any

from picket import stats

#: the game modes a robot's epoch is counted in (its ``modes`` in summary.json: agents/igd/robot.py)
MODES = ("coop", "noncoop", "absent")
METRICS = [*(f"{m}_share" for m in MODES), "epochs_per_period", "wall_s"]


def _ci(lo: float, hi: float) -> list[float]:
    return [round(lo, 4), round(hi, 4)]


def _links(traces: list[dict[str, list[int]]], p: float) -> dict[str, Any]:
    """Pooled over every link and seed of one p: the loss rate (Clopper–Pearson), the mean of the
    per-link rates (t), the burst lengths and the fitted Gilbert model, against Bernoulli(p)'s."""
    seqs = [s for tr in traces for s in tr.values()]
    k, n = sum(sum(s) for s in seqs), sum(len(s) for s in seqs)
    per = [sum(s) / len(s) for s in seqs if s]
    m, hw = stats.mean_ci(per)
    bl = [b for s in seqs for b in stats.bursts(s)]
    joined = [x for s in seqs for x in s + [0]]  # a delivered tick between links: no burst spans two
    pgb, pbg = stats.gilbert_fit(joined)
    return {"k": k, "n": n, "rate": k / n if n else math.nan, "rate_ci": _ci(*stats.clopper_pearson(k, n)),
            "links": len(per), "per_link_mean": m, "per_link_ci": _ci(m - hw, m + hw),
            "per_link_min": min(per, default=math.nan), "per_link_max": max(per, default=math.nan),
            "burst_mean": sum(bl) / len(bl) if bl else math.nan, "burst_max": max(bl, default=0),
            "burst_bernoulli": 1 / (1 - p) if p < 1 else math.inf,
            "gilbert": [pgb, pbg], "gilbert_bernoulli": [p, 1 - p]}


def summarise(rows: list[dict[str, Any]], traces: dict[tuple[float, int], dict[str, list[int]]],
              transport: dict[str, dict[str, Any]], params: dict[str, Any]) -> dict[str, Any]:
    """Everything radio.md shows, as data (radio.json); ``params``: the study's, with ``mark`` (the
    tick the loss starts from)."""
    out: dict[str, Any] = {"params": dict(params), "rows": rows, "transport": transport, "by_p": {}}
    for p in sorted({r["p"] for r in rows}):
        arm = {a: sorted((r for r in rows if r["p"] == p and r["arm"] == a), key=lambda r: r["seed"])
               for a in ("injected", "real")}
        inj, real = arm["injected"], arm["real"]
        e: dict[str, Any] = {"n": len(real)}
        for name, xs in arm.items():
            k = sum(r["detected"] for r in xs)
            e[name] = {"detected": k, "detected_ci": _ci(*stats.wilson(k, len(xs)))}
            for mname in METRICS:  # (epochs per period: None in a run without a whole period)
                mm, hw = stats.mean_ci([float(r[mname]) for r in xs if r[mname] is not None])
                e[name][mname] = [mm, hw]
        d = stats.rate_diff_paired([r["detected"] for r in real], [r["detected"] for r in inj])
        e["diff"] = {"detected": [d.est, d.lo, d.hi, d.test]}
        for mname in METRICS:
            both = [(a[mname], b[mname]) for a, b in zip(real, inj) if a[mname] is not None and b[mname] is not None]
            d = stats.mean_diff([float(a) for a, _ in both], [float(b) for _, b in both], paired=True)
            e["diff"][mname] = [d.est, d.lo, d.hi, d.test]
        late = sum(r["radio_late"] or 0 for r in real)
        lost = sum(r["radio_lost"] or 0 for r in real)
        e["late_of_lost"] = late / lost if lost else math.nan
        e["links"] = _links([traces[(p, r["seed"])] for r in real], p)
        out["by_p"][str(p)] = e
    return out


def _f(x: float, nd: int = 3) -> str:
    return "–" if x != x else f"{x:.{nd}f}"


def markdown(data: dict[str, Any]) -> str:
    pr = data["params"]
    lines = ["# Injected against real radio loss, IGD (issue #23)", "",
             f"`sudo picket radio-study --p {pr['p']} --seeds {pr['seeds']} --duration {pr['duration']} "
             f"--deadline {pr['deadline']} --out docs/results` (the radio lab: launch_scripts/studies/radiolab.py).",
             "",
             f"IGD, k = 1 (6 robots, 30 directed radio links), {pr['duration']} s per run, the whole mission; "
             f"loss from tick {pr['mark']} on. The seed varies the intruder's appearance time; in the real arm, "
             "the losses come from the kernel's random numbers, not from the seed. n = seeds per p, the same seeds "
             "in both arms; real − injected is paired by seed (Newcombe for the detection rate, t for means). "
             "Rates: Wilson intervals; means: 95 % t intervals (± half-width).", "",
             "## Outcomes", "",
             "| p | n | arm | detected | coop share | non-coop share | alone share | epochs / period | wall s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for p, e in data["by_p"].items():
        for a in ("injected", "real"):
            x = e[a]
            ms = " | ".join(f"{_f(x[m][0])} ± {_f(x[m][1])}" for m in METRICS)
            lines.append(f"| {p} | {e['n']} | {a} | {x['detected']}/{e['n']} [{x['detected_ci'][0]:.2f}, "
                         f"{x['detected_ci'][1]:.2f}] | {ms} |")
        dd = e["diff"]
        ms = " | ".join(f"{_f(dd[m][0])} [{_f(dd[m][1])}, {_f(dd[m][2])}]" for m in METRICS)
        lines.append(f"| {p} | {e['n']} | real − injected | {_f(dd['detected'][0], 2)} [{_f(dd['detected'][1], 2)}, "
                     f"{_f(dd['detected'][2], 2)}] | {ms} |")
    lines += ["", "## The real links", "",
              "Each directed link's delivery trace from two ticks after the run's first lost batch on, "
              "a batch per tick (1 = lost: it did not come before the robot decided), pooled over the links and "
              "seeds of each p. "
              "The pooled rate's Clopper–Pearson interval assumes independent batches; the per-link mean's "
              "t interval is over links × seeds.", "",
              "| p | batches | pooled loss | per-link mean | per-link min–max | late share of lost | mean burst "
              "(Bernoulli) | longest | Gilbert P(g→b), P(b→g) (Bernoulli) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for p, e in data["by_p"].items():
        ln = e["links"]
        lines.append(
            f"| {p} | {ln['n']} | {_f(ln['rate'])} [{_f(ln['rate_ci'][0])}, {_f(ln['rate_ci'][1])}] | "
            f"{_f(ln['per_link_mean'])} [{_f(ln['per_link_ci'][0])}, {_f(ln['per_link_ci'][1])}] | "
            f"{_f(ln['per_link_min'])}–{_f(ln['per_link_max'])} | {_f(e['late_of_lost'])} | "
            f"{_f(ln['burst_mean'], 2)} ({_f(ln['burst_bernoulli'], 2)}) | {ln['burst_max']} | "
            f"{_f(ln['gilbert'][0])}, {_f(ln['gilbert'][1])} ({_f(ln['gilbert_bernoulli'][0])}, "
            f"{_f(ln['gilbert_bernoulli'][1])}) |")
    if data.get("transport"):
        lines += ["", "## UDP against TCP on the radio (one run each, seed 1)", "",
                  "| link | p | pooled loss | late share | wall s | detected |", "|---|---|---|---|---|---|"]
        for link, t in data["transport"].items():
            late = (t["radio_late"] or 0) / t["radio_lost"] if t.get("radio_lost") else math.nan
            lines.append(f"| {link} | {t['p']} | {_f(t['loss'])} | {_f(late)} | {_f(t['wall_s'], 1)} | "
                         f"{t['detected']} |")
    return "\n".join(lines) + "\n"
