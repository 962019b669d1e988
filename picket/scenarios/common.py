"""What every kind's scenario shares: the header checks (name, seed, at least one tick), the
runtime and telemetry tables, and the checks of fault nodes and plug-in files."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from picket import nodes
from picket.config import ConfigError


def positive(path: str, v: float, what: str = "must be > 0", finite: bool = False) -> None:
    """ConfigError naming ``path`` unless ``v`` is a number > 0 (and finite, with ``finite``)."""
    if not (isinstance(v, (int, float)) and v > 0 and (not finite or math.isfinite(v))):
        raise ConfigError(path, f"{what}, not {v!r}")


#: ``runtime.radio`` and ``runtime.radio_link`` (RuntimeSpec)
RADIO_PLANES = ("shared", "separate", "mesh")
RADIO_LINKS = ("tcp", "udp")


@dataclass(frozen=True)
class RuntimeSpec:
    """Deadlines (s) of the lock-step protocol."""

    command_deadline: float = 5.0
    neighbour_deadline: float = 5.0
    startup_timeout: float = 60.0
    stop_when_done: bool = True
    real_time: float = 0.0  # > 0: pace the ticks, wall s per simulated s (1 = real time); 0: flat out
    signing: bool = True  # MAVLink 2 signing of every frame with a per-run key
    #: the run's own router admits only the run's nodes (Zenoh usrpwd with per-node passwords
    #: from the run key) and lets each publish only on its own keys (access control)
    auth: bool = True
    #: a robot process that dies mid-run: "continue" (the world marks it failed and the run goes
    #: on), "fail" (the run ends, failed), "restart" (a new process re-joins the run)
    on_robot_crash: str = "continue"
    max_restarts: int = 3  # per robot, with on_robot_crash = "restart"
    #: Zenoh session lease (s) of every process of the run: a node silent this long is gone (its
    #: liveliness token with it). Raise it when many processes share few cores (docs/performance.md).
    lease: float = 1.0
    #: where the robots' keys to each other (``nbr/*``) travel (comms/planes.py): "shared", the
    #: run's one router with everything else; a radio plane of their own, a second Zenoh session
    #: per robot (docs/radio.md): "separate", through a radio router; "mesh", peer to peer
    radio: str = "shared"
    #: the radio plane's Zenoh link with ``radio = "separate"``: "tcp" (reliable: a lost packet
    #: is retransmitted, so late) or "udp" (best-effort publishers: a lost packet is a lost frame)
    radio_link: str = "tcp"

    def __post_init__(self) -> None:
        positive("command_deadline", self.command_deadline)
        positive("neighbour_deadline", self.neighbour_deadline)
        positive("startup_timeout", self.startup_timeout)
        if self.real_time < 0:
            raise ConfigError("real_time", f"must be >= 0 (0: as fast as possible), not {self.real_time}")
        if self.on_robot_crash not in ("continue", "fail", "restart"):
            raise ConfigError("on_robot_crash",
                              f"must be continue, fail or restart, not {self.on_robot_crash!r}")
        if not 0.1 <= self.lease <= 600:
            raise ConfigError("lease", f"must be in [0.1, 600] s, not {self.lease}")
        if self.radio not in RADIO_PLANES:
            raise ConfigError("radio",
                              f"must be {', '.join(RADIO_PLANES[:-1])} or {RADIO_PLANES[-1]}, not {self.radio!r}")
        if self.radio_link not in RADIO_LINKS:
            raise ConfigError("radio_link", f"must be {' or '.join(RADIO_LINKS)}, not {self.radio_link!r}")
        if self.max_restarts < 0:
            raise ConfigError("max_restarts", f"must be >= 0, not {self.max_restarts}")


@dataclass(frozen=True)
class TelemetrySpec:
    enabled: bool = True
    w_step: float = 0.02  # sampling step (m) of the world's W evaluation



#: A scenario name starts every run id, directory and file of its runs: letters, digits, ``_``
#: and ``-``, at most 40.
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_\-]{0,39}$")
#: Seeds are 0 .. 2^32 - 1 (at most 10 digits in a run id).
SEED_MAX = 2**32 - 1


def check_seed(seed: Any, field: str = "seed") -> int:
    """``seed`` as an int in 0..SEED_MAX, or ConfigError naming ``field``."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
        raise ConfigError(field, f"a seed is an integer in 0..{SEED_MAX} (2^32 - 1), not {seed!r}")
    return seed


def check_common(sc: Any) -> None:
    """Checks every kind's scenario shares: its name, seed and at least one tick."""
    if not isinstance(sc.name, str) or not NAME_RE.match(sc.name):
        raise ConfigError("name", f"a scenario name is 1-40 letters, digits, '_' or '-' (it names "
                                  f"the run's directory), not {sc.name!r}")
    check_seed(sc.seed)
    if sc.duration < sc.dt:
        raise ConfigError("duration", f"{sc.duration} s is shorter than one tick (dt = {sc.dt} s)")


def check_plugin_file(field: str, plugin: str, base_dir: Path | None) -> None:
    """A plug-in file must exist (relative paths: to the scenario's directory); a path the system
    cannot even look up (too long, a NUL) is a ConfigError too."""
    pp = Path(plugin)
    if not pp.is_absolute() and base_dir is not None:
        pp = base_dir / pp
    try:
        found = pp.is_file()
    except (OSError, ValueError) as e:
        raise ConfigError(field, f"bad plug-in path {plugin[:80]!r}: {getattr(e, 'strerror', None) or e}") from None
    if not found:
        raise ConfigError(field, f"plug-in file not found: {plugin}")



def check_fault_nodes(sc: Any, n: int) -> None:
    names = {nodes.robot(i) for i in range(1, n + 1)}
    for j, f in enumerate(sc.faults):
        path = f"faults[{j}]"
        if f.kind == "kill" and f.node not in names:
            raise ConfigError(f"{path}.node", f"no robot {f.node!r} (robots are r1..r{n})")
        for g in f.groups:
            for nd in g:
                if nd not in names:
                    raise ConfigError(f"{path}.groups", f"no robot {nd!r} (robots are r1..r{n})")
        for ln in f.links:
            for nd in ln.replace("->", "-").split("-"):
                if nd.strip() not in names:
                    raise ConfigError(f"{path}.links", f"no robot {nd.strip()!r} in link {ln!r}")

