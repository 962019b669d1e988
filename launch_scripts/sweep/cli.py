"""The study commands of ``picket``: sweep, rerun, report, compare (and review, repair).

    picket sweep EXPERIMENT.toml [--jobs N | --cluster ADDRESS] [--set K=V] [--record | --record-when EXPR]
    picket rerun SWEEP_DIR RUN_ID [--engine E] [--record] [--viewer]
    picket report SWEEP_DIR
    picket compare SWEEP_A SWEEP_B [--metrics]

Bad input raises ConfigError, which ``picket`` prints as one line with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Any

from launch_scripts import exits, sweep
from launch_scripts.run import repair, review
from launch_scripts.sweep import cluster
from launch_scripts.sweep.rerun import row_recording
from launch_scripts.sweep.select import Selector
from picket.config import ConfigError
from picket.versions import differences, stack


def recorded_versions(sd: Path, run_id: str | None = None) -> dict[str, str] | None:
    """The software stack a sweep's row ran on (picket/versions.py): its run's summary.json, else
    the sweep's manifest.json. None when neither records one (a sweep made before they did)."""
    for f in ([sd / "runs" / run_id / "summary.json"] if run_id else []) + [sd / "manifest.json"]:
        try:
            v = json.loads(f.read_text()).get("versions")
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(v, dict):
            return v
    return None


def warn_versions(recorded: dict[str, str] | None, current: dict[str, str] | None, what: str,
                  labels: tuple[str, str] = ("row", "here")) -> None:
    """One warning line on stderr when two recorded stacks differ; nothing when either is None (an
    older sweep records none: there is nothing to compare, and a line on every old row is noise)."""
    diff = differences(recorded, current, labels) if recorded and current else []
    if diff:
        print(f"picket: warning: versions differ {what}: {'; '.join(diff)}", file=sys.stderr)


def _sets(items: list[str] | None) -> dict[str, Any]:
    """``--set KEY=VALUE`` items (VALUE as JSON, else a string). ConfigError on a malformed one."""
    sets = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError("--set", f"wants KEY=VALUE, not {item!r}")
        k, v = item.split("=", 1)
        try:
            sets[k.strip()] = json.loads(v)
        except ValueError:
            sets[k.strip()] = v
    return sets


def cmd_sweep(a: argparse.Namespace) -> int:
    formats = tuple(f.strip() for f in a.format.split(",") if f.strip())
    bad = [f for f in formats if f not in ("csv", "parquet")]
    if bad or "csv" not in formats:
        raise ConfigError("--format", f"a list of csv and parquet (csv always), not {a.format!r}")
    try:
        sets = _sets(a.set)
        ld = sweep.read_experiment(a.experiment, a.seeds, sets, a.engine)
        if a.record_when:
            Selector(a.record_when, ld.kind)
        if a.cluster is not None:
            cluster.parse(a.cluster)
    except ConfigError as e:
        raise ConfigError(a.experiment, str(e)) from None
    def _term(_s: int, _f: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _term)  # SIGTERM stops a sweep as Ctrl-C does: resumable
    try:
        sd = sweep.sweep(a.experiment, a.out, a.jobs, seeds=a.seeds, sets=sets, engine=a.engine,
                         record=True if a.record else None, record_when=a.record_when, formats=formats,
                         argv=["picket", *sys.argv[1:]], cluster=a.cluster)
    except KeyboardInterrupt:
        print("picket: sweep interrupted; run the same command again to resume", file=sys.stderr)
        return exits.INTERRUPTED
    rep = sweep.report(sd)
    print(f"picket: sweep done: {sd / 'results.csv'}, {sd / 'stats.csv'}, {rep}", file=sys.stderr)
    rec = sd / "recordings.csv"
    if rec.is_file():
        bad_rec = [r["run_id"] for r in sweep.read_rows(rec) if r["same_digest"] != "True"]
        if bad_rec:
            print(f"picket: {len(bad_rec)} recorded re-run(s) gave another digest than their row: "
                  f"{', '.join(bad_rec)}", file=sys.stderr)
            return exits.FAILED
    return exits.OK


def cmd_rerun(a: argparse.Namespace) -> int:
    """Run one row of a sweep again and check its trajectory digest against the row's."""
    r = sweep.rerun(Path(a.sweep_dir), a.run_id, a.engine, a.record, a.viewer)
    warn_versions(recorded_versions(Path(a.sweep_dir), a.run_id), stack(), "from the row's")
    print(f"row    {r.run_id}: digest {r.row_digest or '(none)'}")
    print(f"re-run ({r.engine}): digest {r.digest or '(the run did not finish: see ' + str(r.run_dir) + ')'}")
    print(f"{'same digest' if r.same else 'DIGESTS DIFFER'}; outputs in {r.run_dir}")
    return exits.OK if r.same else exits.FAILED


def cmd_report(a: argparse.Namespace) -> int:
    sd = Path(a.sweep_dir)
    if not (sd / "results.csv").is_file() or not (sd / "manifest.json").is_file():
        raise ConfigError("", f"{sd} is not a sweep directory (no results.csv / manifest.json)")
    print(sweep.report(sd))
    return exits.OK


def cmd_compare(a: argparse.Namespace) -> int:
    """Two sweeps' rows for the runs both have (e.g. real processes against the in-process engine)."""
    if a.metrics:  # the metrics point by point (launch_scripts/sweep/report.py: compare_metrics)
        try:
            print(sweep.compare_metrics(Path(a.a), Path(a.b)))
        except ValueError as e:
            raise ConfigError("", str(e)) from None
        return exits.OK
    for d in (a.a, a.b):
        if not (Path(d) / "results.csv").is_file():
            raise ConfigError("", f"{d} is not a sweep directory (no results.csv)")
    res = sweep.compare(Path(a.a), Path(a.b))
    warn_versions(recorded_versions(Path(a.a)), recorded_versions(Path(a.b)), "between the sweeps", ("A", "B"))
    for rid, d in res["differ"]:
        print(f"{rid}: " + ", ".join(f"{k} {x!r} != {y!r}" for k, (x, y) in sorted(d.items())))
    print(f"{res['common']} runs in both; {res['identical']} identical rows (trajectory digests included); "
          f"{len(res['differ'])} differ")
    return exits.OK if res["common"] and not res["differ"] else exits.FAILED


def add_parsers(sub: Any) -> None:
    """sweep, rerun, report, compare, review."""
    sw = sub.add_parser("sweep", help="run an experiment: a parameter grid x seeds, resumable")
    sw.add_argument("experiment")
    sw.add_argument("--jobs", type=int, default=1,
                    help="runs at once on this machine (with --cluster: the re-runs with recording)")
    sw.add_argument("--out", default="sweeps")
    sw.add_argument("--seeds", type=int, default=None, help="override the number of seeds (reduced runs)")
    sw.add_argument("--engine", choices=["processes", "inprocess"], default=None,
                    help="override the experiment's engine (default: real processes)")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a scenario parameter for every run, e.g. duration=20 (new runs: "
                    "a run's identity includes every override)")
    rg = sw.add_mutually_exclusive_group()
    rg.add_argument("--record", action="store_true", help="a Rerun recording of every row (in-process rows "
                    "are re-run as processes to record them)")
    rg.add_argument("--record-when", default=None, metavar="EXPR",
                    help="a recording of the rows this selects, e.g. 'escaped' or 'min_margin < 0 and W_rose'")
    sw.add_argument("--format", default="csv", help="table formats: csv (always), parquet (csv,parquet)")
    sw.add_argument("--cluster", default=None, metavar="ADDRESS",
                    help="run the rows on a Dask cluster: tcp://HOST:8786 (a running scheduler) or local:N "
                    "(N worker processes here); docs/cluster.md")
    sw.set_defaults(fn=cmd_sweep)

    rr = sub.add_parser("rerun", help="re-run one row of a sweep and check its trajectory digest")
    rr.add_argument("sweep_dir")
    rr.add_argument("run_id")
    rr.add_argument("--engine", choices=["processes", "inprocess"], default=None,
                    help="default: the row's engine (processes with --record or --viewer)")
    rr.add_argument("--record", action="store_true", help="record it (real processes)")
    rr.add_argument("--viewer", action="store_true", help="stream it live into a Rerun viewer")
    rr.set_defaults(fn=cmd_rerun)

    rp = sub.add_parser("report", help="write SWEEP_DIR/report.md (tables and figures)")
    rp.add_argument("sweep_dir")
    rp.set_defaults(fn=cmd_report)

    cp = sub.add_parser("compare", help="compare two sweeps' rows run by run (e.g. processes vs in-process)")
    cp.add_argument("a")
    cp.add_argument("b")
    cp.add_argument("--metrics", action="store_true",
                    help="the metrics point by point, A − B paired by seed (A, B: sweep dirs or results CSVs)")
    cp.set_defaults(fn=cmd_compare)

    review.add_parser(sub, row_recording)
    repair.add_parser(sub)


