"""``picket falsify``: search a scenario's free parameters for the run that does worst.

    picket falsify SCENARIO --over robots.start,intruders[0].start --budget 300 [--premise]
                   [--bounds FIELD=LO:HI[,LO:HI]] [--seed S] [--jobs N] [--out DIR]

In the spirit of the falsification tools of ARCH-COMP (S-TaLiRo, Breach, PSY-TaLiRo): the
*robustness* of a run is a number that is negative exactly when the claim under test fails, and
the search minimises it with CMA-ES (the ``cma`` package) over the free parameters mapped to the
unit box. Each evaluation is one run of the in-process engine (the nodes, frames and laws of
``picket run``). The search is deterministic for a seed (CMA-ES's own seed, evaluations in a
fixed order whatever the number of jobs).

Robustness, by kind (``ROBUSTNESS``):
- intercept (Ch. 3–6): the smallest interception margin ε − d over the run's crossings (Def. 3.1/
  4.1; no crossing: ε, nothing got through);
- nav (Ch. 8–11): the smallest clearance of a planning robot at its switching steps less ε − μ0
  (the claim of Prop. 8.1/9.1/10.1 as the sweep checks it), or the smallest clearance of any robot
  when that is lower (a collision).

``--premise`` keeps only points where the theorem's premise holds at t0 (``PREMISES``): (3.7) or
(4.9) for the laws of Ch. 3–4, (C) for the cell-guard law, (5.22) on the siege ring, the gap
condition (9.10)/(10.20) for Ch. 9–10, Assumption 11.2 for Ch. 11. Points where it fails are
penalised by how far it fails, so the search finds counter-examples to the theorem, not to the
law outside its premise.

The worst case is written as a scenario TOML that ``picket run`` accepts, and re-run at dt/5 and
dt/25 and as real processes, to say whether the violation survives.
"""

from __future__ import annotations

import copy
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from launch_scripts.sweep.experiment import get_path, set_path
from picket import kinds
from picket.config import ConfigError, read_toml

#: Penalties: a point whose premise fails (plus how far), a point that is not a valid scenario.
PENALTY, INVALID = 1e3, 1e4


# --------------------------------------------------------------------------- free parameters


@dataclass(frozen=True)
class Free:
    """One field searched over: ``dim`` unit-box coordinates decoded into its value."""

    path: str
    dim: int
    decode: Callable[[np.ndarray], Any]
    encode: Callable[[Any], np.ndarray]


def _box(lo: np.ndarray, hi: np.ndarray) -> tuple[Callable, Callable]:
    def dec(u: np.ndarray) -> Any:
        v = lo + np.clip(u, 0, 1) * (hi - lo)
        return float(v[0]) if len(v) == 1 else [float(x) for x in v]

    def enc(v: Any) -> np.ndarray:
        a = np.atleast_1d(np.asarray(v, float))
        return np.clip((a - lo) / np.where(hi > lo, hi - lo, 1.0), 0, 1)

    return dec, enc


def _robot_starts(sc: Any) -> Free:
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


def _intruder_start(path: str, sc: Any) -> Free:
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
    dec, enc = _box(vs.min(axis=0), vs.max(axis=0))
    return Free(path, 2, dec, enc)


def _bounds_of(text: str, dim: int, path: str) -> tuple[np.ndarray, np.ndarray]:
    """``LO:HI[,LO:HI...]`` (one pair per coordinate, or one for all)."""
    try:
        pairs = [tuple(float(x) for x in p.split(":")) for p in text.split(",")]
        if any(len(p) != 2 or not p[0] < p[1] for p in pairs):
            raise ValueError
    except ValueError:
        raise ConfigError(f"--bounds {path}", f"wants LO:HI with LO < HI (one pair per coordinate), not {text!r}") from None
    if len(pairs) == 1:
        pairs *= dim
    if len(pairs) != dim:
        raise ConfigError(f"--bounds {path}", f"{path} has {dim} coordinates, {len(pairs)} pairs given")
    return np.asarray([p[0] for p in pairs]), np.asarray([p[1] for p in pairs])


def free_params(data: dict[str, Any], sc: Any, over: list[str], bounds: dict[str, str]) -> list[Free]:
    """The searched fields: ``robots.start`` and ``intruders[j].start`` of Ch. 3–6 are mapped
    onto S and R; any other numeric field (a number or a list of numbers, e.g. ``robots.v_max``,
    ``faults[0].start``, ``obstacles[0].centre``) within ``--bounds``, by default ±50 % of its
    value in the resolved scenario (a fault time: [0, duration])."""
    from picket.config import to_dict

    resolved = to_dict(sc)
    out = []
    for path in over:
        if path == "robots.start" and kinds.name_of(sc) == "intercept" and path not in bounds:
            out.append(_robot_starts(sc))
            continue
        if path.startswith("intruders[") and path.endswith("].start") and kinds.name_of(sc) == "intercept" \
                and path not in bounds:
            out.append(_intruder_start(path, sc))
            continue
        v = get_path(resolved, path)
        if v is None:
            v = get_path(data, path)
        if not isinstance(v, (int, float, list, tuple)) or isinstance(v, bool) or \
                (isinstance(v, (list, tuple)) and not all(isinstance(x, (int, float)) for x in v)):
            raise ConfigError(f"--over {path}", f"not a numeric field of this scenario ({v!r})")
        a = np.atleast_1d(np.asarray(v, float))
        if path in bounds:
            lo, hi = _bounds_of(bounds[path], len(a), path)
        elif path.startswith("faults[") and path.endswith(".start"):
            lo, hi = np.zeros(1), np.full(1, float(sc.duration))
        else:
            span = np.where(a != 0, 0.5 * np.abs(a), 1.0)
            lo, hi = a - span, a + span
        dec, enc = _box(lo, hi)
        out.append(Free(path, len(a), dec, enc))
    return out


# --------------------------------------------------------------------------- robustness, premises


def _intercept_robustness(r: dict[str, Any], sc: Any) -> float:
    cr = r.get("crossings") or []
    return min(c["margin"] for c in cr) if cr else float(sc.robots.eps)


def _nav_robustness(r: dict[str, Any], sc: Any) -> float:
    floor = r["eps"] - r["mu0"]
    steps = [sg["min_clearance"] for rb in r["robots"] if rb["scans"] for sg in rb["segments"]
             if sg["min_clearance"] is not None]
    rob = (min(steps) - floor) if steps else math.inf
    if r.get("min_clearance") is not None:
        rob = min(rob, float(r["min_clearance"]))
    return rob if math.isfinite(rob) else float(r["eps"])


ROBUSTNESS: dict[str, Callable[[dict[str, Any], Any], float]] = {
    "intercept": _intercept_robustness,
    "nav": _nav_robustness,
}


def _intercept_premise(r: dict[str, Any], sc: Any) -> tuple[float, str]:
    """(margin, equation): >= 0 when the premise holds at t0."""
    conds = r.get("condition_t0") or []
    eps = float(sc.robots.eps)
    if sc.siege:
        return eps - max(c["max_H"] for c in conds), "(5.22)"
    if sc.robots.law == "cell_guard":
        return eps - max(c["C_worst"] for c in conds), "(C)"
    return min(eps - c["W_t0"] for c in conds), "(3.7)" if sc.robots.k == 1 else "(4.9)"


def _nav_premise(r: dict[str, Any], sc: Any) -> tuple[float, str]:
    if sc.robots.law == "vff":
        return 1.0 - float(r["obstacle_speed_ratio_max"]), "Assumption 11.2"
    if sc.robots.law == "pesa":
        return 1.0, "Prop. 8.1 (one convex obstacle: none at t0)"
    return (1.0 if r["gap_condition"] else -1.0), "(9.10)/(10.20)"


PREMISES: dict[str, Callable[[dict[str, Any], Any], tuple[float, str]]] = {
    "intercept": _intercept_premise,
    "nav": _nav_premise,
}


# --------------------------------------------------------------------------- one evaluation


def scenario_with(data: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    d = copy.deepcopy(data)
    for path, v in values.items():
        set_path(d, path, v)
    return d


def _load(d: dict[str, Any], base_dir: Path, seed: int) -> Any:
    from launch_scripts.launcher import validate_file
    from picket.scenario import resolve

    fd, tmp = tempfile.mkstemp(suffix=".json", dir=base_dir if os.access(base_dir, os.W_OK) else None)
    with os.fdopen(fd, "w") as f:
        json.dump(d, f)
    try:
        return resolve(validate_file(tmp), seed, base_dir)
    finally:
        os.unlink(tmp)


def evaluate(data: dict[str, Any], base_dir: Path, values: dict[str, Any], seed: int, premise: bool,
             dt_factor: int = 1) -> dict[str, Any]:
    """One point: {robustness, premise, equation, valid, error}. With ``premise`` a point whose
    premise fails at t0 is not run past t0 (its robustness is None)."""
    import dataclasses

    from launch_scripts.engine import run_inprocess

    d = scenario_with(data, values)
    try:
        sc = _load(d, base_dir, seed)
    except ConfigError as e:
        return {"valid": False, "error": str(e), "robustness": None, "premise": None, "equation": ""}
    if dt_factor != 1:
        sc = dataclasses.replace(sc, dt=sc.dt / dt_factor)
    kind = kinds.name_of(sc)
    if kind not in ROBUSTNESS:
        raise ConfigError("kind", f"picket falsify has no robustness for the {kind!r} kind")
    out: dict[str, Any] = {"valid": True, "error": ""}
    if premise and kind == "intercept":  # the premise is known at t0: no full run where it fails
        pm, eq = PREMISES[kind](run_inprocess(sc, max_ticks=1), sc)
        out.update(premise=pm, equation=eq)
        if pm < 0:
            return {**out, "robustness": None}
    r = run_inprocess(sc)
    pm, eq = PREMISES[kind](r, sc)
    out.update(premise=pm, equation=eq, robustness=ROBUSTNESS[kind](r, sc), digest=r["digest"])
    return out


def objective(ev: dict[str, Any], premise: bool) -> float:
    """What CMA-ES minimises: the robustness, or a penalty above any robustness."""
    if not ev["valid"]:
        return INVALID
    if premise and ev["premise"] < 0:
        return PENALTY - ev["premise"]
    return float(ev["robustness"])


def _eval_task(args: tuple) -> dict[str, Any]:
    return evaluate(*args)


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

    @staticmethod
    def of(path: str | Path, over: list[str], bounds: dict[str, str], premise: bool, seed: int) -> "Search":
        from launch_scripts.launcher import validate_file
        from picket.scenario import resolve

        p = Path(path)
        data = read_toml(p, "scenario") if p.suffix != ".json" else json.loads(p.read_text())
        sc = resolve(validate_file(p), seed, p.parent)
        if kinds.name_of(sc) not in ROBUSTNESS:
            raise ConfigError("kind", f"picket falsify has no robustness for the {kinds.name_of(sc)!r} kind")
        if not over:
            raise ConfigError("--over", "name at least one field to search, e.g. robots.start")
        return Search(p, data, p.parent.resolve(), sc, free_params(data, sc, over, bounds), premise, seed)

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
        from picket.config import to_dict

        resolved = to_dict(self.sc)
        parts = []
        for f in self.free:
            v = get_path(resolved, f.path)
            parts.append(f.encode(v) if v is not None else np.full(f.dim, 0.5))
        return np.concatenate(parts)


def search(s: Search, budget: int, jobs: int = 1, quiet: bool = False, sigma0: float = 0.3,
           on_generation: Callable[[list[dict[str, Any]]], None] | None = None) -> list[dict[str, Any]]:
    """CMA-ES (IPOP restarts, the population doubling) over the unit box until ``budget``
    evaluations: every evaluation, in order, as {"eval", "generation", "x", "values", ...}."""
    import cma
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    history: list[dict[str, Any]] = []
    best = math.inf
    pool = None
    if jobs > 1:
        import multiprocessing as mp

        pool = mp.get_context("spawn").Pool(jobs)
    prog = Progress(TextColumn("[bold]falsify"), BarColumn(), MofNCompleteColumn(), TextColumn("best {task.fields[best]}"),
                    TimeElapsedColumn(), disable=quiet, transient=False)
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
                    args = [(s.data, s.base_dir, s.values(x), s.sc.seed, s.premise) for x in X]
                    evs = pool.map(_eval_task, args) if pool else [_eval_task(a) for a in args]
                    fs = [objective(ev, s.premise) for ev in evs]
                    for x, ev, f in zip(X, evs, fs):
                        history.append({"eval": len(history), "generation": gen, "restart": restart,
                                        "x": [float(v) for v in x], "values": s.values(x), "f": f, **ev})
                        best = min(best, f)
                    if len(X) == es.popsize:
                        es.tell(X, fs)
                    gen += 1
                    prog.update(bar, completed=len(history), best=f"{best:+.4f}" if best < PENALTY else "(premise fails)")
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
    import tomli_w

    from launch_scripts.sweep.experiment import scenario_for

    d = scenario_for(scenario_with(s.data, best["values"]), {}, s.base_dir)
    d["seed"] = int(s.sc.seed)
    d["name"] = f"{str(d.get('name', 'scenario'))[:30]}_worst"
    head = (f"# picket falsify: the worst case found over {', '.join(f.path for f in s.free)}\n"
            f"# robustness {best['robustness']:+.6f} (negative: the claim fails); premise {best['equation']} "
            f"{'holds' if best['premise'] is not None and best['premise'] >= 0 else 'fails'} "
            f"(margin {best['premise']:+.6f})\n" if best["premise"] is not None else "")
    p = out / "worst.toml"
    from picket.runinfo import write_text_atomic

    write_text_atomic(p, head + tomli_w.dumps(d))
    return p


def confirm(path: Path, premise: bool, factors: tuple[int, ...] = (1, 5, 25), processes: bool = True) -> dict[str, Any]:
    """The worst case re-run: robustness at dt/f for each factor (engine), and as real processes
    (digest compared with the engine's at dt)."""
    data = read_toml(path, "scenario")
    out: dict[str, Any] = {"dt": {}}
    for f in factors:
        ev = evaluate(data, path.parent, {}, int(data.get("seed", 0)), False, f)
        out["dt"][str(f)] = {"robustness": ev["robustness"], "premise": ev["premise"], "digest": ev.get("digest")}
    if processes:
        from launch_scripts import launcher

        with tempfile.TemporaryDirectory(prefix="picket-falsify-") as td:
            res = launcher.run(path, out=td, telemetry=False, quiet=True, timeout=600)
            s = res.summary
            sc = launcher.validate_file(path)
            kind = kinds.name_of(sc)
            rob = ROBUSTNESS[kind](s if kind == "intercept" else s.get(kind) or {}, sc) if s.get("status") == "finished" else None
            out["processes"] = {"status": s.get("status"), "robustness": rob, "digest": s.get("trajectory_digest"),
                                "same_digest": s.get("trajectory_digest") == out["dt"].get("1", {}).get("digest")}
    robs = [v["robustness"] for v in out["dt"].values()] + ([out["processes"]["robustness"]] if processes else [])
    out["survives"] = all(r is not None and r < 0 for r in robs)
    return out


def falsify(path: str | Path, over: list[str], budget: int, premise: bool = False, seed: int = 0,
            out: str | Path = "falsify", bounds: dict[str, str] | None = None, jobs: int = 1,
            quiet: bool = False, do_confirm: bool = True) -> dict[str, Any]:
    """The whole command: search, write history.csv, worst.toml and result.json under
    ``<out>/<scenario name>/``, and re-run the worst case."""
    from launch_scripts.sweep import table as T
    from picket.runinfo import write_json_atomic

    s = Search.of(path, over, bounds or {}, premise, seed)
    od = Path(out) / Path(path).stem
    od.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    cols = ["eval", "generation", "restart", "f", "robustness", "premise", "equation", "valid", "error", "values"]

    def save(h: list[dict[str, Any]]) -> None:
        T.write_csv(od / "history.csv", [{**e, "values": json.dumps(e["values"])} for e in h], cols)

    history = search(s, budget, jobs, quiet, on_generation=save)
    save(history)
    best = worst(history, premise)
    res: dict[str, Any] = {"scenario": str(Path(path).resolve()), "over": over, "bounds": bounds or {},
                           "budget": budget, "premise": premise, "seed": seed, "evals": len(history),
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
    import argparse

    ap = argparse.ArgumentParser(prog="picket falsify", description="search a scenario's free parameters "
                                 "for the run of least robustness (CMA-ES)")
    ap.add_argument("scenario")
    ap.add_argument("--over", required=True, help="fields to search, comma-separated, e.g. robots.start,intruders[0].start")
    ap.add_argument("--budget", type=int, default=300, help="evaluations (runs of the in-process engine)")
    ap.add_argument("--premise", action="store_true", help="only points where the theorem's premise holds at t0")
    ap.add_argument("--bounds", action="append", default=[], metavar="FIELD=LO:HI[,LO:HI]")
    ap.add_argument("--seed", type=int, default=0, help="the search's seed (and the scenario's run seed)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default="falsify", help="parent directory of the outputs")
    ap.add_argument("--no-confirm", action="store_true", help="do not re-run the worst case at dt/5, dt/25, as processes")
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
                      a.out, bounds, a.jobs, do_confirm=not a.no_confirm)
    except ConfigError as e:
        print(f"picket: error: {a.scenario}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    b = res["best"]
    if b is None:
        print(f"picket: falsify: no valid point{' where the premise holds' if a.premise else ''} in {res['evals']} "
              f"evaluations", file=sys.stderr)
        return 1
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
    return 0
