"""What the shells (world/process.py, agents/process.py, launch_scripts/run/engine.py) rely on of a
kind's scenario and nodes. A kind's classes satisfy these Protocols structurally;
tests/kinds/test_contract.py checks every registered kind against them.

Messages are pymavlink message objects of picket's dialect; a "batch" is a list of them sent on
one Zenoh key (comms/keys.py).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from collections.abc import Set as AbstractSet
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from picket.faultspec import FaultSpec

Batch = list[Any]
Sends = list[tuple[str, Batch]]  # (key, batch) pairs to publish
#: what a world node emits: one line of events.jsonl
Emit = Callable[[dict[str, Any]], None]


@runtime_checkable
class ScenarioSpec(Protocol):
    """A resolved scenario of any kind: the header every kind shares (picket/scenarios/common.py)."""

    # read-only: the scenarios are frozen dataclasses
    @property
    def name(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def dt(self) -> float: ...  # s
    @property
    def duration(self) -> float: ...  # s
    @property
    def kind(self) -> str: ...
    @property
    def intruders(self) -> tuple[Any, ...]: ...
    @property
    def faults(self) -> tuple[FaultSpec, ...]: ...
    @property
    def runtime(self) -> Any: ...  # picket.scenarios.common.RuntimeSpec
    @property
    def telemetry(self) -> Any: ...  # picket.scenarios.common.TelemetrySpec
    @property
    def n_robots(self) -> int: ...


@runtime_checkable
class WorldCore(Protocol):
    """A kind's pure world state (world/<kind>/sim.py), integrated one tick at a time."""

    @property
    def tick(self) -> int: ...


@runtime_checkable
class WorldNode(Protocol):
    """The truth of one run, ticked by a shell: observations out, commands in, integrate.

    Built as ``cls(sc, run_id, emit, telemetry=None)``; ``emit(event_dict)`` appends to events.jsonl."""

    def __init__(self, sc: Any, run_id: str, emit: Emit, telemetry: Any = None) -> None: ...

    @property
    def core(self) -> WorldCore: ...

    robots: list[str]  # node names
    intruders: list[str]
    lost: dict[str, int]  # robot -> the tick its liveliness went (world/fault_apply.py)
    sysid_of: dict[str, int]
    kill_requests: list[str]  # robots whose process the shell is to end this tick
    fault_acks: list[Any]  # FAULT_ACK messages to publish
    #: set by the shell: called with each tick's trajectory row, a JSON object (one line of
    #: results/trajectory.json, written as it is); a kind without a trajectory never calls it
    on_record: Callable[[dict[str, Any]], None] | None

    def observations(self) -> Iterable[tuple[str, Batch]]: ...
    def on_command(self, sender: str, msgs: Batch) -> bool: ...  # True: it answered the current tick
    def expected(self) -> AbstractSet[str]: ...  # the nodes whose command this tick waits for
    def integrate(self, missing: AbstractSet[str]) -> object: ...  # their commands count as zero
    def done(self) -> bool: ...
    def result(self) -> dict[str, Any]: ...
    def trajectory_digest(self) -> str: ...
    def on_fault_event(self, msgs: Batch) -> None: ...  # FAULT_EVENT injections, acknowledged
    def on_node_lost(self, node: str, wall: float) -> bool: ...  # wall: Unix time, s
    def on_node_back(self, node: str, wall: float) -> bool: ...
    def log_link_table(self) -> None: ...


@runtime_checkable
class AgentNode(Protocol):
    """A robot or an intruder: reacts to its observation, its teammates' states and their delayed
    frames. Built as ``cls(sc, run_id, index, telemetry=None)`` (index 1-based)."""

    def __init__(self, sc: Any, run_id: str, index: int, telemetry: Any = None) -> None: ...

    name: str
    tick: int
    @property
    def neighbours(self) -> Sequence[int]: ...  # the robots whose nbr/idx keys it hears (none for intruders)

    def subscriptions(self) -> list[tuple[str, bool]]: ...  # (key, judged by the fault model)
    def on_obs(self, msgs: Batch) -> Sends: ...
    def on_peer(self, sender: str, tick: int, msgs: Batch) -> None: ...
    def on_delayed(self, sender: str, m: Any) -> None: ...
    def zero_command(self) -> Batch: ...  # the "stop" command of its current tick
    def result(self) -> dict[str, Any]: ...


@runtime_checkable
class RobotNode(AgentNode, Protocol):
    """A robot also decides once its neighbours are heard (lock-step), and publishes its state
    (and its start-up heartbeats) on its own ``nbr/idx`` key."""

    def state_key(self) -> str: ...
    def waiting_for(self) -> set[str]: ...
    def settle(self) -> None: ...  # use the frames it holds, in sender order, before decide
    def decide(self) -> Sends: ...


@runtime_checkable
class Policy(Protocol):
    """An intruder's policy (agents/intruders.py, or a plug-in: docs/plugins.md). Built as
    ``cls(ctx)``; ``act(obs)`` answers the velocity (vx, vy) in m/s."""

    def act(self, obs: Any) -> tuple[float, float]: ...


@runtime_checkable
class TelemetryStream(Protocol):
    """A process's Rerun stream (comms/telemetry/<kind>.py, on comms.telemetry.core.TelemetryCore),
    as the shells use it; the nodes call the kind's own logging methods on it. Built as
    ``cls(run_id, node, path, grpc_url, enabled)``; ``enabled`` is False when nothing is recorded
    (the shells then give the nodes no stream)."""

    def __init__(self, run_id: str, node: str, path: str | Path | None, grpc_url: str | None = None,
                 enabled: bool = True) -> None: ...

    enabled: bool

    def close(self) -> None: ...
