"""What the shells (world/process.py, agents/process.py, launch_scripts/engine.py) rely on of a
kind's scenario and nodes. A kind's classes satisfy these Protocols structurally;
tests/kinds/test_contract.py checks every registered kind against them.

Messages are pymavlink message objects of picket's dialect; a "batch" is a list of them sent on
one Zenoh key (comms/keys.py).
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, Protocol, runtime_checkable

Batch = list[Any]
Sends = list[tuple[str, Batch]]  # (key, batch) pairs to publish


@runtime_checkable
class ScenarioSpec(Protocol):
    """A resolved scenario of any kind: the header every kind shares (picket/scenarios/common.py)."""

    name: str
    seed: int
    dt: float  # s
    duration: float  # s
    kind: str
    intruders: tuple
    faults: tuple
    runtime: Any  # picket.scenarios.common.RuntimeSpec
    telemetry: Any  # picket.scenarios.common.TelemetrySpec

    @property
    def n_robots(self) -> int: ...


@runtime_checkable
class WorldCore(Protocol):
    """A kind's pure world state (world/<kind>/sim.py), integrated one tick at a time."""

    tick: int


@runtime_checkable
class WorldNode(Protocol):
    """The truth of one run, ticked by a shell: observations out, commands in, integrate.

    Built as ``cls(sc, run_id, emit, telemetry=None)``; ``emit(event_dict)`` appends to events.jsonl."""

    core: WorldCore
    robots: list[str]  # node names
    intruders: list[str]
    lost: Any  # robots whose liveliness went (world/fault_apply.py)
    sysid_of: dict[str, int]
    kill_requests: list[str]  # robots whose process the shell is to end this tick
    fault_acks: list[Any]  # FAULT_ACK messages to publish
    on_record: Callable[[Any], None] | None  # set by the shell: each tick's trajectory row

    def observations(self) -> Iterable[tuple[str, Batch]]: ...
    def on_command(self, sender: str, msgs: Batch) -> None: ...
    def expected(self) -> Any: ...  # the nodes whose command this tick waits for
    def integrate(self, expected: Any) -> None: ...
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

    name: str
    tick: int
    neighbours: Any  # the robot indices whose nbr/idx keys it subscribes to (none for intruders)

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
