"""The ``picket`` command line.

    picket run [SCENARIO] [--seed N] [--out DIR] [--viewer | --serve | --viewer-url URL] [--save FILE.rrd]
               [--router ENDPOINT] [--listen tcp/IP:PORT] [--place 'r1,r2=ip netns exec A' ...]
    picket validate SCENARIO.toml ...
    picket scenarios                      list the shipped scenarios
    picket fault RUN KIND [TARGET] [...]  inject a fault; prints the tick the world applies it from
    picket review RUN [RUN ...] | SWEEP_DIR --run RUN_ID     open recordings side by side
    picket agent robot|intruder --run-dir DIR --node NAME     (started by the launcher)
    picket world --run-dir DIR                                (started by the launcher)
    picket router [--listen tcp/IP:PORT]  a Zenoh router for runs over several hosts
    picket bench-tick [SCENARIO] [--runs N]                   tick rate of a scenario
    picket nav-tables [--out DIR]         the thesis's Tables 8.1, 9.1, 10.1 and the sensing count, measured
    picket soak [--ticks 100000] [--robots 10] [--out DIR]    memory of a long run (benchmark)
    picket bench-comms [--pings N] [--out DIR]                 the comms floor (benchmark)
    picket bench [--sizes 5,10,30,100] [--out DIR]             the benchmark suite (docs/performance.md)
    picket bench-sweep [EXPERIMENT] [--configs pool:2,local:2,local:1]   rows/min, local pool vs Dask
    picket radio-study [--p 0.1,0.3,0.5] [--seeds 8] [--out DIR]   injected vs real radio loss (root)
    picket sweep EXPERIMENT.toml [--jobs N | --cluster ADDRESS] [--set K=V] [--record | --record-when EXPR]
    picket report SWEEP_DIR               the sweep's statistics, comparisons and report.md
    picket rerun SWEEP_DIR RUN_ID [--engine E] [--record] [--viewer]   re-run a row, check its digest
    picket falsify SCENARIO --over FIELD[,FIELD...] --budget N [--premise]   the worst case (CMA-ES)
    picket digests [--check FILE] [--out FILE] [--rows N] [--jobs N]   scenarios' and published rows' digests
    picket completion bash|zsh            shell completion (eval "$(picket completion bash)")
    picket --version

``--out`` is always the parent directory of a command's outputs.
Exit codes (launch_scripts/exits.py): 0 ok, 1 the run failed (a crashed process, a timeout), 2 bad
input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Any

from comms.session import ZenohEndpoints, open_session, widen_runtime
from launch_scripts import exits
from launch_scripts.outcomes import of as outcomes
from launch_scripts.run import fault_cli, launcher
from picket.config import ConfigError
from picket.proc import die_with_parent
from picket.runinfo import DISK_FULL

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
DEFAULT_SCENARIO = "eps_straight"


def _scenario_path(arg: str) -> str:
    """A file path, or the name of a shipped scenario."""
    p = Path(arg)
    if p.exists() or p.suffix == ".toml":
        return str(p)
    cand = SCENARIO_DIR / f"{arg}.toml"
    return str(cand) if cand.exists() else str(p)


def _err(msg: str) -> int:
    print(f"picket: error: {msg}", file=sys.stderr)
    return exits.BAD_INPUT


def cmd_run(a: argparse.Namespace) -> int:
    path = _scenario_path(a.scenario)
    try:
        launcher.validate_file(path)
    except ConfigError as e:
        return _err(f"{path}: {e}")
    # launcher.run checks the placement and --listen against --router before it starts anything;
    # its ConfigError is one line and exit 2 (main)
    place = launcher.parse_place(a.place or [])
    if a.replay_faults:
        try:
            fault_cli.replayed_faults(a.replay_faults)
        except ConfigError as e:
            return _err(str(e))
    if a.connect_deprecated:
        print("picket: warning: --connect is deprecated (Rerun's users read it as a viewer address); "
              "use --router", file=sys.stderr)
    connect = tuple(a.connect or ()) + tuple(a.connect_deprecated or ())
    if a.save and (not a.save.endswith(".rrd") or a.no_telemetry):
        return _err(f"--save: wants a FILE.rrd and a recording (not --no-telemetry), not {a.save!r}")
    out = launcher.run(path, seed=a.seed, out=a.out, viewer=a.viewer, telemetry=not a.no_telemetry,
                       run_id=a.run_id, connect=connect, timeout=a.timeout,
                       viewer_url=a.viewer_url, replay_faults=a.replay_faults,
                       listen=tuple(a.listen or ()), place=place or None, serve=a.serve, quiet_after=True,
                       tls=(a.tls_cert or "", a.tls_key or "", a.tls_ca or "")
                       if (a.tls_cert or a.tls_key or a.tls_ca) else None,
                       radio_listen=tuple(a.radio_listen or ()))
    _save(out, a.save)
    s = out.summary
    brief = outcomes(s["kind"]).brief(s) if s.get("kind") else ""
    print(f"picket: {s.get('status')}: {s.get('ticks')} ticks, {brief}; outputs in {out.run_dir}", file=sys.stderr)
    if out.code != exits.OK:
        print(f"picket: {out.reason}", file=sys.stderr)
    replay = (s.get("radio") or {}).get("replay")
    if replay and not replay["exact"]:  # summary.py: _replay
        print(f"picket: warning: the replay is not exact: robots waited out their neighbour deadline "
              f"{replay['neighbour_timeouts']} times (summary.json: radio.replay)", file=sys.stderr)
    if out.live.web_url and out.live.proc is not None:
        _serve_until_interrupted(out.live)
    return out.code


def _save(out: Any, save: str | None) -> None:
    """--save: a copy of the merged recording at FILE.rrd (the run directory keeps its own)."""
    rec = out.run_dir / "recording.rrd"
    if save and rec.is_file():
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(rec, save)
        print(f"picket: recording saved to {save}", file=sys.stderr)
    elif save:
        print(f"picket: no recording to save to {save} (see {out.run_dir})", file=sys.stderr)


def _serve_until_interrupted(live: Any) -> None:
    """--serve: keep the web viewer up after the run until Ctrl-C (or SIGTERM), then stop it."""
    done = threading.Event()
    old = {s: signal.signal(s, lambda *_: done.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    print(f"picket: serving the run at {live.web_url} until Ctrl-C", file=sys.stderr, flush=True)
    try:
        while not done.wait(0.2) and live.proc.poll() is None:
            pass
    finally:
        live.stop()
        for s, h in old.items():
            signal.signal(s, h)


def cmd_validate(a: argparse.Namespace) -> int:
    code = 0
    for f in a.scenarios:
        path = _scenario_path(f)
        try:
            launcher.validate_file(path)
            print(f"{path}: ok")
        except ConfigError as e:
            code = _err(f"{path}: {e}")
    return code


def cmd_scenarios(_a: argparse.Namespace) -> int:
    for p in sorted(SCENARIO_DIR.glob("*.toml")):
        d = tomllib.loads(p.read_text())
        print(f"{p.stem:24s} {d.get('description', '')}")
    return exits.OK


def cmd_router(a: argparse.Namespace) -> int:
    widen_runtime(a.links)  # closing the links of cut clients must not stall it (comms/session.py)
    s = open_session(ZenohEndpoints(listen=tuple(a.listen), mode="router"))
    print(f"picket router listening on {', '.join(a.listen)}", file=sys.stderr)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    try:
        done.wait()
    finally:
        s.close()
    return exits.OK


def cmd_bench_tick(a: argparse.Namespace) -> int:
    path = _scenario_path(a.scenario)
    rates = []
    with tempfile.TemporaryDirectory() as td:
        for k in range(a.runs):
            out = launcher.run(path, seed=a.seed + k, out=td, telemetry=not a.no_telemetry, quiet=True)
            s = out.summary
            rates.append(s["tick_rate_hz"])
            print(f"run {k}: {s['ticks']} ticks, {s['tick_rate_hz']:.1f} ticks/s, wall {s['wall_s']} s",
                  file=sys.stderr)
    sc = launcher.validate_file(path)
    res = {"scenario": Path(path).stem, "robots": sc.n_robots, "intruders": len(sc.intruders),
           "cores": os.cpu_count(), "telemetry": not a.no_telemetry, "runs": a.runs,
           "ticks_per_s": rates, "median_ticks_per_s": sorted(rates)[len(rates) // 2]}
    print(json.dumps(res, indent=1))
    return exits.OK


def _add_run_commands(sub: Any) -> None:
    """run, validate, scenarios, agent, world, router, fault."""
    r = sub.add_parser("run", help="run a scenario: world + one process per robot and intruder")
    r.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO)
    r.add_argument("--seed", type=int, default=None)
    r.add_argument("--out", default="runs", help="parent directory of the run's directory (default runs)")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--viewer", action="store_true", help="stream live into a native Rerun viewer (needs a display)")
    g.add_argument("--serve", action="store_true", help="stream live into a web viewer; its URL is printed, "
                   "and it serves until Ctrl-C after the run")
    g.add_argument("--viewer-url", default=None,
                   help="stream live to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    r.add_argument("--save", default=None, metavar="FILE.rrd", help="also write the run's recording here")
    r.add_argument("--no-telemetry", action="store_true", help="no Rerun recording")
    r.add_argument("--run-id", default=None, help="the run's id (its directory under --out; must be new)")
    r.add_argument("--router", "--zenoh-connect", dest="connect", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint of an external router, e.g. tcp/127.0.0.1:7447 (repeatable)")
    r.add_argument("--connect", dest="connect_deprecated", action="append", help=argparse.SUPPRESS)
    r.add_argument("--listen", action="append", metavar="tcp/IP:PORT",
                   help="the run's router listens here (a routable address) instead of a free "
                   "loopback port; every node connects to it (several hosts: docs/multihost.md)")
    r.add_argument("--radio-listen", action="append", metavar="udp/IP:PORT",
                   help='with runtime.radio = "separate": the radio router listens here; with "mesh": '
                   "rI=udp/IP:PORT, robot rI does (each robot once); the protocol is runtime.radio_link's; "
                   "default: free loopback ports (docs/radio.md)")
    r.add_argument("--tls-cert", default=None, metavar="PEM", help="with --listen tls/IP:PORT: the router's "
                   "certificate (its SAN must name the address; docs/multihost.md)")
    r.add_argument("--tls-key", default=None, metavar="PEM", help="the private key of --tls-cert")
    r.add_argument("--tls-ca", default=None, metavar="PEM", help="the CA that signed --tls-cert: the only "
                   "one the run's nodes trust")
    r.add_argument("--place", action="append", metavar="NODES=PREFIX",
                   help="start these nodes under a command prefix, e.g. 'r1,r2=ip netns exec A' or "
                   "'r3=ssh hostB' (repeatable; nodes: world, r1.., x1..)")
    r.add_argument("--timeout", type=float, default=None, help="wall-clock limit of the run (s)")
    r.add_argument("--replay-faults", default=None, metavar="EVENTS.jsonl",
                   help="replay the runtime fault injections recorded in a run's events.jsonl")
    r.set_defaults(fn=cmd_run)

    v = sub.add_parser("validate", help="check scenario files")
    v.add_argument("scenarios", nargs="+")
    v.set_defaults(fn=cmd_validate)

    s = sub.add_parser("scenarios", help="list the shipped scenarios")
    s.set_defaults(fn=cmd_scenarios)

    ag = sub.add_parser("agent", help="run one agent process (the launcher does this)")
    ag.add_argument("rest", nargs=argparse.REMAINDER)
    ag.set_defaults(fn=lambda a: __import__("agents.process", fromlist=["main"]).main(a.rest))

    w = sub.add_parser("world", help="run the world process (the launcher does this)")
    w.add_argument("rest", nargs=argparse.REMAINDER)
    w.set_defaults(fn=lambda a: __import__("world.process", fromlist=["main"]).main(a.rest))

    ro = sub.add_parser("router", help="a Zenoh router for runs over several hosts")
    ro.add_argument("--listen", action="append", default=None)
    ro.add_argument("--links", type=int, default=14,
                    help="clients that may be cut off at once without stalling the router (default 14)")
    ro.set_defaults(fn=cmd_router)

    fault_cli.add_parser(sub)


def _add_other_commands(sub: Any) -> None:
    """the benchmarks, the nav tables and falsify (their own parsers)."""
    b = sub.add_parser("bench-tick", help="lock-step tick rate of a scenario (multi-process)")
    b.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO)
    b.add_argument("--runs", type=int, default=3)
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--no-telemetry", action="store_true")
    b.set_defaults(fn=cmd_bench_tick)

    nt = sub.add_parser("nav-tables", help="measure the thesis's Tables 8.1, 9.1, 10.1 (obstacle navigation)")
    nt.add_argument("--out", default=None, metavar="DIR",
                    help="parent directory; writes DIR/obstacles_tables.md (default: stdout)")
    nt.add_argument("--dt-factors", default="5,25", help="also run each set-up at dt/F ('' for none)")
    nt.set_defaults(fn=lambda a: __import__("launch_scripts.studies.nav_tables", fromlist=["main"]).main(
        (["--out", a.out] if a.out else []) + ["--dt-factors", a.dt_factors]))

    sub.add_parser("bench", help="the benchmark suite: comms floor, tick rate vs N, fan-out, Rerun, RSS, "
                   "IGD table; picket bench --help")
    sub.add_parser("falsify", help="search a scenario's free parameters for the worst run (CMA-ES); "
                   "picket falsify --help")
    sub.add_parser("bench-comms", help="benchmark: Zenoh round trip between two processes, MAVLink "
                   "encode/decode; picket bench-comms --help")
    sub.add_parser("bench-sweep", help="benchmark: rows per minute of a sweep on the local pool and on Dask "
                   "clusters; picket bench-sweep --help")
    sub.add_parser("radio-study", help="injected against real radio loss for IGD, in the radio lab (root); "
                   "picket radio-study --help")
    sub.add_parser("soak", help="benchmark: RSS of every process over a long run (100k ticks, 10 robots); "
                   "picket soak --help")
    sub.add_parser("digests", help="every shipped scenario's digests and published rows re-run, or --check "
                   "against a saved file: the regression check of a refactor; picket digests --help")


def version() -> str:
    """picket's version and the versions of the libraries its wire and recordings depend on."""
    def v(d: str) -> str:
        try:
            return metadata.version(d)
        except metadata.PackageNotFoundError:
            return "?"

    return (f"picket {v('picket')} (rerun-sdk {v('rerun-sdk')}, eclipse-zenoh {v('eclipse-zenoh')}, "
            f"pymavlink {v('pymavlink')}, Python {sys.version.split()[0]})")


def cmd_completion(a: argparse.Namespace) -> int:
    import argcomplete  # noqa: PLC0415 - optional shell completion: only to print its script

    sys.stdout.write(argcomplete.shellcode(["picket"], shell=a.shell))
    return exits.OK


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="picket", description="picket: decentralised multi-robot "
                                 "intruder interception, one OS process per robot, over Zenoh.")
    ap.add_argument("--version", action="version", version=version())
    sub = ap.add_subparsers(dest="cmd", required=True)
    from launch_scripts.sweep.cli import add_parsers  # noqa: PLC0415 - the sweep package (numpy): not for own-parser commands

    for add in (_add_run_commands, add_parsers, _add_other_commands):
        add(sub)
    c = sub.add_parser("completion", help="print the shell completion script: eval \"$(picket completion bash)\"")
    c.add_argument("shell", choices=["bash", "zsh", "fish", "tcsh"])
    c.set_defaults(fn=cmd_completion)
    return ap


#: the commands with a parser of their own: command -> its module under launch_scripts
OWN_PARSER = {"soak": "bench.soak", "bench": "bench.bench", "falsify": "falsify", "bench-sweep": "bench.bench_sweep",
              "bench-comms": "bench.bench_comms", "radio-study": "studies.radio_study", "digests": "digests"}


def main(argv: list[str] | None = None) -> int:
    die_with_parent()  # when started by `picket sweep`
    args = sys.argv[1:] if argv is None else list(argv)
    if args and args[0] in OWN_PARSER:  # (argparse.REMAINDER does not pass options through)
        return int(importlib.import_module(f"launch_scripts.{OWN_PARSER[args[0]]}").main(args[1:]))
    ap = parser()
    import argcomplete  # noqa: PLC0415 - optional shell completion: not for own-parser commands

    argcomplete.autocomplete(ap)  # a no-op unless the shell's completion hook called us
    a = ap.parse_args(args)
    if a.cmd == "router" and not a.listen:
        a.listen = ["tcp/127.0.0.1:7447"]
    try:
        return int(a.fn(a) or exits.OK)
    except ConfigError as e:
        return _err(str(e))
    except OSError as e:
        if e.errno not in DISK_FULL:
            raise
        print(f"picket: error: the disk is full: {e.filename or ''} ({e.strerror})", file=sys.stderr)
        return exits.FAILED
    except KeyboardInterrupt:
        return exits.INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
