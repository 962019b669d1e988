"""Re-running a sweep's rows: to check that a row is reproducible (``picket rerun``), and to give
the rows that matter a recording (``--record`` of in-process rows, ``--record-when``).

A re-run takes the row's own scenario file (``cfg/<key>.json``) and seed; with a recording it runs
as real processes (the in-process engine keeps none). Its trajectory digest must equal the row's.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.sweep import table as T
from launch_scripts.sweep.experiment import tasks_of as ld_tasks
from launch_scripts.sweep.workers import run_spawned
from picket.config import ConfigError
from picket.runinfo import RECORDING

RECORDED = "recorded"


def _cfg_of(sd: Path, run_id: str) -> tuple[Path, int]:
    """A row's scenario file and seed, from its run id (``<name>-<cfg key>-s<seed>``)."""
    prefix, _, seed = run_id.rpartition("-s")
    key = prefix.rpartition("-")[2]
    cfg = sd / "cfg" / f"{key}.json"
    if not prefix or not seed.isdigit() or not cfg.is_file():
        raise ConfigError("RUN_ID", f"{run_id!r} is not a run of {sd}")
    return cfg, int(seed)


def _argv(cfg: Path, seed: int, out: Path, run_id: str, engine: str, record: bool, viewer: bool) -> list[str]:
    if engine == "inprocess":
        return [sys.executable, "-m", "launch_scripts.run.engine", str(cfg), "--seed", str(seed), "--out", str(out),
                "--run-id", run_id]
    argv = [sys.executable, "-m", "launch_scripts.cli", "run", str(cfg), "--seed", str(seed), "--out", str(out),
            "--run-id", run_id]
    if viewer:
        return argv + ["--viewer"]
    return argv + ([] if record else ["--no-telemetry"])


def _digest_of(run_dir: Path) -> str | None:
    try:
        s = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return s.get("trajectory_digest") if s.get("status") == "finished" else None


def record_rows(sd: Path, ld: Any, want: list[tuple[Any, dict[str, Any]]], rows: dict[int, dict[str, Any]],
                jobs: int, quiet: bool) -> int:
    """Give each wanted row without a recording one: a recorded re-run as real processes into
    ``recorded/<run_id>/`` (kept when one of the same digest is there). Sets the rows' ``recording``
    and writes recordings.csv; returns how many re-runs gave another digest than their row."""
    for t, r in [(t, rows[t.index]) for t in ld_tasks(ld) if t.index in rows]:  # recorded earlier
        rd = sd / RECORDED / t.run_id
        if not r.get("recording") and (rd / "recording.rrd").exists() and _digest_of(rd) == r["digest"] != "":
            r["recording"] = f"{RECORDED}/{t.run_id}/recording.rrd"
    todo = [(t, r) for t, r in want if not r.get("recording")]
    results: list[dict[str, Any]] = []
    lock = threading.Lock()
    procs: dict[int, Any] = {}

    def one(item: tuple[Any, dict[str, Any]]) -> None:
        t, r = item
        out = sd / RECORDED
        rd = out / t.run_id
        got = _digest_of(rd) if (rd / "recording.rrd").exists() else None
        if got != r["digest"]:
            if rd.exists():
                shutil.rmtree(rd)
            argv = _argv(sd / "cfg" / f"{t.cfg_key}.json", t.seed, out, t.run_id, "processes", True, False)
            run_spawned(argv, ld.ex.timeout, procs, t.index, None)
            got = _digest_of(rd)
        rec = f"{RECORDED}/{t.run_id}/recording.rrd" if (rd / "recording.rrd").exists() else ""
        with lock:
            rows[t.index]["recording"] = rec
            results.append({"run_id": t.run_id, "recording": rec, "row_digest": r["digest"],
                            "recorded_digest": got or "", "same_digest": got == r["digest"]})
    if todo:
        if not quiet:
            print(f"picket: recording {len(todo)} row(s) as real processes", file=sys.stderr)
        (sd / RECORDED).mkdir(exist_ok=True)
        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            list(pool.map(one, todo))
    if todo or (sd / "recordings.csv").exists():
        old = {r["run_id"]: r for r in T.read_rows(sd / "recordings.csv")} if (sd / "recordings.csv").exists() else {}
        old.update({r["run_id"]: r for r in results})
        T.write_csv(sd / "recordings.csv", sorted(old.values(), key=lambda r: r["run_id"]),
                    ["run_id", "recording", "row_digest", "recorded_digest", "same_digest"])
    return sum(1 for r in results if not r["same_digest"])


@dataclass(frozen=True)
class Rerun:
    run_id: str
    engine: str
    run_dir: Path
    row_digest: str
    digest: str | None
    returncode: int

    @property
    def same(self) -> bool:
        return self.digest is not None and self.digest == self.row_digest


def find_row(sd: Path, run_id: str) -> dict[str, str]:
    for name in ("results.csv", "dt_results.csv"):
        if (sd / name).is_file():
            for r in T.read_rows(sd / name):
                if r["run_id"] == run_id:
                    return r
    raise ConfigError("RUN_ID", f"no row {run_id!r} in {sd} (see its results.csv)")


def rerun(sd: Path, run_id: str, engine: str | None = None, record: bool = False, viewer: bool = False) -> Rerun:
    """Run one row again (its scenario file, its seed; by default its engine, real processes with
    ``record`` or ``viewer``) into ``reruns/<run_id>-<engine>/``, and give both digests."""
    sd = Path(sd)
    if not (sd / "manifest.json").is_file():
        raise ConfigError("SWEEP_DIR", f"{sd} is not a sweep directory (no manifest.json)")
    row = find_row(sd, run_id)
    cfg, seed = _cfg_of(sd, run_id)
    if engine is None:
        engine = "processes" if (record or viewer) else (row.get("engine") or "processes")
    if engine == "inprocess" and (record or viewer):
        raise ConfigError("--engine", "the in-process engine keeps no recording: use --engine processes")
    label = f"{run_id}-{engine}" + ("-rec" if record or viewer else "")
    out = sd / "reruns" / label
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    argv = _argv(cfg, seed, out, run_id, engine, record, viewer)
    p = subprocess.run(argv, stdout=None if viewer else subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                       start_new_session=True)
    if p.returncode not in (exits.OK, exits.FAILED) and p.stderr:
        sys.stderr.write(p.stderr)
    return Rerun(run_id, engine, out / run_id, row.get("digest", ""), _digest_of(out / run_id), p.returncode)


def row_recording(sd: Path, run_id: str) -> Path:
    """The recording of a sweep row (``picket review SWEEP_DIR --run RUN_ID``): the one the row
    names, one recorded earlier, or a new one (a recorded re-run; its digest is checked)."""
    if not (sd / "manifest.json").is_file():
        raise ConfigError("SWEEP_DIR", f"{sd} is not a sweep directory (no manifest.json)")
    row = find_row(sd, run_id)
    for p in ([sd / row["recording"]] if row.get("recording") else []) + \
            [sd / RECORDED / run_id / RECORDING,
             *sorted((sd / "reruns").glob(f"{run_id}-processes-rec/{run_id}/{RECORDING}"))]:
        if p.is_file():
            return p
    print(f"picket: row {run_id} kept no recording; re-running it with recording on", file=sys.stderr)
    r = rerun(sd, run_id, "processes", record=True)
    if not (r.run_dir / RECORDING).is_file():
        raise ConfigError("--run", f"the recorded re-run of {run_id} failed (see {r.run_dir})")
    if not r.same:
        print(f"picket: warning: the re-run's digest {r.digest} differs from the row's {r.row_digest}",
              file=sys.stderr)
    return r.run_dir / RECORDING
