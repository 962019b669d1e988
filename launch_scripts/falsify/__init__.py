"""``picket falsify``: search a scenario's free parameters for the run that does worst.

    picket falsify SCENARIO --over robots.start,intruders[0].start --budget 300 [--premise]
                   [--bounds FIELD=LO:HI[,LO:HI]] [--seed S] [--jobs N | --cluster ADDRESS] [--out DIR]
                   [--dt-factor F]

In the spirit of the falsification tools of ARCH-COMP (S-TaLiRo, Breach, PSY-TaLiRo): the
*robustness* of a run is a number that is negative exactly when the claim under test fails, and
the search minimises it with CMA-ES (the ``cma`` package) over the free parameters mapped to the
unit box. Each evaluation is one run of the in-process engine (the nodes, frames and laws of
``picket run``). The search is deterministic for a seed (CMA-ES's own seed, evaluations in a
fixed order whatever the number of jobs).

Robustness, by kind (its ``robustness`` in launch_scripts/outcomes/<kind>.py):
- intercept (Ch. 3–6): the smallest interception margin ε − d over the run's crossings (Def. 3.1/
  4.1; no crossing: ε, nothing got through);
- nav (Ch. 8–11): the smallest clearance of a planning robot at its switching steps less ε − μ0
  (the claim of Prop. 8.1/9.1/10.1 as the sweep checks it), or the smallest clearance of any robot
  when that is lower (a collision).

``--premise`` keeps only points where the theorem's premise holds at t0 (the kind's ``premise``): (3.7) or
(4.9) for the laws of Ch. 3–4, (C) for the cell-guard law, (5.22) on the siege ring, the gap
condition (9.10)/(10.20) for Ch. 9–10, Assumption 11.2 for Ch. 11. Points where it fails are
penalised by how far it fails, so the search finds counter-examples to the theorem, not to the
law outside its premise.

The worst case is written as a scenario TOML that ``picket run`` accepts, and re-run at dt/5 and
dt/25 and as real processes, to say whether the violation survives.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.falsify.problem import evaluate, free_params, objective
from launch_scripts.falsify.search import Search, confirm, search, worst, write_worst
from launch_scripts.sweep import table as T
from launch_scripts.sweep.cluster import connected
from picket.config import ConfigError
from picket.runinfo import write_json_atomic

__all__ = ["Search", "confirm", "evaluate", "falsify", "free_params", "main",
           "objective", "search", "worst", "write_worst"]


def falsify(path: str | Path, over: list[str], budget: int, premise: bool = False, seed: int = 0,
            out: str | Path = "falsify", bounds: dict[str, str] | None = None, jobs: int = 1,
            quiet: bool = False, do_confirm: bool = True, dt_factor: int = 1,
            cluster: str | None = None) -> dict[str, Any]:
    """The whole command: search (on the Dask cluster at ``cluster``, if given), write
    history.csv, worst.toml and result.json under ``<out>/<scenario name>/``, and re-run the
    worst case (here)."""
    s = Search.of(path, over, bounds or {}, premise, seed, dt_factor)
    od = Path(out) / Path(path).stem
    od.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    cols = ["eval", "generation", "restart", "f", "robustness", "premise", "equation", "valid", "error", "values"]

    def save(h: list[dict[str, Any]]) -> None:
        T.write_csv(od / "history.csv", [{**e, "values": json.dumps(e["values"])} for e in h], cols)

    with connected(cluster, quiet) as cl:
        history = search(s, budget, jobs, quiet, on_generation=save, cluster=cl)
    save(history)
    best = worst(history, premise)
    res: dict[str, Any] = {"scenario": str(Path(path).resolve()), "over": over, "bounds": bounds or {},
                           "budget": budget, "premise": premise, "seed": seed, "dt_factor": dt_factor,
                           "evals": len(history),
                           "wall_s": round(time.monotonic() - t0, 1),
                           "premise_held": sum(1 for h in history if h["valid"] and h["premise"] is not None
                                               and h["premise"] >= 0),
                           "violations": sum(1 for h in history if h["robustness"] is not None and h["robustness"] < 0
                                             and (not premise or h["premise"] >= 0)),
                           "best": None if best is None else {k: best[k] for k in ("eval", "robustness", "premise",
                                                                                   "equation", "values")}}
    if best is not None:
        wp = write_worst(s, best, od)
        res["worst_toml"] = str(wp)
        if do_confirm:
            res["confirm"] = confirm(wp, premise)
    write_json_atomic(od / "result.json", res)
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="picket falsify", description="search a scenario's free parameters "
                                 "for the run of least robustness (CMA-ES)")
    ap.add_argument("scenario")
    ap.add_argument("--over", required=True,
                    help="fields to search, comma-separated, e.g. robots.start,intruders[0].start")
    ap.add_argument("--budget", type=int, default=300, help="evaluations (runs of the in-process engine)")
    ap.add_argument("--premise", action="store_true", help="only points where the theorem's premise holds at t0")
    ap.add_argument("--bounds", action="append", default=[], metavar="FIELD=LO:HI[,LO:HI]")
    ap.add_argument("--seed", type=int, default=0, help="the search's seed (and the scenario's run seed)")
    ap.add_argument("--jobs", type=int, default=1, help="evaluations at once on this machine")
    ap.add_argument("--cluster", default=None, metavar="ADDRESS",
                    help="evaluate each generation on a Dask cluster: tcp://HOST:8786 or local:N (docs/cluster.md)")
    ap.add_argument("--out", default="falsify", help="parent directory of the outputs")
    ap.add_argument("--no-confirm", action="store_true",
                    help="do not re-run the worst case at dt/5, dt/25, as processes")
    ap.add_argument("--dt-factor", type=int, default=1, metavar="F",
                    help="search at the scenario's dt / F (a worst case found at a coarse dt may be a time-step "
                    "artefact)")
    a = ap.parse_args(argv)
    try:
        if a.budget < 1:
            raise ConfigError("--budget", f"must be >= 1, not {a.budget}")
        bounds = {}
        for b in a.bounds:
            k, sep, v = b.partition("=")
            if not sep:
                raise ConfigError("--bounds", f"wants FIELD=LO:HI, not {b!r}")
            bounds[k.strip()] = v
        res = falsify(a.scenario, [f.strip() for f in a.over.split(",") if f.strip()], a.budget, a.premise, a.seed,
                      a.out, bounds, a.jobs, do_confirm=not a.no_confirm, dt_factor=a.dt_factor, cluster=a.cluster)
    except ConfigError as e:
        print(f"picket: error: {a.scenario}: {e}", file=sys.stderr)
        return exits.BAD_INPUT
    except KeyboardInterrupt:
        return exits.INTERRUPTED
    b = res["best"]
    if b is None:
        print(f"picket: falsify: no valid point{' where the premise holds' if a.premise else ''} in {res['evals']} "
              f"evaluations", file=sys.stderr)
        return exits.FAILED
    print(f"picket: falsify: {res['evals']} evaluations in {res['wall_s']} s; {res['violations']} violate the claim"
          f"{' with the premise holding' if a.premise else ''}; worst robustness {b['robustness']:+.6f} "
          f"({b['equation']} margin {b['premise']:+.6f}); {res.get('worst_toml')}", file=sys.stderr)
    c = res.get("confirm")
    if c:
        parts = [f"dt/{f}: {v['robustness']:+.6f}" for f, v in c["dt"].items() if v["robustness"] is not None]
        p = c.get("processes") or {}
        print(f"picket: re-run {', '.join(parts)}; processes {p.get('status')} "
              f"{'' if p.get('robustness') is None else format(p['robustness'], '+.6f')}"
              f"{' (same digest)' if p.get('same_digest') else ' (DIGEST DIFFERS)'}; the violation "
              f"{'survives' if c['survives'] else 'does not survive'}", file=sys.stderr)
    return exits.OK
