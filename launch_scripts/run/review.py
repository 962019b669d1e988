"""``picket review RUN [RUN ...]`` and ``picket review SWEEP_DIR --run RUN_ID``: open recordings in
the Rerun viewer, each as its own recording (its run id) under the one application id, so they
share the kind's blueprint and a faulted run sits next to its clean twin. A sweep row that kept
no recording is first re-run with recording on (its scenario file and seed; the digest is checked):
the sweep's side, which the sweep's commands hand in (launch_scripts/sweep/rerun.py: row_recording)."""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from comms.telemetry import recording_ids, rerun_exe
from launch_scripts import exits
from launch_scripts.run import runref
from launch_scripts.run.viewer import display
from picket.config import ConfigError

REC = "recording.rrd"


def add_parser(sub: Any, row_recording: Callable[[Path, str], Path]) -> None:
    """``picket review``; ``row_recording(sweep_dir, run_id)``: the recording of a sweep's row (``--run``)."""
    rv = sub.add_parser("review", help="open runs' recordings in the Rerun viewer, side by side")
    rv.add_argument("runs", nargs="+", metavar="RUN", help="run directories or run ids under --out; "
                    "with --run: one sweep directory")
    rv.add_argument("--run", default=None, metavar="RUN_ID",
                    help="a row of the sweep SWEEP_DIR (re-run with recording on if it kept none)")
    rv.add_argument("--out", default="runs", help="parent directory of the runs (default runs)")
    rv.add_argument("--web", action="store_true", help="use the web viewer")
    rv.add_argument("--print", dest="print_only", action="store_true", help="print the command only")
    rv.set_defaults(fn=cmd_review, row_recording=row_recording)


def recordings(a: argparse.Namespace) -> list[Path]:
    if a.run is not None:
        if len(a.runs) != 1:
            raise ConfigError("--run", "takes one sweep directory: picket review SWEEP_DIR --run RUN_ID")
        return [a.row_recording(Path(a.runs[0]), a.run)]
    for r in a.runs:
        if Path(r).is_dir() and not (Path(r) / REC).is_file():
            raise ConfigError("run", f"no recording in {r} (was it run with --no-telemetry?)")
    recs = [runref.resolve(r, a.out, need=REC) / REC for r in a.runs]
    seen: dict[str, Path] = {}
    for p in recs:
        for rid in recording_ids(p):
            if rid in seen and seen[rid] != p:
                raise ConfigError("run", f"{seen[rid]} and {p} are one recording ({rid}): the viewer would merge them")
            seen[rid] = p
    return recs


def cmd_review(a: argparse.Namespace) -> int:
    recs = recordings(a)
    argv = [rerun_exe(), *(["--web-viewer", "--bind", "127.0.0.1"] if a.web else []), *map(str, recs)]
    if a.print_only:
        print(" ".join(argv))
        return exits.OK
    if not a.web and (why := display()):
        raise ConfigError("review", f"{why}: use --web (a browser), or --print for the command")
    os.execv(argv[0], argv)
