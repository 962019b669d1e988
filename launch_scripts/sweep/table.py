"""A sweep's tables: one row per run with the columns of its kind, and the statistics per point.

Every kind has its own columns (``KIND_COLUMNS``) after the common ones, and its own metrics
(``METRICS``): rates (a per-run verdict, with Wilson intervals) and means (Student t). Each fact
is spelled here once; the report and the figures read them from here.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Literal

from agents.nav.laws import RULES
from picket.runinfo import FILE_MODE, write_text_atomic
from picket.stats import mean_ci, rate_ci

COMMON = ["run_id", "point", "seed", "status", "reason", "kind", "engine", "dt", "digest", "ticks",
          "dropped", "lost", "delivered", "killed", "seed_drives", "recording", "identity"]

KIND_COLUMNS: dict[str, list[str]] = {
    "intercept": ["crossings", "escapes", "intercepted", "min_margin", "condition_holds", "W_t0", "W_rose",
                  "W_rises", "W_climb", "max_H", "max_H_holds", "C_holds", "C_worst"],
    "igd": ["appeared", "detected", "missed", "epochs_per_full_scan", "coop_share", "noncoop_share",
            "absent_share", "appear_time", "epochs_ended", "co_locations"],
    "nav": ["collisions", "reached_goal", "min_clearance", "claim_holds", "gap_condition", "switching_steps",
            "baseline_samples", "adjusted_steps", "assumption_11_2", "speed_ratio", "merges", "outside_11_12",
            "pesa_steps_in_band", *(f"{k}_steps" for k in RULES)],
}


def columns(kind: str) -> list[str]:
    return COMMON + KIND_COLUMNS[kind]


# --------------------------------------------------------------------------- rows


def row_from_summary(task: Any, kind: str, s: dict[str, Any] | None, status: str, reason: str) -> dict[str, Any]:
    """The table row of a run (``s`` its summary.json, None if it wrote none)."""
    row: dict[str, Any] = {c: "" for c in columns(kind)}
    row.update(run_id=task.run_id, point=json.dumps(task.point, sort_keys=True), seed=task.seed,
               status=status, reason=reason, kind=kind, identity=task.identity)
    if not s:
        return row
    links = [v for k, v in (s.get("links") or {}).items() if k.startswith("r")]
    row.update(engine=s.get("engine", "processes"), digest=s.get("trajectory_digest") or "", ticks=s.get("ticks"),
               dropped=sum(v["dropped_total"] for v in links), lost=sum(v["lost"] for v in links),
               delivered=sum(v["delivered"] for v in links),
               killed=",".join(sorted((s.get("killed") or {}).keys())),
               seed_drives=";".join(s.get("seed_drives") or []),
               recording=f"runs/{task.run_id}/{s['recording']}" if s.get("recording") else "")
    ticks, sim = s.get("ticks"), s.get("sim_time")
    if ticks and sim:
        row["dt"] = round(sim / ticks, 12)
    row.update(KIND_ROWS[kind](s))
    return row


def _intercept_row(s: dict[str, Any]) -> dict[str, Any]:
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


def _igd_row(s: dict[str, Any]) -> dict[str, Any]:
    """An intruder "appeared" or not; a run's appeared intruders are detected, or missed (a crosser
    that escaped, a hider not found in time)."""
    g = s["igd"]
    appeared = [x for x in g["intruders"] if x["appeared"] is not None]
    det = sum(1 for x in appeared if x["status"] == "detected")
    modes: dict[str, int] = {}
    for a in (s.get("agents") or {}).values():
        for k, v in (a or {}).get("modes", {}).items():
            modes[k] = modes.get(k, 0) + v
    tot = sum(modes.values()) or 1
    return {"appeared": len(appeared), "detected": det, "missed": len(appeared) - det,
            "epochs_per_full_scan": g.get("mean_epochs_per_period") or "",
            "coop_share": round(modes.get("coop", 0) / tot, 6), "noncoop_share": round(modes.get("noncoop", 0) / tot, 6),
            "absent_share": round(modes.get("absent", 0) / tot, 6),
            "appear_time": ";".join(f"{x['appear']:.6f}" for x in g["intruders"]),
            "epochs_ended": g.get("epochs_ended", ""), "co_locations": g.get("co_locations", "")}


def nav_row(nv: dict[str, Any], agents: dict[str, Any]) -> dict[str, Any]:
    """A nav run's row: collisions, goal reached, the minimum clearance over every robot and tick,
    and whether the thesis's claim held — every switching step of every scanning robot kept
    clearance >= ε − μ0 (Prop. 8.1 / 9.1 / 10.1) and no collision."""
    floor = nv["eps"] - nv["mu0"]
    steps = base = band = 0
    holds = nv["collisions"] == 0
    for rb in nv["robots"]:
        if rb["scans"]:
            steps += rb["scans"]
            base += rb["baseline_samples"]
            holds = holds and all(sg["min_clearance"] is None or sg["min_clearance"] >= floor - 1e-9
                                  for sg in rb["segments"])
            band += _in_band(nv, rb, agents.get(f"r{rb['robot']}") or {})
    return {"collisions": nv["collisions"], "reached_goal": nv["reached_goal"],
            "min_clearance": "" if nv["min_clearance"] is None else nv["min_clearance"],
            "claim_holds": holds, "gap_condition": nv["gap_condition"], "switching_steps": steps,
            "baseline_samples": base,
            "adjusted_steps": sum(int((a or {}).get("adjusted_steps") or 0) for a in agents.values()),
            "assumption_11_2": nv.get("assumption_11_2", ""), "speed_ratio": nv.get("obstacle_speed_ratio_max", ""),
            "merges": len(nv.get("merges") or []),
            "outside_11_12": sum(int((a or {}).get("outside_11_12") or 0) for a in agents.values()),
            "pesa_steps_in_band": band,  # (8.6): PESA steps within ε ± μ0, against pesa_steps
            # which rule planned each step, over every planning robot: the thesis's or our goal rule
            **{f"{k}_steps": sum(int(((a or {}).get("rule_counts") or {}).get(k, 0)) for a in agents.values())
               for k in RULES}}


def _in_band(nv: dict[str, Any], rb: dict[str, Any], agent: dict[str, Any]) -> int:
    """The robot's PESA steps whose clearance stayed within ε ± μ0 (8.6)."""
    pesa = {s["step"] for s in agent.get("step_log") or () if s["rule"] == "pesa"}
    return sum(1 for sg in rb["segments"] if sg["step"] in pesa and sg["min_clearance"] is not None
               and abs(sg["min_clearance"] - nv["eps"]) <= nv["mu0"] + 1e-9)


def _moving(r: dict[str, Any]) -> bool:
    """A nav row among moving obstacles (Ch. 11): its largest obstacle speed ratio is above 0."""
    return (_num(r.get("speed_ratio")) or 0.0) > 0.0


KIND_ROWS: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
    "intercept": _intercept_row,
    "igd": _igd_row,
    "nav": lambda s: nav_row(s["nav"], s.get("agents") or {}),
}


# --------------------------------------------------------------------------- metrics


def _num(v: Any) -> float | None:
    if v in ("", None):
        return None
    try:
        return float(v)
    except ValueError:
        return None


def _flag(v: Any) -> bool | None:
    return None if v in ("", None) else str(v) == "True"


def _if(cond: Callable[[dict[str, Any]], bool], value: Callable[[dict[str, Any]], Any]) -> Callable:
    return lambda r: value(r) if cond(r) else None


def _co_share(r: dict[str, Any]) -> float | None:
    ended = _num(r["epochs_ended"])
    return None if not ended else (_num(r["co_locations"]) or 0.0) / ended


def _crossed(r: dict[str, Any]) -> bool:
    return (_num(r.get("crossings")) or 0) > 0


def _escaped(r: dict[str, Any]) -> bool:
    return (_num(r.get("escapes")) or 0) > 0


@dataclass(frozen=True)
class Metric:
    """One outcome of a kind. ``of(row)``: a bool (a rate's per-run verdict), a number (a mean),
    or None where the row does not count (e.g. no crossing). ``better``: +1 when higher is better,
    −1 lower, 0 neither; ``headline``: the kind's headline; ``verdict``: a theorem-check verdict
    (reported against dt)."""

    name: str
    label: str
    kind: Literal["rate", "mean"]
    of: Callable[[dict[str, Any]], Any]
    better: int = 0
    headline: bool = False
    verdict: bool = False
    unit: str = ""


METRICS: dict[str, list[Metric]] = {
    "intercept": [
        Metric("escape_rate", "escape rate", "rate", _if(_crossed, _escaped), -1, headline=True, verdict=True),
        Metric("min_margin", "mean minimum margin", "mean", _if(_crossed, lambda r: _num(r["min_margin"])), +1,
               unit="m"),
        Metric("condition_share", "runs where (3.7)/(4.9) (ring: (5.10)) holds at t0", "rate",
               _if(_crossed, lambda r: _flag(r["condition_holds"]))),
        Metric("escape_rate_when_holds", "escape rate when (3.7)/(4.9) holds (ring: (5.10))", "rate",
               _if(lambda r: _crossed(r) and _flag(r["condition_holds"]) is True, _escaped), -1, verdict=True),
        Metric("escape_rate_when_max_H_holds", "escape rate when (5.22) holds", "rate",
               _if(lambda r: _crossed(r) and _flag(r["max_H_holds"]) is True, _escaped), -1, verdict=True),
        Metric("C_share", "runs where (C) holds at t0", "rate", _if(_crossed, lambda r: _flag(r["C_holds"]))),
        Metric("escape_rate_when_C_holds", "escape rate when (C) holds", "rate",
               _if(lambda r: _crossed(r) and _flag(r["C_holds"]) is True, _escaped), -1, verdict=True),
        Metric("W_rose_rate", "runs where W rose", "rate", lambda r: _flag(r["W_rose"])),
    ],
    "igd": [
        Metric("detection_rate", "detection rate", "rate",
               _if(lambda r: (_num(r["appeared"]) or 0) > 0, lambda r: (_num(r["missed"]) or 0) == 0), +1,
               headline=True),
        Metric("epochs_per_full_scan", "T-steps per full scan", "mean", lambda r: _num(r["epochs_per_full_scan"]), -1),
        Metric("coop_share", "coop epochs", "mean", lambda r: _num(r["coop_share"])),
        Metric("noncoop_share", "non-coop epochs", "mean", lambda r: _num(r["noncoop_share"])),
        Metric("absent_share", "absent epochs", "mean", lambda r: _num(r["absent_share"])),
        Metric("co_location_share", "epochs ending with two robots on one cell", "mean", _co_share, -1),
    ],
    "nav": [
        Metric("collision_rate", "runs with a collision", "rate", lambda r: (_num(r["collisions"]) or 0) > 0, -1,
               verdict=True),
        Metric("claim_rate", "claim holds", "rate", lambda r: _flag(r["claim_holds"]), +1, headline=True,
               verdict=True),
        Metric("reach_rate", "reached goal", "rate", lambda r: _flag(r["reached_goal"]), +1),
        Metric("min_clearance", "mean minimum clearance", "mean", lambda r: _num(r["min_clearance"]), +1, unit="m"),
        Metric("switching_steps", "switching steps", "mean", lambda r: _num(r["switching_steps"])),
        Metric("baseline_samples", "100-ms samples", "mean", lambda r: _num(r["baseline_samples"])),
        Metric("gap_share", "gap condition holds", "rate", lambda r: _flag(r["gap_condition"])),
        Metric("collision_rate_when_gap", "runs with a collision where the gap condition holds", "rate",
               _if(lambda r: _flag(r["gap_condition"]) is True, lambda r: (_num(r["collisions"]) or 0) > 0), -1),
        # Ch. 11's metrics are defined only among moving obstacles (a static field meets (11.2) vacuously)
        Metric("assumption_11_2_share", "(11.2) held", "rate", _if(_moving, lambda r: _flag(r["assumption_11_2"]))),
        Metric("collision_rate_when_11_2", "runs with a collision where (11.2) held", "rate",
               _if(lambda r: _moving(r) and _flag(r["assumption_11_2"]) is True,
                   lambda r: (_num(r["collisions"]) or 0) > 0), -1, verdict=True),
        Metric("merges", "merges", "mean", _if(_moving, lambda r: _num(r["merges"]))),
    ],
}


def metric(kind: str, name: str) -> Metric:
    return next(m for m in METRICS[kind] if m.name == name)


def values(m: Metric, rows: list[dict[str, Any]]) -> list[Any]:
    """The metric's values over the finished rows where it is defined."""
    out = []
    for r in rows:
        if r["status"] != "finished":
            continue
        v = m.of(r)
        if v is not None:
            out.append(v)
    return out


def summarise(m: Metric, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """{n, value, lo, hi} (and k for a rate) of a metric over rows; value nan when n = 0."""
    vs = values(m, rows)
    if m.kind == "rate":
        k = sum(1 for v in vs if v)
        lo, hi = rate_ci(k, len(vs))
        return {"n": len(vs), "k": k, "value": k / len(vs) if vs else math.nan, "lo": lo, "hi": hi}
    mean, half = mean_ci([float(v) for v in vs])
    return {"n": len(vs), "value": mean, "lo": mean - half, "hi": mean + half}


def point_stats(kind: str, grid: list[str], point: dict[str, Any], rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One line of stats.csv: the point's values, its runs, and every metric with n and interval."""
    pj = json.dumps(point, sort_keys=True)
    rs = [r for r in rows if r["point"] == pj]
    out: dict[str, Any] = {k: json.dumps(point[k]) if not isinstance(point[k], (int, float, str)) else point[k]
                           for k in grid}
    out.update(point=pj, runs=len(rs), failed=sum(1 for r in rs if r["status"] != "finished"))
    for m in METRICS[kind]:
        st = summarise(m, rs)
        for key in ("n", "k", "value", "lo", "hi"):
            if key in st:
                out[m.name if key == "value" else f"{m.name}_{key}"] = st[key]
    return out


def stats_columns(kind: str, grid: list[str]) -> list[str]:
    cols = list(grid) + ["point", "runs", "failed"]
    for m in METRICS[kind]:
        cols += [f"{m.name}_n"] + ([f"{m.name}_k"] if m.kind == "rate" else []) + [m.name, f"{m.name}_lo", f"{m.name}_hi"]
    return cols


# --------------------------------------------------------------------------- files


def write_csv(path: Path, rows: list[dict[str, Any]], cols: list[str]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: r.get(c, "") for c in cols})
    write_text_atomic(path, buf.getvalue())


def write_parquet(path: Path, rows: list[dict[str, Any]], cols: list[str]) -> None:
    """The same table as Parquet (pandas + pyarrow): numbers and booleans typed, atomically."""
    import os
    import tempfile

    import pandas as pd

    df = pd.DataFrame([{c: r.get(c, "") for c in cols} for r in rows], columns=cols)
    for c in df.columns:
        s = df[c].replace("", None)
        if s.isna().all():
            continue
        if set(s.dropna().astype(str)) <= {"True", "False"}:
            df[c] = s.map(lambda v: None if v is None else str(v) == "True").astype("boolean")
            continue
        num = pd.to_numeric(s, errors="coerce")
        df[c] = num if num.notna().sum() == s.notna().sum() else s.astype("string")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        df.to_parquet(tmp, index=False)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))
