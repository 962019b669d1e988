"""``picket digests``: the regression check that a change of the code changed no behaviour.

    picket digests [--out DIR] [--rows N] [--jobs N] [--only NAME,...]
    picket digests --check FILE [--out DIR] [--rows N] [--jobs N] [--only NAME,...]

It runs every shipped scenario (scenarios/*.toml) with the in-process engine and records its
trajectory digest, a digest of its events (sha256 of their canonical JSON: keys sorted, no spaces)
and how many events it gave; and it re-runs a sample of the rows of every published table
(docs/results/NAME_results.csv with its NAME_manifest.json) as ``picket rerun`` does, comparing
each re-run's digest with the one the table publishes.

**Rows.** A table's scenarios are rebuilt from its experiment file (experiments/, by the name the
manifest gives) with the manifest's overrides, into a sweep directory of its own (the sweep's own
``prepare``); a row whose point no longer resolves to its scenario (its cfg key, in its run id) gives
an error, not a digest. Each row runs with the in-process engine whatever its table's engine: both
engines give the same digest (tests/system/test_e2e.py, every shipped scenario and a fixed seed; the IGD
experiments' rows, tests/kinds/igd/test_igd.py). The sample is a pure function of the table's name and the
rows' ids: the N rows whose sha256 of ``NAME/RUN_ID`` is smallest (``--rows``, default
:data:`DEFAULT_ROWS`, 0 for none).

**Output.** JSON (to ``DIR/digests.json`` with ``--out DIR``, else to stdout unless ``--check``)::

    {"versions": {"python": ..., "numpy": ...},                 (picket/versions.py)
     "scenarios": {NAME: {"digest", "events_digest", "events"}},
     "rows": {"TABLE/RUN_ID": {"published", "digest", "match"}}}

(an ``"error"`` beside them when a scenario or a row could not be run). Without ``--check`` every row
that does not reproduce its published digest gets a line on stderr, and the exit code is 1 when
there is one (or an error), else 0.

**--check FILE** compares with a file this command wrote (e.g. on the commit before a refactor) and
prints a line per difference on stdout, then a summary line; exit 1 on any difference, 0 when all
is equal. A difference: a scenario's digest, events digest or event count, a row's digest or its
published digest, an error, or a scenario or row in one file only. A row that does not reproduce
its published digest makes the exit 1 unless FILE has the same row not reproducing it with the same
digest: then the code did not change it (the table was made on another stack, or before a change
that was meant), and it is listed as ``known`` without failing the check. Different versions of
the stack are noted (``note: versions differ``), never a difference by themselves.

Bad input (a missing or malformed FILE, a bad flag, an unknown ``--only`` name): one line
``picket: error: ...`` and exit 2, before anything runs. ``--jobs N`` runs N at once in spawned
worker processes; the output is the same for any N.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import multiprocessing
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from launch_scripts.run import engine
from launch_scripts.run.outdir import help_text, out_file
from launch_scripts.sweep.experiment import read_experiment
from launch_scripts.sweep.rerun import rerun as rerun_row
from launch_scripts.sweep.runner import prepare
from picket.config import ConfigError
from picket.proc import die_with_parent_pid
from picket.scenarios.load import read, resolve
from picket.versions import differences, stack

#: the file ``--out DIR`` writes
OUT_NAME = "digests.json"

ROOT = Path(__file__).resolve().parent.parent
SCENARIO_DIR = ROOT / "scenarios"
RESULTS_DIR = ROOT / "docs" / "results"
EXPERIMENT_DIR = ROOT / "experiments"
#: rows re-run per published table by default: the 39 scenarios and 13 tables x 4 rows took 123 s
#: with --jobs 2 on a loaded 2-core machine (x 2 rows: 68 s)
DEFAULT_ROWS = 4


@dataclass(frozen=True)
class Table:
    """A published table: ``NAME_results.csv`` and the ``NAME_manifest.json`` of its sweep."""

    name: str
    results: Path
    manifest: Path


def tables(results_dir: Path = RESULTS_DIR) -> list[Table]:
    """The published tables that have a manifest, by name."""
    out = []
    for p in sorted(results_dir.glob("*_results.csv")):
        name = p.name.removesuffix("_results.csv")
        m = results_dir / f"{name}_manifest.json"
        if m.is_file():
            out.append(Table(name, p, m))
    return out


def scenarios(scenario_dir: Path = SCENARIO_DIR) -> list[Path]:
    return sorted(scenario_dir.glob("*.toml"))


def sample(table: str, run_ids: list[str], n: int) -> list[str]:
    """The ``n`` run ids whose sha256 of ``TABLE/RUN_ID`` is smallest, in that order: a pure
    function of the table's name and the ids (not of their order, nor of the other columns)."""
    return sorted(set(run_ids), key=lambda r: hashlib.sha256(f"{table}/{r}".encode()).hexdigest())[:max(0, n)]


def events_digest(events: list[dict[str, Any]]) -> str:
    """sha256 of the events' canonical JSON (keys sorted, no spaces)."""
    text = json.dumps(events, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------- the jobs (in a worker)


def run_scenario(path: str) -> tuple[str, str, dict[str, Any]]:
    """One shipped scenario with the in-process engine: ("scenarios", name, its entry)."""
    p = Path(path)
    try:
        r = engine.run_inprocess(resolve(read(p), None, p.parent))
    except Exception as e:  # a scenario that no longer runs is a difference, not the end of the check
        return "scenarios", p.stem, {"digest": None, "events_digest": None, "events": None,
                                     "error": f"{type(e).__name__}: {e}"}
    return "scenarios", p.stem, {"digest": r["digest"], "events_digest": events_digest(r["events"]),
                                 "events": len(r["events"])}


def run_row(sd: str, table: str, run_id: str, published: str) -> tuple[str, str, dict[str, Any]]:
    """One published row, as ``picket rerun SD RUN_ID --engine inprocess``: ("rows", key, entry)."""
    entry: dict[str, Any] = {"published": published, "digest": None, "match": False}
    try:
        r = rerun_row(Path(sd), run_id, "inprocess")
    except ConfigError as e:  # its point no longer resolves to its scenario
        return "rows", f"{table}/{run_id}", {**entry, "error": str(e)}
    except Exception as e:
        return "rows", f"{table}/{run_id}", {**entry, "error": f"{type(e).__name__}: {e}"}
    entry.update(digest=r.digest, match=r.digest == published)
    if r.digest is None:
        entry["error"] = f"the re-run did not finish (exit code {r.returncode}; see its summary.json)"
    shutil.rmtree(r.run_dir.parent, ignore_errors=True)
    return "rows", f"{table}/{run_id}", entry


def _job(args: tuple[Any, ...]) -> tuple[str, str, dict[str, Any]]:
    return run_scenario(*args[1:]) if args[0] == "scenario" else run_row(*args[1:])


def _init_worker(parent: int) -> None:
    die_with_parent_pid(parent)  # a worker never outlives the command


# --------------------------------------------------------------------------- collecting


def _read_rows(p: Path) -> list[dict[str, str]]:
    with open(p, newline="") as f:
        return list(csv.DictReader(f))


def prepare_table(t: Table, into: Path) -> Path:
    """A sweep directory of a published table (its manifest's experiment, overrides and points:
    the sweep's own ``prepare``, and the published results.csv), for ``picket rerun``."""
    m = json.loads(t.manifest.read_text())
    exp = EXPERIMENT_DIR / Path(str(m.get("experiment", ""))).name
    ld = read_experiment(exp, m.get("seeds"), m.get("sets") or {}, m.get("engine_override"))
    sd = prepare(ld, into / t.name, False, None, ("csv",), None)
    shutil.copyfile(t.results, sd / "results.csv")
    return sd


def _table_versions(t: Table) -> None:
    """A warning when the table's sweep recorded another stack than this one (older ones record none)."""
    try:
        rec = json.loads(t.manifest.read_text()).get("versions")
    except (OSError, ValueError, AttributeError):
        rec = None
    diff = differences(rec, stack(), ("table", "here")) if isinstance(rec, dict) else []
    if diff:
        print(f"picket: warning: versions differ from the table {t.name}'s: {'; '.join(diff)}", file=sys.stderr)


def jobs_of(scens: list[Path], tabs: list[Table], rows: int, work: Path) -> tuple[list[tuple[Any, ...]],
                                                                             dict[str, dict[str, Any]]]:
    """The jobs (the rows first: each runs as its own process) and the entries of the rows that
    cannot be run (their table's scenarios no longer build)."""
    jobs: list[tuple[Any, ...]] = []
    failed: dict[str, dict[str, Any]] = {}
    for t in tabs:
        table_rows = {r["run_id"]: r for r in _read_rows(t.results)
                      if r.get("status") == "finished" and r.get("digest")}
        want = sample(t.name, list(table_rows), rows)
        if not want:
            continue
        _table_versions(t)
        try:
            sd = prepare_table(t, work)
        except (ConfigError, OSError, ValueError) as e:
            for rid in want:
                failed[f"{t.name}/{rid}"] = {"published": table_rows[rid]["digest"], "digest": None, "match": False,
                                             "error": f"the table's scenarios do not build: {e}"}
            continue
        jobs += [("row", str(sd), t.name, rid, table_rows[rid]["digest"]) for rid in want]
    jobs += [("scenario", str(p)) for p in scens]
    return jobs, failed


def collect(scens: list[Path], tabs: list[Table], rows: int, jobs: int) -> dict[str, Any]:
    """The digests file: every scenario of ``scens``, ``rows`` rows of every table of ``tabs``."""
    out: dict[str, Any] = {"versions": stack(), "scenarios": {}, "rows": {}}
    with tempfile.TemporaryDirectory(prefix="picket-digests-") as td:
        todo, failed = jobs_of(scens, tabs, rows, Path(td))
        out["rows"].update(failed)
        if jobs <= 1 or len(todo) <= 1:
            for part, key, entry in map(_job, todo):
                out[part][key] = entry
        else:
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(min(jobs, len(todo)), _init_worker, (os.getpid(),)) as pool:
                for part, key, entry in pool.imap_unordered(_job, todo, chunksize=1):
                    out[part][key] = entry
    return {k: dict(sorted(v.items())) if isinstance(v, dict) else v for k, v in out.items()}


# --------------------------------------------------------------------------- --check


def _scenario_diff(name: str, old: dict[str, Any], new: dict[str, Any]) -> str | None:
    parts = [f"{k} {old.get(k)} != {new.get(k)}" for k in ("digest", "events_digest", "events", "error")
             if old.get(k) != new.get(k)]
    return f"scenario {name}: " + "; ".join(parts) + " (saved != here)" if parts else None


def _row_diff(key: str, old: dict[str, Any], new: dict[str, Any]) -> str | None:
    parts = [f"{k} {old.get(k)} != {new.get(k)}" for k in ("digest", "published", "error") if old.get(k) != new.get(k)]
    if not parts:
        return None
    tail = "" if new.get("match") else f"; here it does not reproduce its published digest {new.get('published')}"
    return f"row {key}: " + "; ".join(parts) + " (saved != here)" + tail


def compare(saved: dict[str, Any], now: dict[str, Any], name: str) -> tuple[list[str], list[str], list[str]]:
    """(differences, known non-reproducing rows, notes) of ``now`` against the ``saved`` file ``name``."""
    diffs: list[str] = []
    for part, what, line in (("scenarios", "scenario", _scenario_diff), ("rows", "row", _row_diff)):
        old, new = saved.get(part, {}), now.get(part, {})
        for key in sorted(set(old) | set(new)):
            if key not in new:
                diffs.append(f"{what} {key}: in {name}, not run here")
            elif key not in old:
                diffs.append(f"{what} {key}: not in {name}")
            elif (d := line(key, old[key], new[key])) is not None:
                diffs.append(d)
    known = [f"row {k}: known: does not reproduce its published digest {r['published']} (gives {r['digest']}, "
             f"as in {name})" for k, r in sorted(now.get("rows", {}).items())
             if not r.get("match") and _row_diff(k, saved.get("rows", {}).get(k, {}), r) is None]
    rec = saved.get("versions")
    vd = differences(rec, now.get("versions") or {}, ("saved", "here")) if isinstance(rec, dict) else []
    notes = [f"note: versions differ: {'; '.join(vd)}"] if vd else []
    return diffs, known, notes


def load_saved(path: str) -> dict[str, Any]:
    """A digests file, checked: ConfigError if it is missing or not one."""
    try:
        d = json.loads(Path(path).read_text())
    except OSError as e:
        raise ConfigError("--check", f"cannot read {path}: {e.strerror or e}") from None
    except ValueError as e:
        raise ConfigError("--check", f"{path} is not JSON: {e}") from None
    if not isinstance(d, dict) or not all(isinstance(d.get(k), dict) for k in ("scenarios", "rows")):
        raise ConfigError("--check", f"{path} is not a digests file (no \"scenarios\" and \"rows\" tables)")
    for part in ("scenarios", "rows"):
        if not all(isinstance(v, dict) for v in d[part].values()):
            raise ConfigError("--check", f"{path} is not a digests file (an entry of \"{part}\" is not a table)")
    return d


# --------------------------------------------------------------------------- the command


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, as every picket error
        print(f"picket: error: {message}", file=sys.stderr)
        sys.exit(2)


def parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="picket digests", description="Every shipped scenario's trajectory and events digests, and "
                 "a sample of the published tables' rows re-run against their published digests.")
    ap.add_argument("--check", default=None, metavar="FILE", help="compare with a file this command wrote: a line "
                    "per difference, exit 1 on any")
    ap.add_argument("--out", default=None, metavar="DIR",
                    help=help_text(OUT_NAME, "stdout, none with --check"))
    ap.add_argument("--rows", type=int, default=DEFAULT_ROWS, metavar="N",
                    help=f"rows re-run per published table (default {DEFAULT_ROWS}; 0: none)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), metavar="N",
                    help="runs at once, in worker processes (default: 2, or 1 on one core)")
    ap.add_argument("--only", default=None, metavar="NAME,...",
                    help="only these scenarios and published tables (their names)")
    return ap


def select(only: str | None) -> tuple[list[Path], list[Table]]:
    """The scenarios and tables to run: all, or those ``--only`` names (ConfigError on an unknown one)."""
    scens, tabs = scenarios(), tables()
    if only is None:
        return scens, tabs
    names = {n.strip() for n in only.split(",") if n.strip()}
    unknown = names - {p.stem for p in scens} - {t.name for t in tabs}
    if unknown or not names:
        raise ConfigError("--only", "not a shipped scenario nor a published table: "
                          f"{', '.join(sorted(unknown)) or repr(only)}")
    return [p for p in scens if p.stem in names], [t for t in tabs if t.name in names]


def _report(res: dict[str, Any], saved: dict[str, Any] | None, name: str) -> int:
    """Print the outcome; the exit code."""
    n = f"{len(res['scenarios'])} scenarios and {len(res['rows'])} rows"
    errors = [f"{k}: {e['error']}" for part in ("scenarios", "rows") for k, e in res[part].items() if e.get("error")]
    if saved is None:
        bad = [(k, r) for k, r in res["rows"].items() if not r["match"] and not r.get("error")]
        for k, r in bad:
            print(f"picket: row {k} does not reproduce its published digest {r['published']}: it gives {r['digest']}",
                  file=sys.stderr)
        for e in errors:
            print(f"picket: {e}", file=sys.stderr)
        print(f"picket: digests of {n}: {len(bad)} rows do not reproduce their published digest, "
              f"{len(errors)} errors", file=sys.stderr)
        return 1 if bad or errors else 0
    diffs, known, notes = compare(saved, res, name)
    for line in notes + diffs + known:
        print(line)
    print(f"{n} against {name}: {len(diffs)} differences" + (f"; {len(known)} rows known not to reproduce "
          "their published digest (as in the file)" if known else ""))
    return 1 if diffs else 0


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    dest = out_file(a.out, OUT_NAME)  # a bad --out is one line and exit 2 before anything runs
    try:
        if a.rows < 0 or a.jobs < 1:
            raise ConfigError("--rows/--jobs", f"want --rows >= 0 and --jobs >= 1, not {a.rows} and {a.jobs}")
        saved = load_saved(a.check) if a.check is not None else None
        scens, tabs = select(a.only)
    except ConfigError as e:
        print(f"picket: error: {e}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    try:
        res = collect(scens, tabs, a.rows, a.jobs)
    except KeyboardInterrupt:  # the pool's workers are ended as it closes
        print("picket: interrupted", file=sys.stderr)
        return 130
    text = json.dumps(res, indent=1, sort_keys=True) + "\n"
    if dest is not None:
        dest.write_text(text)
    elif saved is None:
        sys.stdout.write(text)
    code = _report(res, saved, a.check or "")
    print(f"picket: {time.monotonic() - t0:.0f} s with --jobs {a.jobs}" + (f"; written to {dest}" if dest else ""),
          file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
