"""Copy a sweep's tables, figures and report into a results directory under one prefix:

    python -m launch_scripts.sweep.publish SWEEP_DIR [DEST] [--prefix NAME]

writes ``DEST/NAME_report.md`` (its figure links rewritten), ``NAME_results.csv``,
``NAME_stats.csv`` and, where the sweep has them, ``NAME_compare.csv``, ``NAME_dt_convergence.csv``,
``NAME_robustness.csv``, ``NAME_manifest.json`` and every figure as ``NAME_<figure>.png``
(DEST: docs/results; NAME: the sweep's name). Run directories are not copied.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from pathlib import Path

from launch_scripts import exits

TABLES = ("results.csv", "stats.csv", "compare.csv", "dt_convergence.csv", "robustness.csv", "manifest.json")


def publish(sd: Path, dest: Path, prefix: str | None = None) -> list[Path]:
    sd, dest = Path(sd), Path(dest)
    name = prefix or sd.name
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for f in TABLES:
        if (sd / f).is_file():
            shutil.copyfile(sd / f, dest / f"{name}_{f}")
            out.append(dest / f"{name}_{f}")
    figs = sorted(p.name for p in sd.glob("*.png"))
    for f in figs:
        shutil.copyfile(sd / f, dest / f"{name}_{f}")
        out.append(dest / f"{name}_{f}")
    rep = (sd / "report.md").read_text()
    for f in figs:
        rep = re.sub(rf"\]\({re.escape(f)}\)", f"]({name}_{f})", rep)
    (dest / f"{name}_report.md").write_text(rep)
    out.append(dest / f"{name}_report.md")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m launch_scripts.sweep.publish")
    ap.add_argument("sweep_dir")
    ap.add_argument("dest", nargs="?", default="docs/results")
    ap.add_argument("--prefix", default=None)
    a = ap.parse_args(argv)
    if not (Path(a.sweep_dir) / "report.md").is_file():
        print(f"picket: error: {a.sweep_dir} has no report.md (run picket report first)", file=sys.stderr)
        return exits.BAD_INPUT
    for p in publish(Path(a.sweep_dir), Path(a.dest), a.prefix):
        print(p)
    return exits.OK


if __name__ == "__main__":
    sys.exit(main())
