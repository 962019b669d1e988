"""``picket repair RUN_DIR``: complete the outputs of a run whose launcher died (kill -9, a crash,
the machine's OOM killer): summary.json rebuilt from results/ and events.jsonl, the recording
parts merged into recording.rrd, and what the dead launcher left removed — the run key, the space
it held for the outputs, temporary files of an interrupted merge or write.

A run that still has live processes is refused (they are writing). Repairing a complete run
changes nothing but the summary's ``repaired`` flag. Nothing here starts a run process.
"""

from __future__ import annotations

import argparse
import json
import sys
import types
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.run.summary import summarise
from launch_scripts.run.supervise import Child
from picket import nodes, runinfo
from picket.config import ConfigError
from picket.proc import procs_mentioning
from picket.scenarios.load import loads


def add_parser(sub: Any) -> None:
    rp = sub.add_parser("repair", help="complete the outputs of a run whose launcher died")
    rp.add_argument("run_dir", metavar="RUN_DIR", help="the run's directory")
    rp.set_defaults(fn=cmd_repair)


def _leftovers(run_dir: Path) -> list[Path]:
    """What a dead launcher or a killed node leaves: the key, reserves, temporary files."""
    pats = [runinfo.KEY, "*.tmp", "*.reserve", f"{runinfo.RESULTS}/*.tmp", f"{runinfo.RESULTS}/*.reserve"]
    return sorted({p for pat in pats for p in run_dir.glob(pat) if p.is_file()})


def repair(run_dir: Path) -> dict[str, Any]:
    """Complete ``run_dir``'s outputs; returns the new summary. ConfigError when it is not a run
    directory or its processes still run."""
    if not (run_dir / runinfo.RUNTIME).is_file() or not (run_dir / runinfo.SCENARIO).is_file():
        raise ConfigError("RUN_DIR", f"{run_dir} is not a run directory (no {runinfo.RUNTIME} or {runinfo.SCENARIO})")
    if pids := procs_mentioning(str(run_dir.resolve())):
        raise ConfigError("RUN_DIR", f"{run_dir} still has live processes {pids}: stop them first")
    removed = _leftovers(run_dir)
    for p in removed:
        p.unlink()
    info = runinfo.RunInfo.read(run_dir)
    sc = loads((run_dir / runinfo.SCENARIO).read_text())
    table = nodes.sysid_table(sc.n_robots, len(sc.intruders))
    names = [n for n in table.values() if n != nodes.OPERATOR]
    results = {n: _load(run_dir / runinfo.RESULTS / f"{n}.json") for n in names}
    children = [Child(n, [], types.SimpleNamespace(pid=None),  # type: ignore[arg-type]  # no process: repair only reads names and codes
                      run_dir / runinfo.LOGS / f"{n}.log", exit_code=(r or {}).get("exit_code"))
                for n, r in results.items()]
    world = results.get(nodes.WORLD) or {}
    status = world.get("status") or "incomplete"
    code = exits.OK if status == "finished" else exits.FAILED
    missing = sorted(n for n, r in results.items() if r is None)
    reason = "the launcher died; outputs completed by picket repair" + \
        (f" (no results from {', '.join(missing)})" if missing else "")
    old = _load(run_dir / runinfo.SUMMARY) or {}
    wall = float(old.get("wall_s") or (world.get("timing") or {}).get("loop_s") or 0.0)
    summary = summarise(run_dir, sc, info.run_id, children, status, code,
                                  old.get("reason") or reason, wall)
    summary["repaired"] = {"removed": [str(p.relative_to(run_dir)) for p in removed], "missing_results": missing}
    runinfo.write_json_atomic(run_dir / runinfo.SUMMARY, summary)
    return summary


def _load(p: Path) -> dict[str, Any] | None:
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def cmd_repair(a: argparse.Namespace) -> int:
    rd = Path(a.run_dir)
    s = repair(rd)
    rec = "recording merged" if s.get("recording") else f"no recording ({s.get('recording_error') or 'none made'})"
    print(f"picket: repaired {rd}: summary.json (status {s['status']}), {rec}; removed "
          f"{len(s['repaired']['removed'])} leftover file(s)", file=sys.stderr)
    return exits.OK
