"""A sweep's statistics files and its report.

    stats.csv           per point: runs, and every metric of the kind with n and its 95 % interval
    compare.csv         every [[compare]]: A − B per metric, its interval, test and p-value
    dt_convergence.csv  every verdict at dt, dt/f… on the same seeds, and the runs that flip
    robustness.csv      the headline's exact value under each [robustness] perturbation
    report.md           the manifest, what the seed varies, and the tables and figures above
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from launch_scripts.outcomes import of as outcomes
from launch_scripts.outcomes.plot import axis_words, short
from launch_scripts.sweep import analysis as A
from launch_scripts.sweep import table as T
from launch_scripts.sweep.experiment import points
from launch_scripts.sweep.figures import write_figures
from picket.runinfo import write_text_atomic


def pct(x: float) -> str:
    return "–" if x != x else f"{100 * x:.1f} %"


def fmt_rate(st: dict[str, Any]) -> str:
    """``k/n = p % (lo–hi)``."""
    if not st.get("n"):
        return "–"
    return f"{st['k']}/{st['n']} = {pct(st['value'])} ({100 * st['lo']:.1f}–{100 * st['hi']:.1f})"


def fmt_mean(st: dict[str, Any], unit: str = "") -> str:
    if not st.get("n"):
        return "–"
    v, lo, hi = st["value"], st["lo"], st["hi"]
    ci = "" if lo != lo else f" ({lo:+.3f} to {hi:+.3f})" if unit else f" ({lo:.3f}–{hi:.3f})"
    return f"{v:+.3f}{ci}, n = {st['n']}" if unit else f"{v:.3f}{ci}, n = {st['n']}"


def fmt_diff(c: dict[str, Any], spec: str) -> str:
    """A − B with its interval: percentage points for a rate, else the means' difference in ``spec``."""
    if c["kind"] == "rate":
        return f"{100 * c['diff']:+.1f} pp ({100 * c['lo']:+.1f} to {100 * c['hi']:+.1f})"
    return f"{c['diff']:+{spec}} ({c['lo']:+{spec}} to {c['hi']:+{spec}})"


def _stat(line: dict[str, Any], m: T.Metric) -> dict[str, Any]:
    st = {"n": int(line.get(f"{m.name}_n") or 0), "value": line.get(m.name), "lo": line.get(f"{m.name}_lo"),
          "hi": line.get(f"{m.name}_hi")}
    if m.kind == "rate":
        st["k"] = int(line.get(f"{m.name}_k") or 0)
    return st


def write_stats(sd: Path, jobs: int = 1) -> list[dict[str, Any]]:
    """stats.csv, compare.csv, dt_convergence.csv, robustness.csv and the figures; the exact
    expectations they need are computed ``jobs`` at a time first."""
    data = A.SweepData.read(sd)
    A.precompute_exact(data, jobs)
    stats = A.point_stats(data)
    T.write_csv(sd / "stats.csv", stats, T.stats_columns(data.kind, list(data.ex.grid)))
    cmp = A.comparisons(data)
    if data.ex.compare:
        T.write_csv(sd / "compare.csv", cmp, ["compare", "at", "metric", "a_value", "a_n", "b_value", "b_n",
                                              "diff", "lo", "hi", "test", "p", "paired", "pairs", "shown"])
    dtc = A.dt_convergence(data)
    if data.ex.dt_factors:
        cols = ["point", "metric", "dt", "n"] + [f"{w}@{f}" for f in (1, *data.ex.dt_factors) for w in ("k", "rate")]
        T.write_csv(sd / "dt_convergence.csv", dtc, cols + ["flips", "flips_to_finest", "flipped_seeds",
                                                            "per_tick_draws"])
    rob = A.robustness(data)
    if data.ex.robustness:
        T.write_csv(sd / "robustness.csv", rob,
                    ["point", "perturbation", "sets", "base", "value", "change", "relative"])
    exact = {pj: e["p_detect"] for pj, e in A.exact_points(data).items() if e.get("exact")}
    write_figures(sd, data.ex, data.kind, stats, exact)
    return stats


def _results_table(data: A.SweepData, stats: list[dict[str, Any]]) -> list[str]:
    ms = [T.metric(data.kind, n) for n in outcomes(data.kind).shown]
    ms = [m for m in ms if any(int(st.get(f"{m.name}_n") or 0) for st in stats)]
    head = [axis_words(k) for k in data.ex.grid] + ["runs"] + [m.label + (f" ({m.unit})" if m.unit else "") for m in ms]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for st in stats:
        pt = json.loads(st["point"])
        runs = f"{st['runs']}" + (f" ({st['failed']} failed)" if st["failed"] else "")
        cells = [short(pt[k]) for k in data.ex.grid] + [runs]
        for m in ms:
            s = _stat(st, m)
            cells.append(fmt_rate(s) if m.kind == "rate" else fmt_mean(s, m.unit))
        lines.append("| " + " | ".join(cells) + " |")
    return lines + ["", "Rates: k/n with the 95 % Wilson interval; means: the 95 % Student t interval. "
                        "n counts the runs where the metric is defined (e.g. runs with a crossing)."]


def _seed_section(data: A.SweepData) -> list[str]:
    drives = A.seed_drives(data)
    distinct = {tuple(v) for v in drives.values()}
    lines = ["## What the seed varies", ""]
    if len(distinct) == 1:
        lines.append(f"At every point the seed drives: **{A.seed_words(list(next(iter(distinct))))}**.")
    else:
        for pj, tags in drives.items():
            pt = json.loads(pj)
            lines.append(f"- {', '.join(f'{axis_words(k)} = {short(pt[k])}' for k in data.ex.grid)}: "
                         f"{A.seed_words(tags)}")
    return lines + ["", f"Seeds {data.ex.first_seed}–{data.ex.first_seed + data.ex.seeds - 1} "
                    f"({data.ex.seeds} per point); every draw is a pure function of the seed and the ids involved "
                    "(picket/rng.py).", ""]


def _exact_section(data: A.SweepData) -> list[str]:
    ex = A.exact_points(data)
    if not ex:
        return []
    m = next(m for m in T.metrics(data.kind) if m.headline)
    title, words, column = outcomes(data.kind).exact_words
    lines = [f"## Exact expectation over {title}", "", words + ", beside the Monte-Carlo estimate of the rows:", "",
             "| " + " | ".join([axis_words(k) for k in data.ex.grid] + ["Monte Carlo (n, 95 % CI)", "exact",
                                                                        column, "exact inside the CI"]) + " |",
             "|" + "---|" * (len(data.ex.grid) + 4)]
    for point in points(data.ex):
        pj = json.dumps(point, sort_keys=True)
        e = ex.get(pj)
        if not e:
            continue
        st = T.summarise(m, data.point_rows(point))
        if not e.get("exact"):
            val, ticks, inside = f"not exact: {e.get('why')}", "–", "–"
        else:
            val, ticks = pct(e["p_detect"]), str(e["ticks_evaluated"])
            inside = "yes" if st["n"] and st["lo"] - 1e-9 <= e["p_detect"] <= st["hi"] + 1e-9 else "no"
        cells = [short(point[k]) for k in data.ex.grid] + [fmt_rate(st), val, ticks, inside]
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def _compare_section(data: A.SweepData) -> list[str]:
    cmp = A.comparisons(data)
    if not cmp:
        return []
    lines = ["## Comparisons", "",
             "A − B per metric at each value of the other grid keys. The arms share seeds, so the test is paired: "
             "McNemar's exact test and Newcombe's paired interval for rates, the paired t interval for means. "
             "A beats B only where the interval of the difference excludes 0.", "",
             "| comparison | at | metric | A | B | A − B (95 % CI) | p | verdict |",
             "|---|---|---|---|---|---|---|---|"]
    for c in cmp:
        if c["metric"] not in outcomes(data.kind).shown or not c["better"]:
            continue
        at = ", ".join(f"{axis_words(k)} = {short(v)}" for k, v in json.loads(c["at"]).items()) or "–"
        f: Callable[[Any], str] = (lambda v: pct(v)) if c["kind"] == "rate" else (lambda v: f"{v:.3f}")
        d = fmt_diff(c, ".3f")
        n = f", {c['pairs']} pairs" if c["paired"] else ""
        lines.append(f"| {c['compare']} | {at} | {c['label']} | {f(c['a_value'])} | {f(c['b_value'])} | {d}{n} | "
                     f"{c['p']:.3g} ({c['test']}) | {A.verdict_word(c, 'A', 'B')} |")
    return lines + [""]


def _dt_section(data: A.SweepData) -> list[str]:
    dtc = A.dt_convergence(data)
    if not dtc:
        return []
    fs = (1, *data.ex.dt_factors)
    lines = ["## Verdicts against dt", "",
             f"Every theorem-check rate at the scenario's dt and at dt/{', dt/'.join(map(str, data.ex.dt_factors))}, "
             "on the same seeds (the first "
             f"{min(data.ex.dt_seeds or data.ex.seeds, data.ex.seeds)} of each point). A run *flips* when its "
             "verdict is not the same at every dt.", "",
             "| " + " | ".join([axis_words(k) for k in data.ex.grid] + ["verdict", "n"] +
                               [f"dt/{f}" if f > 1 else "dt" for f in fs] + ["runs that flip"]) + " |",
             "|" + "---|" * (len(data.ex.grid) + 3 + len(fs))]
    for line in dtc:
        pt = json.loads(line["point"])
        cells = [short(pt[k]) for k in data.ex.grid] + [line["label"], str(line["n"])]
        cells += [f"{line[f'k@{f}']} ({pct(line[f'rate@{f}'])})" for f in fs]
        seeds = f" (seeds {line['flipped_seeds'].replace(';', ', ')})" if line["flips"] else ""
        cells.append(str(line["flips"]) + seeds + (" †" if line["per_tick_draws"] else ""))
        lines.append("| " + " | ".join(cells) + " |")
    return lines + ["", f"dt = {dtc[0]['dt']} s at the first point. † The seed drives draws made every tick "
                    "there (fault draws, a random walk): at another dt they are other draws, so a flip there is "
                    "another sample, not a time-step effect.", ""]


def _robust_section(data: A.SweepData) -> list[str]:
    rob = A.robustness(data)
    if not rob:
        return []
    labels = list(data.ex.robustness)
    by_point: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rob:
        by_point.setdefault(r["point"], {})[r["perturbation"]] = r
    lines = ["## Robustness of the headline", "",
             "The exact detection probability under perturbations the thesis does not pin, with the change "
             "in percentage points (**bold**: the headline halves or doubles):", "",
             "| " + " | ".join([axis_words(k) for k in data.ex.grid] + ["unperturbed"] + labels) + " |",
             "|" + "---|" * (len(data.ex.grid) + 1 + len(labels))]
    for pj, per in by_point.items():
        pt = json.loads(pj)
        base = next(iter(per.values()))["base"]
        cells = [short(pt[k]) for k in data.ex.grid] + [pct(base)]
        for label in labels:
            pr = per.get(label)
            if pr is None:
                cells.append("–")
                continue
            big = pr["value"] <= 0.5 * base or pr["value"] >= 2 * base > 0
            txt = f"{pct(pr['value'])} ({100 * pr['change']:+.1f})"
            cells.append(f"**{txt}**" if big else txt)
        lines.append("| " + " | ".join(cells) + " |")
    sets = "; ".join(f"{label}: {', '.join(f'`{k} = {json.dumps(v)}`' for k, v in s.items())}"
                     for label, s in data.ex.robustness.items())
    return lines + ["", f"Perturbations: {sets}.", ""]


def _manifest_section(data: A.SweepData) -> list[str]:
    man = data.manifest
    sets = man.get("sets") or {}
    lines = ["## Manifest", "", f"- experiment: `{man['experiment']}`, engine **{man['engine']}**"
             + (" (overridden: `--engine`)" if man.get("engine_override") else ""),
             f"- picket {man['picket']}, dialect {man['dialect']}",
             f"- overrides: {', '.join(f'`--set {k}={json.dumps(v)}`' for k, v in sets.items()) or 'none'}"
             + (f"; `--seeds {man['seeds']}`" if man.get("seeds") is not None else "")]
    if man.get("command"):
        lines.append(f"- command: `{' '.join(man['command'])}`")
    if man.get("record") or man.get("record_when"):
        which = "every row" if man.get("record") else "`--record-when " + man["record_when"] + "`"
        lines.append(f"- recordings: {which}")
    return lines + [""]


def report(sd: Path) -> Path:
    """SWEEP_DIR/report.md (the statistics files and figures first)."""
    sd = Path(sd)
    stats = write_stats(sd)
    data = A.SweepData.read(sd)
    ex = data.ex
    failed = [r for r in data.rows if r["status"] != "finished"]
    lines = [f"# Sweep `{ex.name}`", "", ex.description, "",
             f"{len(data.rows)} runs ({len(failed)} failed), {ex.seeds} seeds per point, scenario `{ex.scenario}`, "
             f"kind **{data.kind}**.", ""]
    lines += _manifest_section(data) + _seed_section(data)
    lines += ["## Results", ""] + _results_table(data, stats) + [""]
    lines += _exact_section(data) + _compare_section(data) + _robust_section(data) + _dt_section(data)
    figs = [p for p in sorted(sd.glob("*.png"))]
    lines += [""] + [f"![{f.stem}]({f.name})" for f in figs] + [""]
    rec = sd / "recordings.csv"
    if rec.is_file():
        bad = [r for r in T.read_rows(rec) if r["same_digest"] != "True"]
        lines += ["## Recordings", "", f"{len(T.read_rows(rec))} rows re-run with a recording; "
                  f"{len(bad)} gave another digest than their row"
                  + (": " + ", ".join(r["run_id"] for r in bad) if bad else "."), ""]
    if failed:
        lines += ["## Failed runs", "", "| run | reason |", "|---|---|"]
        lines += [f"| {r['run_id']} | {r['reason']} |" for r in failed]
    out = sd / "report.md"
    write_text_atomic(out, "\n".join(lines) + "\n")
    return out


def metrics_table(kind: str, rows_a: list[dict[str, str]], rows_b: list[dict[str, str]]) -> list[str]:
    """Markdown: the kind's reported metrics of two sweeps point by point, A, B and A − B paired by
    seed with its interval and test (:func:`analysis.paired_metrics`)."""
    lines = ["| point | metric | A | B | A − B (95 % CI), pairs | p | |", "|---|---|---|---|---|---|---|"]
    for c in A.paired_metrics(kind, rows_a, rows_b):
        if c["metric"] not in outcomes(kind).shown:
            continue
        at = ", ".join(f"{axis_words(k)} = {short(v)}" for k, v in json.loads(c["point"]).items()) or "–"
        f = fmt_rate if c["kind"] == "rate" else fmt_mean
        d = fmt_diff(c, ".4g")
        p = f"{c['p']:.3g} ({c['test']})" if c["p"] == c["p"] else f"– ({c['test']})"
        lines.append(f"| {at} | {c['label']} | {f(c['a'])} | {f(c['b'])} | {d}, {c['pairs'] or 'unpaired'} | {p} | "
                     f"{'differs' if c['shown'] else 'no difference shown'} |")
    return lines


def compare_metrics(pa: Path, pb: Path) -> str:
    """The :func:`metrics_table` of A and B, each a sweep directory or a results CSV, finished
    rows of one kind; ValueError (its message for the user) otherwise."""
    rows = []
    for p in (Path(pa), Path(pb)):
        f = p / "results.csv" if p.is_dir() else p
        if not f.is_file():
            raise ValueError(f"{p} is neither a sweep directory nor a results CSV")
        rows.append([r for r in T.read_rows(f) if r["status"] == "finished"])
    kinds = {r["kind"] for rs in rows for r in rs}
    if len(kinds) != 1:
        raise ValueError(f"{pa} and {pb} must hold finished rows of one kind, not {sorted(kinds) or 'none'}")
    return "\n".join(metrics_table(kinds.pop(), rows[0], rows[1]))


def compare_sweeps(a: Path, b: Path) -> dict[str, Any]:
    """The rows of two sweep directories (say processes against in-process) for the runs both have:
    which are identical in every column but the engine and the identity (digest included)."""
    ra = {r["run_id"]: r for r in T.read_rows(Path(a) / "results.csv") if r["status"] == "finished"}
    rb = {r["run_id"]: r for r in T.read_rows(Path(b) / "results.csv") if r["status"] == "finished"}
    common = sorted(set(ra) & set(rb))
    differ = []
    for rid in common:
        d = {k: (ra[rid][k], rb[rid].get(k)) for k in ra[rid]
             if k not in ("engine", "identity", "recording") and ra[rid][k] != rb[rid].get(k)}
        if d:
            differ.append((rid, d))
    return {"common": len(common), "identical": len(common) - len(differ), "differ": differ}
