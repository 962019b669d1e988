"""Seeded studies of Theorems 3.1/4.1 with the in-process engine (same nodes, frames and laws as
a multi-process run; see launch_scripts/run/engine.py).

    python -m launch_scripts.studies.studies intercept [--seeds N] [--out DIR] [--markdown FILE]

``--out DIR`` (default docs/results, created if missing) is the parent directory of the JSON: the
study writes ``DIR/intercept.json``, ``DIR/dropout_inprocess.json`` or ``DIR/igd_inprocess.json``
(``OUT_NAMES``); ``--from-json`` reads ``DIR/intercept.json`` back.

A *random configuration* (seed) draws the robots uniformly (sorted) on S and the intruder uniformly
in R at least 1 m from S, from (seed, ids) only. ``condition`` selects configurations where
(3.7)/(4.9) holds at t0 (``holds``), fails (``fails``), or either.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, cast

import numpy as np

from launch_scripts import exits
from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.outdir import out_file
from picket import rng
from picket.faultspec import FaultSpec
from picket.geometry import cell_condition, threat
from picket.runinfo import write_text_atomic
from picket.scenarios import load as S
from picket.scenarios.common import TelemetrySpec
from picket.scenarios.intercept import CurveSpec, IntruderSpec, RegionSpec, RobotsSpec, Scenario
from picket.scenarios.load import resolve
from picket.stats import CONF, rate_diff_paired, wilson

#: the file each study writes under ``--out DIR``
OUT_NAMES = {"intercept": "intercept.json", "dropout": "dropout_inprocess.json", "igd": "igd_inprocess.json"}

CURVES = {
    # The reference setting: straight S of length 20.
    "straight": (CurveSpec("segment", points=((0.0, 0.0), (20.0, 0.0))),
                 RegionSpec("polygon", vertices=((0.0, 0.0), (20.0, 0.0), (20.0, 15.0), (0.0, 15.0)))),
    # A curved S: the lower 140 degrees of a circle of radius 10 (arc length 24.43 m); R the disk.
    "curved": (CurveSpec("arc", center=(0.0, 0.0), radius=10.0, theta0_deg=200.0, theta1_deg=340.0),
               RegionSpec("disk", center=(0.0, 0.0), radius=10.0)),
}


def random_config(seed: int, curve: str = "straight", k: int = 1, n: int = 5, v_r: float = 3.0,
                  v_i: float = 4.2, eps: float = 0.5, law: str | None = None, policy: str = "dash",
                  params: dict[str, Any] | None = None, duration: float = 30.0, dt: float = 0.05,
                  telemetry: bool = False, spread: str = "uniform", plugin: str = "",
                  plugin_class: str = "") -> Scenario:
    """``spread``: "uniform" (sorted uniform robots on S) or "jitter" (even spacing, each robot moved
    by up to ±40 % of the spacing). ``policy = "plugin"`` with ``plugin`` (a file) and
    ``plugin_class``: a plug-in intruder, as in a scenario file (docs/plugins.md)."""
    cs, rs = CURVES[curve]
    L = cs.build().length
    g = rng.generator(seed, "study", curve, n, k, spread)
    if spread == "jitter":
        base = (np.arange(n) + 0.5) * L / n
        start = tuple(float(x) for x in np.sort(np.clip(base + g.uniform(-0.4, 0.4, n) * L / n, 0, L)))
    else:
        start = tuple(float(x) for x in np.sort(g.uniform(0.0, L, n)))
    if law is None:
        law = ("eps_simplified" if k == 1 else "k_simplified") if v_i >= v_r else \
              ("eps_general" if k == 1 else "k_general")
    sc = Scenario(
        name=f"study_{curve}_k{k}", curve=cs, region=rs,
        robots=RobotsSpec(n=n, v_max=v_r, eps=eps, law=law, k=k, start=start),
        intruders=(IntruderSpec(policy=policy, v_max=v_i, start="random", min_clearance=1.0,
                                params=dict(params or {}), plugin=str(Path(plugin).resolve()) if plugin else "",
                                plugin_class=plugin_class),),
        seed=seed, dt=dt, duration=duration,
        telemetry=dataclasses.replace(cast(TelemetrySpec, Scenario.__dataclass_fields__["telemetry"].default),
                                      enabled=telemetry),
    )
    return resolve(sc)


def condition_t0(sc: Scenario) -> float:
    """W(t0) of (3.7)/(4.9) for the scenario's first intruder (t0 = 0)."""
    return threat(sc.build_curve(), np.asarray(sc.robots.start), np.asarray(sc.intruders[0].start),
                  sc.robots.v_max / sc.intruders[0].v_max, sc.robots.k, sc.telemetry.w_step)[0]


def configs(n_wanted: int, condition: str, first_seed: int = 0, max_tries: int = 200000,
            **kw: Any) -> list[Scenario]:
    """The first ``n_wanted`` random configurations (seeds from ``first_seed``) meeting ``condition``."""
    out: list[Scenario] = []
    seed = first_seed
    while len(out) < n_wanted and seed < first_seed + max_tries:
        sc = random_config(seed, **kw)
        w = condition_t0(sc)
        eps = sc.robots.eps
        if condition == "any" or (condition == "holds" and w <= eps) or \
                (condition == "fails" and w > eps + 1e-6):
            out.append(sc)
        seed += 1
    return out


def escape_study(scs: list[Scenario], dt_factors: tuple[int, ...] = (), dt_seeds: int = 0) -> dict[str, Any]:
    """Escape rate (95 % Wilson interval, n) over the configurations, and — for each factor f of
    ``dt_factors`` — the verdict of each of the first ``dt_seeds`` configurations again at dt/f:
    escapes at every dt and the seeds whose verdict flips."""
    esc, margins, rose, seeds_esc, not_crossed, c_holds = 0, [], 0, [], 0, 0
    verdicts: dict[int, dict[int, bool]] = {1: {}}
    for sc in scs:
        r = run_inprocess(sc)
        escaped = bool(r["crossings"]) and not r["crossings"][0]["intercepted"]
        verdicts[1][sc.seed] = escaped
        if r["crossings"]:
            margins.append(r["crossings"][0]["margin"])
            if escaped:
                esc += 1
                seeds_esc.append(sc.seed)
        else:
            not_crossed += 1
        rose += bool(r["W_rose"])
        c_holds += bool((r.get("condition_t0") or [{}])[0].get("C_holds"))
    n = len(scs)
    lo, hi = wilson(esc, n)
    out = {"runs": n, "escapes": esc, "escape_rate": esc / n if n else math.nan, "ci95": [lo, hi],
           "not_crossed": not_crossed, "W_rose_runs": rose, "C_holds_runs": c_holds,
           "min_margin": min(margins) if margins else None,
           "mean_margin": float(np.mean(margins)) if margins else None, "escaped_seeds": seeds_esc}
    if dt_factors:
        sub = scs[:dt_seeds or len(scs)]
        for f in dt_factors:
            verdicts[f] = {}
            for sc in sub:
                r = run_inprocess(dataclasses.replace(sc, dt=sc.dt / f))
                verdicts[f][sc.seed] = bool(r["crossings"]) and not r["crossings"][0]["intercepted"]
        seeds = [sc.seed for sc in sub]
        flipped = [s for s in seeds if len({verdicts[f][s] for f in verdicts}) > 1]
        out["dt_check"] = {"n": len(seeds), "dt": scs[0].dt if scs else None,
                     "escapes": {str(f): sum(verdicts[f][s] for s in seeds) for f in verdicts},
                     "flips": len(flipped), "flipped_seeds": flipped}
    return out


def _cell(task: dict[str, Any]) -> dict[str, Any]:
    t = time.monotonic()
    cond = task.pop("condition")
    n_seeds = task.pop("seeds")
    tag = task.pop("tag")
    dt_factors = tuple(task.pop("dt_factors", ()))
    dt_seeds = int(task.pop("dt_seeds", 0))
    if cond == "C":
        scs: list[Scenario] = []
        seed = 0
        while len(scs) < n_seeds and seed < 200000:
            sc = random_config(seed, **task)
            cc = cell_condition(sc.build_curve(), np.asarray(sc.robots.start),
                                np.asarray(sc.intruders[0].start), sc.robots.v_max / sc.intruders[0].v_max,
                                sc.robots.eps, sc.robots.v_max, sc.dt)
            if cc["holds"]:
                scs.append(sc)
            seed += 1
    else:
        scs = configs(n_seeds, cond, **task)
    res = escape_study(scs, dt_factors, dt_seeds)
    res.update({"tag": tag, "condition": cond, **{k: v for k, v in task.items() if k != "params"},
                "wall_s": round(time.monotonic() - t, 1)})
    return res


def intercept_tasks(n_seeds: int, dt_factors: tuple[int, ...] = (), dt_seeds: int = 0,
                    plugins: tuple[dict[str, Any], ...] = ()) -> list[dict[str, Any]]:
    """Every cell of the study: necessity, sufficiency per law and intruder (the built-in policies
    and each of ``plugins``: {"plugin": file, "plugin_class": name, "params": {...}}), and (C)."""
    tasks: list[dict[str, Any]] = []
    dtk = {"dt_factors": list(dt_factors), "dt_seeds": dt_seeds}
    # the random walk draws its turn every tick: at another dt it is another walk, so its verdicts
    # are not compared across dt (a flip there is not a time-step effect)
    walk = {"dt_factors": [], "dt_seeds": 0}
    intruders = [{"policy": p} for p in ("dash", "prober", "random_walk")] + \
        [{"policy": "plugin", **pl} for pl in plugins]
    for curve in ("straight", "curved"):
        for k in (1, 2):
            tasks.append({"tag": "necessity", "condition": "fails", "seeds": n_seeds, "curve": curve,
                          "k": k, "policy": "dash", **dtk})
            base_law = "eps_simplified" if k == 1 else "k_simplified"
            for law in (base_law, "balanced"):
                for it in intruders:
                    tasks.append({"tag": "sufficiency", "condition": "holds", "seeds": n_seeds, "curve": curve,
                                  "k": k, "law": law, "duration": 20.0, **it,
                                  **(walk if it["policy"] == "random_walk" else dtk)})
    for curve in ("straight", "curved"):  # the cell-guard law outside its premise (C): 5 robots, (3.7) holds
        for it in intruders:
            tasks.append({"tag": "cell_guard_outside_C", "condition": "holds", "seeds": n_seeds, "curve": curve,
                          "k": 1, "law": "cell_guard", "duration": 20.0, **it,
                          **(walk if it["policy"] == "random_walk" else dtk)})
    for law in ("eps_simplified", "cell_guard"):
        for it in intruders:
            tasks.append({"tag": "condition_C", "condition": "C", "seeds": n_seeds, "curve": "straight",
                          "k": 1, "n": 10, "dt": 0.02, "spread": "jitter", "law": law, "duration": 15.0,
                          **it, **(walk if it["policy"] == "random_walk" else dtk)})
    return tasks


def intercept_study(n_seeds: int, jobs: int = 1, dt_factors: tuple[int, ...] = (), dt_seeds: int = 0,
                    plugins: tuple[dict[str, Any], ...] = (), only: tuple[str, ...] = ()) -> dict[str, Any]:
    """Thm 3.1/4.1 measured: necessity (condition fails), sufficiency (it holds) per law and policy,
    and picket's condition (C) with the cell-guard law; each verdict again at dt/f on the first
    ``dt_seeds`` configurations of each cell."""
    tasks = [t for t in intercept_tasks(n_seeds, dt_factors, dt_seeds, plugins) if not only or t["tag"] in only]
    out: dict[str, Any] = {"setting": {"n": 5, "v_i": 4.2, "v_r": 3.0, "eps": 0.5, "dt": 0.05,
                                       "seeds_per_cell": n_seeds, "dt_factors": list(dt_factors),
                                       "dt_seeds": dt_seeds}, "cells": []}
    t0 = time.monotonic()
    if jobs > 1:
        with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as ex:
            results = list(ex.map(_cell, tasks))
    else:
        results = [_cell(t) for t in tasks]
    for res in results:
        out["cells"].append(res)
        print(f"{res['tag']:11s} {res['curve']:8s} k={res['k']} {res.get('law', '-'):15s} "
              f"{_intruder(res):11s} escapes {res['escapes']:4d}/{res['runs']}"
              f" ({100 * res['escape_rate']:.1f} %, CI {100 * res['ci95'][0]:.1f}-"
              f"{100 * res['ci95'][1]:.1f}) min margin {res['min_margin']}", file=sys.stderr)
    out["wall_s"] = round(time.monotonic() - t0, 1)
    return out


def dropout_study(n_seeds: int, ps: tuple[float, ...] = (0.0, 0.5, 0.8, 0.9, 0.95, 0.99, 1.0)
                  ) -> dict[str, Any]:
    """ε-intercepting under Bernoulli dropout on every neighbour link, on the reference setting's
    first ``n_seeds`` starts where (3.7) holds: the same starts at every p."""
    out: dict[str, Any] = {"seeds": n_seeds, "cells": []}
    for policy in ("dash", "prober"):
        base = configs(n_seeds, "holds", policy=policy, duration=20.0)
        for p in ps:
            scs = [dataclasses.replace(sc, faults=(FaultSpec("drop", p=p),)) for sc in base]
            res = escape_study(scs)
            res.update({"policy": policy, "p": p})
            out["cells"].append(res)
            print(f"dropout p={p:4.2f} {policy:7s} escapes {res['escapes']:3d}/{res['runs']} "
                  f"CI {res['ci95'][0]:.3f}-{res['ci95'][1]:.3f} mean margin {res['mean_margin']:+.3f}",
                  file=sys.stderr)
    return out


def igd_table(n_seeds: int, k: int, kind: str = "crosser", v_i: float = 2.0) -> dict[str, Any]:
    """Table 7.1 measured (in-process engine): detection rate of IGD and of sweeping, and the mean
    T-steps (epochs) to a full scan, over ``n_seeds`` seeds (the intruder's appearance time and the
    seed's draws), for corridor k, with the intruder kind and speed given."""
    out: dict[str, Any] = {"k": k, "kind": kind, "v_i": v_i, "seeds": n_seeds, "arms": {}}
    for policy in ("igd", "sweep"):
        det, eps, t0 = 0, [], time.monotonic()
        for seed in range(n_seeds):
            sc = S.resolve(S.parse({"kind": "igd", "name": f"t71_{policy}_k{k}", "duration": 120.0,
                                    "corridor": {"R": 1.0, "k": k}, "robots": {"policy": policy},
                                    "intruders": [{"kind": kind, "v": v_i}]}), seed)
            r = run_inprocess(sc)
            det += r["detected"]
            eps += [p["epochs"] for p in r["periods"]]
        lo, hi = wilson(det, n_seeds)
        out["arms"][policy] = {"detected": det, "rate": det / n_seeds, "ci95": [lo, hi],
                               "mean_epochs_per_full_scan": float(np.mean(eps)) if eps else None,
                               "periods": len(eps), "wall_s": round(time.monotonic() - t0, 1)}
        print(f"k={k} {kind} v_I={v_i} {policy:5s}: detected {det}/{n_seeds} ({lo:.2f}-{hi:.2f}), "
              f"T-steps per full scan {out['arms'][policy]['mean_epochs_per_full_scan']}", file=sys.stderr)
    return out


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _intruder(c: dict[str, Any]) -> str:
    """A cell's intruder: its policy, or its plug-in class."""
    return c.get("plugin_class") or c["policy"] if c["policy"] == "plugin" else c["policy"]


THESIS_LAWS = ("eps_simplified", "k_simplified", "eps_general", "k_general")


def paired_escapes(a: dict[str, Any], b: dict[str, Any]) -> Any:
    """Escape rate of cell ``a`` minus cell ``b`` (picket.stats.Diff: Newcombe's paired interval,
    McNemar's exact test). The two cells must be of the same (tag, curve, k, intruder): then they ran
    on the same seeds (the first ``runs`` starts of :func:`configs`, which the law does not change),
    so the pairs are rebuilt from the escaped seeds and ``runs``."""
    if a["runs"] != b["runs"]:
        raise ValueError("paired cells must have the same runs")
    ea, eb = set(a["escaped_seeds"]), set(b["escaped_seeds"])
    seen = sorted(ea | eb)
    rest = a["runs"] - len(seen)  # seeds where neither escaped
    return rate_diff_paired([x in ea for x in seen] + [False] * rest, [x in eb for x in seen] + [False] * rest)


def compare_table(cells: list[dict[str, Any]]) -> str:
    """Every other law against the thesis law on the same starts, per (tag, curve, k, intruder)."""
    rows = []
    for b in (c for c in cells if c.get("law") in THESIS_LAWS):
        same = (b["tag"], b["curve"], b["k"], _intruder(b))
        for a in (c for c in cells if (c["tag"], c["curve"], c["k"], _intruder(c)) == same and c is not b):
            d = paired_escapes(a, b)
            word = {1: f"{a['law']} lets more through", -1: f"{a['law']} lets fewer through", 0: "no difference shown"}
            if d.shown and d.p >= 1 - CONF:
                word[d.shown] = f"borderline (the interval excludes 0, p = {d.p:.2g})"
            rows.append(f"| {b['tag']} | {b['curve']} | {b['k']} | {_intruder(b)} | {a['law']} − {b['law']} | "
                        f"{a['escapes']} vs {b['escapes']} of {b['runs']} | {100 * d.est:+.1f} pp "
                        f"({100 * d.lo:+.1f} to {100 * d.hi:+.1f}) | {d.p:.3g} | {word[d.shown]} |")
    if not rows:
        return ""
    return ("Law against law on the same starts (escape-rate difference, Newcombe's paired 95 % interval, "
            "McNemar's exact p):\n\n| tag | curve | k | intruder | A − B | escapes | A − B (95 % CI) | p | verdict |\n"
            "|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n")


def render_tables(res: dict[str, Any]) -> dict[str, str]:
    """Markdown tables of an intercept study: SUFFICIENCY_TABLE, CELL_GUARD_TABLE, COMPARE_TABLE,
    DT_TABLE, STUDY_META."""
    cells = res["cells"]
    head = ("| curve | k | law | intruder | runs | escapes | escape rate (95 % CI) | no crossing | "
            "W rose | (C) holds | min margin (m) |\n|---|---|---|---|---|---|---|---|---|---|---|\n")

    def row(c: dict[str, Any]) -> str:
        mm = "–" if c["min_margin"] is None else f"{c['min_margin']:+.3f}"
        return (f"| {c['curve']} | {c['k']} | {c.get('law', '–')} | {_intruder(c)} | {c['runs']} | "
                f"{c['escapes']} | {_pct(c['escape_rate'])} ({_pct(c['ci95'][0])}–{_pct(c['ci95'][1])}) | "
                f"{c['not_crossed']} | {c['W_rose_runs']} | {c.get('C_holds_runs', '–')} | {mm} |\n")

    nec = [c for c in cells if c["tag"] == "necessity"]
    suf = [c for c in cells if c["tag"] == "sufficiency"]
    cg = [c for c in cells if c["tag"] == "condition_C"]
    out_c = [c for c in cells if c["tag"] == "cell_guard_outside_C"]
    t_nec = "Necessity — (3.7)/(4.9) fails at t0, optimal dash:\n\n" + head + "".join(
        row({**c, "law": "thesis"}) for c in nec)
    t_suf = "Sufficiency — (3.7)/(4.9) holds at t0:\n\n" + head + "".join(row(c) for c in suf)
    t_cg = "Condition (C) holds at t0 (10 robots, dt = 0.02 s):\n\n" + head + "".join(row(c) for c in cg)
    if out_c:
        t_cg += ("\nThe cell-guard law outside (C): the reference team (5 robots), starts where (3.7) holds:\n\n"
                 + head + "".join(row(c) for c in out_c))
    fs = res["setting"].get("dt_factors") or []
    t_dt = ""
    if fs:
        t_dt = ("The same verdicts (escaped or not) at dt, " + ", ".join(f"dt/{f}" for f in fs) +
                f" on the first {res['setting'].get('dt_seeds')} configurations of each cell:\n\n"
                "| tag | curve | k | law | intruder | dt (s) | n | "
                + " | ".join(["escapes at dt"] + [f"at dt/{f}" for f in fs]) +
                " | runs that flip |\n|" + "---|" * (9 + len(fs)) + "\n")
        for c in cells:
            d = c.get("dt_check")
            if not d:
                continue
            e = d["escapes"]
            t_dt += (f"| {c['tag']} | {c['curve']} | {c['k']} | {c.get('law', 'thesis')} | {_intruder(c)} | "
                     f"{d['dt']} | {d['n']} | " + " | ".join(str(e[str(f)]) for f in [1, *fs]) + f" | {d['flips']}"
                     + (f" (seeds {', '.join(map(str, d['flipped_seeds']))})" if d["flips"] else "") + " |\n")
    meta = (f"{sum(c['runs'] for c in cells)} runs at dt in {res.get('wall_s', '?')} s of wall time (the dt/f runs "
            f"included); seeds per cell: {res['setting']['seeds_per_cell']}; raw figures in "
            f"`docs/results/intercept.json` (escaped seeds included, to replay any of them with "
            f"`launch_scripts.studies.studies.random_config(seed, ...)`).")
    return {"SUFFICIENCY_TABLE": t_nec + "\n" + t_suf, "CELL_GUARD_TABLE": t_cg, "COMPARE_TABLE": compare_table(cells),
            "DT_TABLE": t_dt, "STUDY_META": meta}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m launch_scripts.studies.studies")
    ap.add_argument("study", choices=["intercept", "dropout", "igd"])
    ap.add_argument("--k", type=int, default=0)
    ap.add_argument("--intruder", default="crosser")
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", metavar="DIR", default="docs/results",
                    help="parent directory of the JSON, written as "
                         + ", ".join(f"DIR/{n} ({k})" for k, n in OUT_NAMES.items())
                         + " (created if missing; default: docs/results)")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the tables here (a file)")
    ap.add_argument("--from-json", action="store_true", help="only render DIR/intercept.json into --markdown")
    ap.add_argument("--dt-factors", default="", help="also run every cell at dt/f, e.g. 5,25")
    ap.add_argument("--dt-seeds", type=int, default=30, help="configurations per cell re-run at dt/f")
    ap.add_argument("--only", default="", help="only the cells of these tags (comma-separated)")
    ap.add_argument("--plugin", action="append", default=[], metavar="FILE:CLASS[:PARAMS_JSON]",
                    help="a plug-in intruder's sufficiency cells too (docs/plugins.md)")
    a = ap.parse_args(argv)
    out = out_file(a.out, OUT_NAMES[a.study])
    assert out is not None  # --out has a default
    plugins = []
    for item in a.plugin:
        f, _, rest = item.partition(":")
        cls, _, params = rest.partition(":")
        plugins.append({"plugin": str(Path(f).resolve()), "plugin_class": cls, "params": json.loads(params or "{}")})
    factors = tuple(int(x) for x in a.dt_factors.split(",") if x.strip())
    if a.study == "igd":
        res = igd_table(a.seeds, a.k, a.intruder)
        write_text_atomic(out, json.dumps(res, indent=1))
        return exits.OK
    if a.study == "dropout":
        res = dropout_study(a.seeds)
        write_text_atomic(out, json.dumps(res, indent=1))
        return exits.OK
    if a.from_json:
        res = json.loads(out.read_text())
    else:
        res = intercept_study(a.seeds, a.jobs, factors, a.dt_seeds, tuple(plugins),
                              tuple(t for t in a.only.split(",") if t))
        write_text_atomic(out, json.dumps(res, indent=1))
    if a.markdown is not None:
        t = render_tables(res)
        names = ("SUFFICIENCY_TABLE", "CELL_GUARD_TABLE", "COMPARE_TABLE", "DT_TABLE", "STUDY_META")
        write_text_atomic(a.markdown, "\n\n".join(t[k] for k in names if t[k]) + "\n")
    return exits.OK


if __name__ == "__main__":
    sys.exit(main())
