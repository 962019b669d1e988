"""``--out DIR`` means one thing across subcommands: the parent directory for outputs.

Every command that takes ``--out`` writes its file(s) under ``DIR`` with a fixed name
(``picket bench --out docs/results`` writes docs/results/bench.json). :func:`out_file` is the one
place that turns ``--out`` into that path: it creates ``DIR`` if missing and rejects a path that
looks like a file (exit 2, one line on stderr), so a long benchmark fails at once rather than at
the end.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from launch_scripts import exits
from picket.config import ConfigError

#: a ``--out`` ending in one of these is taken for a file name, not a directory
FILE_SUFFIXES = frozenset({".json", ".jsonl", ".md", ".txt", ".csv", ".tsv", ".parquet", ".html", ".toml",
                           ".yaml", ".yml", ".rrd", ".png", ".svg", ".log"})


def out_file(out: str | Path | None, name: str) -> Path | None:
    """``DIR/name`` for ``--out DIR`` (``DIR`` created if missing); None for None (no ``--out``).

    A ``DIR`` ending in a file suffix (``bench.json``) or naming an existing file is an error: the
    message says so in one line and the process exits with status 2 (argparse's usage error)."""
    if out is None:
        return None
    d = Path(out)
    if d.suffix.lower() in FILE_SUFFIXES or (d.exists() and not d.is_dir()):
        print(f"picket: error: --out is the parent directory for outputs (got {out}); "
              f"the file is written as DIR/{name}", file=sys.stderr)
        raise SystemExit(exits.BAD_INPUT)
    d.mkdir(parents=True, exist_ok=True)
    return d / name


def help_text(name: str, default: str = "no file") -> str:
    """the ``--help`` line of an ``--out DIR`` option that writes ``DIR/name``."""
    return f"parent directory for the output, written as DIR/{name} (created if missing; default: {default})"


def writable_dir(out: str | Path, field: str = "--out") -> Path:
    """``out`` as a directory this process can write in: created if missing, then probed with a
    file made and removed. Anything else — a file there, a parent that is a file, no permission, a
    read-only or full file system, a name too long, a dangling link — is a ConfigError naming
    ``field`` (one line, exit 2), raised before anything of a run is written."""
    d = Path(out)
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=d, prefix=".picket-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ConfigError(field, f"cannot write in {out}: {e.strerror or e}") from None
    return d
