"""The experiment runner: a grid of scenario parameters × seeds, as real multi-process runs.

    picket sweep EXPERIMENT.toml [--jobs N] [--out DIR] [--retry-failed]
    picket report SWEEP_DIR

An experiment file::

    name = "dropout_eps"
    scenario = "../scenarios/eps_straight.toml"   # relative to the experiment file
    seeds = 20                                    # seeds first_seed .. first_seed + seeds - 1
    first_seed = 0
    telemetry = true                              # a recording per run (for `picket review`)
    engine = "processes"                          # or "inprocess": the same nodes in one process
    timeout = 300.0                               # s, per run
    [base]                                        # overrides applied to every run
    robots = { start = "random" }
    faults = [{ kind = "drop", p = 0.0 }]
    [grid]                                        # every combination is a point
    "faults[0].p" = [0.0, 0.3, 0.6]
    "intruders[0].policy" = ["dash", "prober"]
    [plot]
    x = "faults[0].p"                             # default: the first grid key

Each (point, seed) is one `picket run` (``engine = "inprocess"``: one
``python -m launch_scripts.engine`` run, the same nodes, frames and fault models over an in-memory
bus — the same rows, digest included, at a fraction of the cost) in its own process group with a deterministic run id, so
an interrupted sweep resumes where it stopped: a run whose summary says ``finished`` is not run
again. A failed run (non-zero exit, timeout) is a row with its reason and does not stop the
sweep. Outputs in ``<out>/<name>/``: ``runs/<run_id>/`` (each run's directory), ``results.csv``
(a row per run, in task order: the same bytes after any number of interruptions),
``timings.csv`` (wall times), ``stats.csv`` (per point: escape rate with a 95 % Wilson interval,
mean minimum margin with a 95 % interval), ``escape_rate.png`` and ``margin.png``.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from picket.config import ConfigError, load, read_toml
from picket.runinfo import write_text_atomic
from picket.stats import mean_ci, wilson

COLUMNS = ["run_id", "point", "seed", "status", "reason", "kind", "crossings", "escapes", "intercepted",
           "min_margin", "condition_holds", "W_t0", "W_rose", "ticks", "dropped", "lost", "delivered",
           "killed", "epochs_per_full_scan", "coop_share", "noncoop_share", "absent_share", "engine",
           "digest", "max_H", "max_H_holds", "collisions", "reached_goal", "min_clearance",
           "claim_holds", "gap_condition", "switching_steps", "baseline_samples", "adjusted_steps",
           "assumption_11_2", "speed_ratio", "merges", "outside_11_12"]


@dataclass(frozen=True)
class PlotSpec:
    x: str = ""


@dataclass(frozen=True)
class Experiment:
    name: str
    scenario: str
    seeds: int = 10
    first_seed: int = 0
    telemetry: bool = True
    timeout: float = 300.0
    base: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, Any] = field(default_factory=dict)
    plot: PlotSpec = PlotSpec()
    description: str = ""
    engine: Literal["processes", "inprocess"] = "processes"

    def __post_init__(self) -> None:
        if not re.match(r"^[A-Za-z0-9_\-]{1,48}$", self.name):
            raise ConfigError("name", "letters, digits, _ and - only (1-48)")
        if self.seeds < 1:
            raise ConfigError("seeds", f"must be >= 1, not {self.seeds}")
        if self.timeout <= 0:
            raise ConfigError("timeout", f"must be > 0, not {self.timeout}")
        for k, v in self.grid.items():
            if not isinstance(v, list) or not v:
                raise ConfigError(f"grid.{k}", "must be a non-empty list of values")
        if self.plot.x and self.plot.x not in self.grid:
            raise ConfigError("plot.x", f"{self.plot.x!r} is not a grid key")


_PATH_RE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")


def set_path(d: dict[str, Any], path: str, value: Any) -> None:
    """Set ``robots.k`` or ``faults[0].p`` in a scenario table (list items are created when the
    index is the next one)."""
    parts = path.split(".")
    cur: Any = d
    for n, part in enumerate(parts):
        m = _PATH_RE.fullmatch(part)
        if m is None:
            raise ConfigError(f"grid.{path}", f"bad parameter path {path!r}")
        key, idx = m.group(1), m.group(2)
        last = n == len(parts) - 1
        if not isinstance(cur, dict):
            raise ConfigError(f"grid.{path}", f"{'.'.join(parts[:n]) or 'the scenario'} is not a table")
        if idx is None:
            if last:
                cur[key] = value
            else:
                cur = cur.setdefault(key, {})
                if not isinstance(cur, dict):
                    raise ConfigError(f"grid.{path}", f"{key} is not a table")
        else:
            lst = cur.setdefault(key, [])
            i = int(idx)
            if not isinstance(lst, list) or i > len(lst):
                raise ConfigError(f"grid.{path}", f"{key}[{i}] does not exist")
            if i == len(lst):
                lst.append({})
            if last:
                lst[i] = value
            else:
                cur = lst[i]


def _merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def read_experiment(path: str | Path, seeds: int | None = None, sets: dict[str, Any] | None = None,
                    engine: str | None = None) -> tuple[Experiment, dict[str, Any], Path]:
    """The experiment, the base scenario table, and the scenario's directory. ConfigError on bad
    input. ``seeds`` and ``sets`` (path -> value) override the file (reduced-size runs)."""
    p = Path(path)
    data = read_toml(p, "experiment")
    if seeds is not None:
        data["seeds"] = seeds
    if engine is not None:
        data["engine"] = engine
    ex = load(Experiment, data)
    try:
        sp = (p.parent / ex.scenario).resolve()
        found = sp.is_file()
    except OSError as e:
        raise ConfigError("scenario", f"bad path {ex.scenario!r}: {e.strerror or e}") from None
    if not found:
        raise ConfigError("scenario", f"file not found: {ex.scenario}")
    base = _merge(read_toml(sp, "scenario"), ex.base)
    for k, v in (sets or {}).items():
        set_path(base, k, v)
    # every point must give a valid scenario: check them all before anything runs
    from launch_scripts.launcher import validate_file

    for point in points(ex):
        d = scenario_for(base, point, sp.parent)
        tmp = Path(os.environ.get("TMPDIR", "/tmp")) / f"picket-check-{os.getpid()}.json"
        tmp.write_text(json.dumps(d))
        try:
            validate_file(tmp)
        except ConfigError as e:
            raise ConfigError(f"grid {json.dumps(point)}", str(e)) from None
        finally:
            tmp.unlink(missing_ok=True)
    return ex, base, sp.parent


def points(ex: Experiment) -> list[dict[str, Any]]:
    keys = list(ex.grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(ex.grid[k] for k in keys))] or [{}]


def point_key(point: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(point, sort_keys=True).encode()).hexdigest()[:8]


def scenario_for(base: dict[str, Any], point: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    d = copy.deepcopy(base)
    for k, v in point.items():
        set_path(d, k, v)
    its = d.get("intruders", [])
    for it in its if isinstance(its, list) else []:  # plug-in paths stay valid from the sweep's directory
        if isinstance(it, dict) and isinstance(it.get("plugin"), str) and it["plugin"] \
                and not Path(it["plugin"]).is_absolute():
            it["plugin"] = str((base_dir / it["plugin"]).resolve())
    return d


@dataclass
class Task:
    index: int
    point: dict[str, Any]
    seed: int
    run_id: str


def tasks_of(ex: Experiment) -> list[Task]:
    out = []
    for point in points(ex):
        for s in range(ex.first_seed, ex.first_seed + ex.seeds):
            out.append(Task(len(out), point, s, f"{ex.name}-{point_key(point)}-s{s}"))
    return out


def row_from_summary(task: Task, s: dict[str, Any] | None, status: str, reason: str) -> dict[str, Any]:
    row = {c: "" for c in COLUMNS}
    row.update(run_id=task.run_id, point=json.dumps(task.point, sort_keys=True), seed=task.seed,
               status=status, reason=reason)
    if s:
        row.update(engine=s.get("engine", "processes"), digest=s.get("trajectory_digest") or "")
        cr = s.get("crossings") or []
        conds = s.get("condition_t0") or [{}]
        cond = dict(conds[0])  # several intruders: the condition holds when it holds for each
        if len(conds) > 1:
            cond.update(holds=all(c.get("holds") for c in conds), W_t0=max(c.get("W_t0", -math.inf) for c in conds))
        links = [v for k, v in (s.get("links") or {}).items() if k.startswith("r")]
        row.update(kind="intercept", crossings=len(cr), escapes=s.get("escapes"), intercepted=s.get("intercepted"),
                   min_margin=(min(c["margin"] for c in cr) if cr else ""),
                   condition_holds=cond.get("holds", ""), W_t0=cond.get("W_t0", ""),
                   max_H=cond.get("max_H", ""), max_H_holds=cond.get("max_H_holds", ""),
                   W_rose=s.get("W_rose"), ticks=s.get("ticks"),
                   dropped=sum(v["dropped_total"] for v in links), lost=sum(v["lost"] for v in links),
                   delivered=sum(v["delivered"] for v in links),
                   killed=",".join(sorted((s.get("killed") or {}).keys())))
        g = s.get("igd")
        if g:  # IGD: a "crossing" is an intruder that appeared; an "escape" one never detected
            appeared = [x for x in g["intruders"] if x["appeared"] is not None]
            det = sum(1 for x in appeared if x["status"] == "detected")
            modes: dict[str, int] = {}
            for a in (s.get("agents") or {}).values():
                for k, v in (a or {}).get("modes", {}).items():
                    modes[k] = modes.get(k, 0) + v
            tot = sum(modes.values()) or 1
            row.update(kind="igd", crossings=len(appeared), escapes=len(appeared) - det, intercepted=det,
                       epochs_per_full_scan=g.get("mean_epochs_per_period") or "",
                       coop_share=round(modes.get("coop", 0) / tot, 6),
                       noncoop_share=round(modes.get("noncoop", 0) / tot, 6),
                       absent_share=round(modes.get("absent", 0) / tot, 6))
        nv = s.get("nav")
        if nv:  # obstacle navigation (Ch. 8-10)
            row.update(kind="nav", crossings="", escapes="", intercepted="", **nav_row(nv, s.get("agents") or {}))
    return row


def nav_row(nv: dict[str, Any], agents: dict[str, Any]) -> dict[str, Any]:
    """A nav run's row: collisions, goal reached, the minimum clearance over every robot and tick,
    and whether the thesis's claim held — every switching step of every scanning robot kept
    clearance >= ε − μ0 (Prop. 8.1 / 9.1 / 10.1) and no collision."""
    floor = nv["eps"] - nv["mu0"]
    steps = base = 0
    holds = nv["collisions"] == 0
    for rb in nv["robots"]:
        if rb["scans"]:
            steps += rb["scans"]
            base += rb["baseline_samples"]
            holds = holds and all(sg["min_clearance"] is None or sg["min_clearance"] >= floor - 1e-9
                                  for sg in rb["segments"])
    return {"collisions": nv["collisions"], "reached_goal": nv["reached_goal"],
            "min_clearance": "" if nv["min_clearance"] is None else nv["min_clearance"],
            "claim_holds": holds, "gap_condition": nv["gap_condition"], "switching_steps": steps,
            "baseline_samples": base,
            "adjusted_steps": sum(int((a or {}).get("adjusted_steps") or 0) for a in agents.values()),
            "assumption_11_2": nv.get("assumption_11_2", ""), "speed_ratio": nv.get("obstacle_speed_ratio_max", ""),
            "merges": len(nv.get("merges") or []),
            "outside_11_12": sum(int((a or {}).get("outside_11_12") or 0) for a in agents.values())}


def _csv_atomic(path: Path, rows: list[dict[str, Any]], cols: list[str]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: r.get(c, "") for c in cols})
    write_text_atomic(path, buf.getvalue())



class _Stop(Exception):
    pass


class _Zygote:
    """A warm worker (launch_scripts/zygote.py) that forks each in-process run: one per sweep
    thread, started on its first run, replaced if it dies."""

    def __init__(self, sd: Path):
        env = dict(os.environ, PICKET_PARENT_PID=str(os.getpid()))  # it dies with the sweep
        self.p = subprocess.Popen([sys.executable, "-m", "launch_scripts.zygote", "--sweep", str(sd)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, start_new_session=True, env=env)
        self._buf = b""

    def _line(self, deadline: float | None) -> dict[str, Any] | None:
        """The next reply, or None at the deadline. EOFError when the zygote is gone."""
        import select

        assert self.p.stdout is not None
        fd = self.p.stdout.fileno()
        while b"\n" not in self._buf:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                return None
            chunk = os.read(fd, 4096)
            if not chunk:
                raise EOFError("the warm worker died")
            self._buf += chunk
        line, _, self._buf = self._buf.partition(b"\n")
        return json.loads(line)

    def start(self, argv: list[str], stderr: Path) -> int:
        """Fork a run of ``python -m launch_scripts.engine ARGV``; its pid (a session leader)."""
        assert self.p.stdin is not None
        self.p.stdin.write((json.dumps({"argv": argv, "stderr": str(stderr)}) + "\n").encode())
        self.p.stdin.flush()
        r = self._line(time.monotonic() + 60.0)
        if r is None or "pid" not in r:
            raise EOFError("the warm worker did not start the run")
        return int(r["pid"])

    def wait(self, timeout: float | None) -> int | None:
        """The run's exit code (negative: killed by that signal), or None after ``timeout`` s."""
        r = self._line(None if timeout is None else time.monotonic() + timeout)
        return None if r is None else int(r["exit"])

    def close(self) -> None:
        try:
            if self.p.stdin is not None:
                self.p.stdin.close()
            self.p.wait(5)
        except (OSError, subprocess.TimeoutExpired):
            self.p.kill()
            self.p.wait(5)


class _Zygotes:
    """This sweep's warm workers, one per thread."""

    def __init__(self, sd: Path):
        import threading

        self.sd, self._local, self._all = sd, threading.local(), []
        self._lock = threading.Lock()

    def get(self) -> _Zygote:
        z = getattr(self._local, "z", None)
        if z is None or z.p.poll() is not None:
            z = self._local.z = _Zygote(self.sd)
            with self._lock:
                self._all.append(z)
        return z

    def close(self) -> None:
        for z in self._all:
            z.close()


class _Forked:
    """What ``procs`` keeps of a forked run: its pid (its process group)."""

    def __init__(self, pid: int):
        self.pid = pid


def _run_forked(z: _Zygote, argv: list[str], rd: Path, ex: Experiment, procs: dict[int, Any], index: int,
                stopping: Any) -> tuple[int | None, str]:
    """One in-process run forked by a warm worker, with the spawned run's timeout and stop rules:
    its exit code (None if the worker died) and its stderr."""
    rd.mkdir(parents=True)
    errf = rd / "engine.stderr"
    try:
        pid = z.start(argv, errf)
    except (EOFError, OSError, ValueError) as e:
        return None, str(e)
    procs[index] = _Forked(pid)
    err = None
    try:
        if stopping is not None and stopping.is_set():
            os.killpg(pid, signal.SIGINT)
        code = z.wait(ex.timeout)
        if code is None:
            err = f"timeout after {ex.timeout} s"
            code = _end_group(pid, z.wait)
            if code is None:  # the worker still owes this run's exit: replace it, or its next reply is stale
                z.p.kill()
    except (EOFError, OSError, ValueError) as e:
        code, err = None, str(e)
    finally:
        procs.pop(index, None)
    if err is None:
        try:
            err = errf.read_text()
        except OSError:
            err = ""
    return code, err


def run_task(task: Task, cfg: Path, runs: Path, ex: Experiment, procs: dict[int, Any],
             stopping: Any = None, zygotes: _Zygotes | None = None) -> tuple[dict[str, Any], float]:
    rd = runs / task.run_id
    summ = rd / "summary.json"
    if summ.exists():
        try:
            s = json.loads(summ.read_text())
            if s.get("status") == "finished":
                return row_from_summary(task, s, "finished", ""), -1.0
        except ValueError:
            pass
    if stopping is not None and stopping.is_set():
        raise _Stop()
    if rd.exists():
        shutil.rmtree(rd)  # an interrupted or failed run: start it again
    t0 = time.monotonic()
    if ex.engine == "inprocess":
        argv = [sys.executable, "-m", "launch_scripts.engine", str(cfg), "--seed", str(task.seed),
                "--out", str(runs), "--run-id", task.run_id]
    else:
        argv = [sys.executable, "-m", "launch_scripts.cli", "run", str(cfg), "--seed", str(task.seed),
                "--out", str(runs), "--run-id", task.run_id, "--headless"]
        if not ex.telemetry:
            argv.append("--no-telemetry")
    if ex.engine == "inprocess" and zygotes is not None:  # forked by a warm worker (same run)
        returncode, err = _run_forked(zygotes.get(), argv[3:], rd, ex, procs, task.index, stopping)
    else:
        returncode, err = _run_spawned(argv, ex, procs, task.index, stopping)
    wall = time.monotonic() - t0
    s = None
    if summ.exists():
        try:
            s = json.loads(summ.read_text())
        except ValueError:
            s = None
    if returncode == 0 and s and s.get("status") == "finished":
        return row_from_summary(task, s, "finished", ""), wall
    reason = (s or {}).get("reason") or (err or "").strip().splitlines()[-1:] or ["failed"]
    if isinstance(reason, list):
        reason = reason[0] if reason else "failed"
    if returncode in (-signal.SIGINT, 130) or (s or {}).get("status") == "interrupted":
        raise _Stop()  # the sweep is being interrupted: this run is redone on resume
    return row_from_summary(task, s, "failed", str(reason)), wall


def _end_group(pid: int, wait: Any) -> int | None:
    """A run past its timeout: SIGTERM its process group, 15 s, then SIGKILL, 5 s. ``wait(s)``
    gives its exit code, or None if it has not ended within s; returns the last of those."""
    for sig, grace in ((signal.SIGTERM, 15.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(pid, sig)
        except ProcessLookupError:
            pass
        code = wait(grace)
        if code is not None:
            return code
    return None


def _run_spawned(argv: list[str], ex: Experiment, procs: dict[int, Any], index: int,
                 stopping: Any) -> tuple[int | None, str]:
    """One run as a new process (``picket run``, or the engine without a warm worker): its exit
    code and its stderr."""
    env = dict(os.environ, PICKET_PARENT_PID=str(os.getpid()))  # the run dies with the sweep
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, env=env)
    procs[index] = p
    if stopping is not None and stopping.is_set():  # the sweep stopped while this one started
        os.killpg(p.pid, signal.SIGINT)
    try:
        _, err = p.communicate(timeout=ex.timeout)
    except subprocess.TimeoutExpired:
        def wait(s: float) -> int | None:
            try:
                return p.wait(s)
            except subprocess.TimeoutExpired:
                return None

        _end_group(p.pid, wait)
        err = f"timeout after {ex.timeout} s"
    finally:
        procs.pop(index, None)
    return p.returncode, err


def sweep(path: str | Path, out: str | Path = "sweeps", jobs: int = 1, quiet: bool = False,
          seeds: int | None = None, sets: dict[str, Any] | None = None, engine: str | None = None) -> Path:
    ex, base, base_dir = read_experiment(path, seeds, sets, engine)
    sd = Path(out) / ex.name
    (sd / "cfg").mkdir(parents=True, exist_ok=True)
    runs = sd / "runs"
    runs.mkdir(exist_ok=True)
    text = Path(path).read_text()
    if seeds is not None:  # the report reads the experiment back: keep the override visible
        text = re.sub(r"(?m)^seeds\s*=.*$", f"seeds = {seeds}", text)
    if engine is not None:
        text = re.sub(r"(?m)^engine\s*=.*\n", "", text)
        text = f'engine = "{engine}"  # --engine\n' + text
    (sd / "experiment.toml").write_text(text)
    cfgs = {}
    for point in points(ex):
        c = sd / "cfg" / f"{point_key(point)}.json"
        c.write_text(json.dumps(scenario_for(base, point, base_dir), indent=1, sort_keys=True))
        cfgs[point_key(point)] = c
    tasks = tasks_of(ex)
    rows: dict[int, dict[str, Any]] = {}
    walls: dict[int, float] = {}
    procs: dict[int, Any] = {}
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    prog = Progress(TextColumn(f"[bold]{ex.name}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), disable=quiet, transient=False)
    interrupted = False
    import threading

    stopping = threading.Event()
    with prog:
        bar = prog.add_task("runs", total=len(tasks), info="")
        pool = ThreadPoolExecutor(max_workers=max(1, jobs))
        zygotes = _Zygotes(sd) if ex.engine == "inprocess" else None
        futs = {pool.submit(run_task, t, cfgs[point_key(t.point)], runs, ex, procs, stopping, zygotes): t
                for t in tasks}
        try:
            for f in as_completed(futs):
                t = futs[f]
                try:
                    row, wall = f.result()
                except _Stop:
                    interrupted = True
                    continue
                rows[t.index] = row
                if wall >= 0:
                    walls[t.index] = wall
                failed = sum(1 for r in rows.values() if r["status"] != "finished")
                prog.update(bar, advance=1, info=f"{failed} failed")
                _csv_atomic(sd / "results.csv", [rows[i] for i in sorted(rows)], COLUMNS)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if interrupted:
                stopping.set()
                for f in futs:
                    f.cancel()
                for p in list(procs.values()):
                    try:
                        os.killpg(p.pid, signal.SIGINT)
                    except ProcessLookupError:
                        pass
            pool.shutdown(wait=True, cancel_futures=True)
            if zygotes is not None:
                zygotes.close()
    _csv_atomic(sd / "results.csv", [rows[i] for i in sorted(rows)], COLUMNS)
    _csv_atomic(sd / "timings.csv", [{"run_id": tasks[i].run_id, "wall_s": f"{w:.3f}"} for i, w in sorted(walls.items())],
                ["run_id", "wall_s"])
    if interrupted:
        raise KeyboardInterrupt
    stats = write_stats(sd, ex)
    write_figures(sd, ex, stats)
    return sd


def read_rows(sd: Path) -> list[dict[str, str]]:
    with open(sd / "results.csv") as f:
        return list(csv.DictReader(f))


def write_stats(sd: Path, ex: Experiment) -> list[dict[str, Any]]:
    rows = read_rows(sd)
    out = []
    for point in points(ex):
        pj = json.dumps(point, sort_keys=True)
        rs = [r for r in rows if r["point"] == pj]
        ok = [r for r in rs if r["status"] == "finished"]
        crossed = [r for r in ok if r["crossings"] not in ("", "0")]
        esc = sum(1 for r in crossed if int(r["escapes"] or 0) > 0)
        lo, hi = wilson(esc, len(crossed))
        mean, half = mean_ci([float(r["min_margin"]) for r in crossed if r["min_margin"] != ""])
        def mean_of(col: str) -> float:
            xs = [float(r[col]) for r in ok if r.get(col, "") not in ("", None)]
            return sum(xs) / len(xs) if xs else math.nan

        hold = [r for r in crossed if r["condition_holds"] == "True"]
        esc_h = sum(1 for r in hold if int(r["escapes"] or 0) > 0)
        hold_h = [r for r in crossed if r.get("max_H_holds") == "True"]
        esc_hh = sum(1 for r in hold_h if int(r["escapes"] or 0) > 0)
        nav = [r for r in ok if r.get("kind") == "nav"]
        coll = sum(1 for r in nav if int(r["collisions"] or 0) > 0)
        c_lo, c_hi = wilson(coll, len(nav))
        reach = sum(1 for r in nav if r["reached_goal"] == "True")
        claim = sum(1 for r in nav if r["claim_holds"] == "True")
        gapok = [r for r in nav if r["gap_condition"] == "True"]
        out.append({**{k: json.dumps(v) if not isinstance(v, (int, float, str)) else v for k, v in point.items()},
                    "nav_runs": len(nav), "collision_runs": coll,
                    "collision_rate": coll / len(nav) if nav else math.nan, "collision_ci_lo": c_lo,
                    "collision_ci_hi": c_hi, "reach_rate": reach / len(nav) if nav else math.nan,
                    "claim_rate": claim / len(nav) if nav else math.nan, "gap_ok_runs": len(gapok),
                    "collision_runs_gap_ok": sum(1 for r in gapok if int(r["collisions"] or 0) > 0),
                    "mean_min_clearance": mean_of("min_clearance"),
                    "mean_switching_steps": mean_of("switching_steps"),
                    "mean_baseline_samples": mean_of("baseline_samples"),
                    "runs_11_2": sum(1 for r in nav if r.get("assumption_11_2") == "True"),
                    "collision_runs_11_2": sum(1 for r in nav if r.get("assumption_11_2") == "True"
                                               and int(r["collisions"] or 0) > 0),
                    "mean_merges": mean_of("merges"),
                    "point": pj, "runs": len(rs), "failed": len(rs) - len(ok), "crossed": len(crossed),
                    "escapes": esc, "escape_rate": esc / len(crossed) if crossed else math.nan,
                    "escape_ci_lo": lo, "escape_ci_hi": hi, "mean_min_margin": mean,
                    "margin_ci": half, "holds_runs": len(hold),
                    "escape_rate_when_holds": esc_h / len(hold) if hold else math.nan,
                    "max_H_holds_runs": len(hold_h),
                    "escape_rate_when_max_H_holds": esc_hh / len(hold_h) if hold_h else math.nan,
                    "epochs_per_full_scan": mean_of("epochs_per_full_scan"),
                    "coop_share": mean_of("coop_share"), "noncoop_share": mean_of("noncoop_share"),
                    "absent_share": mean_of("absent_share")})
    cols = list(ex.grid) + ["point", "runs", "failed", "crossed", "escapes", "escape_rate", "escape_ci_lo",
                            "escape_ci_hi", "mean_min_margin", "margin_ci", "holds_runs",
                            "escape_rate_when_holds", "max_H_holds_runs", "escape_rate_when_max_H_holds",
                            "epochs_per_full_scan", "coop_share",
                            "noncoop_share", "absent_share"]
    if any(st["nav_runs"] for st in out):
        cols += ["nav_runs", "collision_runs", "collision_rate", "collision_ci_lo", "collision_ci_hi",
                 "reach_rate", "claim_rate", "gap_ok_runs", "collision_runs_gap_ok", "mean_min_clearance",
                 "mean_switching_steps", "mean_baseline_samples", "runs_11_2", "collision_runs_11_2", "mean_merges"]
    _csv_atomic(sd / "stats.csv", out, cols)
    return out


@dataclass
class _Series:
    """The plot set-up both figure writers share: the x key, its grid values, one series (sorted
    by x) per combination of the other grid keys, and where a value sits on the x axis."""

    x: str
    xvals: list[Any]
    numeric: bool
    groups: dict[str, list[dict[str, Any]]]

    def pos(self, v: Any) -> float:  # categorical axes (strings, lists) plot at their grid index
        return float(v) if self.numeric else float(next(k for k, w in enumerate(self.xvals) if w == v))

    def finish(self, ax: Any, ylabel: str) -> None:
        if not self.numeric:
            ax.set_xticks(range(len(self.xvals)))
            ax.set_xticklabels([_short(v) for v in self.xvals], fontsize=7)
        ax.set_xlabel(self.x)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)


def _series(ex: Experiment, stats: list[dict[str, Any]]) -> _Series | None:
    keys = list(ex.grid)
    if not keys:
        return None
    x = ex.plot.x or keys[0]
    others = [k for k in keys if k != x]
    xvals = ex.grid[x]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xvals)
    sr = _Series(x, xvals, numeric, {})
    for st in stats:
        pt = json.loads(st["point"])
        label = ", ".join(f"{k}={_short(pt[k])}" for k in others) or ex.name
        sr.groups.setdefault(label, []).append({**st, "_x": pt[x]})
    for g in sr.groups.values():
        g.sort(key=lambda r: sr.pos(r["_x"]))
    return sr


def write_figures(sd: Path, ex: Experiment, stats: list[dict[str, Any]]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sr = _series(ex, stats)
    if sr is None:
        return []
    made = []
    if stats and all(st.get("nav_runs") for st in stats):  # obstacle navigation: collisions, goal
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for label, g in sr.groups.items():
            xs = [sr.pos(r["_x"]) for r in g]
            ax.errorbar(xs, [r["collision_rate"] for r in g], marker="o", capsize=3, label=f"collision, {label}",
                        yerr=[[max(0.0, r["collision_rate"] - r["collision_ci_lo"]) for r in g],
                              [max(0.0, r["collision_ci_hi"] - r["collision_rate"]) for r in g]])
            ax.plot(xs, [r["reach_rate"] for r in g], marker="s", linestyle="--", label=f"goal reached, {label}")
        sr.finish(ax, "share of runs (collision: 95 % CI)")
        ax.set_title(ex.name)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(sd / "collisions.png", dpi=110)
        plt.close(fig)
        return [sd / "collisions.png"]
    for ykey, lo, hi, fname, ylabel in [("escape_rate", "escape_ci_lo", "escape_ci_hi", "escape_rate.png",
                                         "escape rate (95 % CI)"),
                                        ("mean_min_margin", None, None, "margin.png",
                                         "mean minimum margin, m (95 % CI)")]:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for label, g in sr.groups.items():
            xs = [sr.pos(r["_x"]) for r in g]
            ys = [r[ykey] for r in g]
            if lo:
                err = [[max(0.0, r[ykey] - r[lo]) for r in g], [max(0.0, r[hi] - r[ykey]) for r in g]]
            else:
                err = [r["margin_ci"] for r in g]
            ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, label=label)
        sr.finish(ax, ylabel)
        ax.set_title(ex.name)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(sd / fname, dpi=110)
        plt.close(fig)
        made.append(sd / fname)
    return made


def write_igd_figures(sd: Path, ex: Experiment, stats: list[dict[str, Any]]) -> list[Path]:
    """IGD sweeps: ``detection_rate.png`` (1 − escape rate with its 95 % Wilson interval against the
    plot's x, a line per combination of the other grid keys) and ``modes.png`` (the share of
    epochs in the cooperative, non-cooperative and absent modes, for the series that play IGD)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sr = _series(ex, stats)
    if sr is None:
        return []
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, g in sr.groups.items():
        ys = [1 - r["escape_rate"] for r in g]
        err = [[max(0.0, y - (1 - r["escape_ci_hi"])) for r, y in zip(g, ys)],  # the interval of
               [max(0.0, (1 - r["escape_ci_lo"]) - y) for r, y in zip(g, ys)]]  # 1 − p: flipped
        ax.errorbar([sr.pos(r["_x"]) for r in g], ys, yerr=err, marker="o", capsize=3, label=label)
    sr.finish(ax, "detection rate (95 % CI)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(ex.name)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(sd / "detection_rate.png", dpi=110)
    plt.close(fig)
    made = [sd / "detection_rate.png"]
    playing = {lb: g for lb, g in sr.groups.items()
               if any((r["coop_share"] or 0) + (r["noncoop_share"] or 0) > 0 for r in g)}
    if playing:
        fig, axs = plt.subplots(1, len(playing), figsize=(4.2 * len(playing), 3.6), squeeze=False)
        for ax, (label, g) in zip(axs[0], playing.items()):
            xs = [sr.pos(r["_x"]) for r in g]
            for col, name in (("coop_share", "coop"), ("noncoop_share", "non-coop"), ("absent_share", "absent")):
                ax.plot(xs, [r[col] for r in g], marker="o", label=name)
            sr.finish(ax, "share of epochs")
            ax.set_ylim(-0.02, 1.02)
            ax.set_title(label, fontsize=8)
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(sd / "modes.png", dpi=110)
        plt.close(fig)
        made.append(sd / "modes.png")
    return made


def _report_igd(sd: Path, ex: Experiment, stats: list[dict[str, Any]], rows: list[dict[str, str]]) -> Path:
    """The report of an IGD sweep: detection rate (1 − escape rate), T-steps, game-mode shares."""
    lines = [f"# Sweep `{ex.name}`", "", ex.description, "",
             f"{len(rows)} runs ({sum(1 for r in rows if r['status'] != 'finished')} failed), "
             f"{ex.seeds} seeds per point, scenario `{ex.scenario}`.", "",
             "| " + " | ".join(list(ex.grid) + ["runs", "detected", "detection rate (95 % CI)",
                                                "T-steps per full scan", "coop", "non-coop", "absent"]) + " |",
             "|" + "---|" * (len(ex.grid) + 7)]
    for st in stats:
        pt = json.loads(st["point"])
        er = st["escape_rate"]
        det = st["crossed"] - st["escapes"]
        ci = "–" if er != er else f"{pct(1 - er)} ({pct(1 - st['escape_ci_hi'])}–{pct(1 - st['escape_ci_lo'])})"
        eps = st["epochs_per_full_scan"]
        lines.append("| " + " | ".join([_short(pt[k]) for k in ex.grid] + [
            str(st["runs"]), f"{det}/{st['crossed']}", ci, "–" if eps != eps else f"{eps:.2f}",
            pct(st["coop_share"]), pct(st["noncoop_share"]), pct(st["absent_share"])]) + " |")
    figs = write_igd_figures(sd, ex, stats)
    lines += ["", "Detection rate = 1 − the escape rate of `stats.csv` (its 95 % Wilson interval);",
              "modes: the mean share of epochs in each game mode (IGD rows).", ""]
    lines += [f"![{f.stem}]({f.name})" for f in figs] + [""]
    return _write_report(sd, lines, rows)


def _report_nav(sd: Path, ex: Experiment, stats: list[dict[str, Any]], rows: list[dict[str, str]]) -> Path:
    """The report of an obstacle-navigation sweep (Ch. 8–10): collisions, goal reached, the claim."""
    moving = any(r.get("merges", "") not in ("", None) and r.get("assumption_11_2") not in ("", None)
                 and r.get("speed_ratio") not in ("", "0.0", None) for r in rows)
    if moving:
        return _report_vff(sd, ex, stats, rows)
    lines = [f"# Sweep `{ex.name}`", "", ex.description, "",
             f"{len(rows)} runs ({sum(1 for r in rows if r['status'] != 'finished')} failed), "
             f"{ex.seeds} seeds per point, scenario `{ex.scenario}`. The claim holds in a run when every "
             "switching step of every scanning robot kept clearance >= ε − μ0 and nothing collided.", "",
             "| " + " | ".join(list(ex.grid) + ["runs", "runs with a collision (95 % CI)", "reached goal",
                                                "claim holds", "gap condition", "collisions where it holds",
                                                "mean min clearance (m)", "switching steps",
                                                "100-ms samples"]) + " |",
             "|" + "---|" * (len(ex.grid) + 9)]
    for st in stats:
        pt = json.loads(st["point"])
        cr = st["collision_rate"]
        lines.append("| " + " | ".join([_short(pt[k]) for k in ex.grid] + [
            str(st["nav_runs"]),
            "–" if cr != cr else f"{st['collision_runs']} ({pct(st['collision_ci_lo'])}–{pct(st['collision_ci_hi'])})",
            pct(st["reach_rate"]), pct(st["claim_rate"]), str(st["gap_ok_runs"]), str(st["collision_runs_gap_ok"]),
            "–" if st["mean_min_clearance"] != st["mean_min_clearance"] else f"{st['mean_min_clearance']:.3f}",
            f"{st['mean_switching_steps']:.1f}", f"{st['mean_baseline_samples']:.0f}"]) + " |")
    lines += ["", "![collisions](collisions.png)", ""]
    return _write_report(sd, lines, rows)


def _report_vff(sd: Path, ex: Experiment, stats: list[dict[str, Any]], rows: list[dict[str, str]]) -> Path:
    """The report of a moving-obstacle sweep (Ch. 11): collisions (those where (11.2) held apart),
    goal reached, merges, minimum clearance."""
    lines = [f"# Sweep `{ex.name}`", "", ex.description, "",
             f"{len(rows)} runs ({sum(1 for r in rows if r['status'] != 'finished')} failed), "
             f"{ex.seeds} seeds per point, scenario `{ex.scenario}`. Theorem 11.1 covers the runs where "
             "(11.2) held (every obstacle boundary point no faster than the robot).", "",
             "| " + " | ".join(list(ex.grid) + ["runs", "runs with a collision (95 % CI)", "(11.2) held",
                                                "collisions where it held", "reached goal", "mean min clearance (m)",
                                                "mean merges"]) + " |",
             "|" + "---|" * (len(ex.grid) + 7)]
    for st in stats:
        pt = json.loads(st["point"])
        cr = st["collision_rate"]
        lines.append("| " + " | ".join([_short(pt[k]) for k in ex.grid] + [
            str(st["nav_runs"]),
            "–" if cr != cr else f"{st['collision_runs']} ({pct(st['collision_ci_lo'])}–{pct(st['collision_ci_hi'])})",
            str(st["runs_11_2"]), str(st["collision_runs_11_2"]), pct(st["reach_rate"]),
            "–" if st["mean_min_clearance"] != st["mean_min_clearance"] else f"{st['mean_min_clearance']:.3f}",
            f"{st['mean_merges']:.2f}"]) + " |")
    lines += ["", "![collisions](collisions.png)", ""]
    return _write_report(sd, lines, rows)


def pct(x: float) -> str:
    """A share as a percentage for the reports; "–" for NaN (no runs)."""
    return "–" if x != x else f"{100 * x:.1f} %"


def _write_report(sd: Path, lines: list[str], rows: list[dict[str, str]]) -> Path:
    """Append the failed runs, if any, and write SWEEP_DIR/report.md."""
    failed = [r for r in rows if r["status"] != "finished"]
    if failed:
        lines += ["## Failed runs", "", "| run | reason |", "|---|---|"]
        lines += [f"| {r['run_id']} | {r['reason']} |" for r in failed]
    out = sd / "report.md"
    write_text_atomic(out, "\n".join(lines) + "\n")
    return out


def _short(v: Any) -> str:
    if isinstance(v, list):
        return f"{len(v)} item{'s' if len(v) != 1 else ''}" if not v or isinstance(v[0], dict) else str(v)
    return str(v)


def report(sd: Path) -> Path:
    """SWEEP_DIR/report.md: the statistics table, the figures, the failures."""
    sd = Path(sd)
    data = tomllib.loads((sd / "experiment.toml").read_text())
    ex = load(Experiment, data)
    stats = write_stats(sd, ex)
    write_figures(sd, ex, stats)
    rows = read_rows(sd)
    if any(r.get("kind") == "igd" for r in rows):
        return _report_igd(sd, ex, stats, rows)
    if any(r.get("kind") == "nav" for r in rows):
        return _report_nav(sd, ex, stats, rows)
    siege = any(r.get("max_H", "") not in ("", None) for r in rows)
    lines = [f"# Sweep `{ex.name}`", "", ex.description, "",
             f"{len(rows)} runs ({sum(1 for r in rows if r['status'] != 'finished')} failed), "
             f"{ex.seeds} seeds per point, scenario `{ex.scenario}`. A run escapes when any of its "
             "intruders does; its margin is the smallest over its crossings.", "",
             "| " + " | ".join(list(ex.grid) + ["runs", "crossed", "escapes", "escape rate (95 % CI)",
                                                "mean min margin (m)",
                                                f"escape rate when {'(5.10)' if siege else '(3.7)'} holds"] +
                                               (["escape rate when (5.22) holds"] if siege else [])) + " |",
             "|" + "---|" * (len(ex.grid) + 6 + siege)]
    for st in stats:
        pt = json.loads(st["point"])
        er = st["escape_rate"]
        cells = [_short(pt[k]) for k in ex.grid] + [
            str(st["runs"]), str(st["crossed"]), str(st["escapes"]),
            "–" if er != er else f"{100 * er:.1f} % ({100 * st['escape_ci_lo']:.1f}–{100 * st['escape_ci_hi']:.1f})",
            "–" if st["mean_min_margin"] != st["mean_min_margin"] else
            f"{st['mean_min_margin']:+.3f} ± {st['margin_ci']:.3f}" if st["margin_ci"] == st["margin_ci"]
            else f"{st['mean_min_margin']:+.3f}",
            "–" if st["escape_rate_when_holds"] != st["escape_rate_when_holds"] else
            f"{100 * st['escape_rate_when_holds']:.1f} % of {st['holds_runs']}"]
        if siege:
            e = st["escape_rate_when_max_H_holds"]
            cells.append("–" if e != e else f"{100 * e:.1f} % of {st['max_H_holds_runs']}")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "![escape rate](escape_rate.png)", "", "![margin](margin.png)", ""]
    return _write_report(sd, lines, rows)


def compare(a: Path, b: Path) -> dict[str, Any]:
    """The rows of two sweep directories (say one run with ``engine = "processes"`` and one with
    ``"inprocess"``) for the runs both have: which are identical in every column but the engine
    (the trajectory digest included). Returns {"common", "identical", "differ": [(run_id,
    {column: (a, b)})]}."""
    ra = {r["run_id"]: r for r in read_rows(a) if r["status"] == "finished"}
    rb = {r["run_id"]: r for r in read_rows(b) if r["status"] == "finished"}
    common = sorted(set(ra) & set(rb))
    differ = []
    for rid in common:
        d = {k: (ra[rid][k], rb[rid].get(k)) for k in ra[rid] if k != "engine" and ra[rid][k] != rb[rid].get(k)}
        if d:
            differ.append((rid, d))
    return {"common": len(common), "identical": len(common) - len(differ), "differ": differ}
