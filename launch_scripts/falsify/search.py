"""The search (CMA-ES with IPOP restarts), the worst case as a scenario TOML, and its re-runs at
dt/5, dt/25 and as real processes."""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from launch_scripts.falsify.problem import (
    PENALTY,
    Free,
    _eval_task,
    evaluate,
    free_params,
    objective,
    scenario_with,
    searchable,
)
from launch_scripts.outcomes import section
from launch_scripts.run import launcher
from launch_scripts.run.launcher import validate_file
from launch_scripts.sweep.experiment import get_path, scenario_for
from picket.config import ConfigError, read_toml, to_dict
from picket.runinfo import write_text_atomic
from picket.scenarios.load import resolve

# --------------------------------------------------------------------------- the search


@dataclass
class Search:
    """A falsification problem: the scenario's table, its directory, the searched fields."""

    path: Path
    data: dict[str, Any]
    base_dir: Path
    sc: Any
    free: list[Free]
    premise: bool
    seed: int
    dt_factor: int = 1  # the search runs at the scenario's dt / dt_factor

    @staticmethod
    def of(path: str | Path, over: list[str], bounds: dict[str, str], premise: bool, seed: int,
           dt_factor: int = 1) -> Search:
        p = Path(path)
        data = read_toml(p, "scenario") if p.suffix != ".json" else json.loads(p.read_text())
        sc = resolve(validate_file(p), seed, p.parent)
        searchable(sc)
        if not over:
            raise ConfigError("--over", "name at least one field to search, e.g. robots.start")
        if dt_factor < 1:
            raise ConfigError("--dt-factor", f"must be >= 1, not {dt_factor}")
        return Search(p, data, p.parent.resolve(), sc, free_params(data, sc, over, bounds), premise, seed, dt_factor)

    @property
    def dim(self) -> int:
        return sum(f.dim for f in self.free)

    def values(self, x: np.ndarray) -> dict[str, Any]:
        out, i = {}, 0
        for f in self.free:
            out[f.path] = f.decode(np.asarray(x[i:i + f.dim], float))
            i += f.dim
        return out

    def x0(self) -> np.ndarray:
        """The resolved scenario's own values, in the unit box: where the search starts."""
        resolved = to_dict(self.sc)
        parts = []
        for f in self.free:
            v = get_path(resolved, f.path)
            parts.append(f.encode(v) if v is not None else np.full(f.dim, 0.5))
        return np.concatenate(parts)


def search(s: Search, budget: int, jobs: int = 1, quiet: bool = False, sigma0: float = 0.3,
           on_generation: Callable[[list[dict[str, Any]]], None] | None = None,
           cluster: Any = None) -> list[dict[str, Any]]:
    """CMA-ES (IPOP restarts, the population doubling) over the unit box until ``budget``
    evaluations: every evaluation, in order, as {"eval", "generation", "x", "values", ...}.
    A generation's candidates run on ``jobs`` processes here, or on ``cluster``
    (launch_scripts/sweep/cluster.py: ``Cluster``); the history is the same either way."""
    import cma  # noqa: PLC0415 - cma: only to search (~3 s of imports)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn  # noqa: PLC0415 - rich: only once a search runs (--help stays fast)

    history: list[dict[str, Any]] = []
    best = math.inf
    pool = None
    if jobs > 1 and cluster is None:
        pool = mp.get_context("spawn").Pool(jobs)
    prog = Progress(TextColumn("[bold]falsify"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("best {task.fields[best]}"), TimeElapsedColumn(), disable=quiet, transient=False)
    try:
        with prog:
            bar = prog.add_task("evals", total=budget, best="–")
            restart, popsize, gen = 0, None, 0
            x0 = s.x0()
            while len(history) < budget:
                opts = {"bounds": [0, 1], "seed": s.seed * 1000 + restart + 1, "verbose": -9,
                        "maxfevals": budget - len(history)}
                if popsize:
                    opts["popsize"] = popsize
                es = cma.CMAEvolutionStrategy(x0, sigma0, opts)
                popsize = es.popsize
                while not es.stop() and len(history) < budget:
                    X = es.ask()[: budget - len(history)]
                    args = [(s.data, s.base_dir, s.values(x), s.sc.seed, s.premise, s.dt_factor) for x in X]
                    evs = (cluster.map(_eval_task, args) if cluster is not None else pool.map(_eval_task, args)
                           if pool else [_eval_task(a) for a in args])
                    fs = [objective(ev, s.premise) for ev in evs]
                    for x, ev, f in zip(X, evs, fs):
                        history.append({"eval": len(history), "generation": gen, "restart": restart,
                                        "x": [float(v) for v in x], "values": s.values(x), "f": f, **ev})
                        best = min(best, f)
                    if len(X) == es.popsize:
                        es.tell(X, fs)
                    gen += 1
                    prog.update(bar, completed=len(history),
                                best=f"{best:+.4f}" if best < PENALTY else "(premise fails)")
                    if on_generation is not None:
                        on_generation(history)
                restart += 1
                popsize *= 2
                x0 = np.asarray(min(history, key=lambda h: h["f"])["x"])
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return history


def worst(history: list[dict[str, Any]], premise: bool) -> dict[str, Any] | None:
    """The evaluation of smallest robustness (with ``premise``: among those where it holds)."""
    ok = [h for h in history if h["valid"] and h["robustness"] is not None and (not premise or h["premise"] >= 0)]
    return min(ok, key=lambda h: (h["robustness"], h["eval"])) if ok else None


# --------------------------------------------------------------------------- the worst case


def write_worst(s: Search, best: dict[str, Any], out: Path) -> Path:
    """The worst case as a scenario TOML ``picket run`` accepts (its seed pinned, plug-in paths
    absolute), with what was found in its header."""
    d = scenario_for(scenario_with(s.data, best["values"]), {}, s.base_dir)
    d["seed"] = int(s.sc.seed)
    d["name"] = f"{str(d.get('name', 'scenario'))[:30]}_worst"
    head = (f"# picket falsify: the worst case found over {', '.join(f.path for f in s.free)}\n"
            f"# robustness {best['robustness']:+.6f} (negative: the claim fails); premise {best['equation']} "
            f"{'holds' if best['premise'] is not None and best['premise'] >= 0 else 'fails'} "
            f"(margin {best['premise']:+.6f})\n" if best["premise"] is not None else "")
    p = out / "worst.toml"
    write_text_atomic(p, head + tomli_w.dumps(d))
    return p


def confirm(path: Path, premise: bool, factors: tuple[int, ...] = (1, 5, 25), processes: bool = True) -> dict[str, Any]:
    """The worst case re-run: robustness at dt/f for each factor (engine), and as real processes
    (digest compared with the engine's at dt). It *survives* when the robustness is negative
    everywhere and, with ``premise``, the premise holds (>= 0) at every dt too."""
    data = read_toml(path, "scenario")
    out: dict[str, Any] = {"dt": {}}
    for f in factors:
        ev = evaluate(data, path.parent, {}, int(data.get("seed", 0)), False, f)
        out["dt"][str(f)] = {"robustness": ev["robustness"], "premise": ev["premise"], "digest": ev.get("digest")}
    if processes:
        with tempfile.TemporaryDirectory(prefix="picket-falsify-") as td:
            res = launcher.run(path, out=td, telemetry=False, quiet=True, timeout=600)
            s = res.summary
            sc = launcher.validate_file(path)
            rob = searchable(sc).robustness(section(sc, s), sc) if s.get("status") == "finished" else None
            out["processes"] = {"status": s.get("status"), "robustness": rob, "digest": s.get("trajectory_digest"),
                                "same_digest": s.get("trajectory_digest") == out["dt"].get("1", {}).get("digest")}
    robs = [v["robustness"] for v in out["dt"].values()] + ([out["processes"]["robustness"]] if processes else [])
    held = all(v["premise"] is not None and v["premise"] >= 0 for v in out["dt"].values()) if premise else True
    out["survives"] = held and all(r is not None and r < 0 for r in robs)
    return out


