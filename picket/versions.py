"""The software stack a run's numbers depend on: Python and the libraries whose builds can change a
trajectory (numpy, scipy: floating point), its frames (pymavlink), its wire (eclipse-zenoh) and its
recording (rerun-sdk), and picket itself.

Recorded in every run's summary.json and every sweep's manifest (``"versions"``), and compared by
``picket rerun``, ``picket compare`` and ``picket digests --check``, so that a digest that no longer
reproduces can be told from a change of the stack. Pure: read from the installed distributions'
metadata (importlib.metadata), nothing of the libraries is imported.
"""

from __future__ import annotations

import functools
import platform
from importlib import metadata

#: the distributions recorded, in this order (their names on PyPI)
DISTRIBUTIONS = ("picket", "numpy", "scipy", "pymavlink", "eclipse-zenoh", "rerun-sdk")
#: the value of a distribution that is not installed
ABSENT = "not installed"


@functools.cache
def _stack() -> tuple[tuple[str, str], ...]:
    out = [("python", platform.python_version())]
    for d in DISTRIBUTIONS:
        try:
            out.append((d, metadata.version(d)))
        except metadata.PackageNotFoundError:
            out.append((d, ABSENT))
    return tuple(out)


def stack() -> dict[str, str]:
    """``{"python": "3.12.3", "picket": "0.1.0", "numpy": "2.4.6", ...}``: this interpreter's
    version and each of :data:`DISTRIBUTIONS`' (:data:`ABSENT` when not installed)."""
    return dict(_stack())


def differences(recorded: dict[str, str], current: dict[str, str],
                labels: tuple[str, str] = ("row", "here")) -> list[str]:
    """What differs between two stacks, one item per name in either, in the order of ``current``
    then ``recorded``: ``"numpy 2.3.1 (row) vs 2.3.2 (here)"``. A name only one of them has is
    shown as ``(none)`` on the other side. Empty when they are equal."""
    names = list(current) + [k for k in recorded if k not in current]
    a, b = labels
    return [f"{k} {recorded.get(k, '(none)')} ({a}) vs {current.get(k, '(none)')} ({b})"
            for k in names if recorded.get(k) != current.get(k)]
