"""Seeded studies of Theorems 3.1/4.1 with the in-process engine (same nodes, frames and laws as
a multi-process run; see launch_scripts/engine.py).

    python -m launch_scripts.studies intercept [--seeds N] [--out docs/results/intercept.json]

A *random configuration* (seed) draws the robots uniformly (sorted) on S and the intruder uniformly
in R at least 1 m from S, from (seed, ids) only. ``condition`` selects configurations where
(3.7)/(4.9) holds at t0 (``holds``), fails (``fails``), or either.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from picket import rng
from picket.geometry import threat
from picket.scenario import (CurveSpec, IntruderSpec, RegionSpec, RobotsSpec, Scenario, resolve)

CURVES = {
    # The reference setting of issue #2: straight S of length 20.
    "straight": (CurveSpec("segment", points=((0.0, 0.0), (20.0, 0.0))),
                 RegionSpec("polygon", vertices=((0.0, 0.0), (20.0, 0.0), (20.0, 15.0), (0.0, 15.0)))),
    # A curved S: the lower 140 degrees of a circle of radius 10 (arc length 24.43 m); R the disk.
    "curved": (CurveSpec("arc", center=(0.0, 0.0), radius=10.0, theta0_deg=200.0, theta1_deg=340.0),
               RegionSpec("disk", center=(0.0, 0.0), radius=10.0)),
}


def random_config(seed: int, curve: str = "straight", k: int = 1, n: int = 5, v_r: float = 3.0,
                  v_i: float = 4.2, eps: float = 0.5, law: str | None = None, policy: str = "dash",
                  params: dict[str, Any] | None = None, duration: float = 30.0, dt: float = 0.05,
                  telemetry: bool = False, spread: str = "uniform") -> Scenario:
    """``spread``: "uniform" (sorted uniform robots on S) or "jitter" (even spacing, each robot moved
    by up to ±40 % of the spacing)."""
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
                                params=dict(params or {})),),
        seed=seed, dt=dt, duration=duration,
        telemetry=dataclasses.replace(Scenario.__dataclass_fields__["telemetry"].default, enabled=telemetry),
    )
    return resolve(sc)


def condition_t0(sc: Scenario) -> float:
    """W(t0) of (3.7)/(4.9) for the scenario's first intruder (t0 = 0)."""
    return threat(sc.build_curve(), np.asarray(sc.robots.start), np.asarray(sc.intruders[0].start),
                  sc.robots.v_max / sc.intruders[0].v_max, sc.robots.k, sc.telemetry.w_step)[0]


def configs(n_wanted: int, condition: str, first_seed: int = 0, max_tries: int = 200000,
            **kw: Any) -> list[Scenario]:
    """The first ``n_wanted`` random configurations (seeds from ``first_seed``) meeting ``condition``."""
    out = []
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


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k/n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def escape_study(scs: list[Scenario]) -> dict[str, Any]:
    from launch_scripts.engine import run_inprocess

    esc, margins, rose, seeds_esc, not_crossed = 0, [], 0, [], 0
    for sc in scs:
        r = run_inprocess(sc)
        if r["crossings"]:
            m = r["crossings"][0]["margin"]
            margins.append(m)
            if not r["crossings"][0]["intercepted"]:
                esc += 1
                seeds_esc.append(sc.seed)
        else:
            not_crossed += 1
        rose += bool(r["W_rose"])
    n = len(scs)
    lo, hi = wilson(esc, n)
    return {"runs": n, "escapes": esc, "escape_rate": esc / n if n else math.nan, "ci95": [lo, hi],
            "not_crossed": not_crossed, "W_rose_runs": rose,
            "min_margin": min(margins) if margins else None,
            "mean_margin": float(np.mean(margins)) if margins else None, "escaped_seeds": seeds_esc}


def intercept_study(n_seeds: int) -> dict[str, Any]:
    """Sufficiency of Thm 3.1/4.1, measured: escape rates per policy and law where (3.7)/(4.9) holds."""
    out: dict[str, Any] = {"setting": {"n": 5, "v_i": 4.2, "v_r": 3.0, "eps": 0.5, "dt": 0.05,
                                       "seeds_per_cell": n_seeds}, "cells": []}
    for curve in ("straight", "curved"):
        for k in (1, 2):
            base_law = "eps_simplified" if k == 1 else "k_simplified"
            for law in (base_law, "balanced"):
                for policy in ("dash", "prober", "random_walk"):
                    t = time.monotonic()
                    scs = configs(n_seeds, "holds", curve=curve, k=k, law=law, policy=policy)
                    res = escape_study(scs)
                    res.update({"curve": curve, "k": k, "law": law, "policy": policy,
                                "wall_s": round(time.monotonic() - t, 1)})
                    out["cells"].append(res)
                    print(f"{curve:8s} k={k} {law:15s} {policy:11s} escapes {res['escapes']:4d}/{res['runs']}"
                          f" ({100 * res['escape_rate']:.1f} %, CI {100 * res['ci95'][0]:.1f}-"
                          f"{100 * res['ci95'][1]:.1f}) min margin {res['min_margin']}", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m launch_scripts.studies")
    ap.add_argument("study", choices=["intercept"])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--out", type=Path, default=Path("docs/results/intercept.json"))
    a = ap.parse_args(argv)
    res = intercept_study(a.seeds)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
