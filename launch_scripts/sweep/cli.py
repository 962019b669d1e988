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
import sys
from pathlib import Path
from typing import Any

from picket.config import ConfigError


def _sets(items: list[str] | None) -> dict:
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
    from launch_scripts import sweep
    from launch_scripts.sweep import cluster
    from launch_scripts.sweep.select import Selector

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
    import signal

    def _term(_s: int, _f: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _term)  # SIGTERM stops a sweep as Ctrl-C does: resumable
    try:
        sd = sweep.sweep(a.experiment, a.out, a.jobs, seeds=a.seeds, sets=sets, engine=a.engine,
                         record=True if a.record else None, record_when=a.record_when, formats=formats,
                         argv=["picket", *sys.argv[1:]], cluster=a.cluster)
    except KeyboardInterrupt:
        print("picket: sweep interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    rep = sweep.report(sd)
    print(f"picket: sweep done: {sd / 'results.csv'}, {sd / 'stats.csv'}, {rep}", file=sys.stderr)
    rec = sd / "recordings.csv"
    if rec.is_file():
        bad_rec = [r["run_id"] for r in sweep.read_rows(rec) if r["same_digest"] != "True"]
        if bad_rec:
            print(f"picket: {len(bad_rec)} recorded re-run(s) gave another digest than their row: "
                  f"{', '.join(bad_rec)}", file=sys.stderr)
            return 1
    return 0


def cmd_rerun(a: argparse.Namespace) -> int:
    """Run one row of a sweep again and check its trajectory digest against the row's."""
    from launch_scripts import sweep

    r = sweep.rerun(Path(a.sweep_dir), a.run_id, a.engine, a.record, a.viewer)
    print(f"row    {r.run_id}: digest {r.row_digest or '(none)'}")
    print(f"re-run ({r.engine}): digest {r.digest or '(the run did not finish: see ' + str(r.run_dir) + ')'}")
    print(f"{'same digest' if r.same else 'DIGESTS DIFFER'}; outputs in {r.run_dir}")
    return 0 if r.same else 1


def cmd_report(a: argparse.Namespace) -> int:
    from launch_scripts import sweep

    sd = Path(a.sweep_dir)
    if not (sd / "results.csv").is_file() or not (sd / "manifest.json").is_file():
        raise ConfigError("", f"{sd} is not a sweep directory (no results.csv / manifest.json)")
    print(sweep.report(sd))
    return 0


def cmd_compare(a: argparse.Namespace) -> int:
    """Two sweeps' rows for the runs both have (e.g. real processes against the in-process engine)."""
    from launch_scripts import sweep

    if a.metrics:  # the metrics point by point (launch_scripts/sweep/report.py: compare_metrics)
        try:
            print(sweep.compare_metrics(Path(a.a), Path(a.b)))
        except ValueError as e:
            raise ConfigError("", str(e)) from None
        return 0
    for d in (a.a, a.b):
        if not (Path(d) / "results.csv").is_file():
            raise ConfigError("", f"{d} is not a sweep directory (no results.csv)")
    res = sweep.compare(Path(a.a), Path(a.b))
    for rid, d in res["differ"]:
        print(f"{rid}: " + ", ".join(f"{k} {x!r} != {y!r}" for k, (x, y) in sorted(d.items())))
    print(f"{res['common']} runs in both; {res['identical']} identical rows (trajectory digests included); "
          f"{len(res['differ'])} differ")
    return 0 if res["common"] and not res["differ"] else 1


def add_parsers(sub: Any) -> None:
    """sweep, rerun, report, compare, review."""
    sw = sub.add_parser("sweep", help="run an experiment: a parameter grid x seeds, resumable")
    sw.add_argument("experiment")
    sw.add_argument("--jobs", type=int, default=1, help="runs at once on this machine (with --cluster: the re-runs with recording)")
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

    from launch_scripts import repair, review

    review.add_parser(sub)
    repair.add_parser(sub)


