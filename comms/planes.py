"""Two planes for one node (``runtime.radio = "separate"`` or ``"mesh"``): the robots' keys to
each other on a radio plane of their own, everything else on the control plane.

The control plane is the run's router: observations, commands, run control, faults, liveliness.
The radio plane is a second Zenoh session per robot, to the radio router or to every other robot
(a mesh: launch_scripts/run/radio_plane.py), on its own endpoints, so that its network can be
impaired or cut without touching the physics (docs/radio.md). Which keys are radio keys is :func:`comms.keys.on_radio`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from comms import keys
from comms.link import ZenohTransport
from comms.session import ZenohEndpoints


def radio_endpoints(radio: dict[str, Any], node: str) -> Any:
    """The ZenohEndpoints of ``node``'s radio session from ``runtime.json`` → ``radio``: a mesh
    peer listens on its own endpoint and connects to every robot before it (one link a pair)."""
    if "peers" not in radio:
        return ZenohEndpoints.from_dict(radio)
    names = list(radio["peers"])
    before = names[:names.index(node)]
    return ZenohEndpoints(listen=(radio["peers"][node],), connect=tuple(radio["peers"][n] for n in before),
                          mode="peer", lease_ms=int(radio["lease_ms"]), keep_alive=int(radio["keep_alive"]))


class Planes:
    """A Transport (comms/link.py) that sends and subscribes each key on its plane: radio keys on
    ``radio``, the rest on ``control``. Liveliness and the world's matching checks are control's."""

    def __init__(self, control: ZenohTransport, radio: ZenohTransport, radio_session: Any = None):
        """``radio_session``: the radio plane's Zenoh session, closed with the planes."""
        self.control, self.radio, self._session = control, radio, radio_session

    def _plane(self, key: str) -> ZenohTransport:
        return self.radio if keys.on_radio(key) else self.control

    def publish(self, key: str, payload: bytes) -> None:
        self._plane(key).publish(key, payload)

    def publish_droppable(self, key: str, payload: bytes) -> None:
        self._plane(key).publish_droppable(key, payload)

    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> Any:
        return self._plane(keyexpr).subscribe(keyexpr, callback)

    def matched(self, key: str) -> bool:
        return bool(self._plane(key).matched(key))

    def declare_alive(self, key: str) -> None:
        self.control.declare_alive(key)

    def watch_alive(self, keyexpr: str, callback: Callable[[str, bool], None]) -> None:
        self.control.watch_alive(keyexpr, callback)

    def close(self) -> None:
        """Both transports, then the radio session (the control session is its opener's)."""
        self.radio.close()
        self.control.close()
        if self._session is not None:
            self._session.close()
