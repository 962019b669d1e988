"""A sweep's tables: one row per run with the columns of its kind, and the statistics per point.

Every kind has its own columns after the common ones, and its own metrics: rates (a per-run
verdict, with Wilson intervals) and means (Student t), in its launch_scripts/outcomes/<kind>.py.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from launch_scripts.outcomes import of as outcomes
from launch_scripts.outcomes.metric import Metric
from picket.runinfo import FILE_MODE, write_text_atomic
from picket.stats import mean_ci, rate_ci

COMMON = ["run_id", "point", "seed", "status", "reason", "kind", "engine", "dt", "digest", "ticks",
          "dropped", "lost", "delivered", "killed", "seed_drives", "recording", "identity"]

def columns(kind: str) -> list[str]:
    return COMMON + list(outcomes(kind).columns)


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
    row.update(outcomes(kind).row(s))
    return row


# --------------------------------------------------------------------------- metrics


def metrics(kind: str) -> tuple[Metric, ...]:
    return outcomes(kind).metrics


def metric(kind: str, name: str) -> Metric:
    return next(m for m in metrics(kind) if m.name == name)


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
    for m in metrics(kind):
        st = summarise(m, rs)
        for key in ("n", "k", "value", "lo", "hi"):
            if key in st:
                out[m.name if key == "value" else f"{m.name}_{key}"] = st[key]
    return out


def stats_columns(kind: str, grid: list[str]) -> list[str]:
    cols = list(grid) + ["point", "runs", "failed"]
    for m in metrics(kind):
        cols += [f"{m.name}_n"] + ([f"{m.name}_k"] if m.kind == "rate" else [])
        cols += [m.name, f"{m.name}_lo", f"{m.name}_hi"]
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
    import pandas as pd  # noqa: PLC0415 - pandas and pyarrow: only for --format parquet (~1 s)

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
