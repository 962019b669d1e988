"""What a sweep's rows say: statistics per point, comparisons between arms, verdicts against dt,
what the seed varies, and (where the outcome is a function of one drawn variable) its exact
expectation and how it moves under perturbations the thesis does not pin."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launch_scripts.outcomes import of as outcomes
from launch_scripts.sweep import table as T
from launch_scripts.sweep.experiment import Experiment, _with_sets, cfg_key, points
from picket import rng
from picket.config import load
from picket.runinfo import write_json_atomic
from picket.stats import CONF, mean_diff, rate_diff, rate_diff_paired


@dataclass
class SweepData:
    sd: Path
    ex: Experiment
    manifest: dict[str, Any]
    kind: str
    rows: list[dict[str, str]]
    dt_rows: list[dict[str, str]]

    @staticmethod
    def read(sd: Path) -> SweepData:
        sd = Path(sd)
        man = json.loads((sd / "manifest.json").read_text())
        ex = load(Experiment, man["effective"])
        dt_rows = T.read_rows(sd / "dt_results.csv") if (sd / "dt_results.csv").is_file() else []
        return SweepData(sd, ex, man, man["kind"], T.read_rows(sd / "results.csv"), dt_rows)

    def point_rows(self, point: dict[str, Any], rows: list[dict[str, str]] | None = None) -> list[dict[str, str]]:
        pj = json.dumps(point, sort_keys=True)
        return [r for r in (self.rows if rows is None else rows) if r["point"] == pj]

    def cfg(self, point: dict[str, Any]) -> dict[str, Any]:
        pj = json.dumps(point, sort_keys=True)
        p = next(p for p in self.manifest["points"] if json.dumps(p["point"], sort_keys=True) == pj)
        return json.loads((self.sd / p["cfg"]).read_text())


def point_stats(data: SweepData) -> list[dict[str, Any]]:
    return [T.point_stats(data.kind, list(data.ex.grid), p, data.rows) for p in points(data.ex)]


# --------------------------------------------------------------------------- comparisons


def _by_seed(m: T.Metric, rows: list[dict[str, str]]) -> dict[int, Any]:
    out = {}
    for r in rows:
        if r["status"] == "finished":
            v = m.of(r)
            if v is not None:
                out[int(r["seed"])] = v
    return out


def compare_arms(m: T.Metric, ra: list[dict[str, str]], rb: list[dict[str, str]]) -> Any:
    """A − B for a metric: paired by seed when both arms have values at the same seeds (McNemar /
    paired t on the common seeds), unpaired otherwise."""
    a, b = _by_seed(m, ra), _by_seed(m, rb)
    common = sorted(set(a) & set(b))
    paired = bool(common) and len(common) >= 0.5 * max(len(a), len(b))
    if m.kind == "rate":
        if paired:
            return rate_diff_paired([bool(a[s]) for s in common], [bool(b[s]) for s in common])
        return rate_diff(sum(1 for v in a.values() if v), len(a), sum(1 for v in b.values() if v), len(b))
    if paired:
        return mean_diff([float(a[s]) for s in common], [float(b[s]) for s in common], True)
    return mean_diff([float(v) for v in a.values()], [float(v) for v in b.values()], False)


def comparisons(data: SweepData) -> list[dict[str, Any]]:
    """Every ``[[compare]]`` of the experiment, at every value of the other grid keys, for every
    metric of the kind that has values in both arms."""
    out = []
    for c in data.ex.compare:
        others = [k for k in data.ex.grid if k != c.key]
        for pa in points(data.ex):
            if pa[c.key] != c.a:
                continue
            pb = {**pa, c.key: c.b}
            ra, rb = data.point_rows(pa), data.point_rows(pb)
            for m in T.metrics(data.kind):
                d = compare_arms(m, ra, rb)
                if d.est != d.est:
                    continue
                sa, sb = T.summarise(m, ra), T.summarise(m, rb)
                out.append({"compare": c.label or f"{c.key}: {c.a} vs {c.b}", "key": c.key, "a": c.a, "b": c.b,
                            "at": json.dumps({k: pa[k] for k in others}, sort_keys=True), "metric": m.name,
                            "label": m.label, "kind": m.kind, "better": m.better, "a_value": sa["value"],
                            "a_n": sa["n"], "b_value": sb["value"], "b_n": sb["n"], "diff": d.est, "lo": d.lo,
                            "hi": d.hi, "p": d.p, "test": d.test, "paired": d.paired,
                            "pairs": d.n[0] if d.paired else "", "shown": d.shown})
    return out


def verdict_word(c: dict[str, Any], a: str, b: str) -> str:
    """What a comparison may say: 'A beats B' only when the difference's interval excludes 0 (and
    'borderline' when the interval does but the test's p is not below 0.05: the two disagree)."""
    if not c["shown"]:
        return "no difference shown"
    if isinstance(c.get("p"), float) and c["p"] >= 1 - CONF:  # NaN compares false
        return f"borderline (the interval excludes 0, p = {c['p']:.2g})"
    if not c["better"]:
        return f"{a} {'higher' if c['shown'] > 0 else 'lower'}"
    return f"{a} beats {b}" if c["shown"] * c["better"] > 0 else f"{b} beats {a}"


def paired_metrics(kind: str, rows_a: list[dict[str, str]], rows_b: list[dict[str, str]]) -> list[dict[str, Any]]:
    """Two sweeps of one kind point by point (say a re-run after a change against the published
    rows): every metric with values in both, A, B and A − B paired by seed (:func:`compare_arms`).
    A metric that one sweep's rows have no column for is skipped at that point. Both sides are
    summarised over the seeds they share, so A, B and A − B count the same runs."""
    out = []
    for pj in sorted({r["point"] for r in rows_a} & {r["point"] for r in rows_b}):
        seeds = {r["seed"] for r in rows_a if r["point"] == pj} & {r["seed"] for r in rows_b if r["point"] == pj}
        ra = [r for r in rows_a if r["point"] == pj and r["seed"] in seeds]
        rb = [r for r in rows_b if r["point"] == pj and r["seed"] in seeds]
        for m in T.metrics(kind):
            try:
                d = compare_arms(m, ra, rb)
                sa, sb = T.summarise(m, ra), T.summarise(m, rb)
            except KeyError:
                continue
            if d.est != d.est:
                continue
            out.append({"point": pj, "metric": m.name, "label": m.label, "kind": m.kind, "a": sa, "b": sb,
                        "diff": d.est, "lo": d.lo, "hi": d.hi, "p": d.p, "test": d.test,
                        "pairs": d.n[0] if d.paired else "", "shown": d.shown})
    return out


# --------------------------------------------------------------------------- dt convergence


def dt_convergence(data: SweepData) -> list[dict[str, Any]]:
    """Each verdict metric at dt, dt/f... on the same seeds, and how many runs flip their verdict
    between the scenario's dt and the finest."""
    if not data.ex.dt_factors:
        return []
    out = []
    for point in points(data.ex):
        base = data.point_rows(point)
        fine = data.point_rows(point, data.dt_rows)
        by_f = {1: base, **{f: [r for r in fine if int(r["dt_factor"]) == f] for f in data.ex.dt_factors}}
        seeds = sorted({int(r["seed"]) for r in by_f[data.ex.dt_factors[-1]]})
        for m in T.metrics(data.kind):
            if not m.verdict:
                continue
            vals = {f: _by_seed(m, rs) for f, rs in by_f.items()}
            common = [s for s in seeds if all(s in v for v in vals.values())]
            if not common:
                continue
            line: dict[str, Any] = {"point": json.dumps(point, sort_keys=True), "metric": m.name, "label": m.label,
                                    "n": len(common), "dt": float(data.cfg(point).get("dt", 0.05))}
            for f in by_f:
                k = sum(1 for s in common if vals[f][s])
                line[f"k@{f}"] = k
                line[f"rate@{f}"] = k / len(common)
            finest = data.ex.dt_factors[-1]
            tags = {t for r in base for t in (r.get("seed_drives") or "").split(";") if t}
            line["per_tick_draws"] = ";".join(rng.per_tick(tags))
            line["flips"] = sum(1 for s in common if len({bool(vals[f][s]) for f in by_f}) > 1)
            line["flips_to_finest"] = sum(1 for s in common if bool(vals[1][s]) != bool(vals[finest][s]))
            line["flipped_seeds"] = ";".join(str(s) for s in common if len({bool(vals[f][s]) for f in by_f}) > 1)
            out.append(line)
    return out


# --------------------------------------------------------------------------- the seed


def seed_drives(data: SweepData) -> dict[str, list[str]]:
    """Per point: the random draws its runs made (picket.rng tags), over every finished row."""
    out = {}
    for point in points(data.ex):
        tags: set[str] = set()
        for r in data.point_rows(point):
            tags |= {t for t in (r.get("seed_drives") or "").split(";") if t}
        out[json.dumps(point, sort_keys=True)] = sorted(tags)
    return out


def seed_words(tags: list[str]) -> str:
    return ", ".join(rng.describe(tags)) if tags else "nothing (every run of the point is the same run)"


# --------------------------------------------------------------------------- exact forms


def _exact_cases(data: SweepData, sets: dict[str, Any] | None) -> list[tuple[str, dict[str, Any], Path]]:
    """(point, its scenario table with ``sets`` applied, its cache file) of every point whose
    outcome is a function of the kind's ``exact_drive`` alone."""
    oc = outcomes(data.kind)
    if oc.exact is None:
        return []
    drives = seed_drives(data)
    out = []
    for point in points(data.ex):
        pj = json.dumps(point, sort_keys=True)
        if set(drives.get(pj, [])) - {oc.exact_drive} or not drives.get(pj):
            continue
        cfg = _with_sets(data.cfg(point), sets or {})
        out.append((pj, cfg, data.sd / "exact" / f"{cfg_key(cfg)}.json"))
    return out


def exact_points(data: SweepData, sets: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """Per point whose outcome is a function of one drawn variable alone (the kind's
    ``exact_drive``, e.g. IGD's appearance time): the headline's exact expectation (the kind's
    ``exact``), with ``sets`` applied to its scenario. Cached in ``exact/<cfg key>.json``."""
    out = {}
    for pj, cfg, cache in _exact_cases(data, sets):
        try:
            res = json.loads(cache.read_text())
        except (OSError, ValueError):
            res = _exact_one(data.kind, cfg, str(data.sd / "cfg"))
            _keep_exact(cache, res)
        out[pj] = res
    return out


def _exact_one(kind: str, cfg: dict[str, Any], cfg_dir: str) -> dict[str, Any]:
    exact = outcomes(kind).exact
    assert exact is not None  # _exact_cases yields no case for a kind without one
    return exact(cfg, Path(cfg_dir))


def _keep_exact(cache: Path, res: dict[str, Any]) -> None:
    cache.parent.mkdir(exist_ok=True)
    write_json_atomic(cache, res)


def precompute_exact(data: SweepData, jobs: int) -> int:
    """Every exact expectation the report will read (each point, bare and under each
    ``[robustness]`` perturbation) not cached yet, computed ``jobs`` at a time in ``forkserver``
    processes (clean ones, whatever threads the driver holds) and cached; :func:`exact_points`
    then reads them. Each is a pure function of its scenario table, so the values do not depend
    on the order or the processes. Returns how many were computed; with ``jobs`` < 2 none (the
    report computes them in turn)."""
    todo = {}
    for sets in [None, *(data.ex.robustness or {}).values()]:
        for _pj, cfg, cache in _exact_cases(data, sets):
            if not cache.exists():
                todo[cache] = cfg
    if jobs < 2 or len(todo) < 2:
        return 0
    import multiprocessing  # noqa: PLC0415 - only for --jobs > 1 (--help stays fast)
    from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415 - as multiprocessing

    caches = list(todo)
    with ProcessPoolExecutor(min(jobs, len(caches)), mp_context=multiprocessing.get_context("forkserver")) as ex:
        for cache, res in zip(caches, ex.map(_exact_one, [data.kind] * len(caches), [todo[c] for c in caches],
                                             [str(data.sd / "cfg")] * len(caches))):
            _keep_exact(cache, res)
    return len(caches)


def robustness(data: SweepData) -> list[dict[str, Any]]:
    """The headline's exact value at every point under each ``[robustness]`` perturbation."""
    if not data.ex.robustness:
        return []
    base = exact_points(data)
    out = []
    for label, sets in data.ex.robustness.items():
        pert = exact_points(data, sets)
        for pj, b in base.items():
            p = pert.get(pj)
            if not b.get("exact") or not p or not p.get("exact"):
                continue
            out.append({"point": pj, "perturbation": label, "sets": json.dumps(sets, sort_keys=True),
                        "base": b["p_detect"], "value": p["p_detect"], "change": p["p_detect"] - b["p_detect"],
                        "relative": (p["p_detect"] - b["p_detect"]) / b["p_detect"] if b["p_detect"] else math.nan})
    return out
