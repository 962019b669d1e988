"""A warm worker for in-process sweep runs: it imports the engine once, then forks one fresh
child per run, so a run does not pay the ~0.47 s of interpreter start-up and imports.

Each run is still its own process: a child forked from a zygote that has imported but never run
anything, so no state passes from one run to the next (every run starts from the same memory).
The child gets its own session (the sweep kills its process group on a timeout or Ctrl-C, as
it does a spawned run), its stderr in a file, and dies with the zygote, which dies with the sweep
(``PR_SET_PDEATHSIG``), even on ``kill -9``.

Protocol, one JSON object a line. The sweep writes ``{"argv": [...], "stderr": PATH}`` (argv of
``python -m launch_scripts.run.engine``); the zygote answers ``{"pid": N}`` when the child is
running, then ``{"exit": CODE}`` (``os.waitstatus_to_exitcode``: negative for a signal) when it
has ended. One run at a time per zygote; the sweep starts one per job.

    python -m launch_scripts.run.zygote --sweep DIR     (DIR only names the processes, for ps and tests)
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import traceback
from typing import Any

from launch_scripts import exits
from picket.proc import PARENT_ENV, die_with_parent, die_with_parent_pid


def _child(req: dict[str, Any], zygote: int, ready: int) -> int:
    """In the forked child: a new session and the Ctrl-C handler, then ``ready`` is written (the
    zygote names the pid only after, so a SIGINT to the pid's group is never lost), stdio
    redirected, and the engine's main; returns its code (exits.INTERRUPTED for a SIGINT at any point)."""
    os.setsid()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        os.write(ready, b"1")
        os.close(ready)
        die_with_parent_pid(zygote)
        os.environ[PARENT_ENV] = str(zygote)  # for anything that watches its parent
        fd = os.open(req["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        null = os.open(os.devnull, os.O_RDWR)
        os.dup2(null, 0)
        os.dup2(null, 1)
        os.dup2(fd, 2)
        os.close(fd)
        os.close(null)
        from launch_scripts.run import engine  # noqa: PLC0415 - loaded by serve() (after die_with_parent); binds it here

        return int(engine.main(list(req["argv"])))
    except KeyboardInterrupt:
        return exits.INTERRUPTED
    except SystemExit as e:  # argparse
        return int(e.code) if isinstance(e.code, int) else exits.BAD_INPUT
    except BaseException:
        traceback.print_exc()
        return exits.FAILED


def serve() -> int:
    die_with_parent()  # $PICKET_PARENT_PID: the sweep
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the sweep decides what a Ctrl-C stops
    # what every run imports, once: the engine, every kind's nodes, the launcher's validation
    import launch_scripts.run.engine  # noqa: F401, PLC0415 - once this dies with the sweep and ignores SIGINT
    import launch_scripts.run.launcher  # noqa: F401, PLC0415 - as the engine
    from picket import kinds  # noqa: PLC0415 - as the engine

    kinds.preload()
    me = os.getpid()
    out = sys.stdout
    for line in sys.stdin:
        if not line.strip():
            continue
        req = json.loads(line)
        sys.stderr.flush()
        out.flush()
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            code = exits.FAILED
            try:
                os.close(r)
                code = _child(req, me, w)
            finally:
                try:
                    sys.stderr.flush()
                except Exception:
                    pass
                os._exit(code)
        os.close(w)
        os.read(r, 1)  # the child leads its session and handles SIGINT (b"" if it died first)
        os.close(r)
        out.write(json.dumps({"pid": pid}) + "\n")
        out.flush()
        _, status = os.waitpid(pid, 0)
        out.write(json.dumps({"exit": os.waitstatus_to_exitcode(status)}) + "\n")
        out.flush()
    return exits.OK


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m launch_scripts.run.zygote")
    ap.add_argument("--sweep", default="")
    ap.parse_args(argv)
    return serve()


if __name__ == "__main__":
    raise SystemExit(main())
