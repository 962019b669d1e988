"""The radio lab: one host, one network namespace per robot, a control plane and a radio plane on
separate veths, and real impairment on the radio (docs/radio.md). Needs root and ``ip(8)``.

Layout (``Lab(n, groups=...)``; names are unique per lab)::

    hub namespace H   br0 10.215.0.1/24 (control)   br1 10.216.0.1/24, br2, ... (radio, a bridge a group)
                      the launcher, its routers, the world and the intruders
    robot i: ns Ri    eth0 10.215.0.(i+1) -- veth -- H:br0   (observations, commands, liveliness)
                      rad0 10.216.0.(i+1) -- veth -- H:br<its group>   (nbr/*: the robots' radio)
                      the group bridges chained by trunk veths: one layer-2 radio network

Impairment is on the radio only, so the physics never loses a frame:

- ``loss(p)``: nftables in each robot's namespace drops an incoming radio packet with probability
  p (``numgen random mod 10000 < 10000 p``), over netlink with pyroute2 (no ``nft`` binary
  here). Through the radio router (``runtime.radio = "separate"``) every packet to robot i
  crosses exactly one such rule, as it does from a mesh peer, so each directed link j -> i loses
  p of its batches.
- ``rate(bits_per_s)``: a token bucket (``tc qdisc ... tbf``) on the hub's end of each radio veth.
- ``cut(robots)`` / ``mend(robots)``: the radio veths of those robots down / up; their control
  veths stay up, so this is a cut of the radio, not the death of the robots.
- ``cut_groups()`` / ``mend_groups()``: the trunks between the group bridges down / up. With a
  mesh radio (``runtime.radio = "mesh"``) that is exactly the partition of the groups.

netem is probed (``has_netem``) and not needed: this kernel has no netem qdisc.
"""

from __future__ import annotations

import importlib
import importlib.util
import itertools
import json
import os
import shutil
import struct
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path
from typing import Any

from launch_scripts import exits

IP = shutil.which("ip") or "/usr/sbin/ip"
CONTROL_NET, RADIO_NET = "10.215.0", "10.216.0"
RADIO_IF = "rad0"  # a robot's radio interface (its control one is eth0)
CONTROL_PORT, RADIO_PORT = 7447, 7448
#: loss resolution: numgen's modulus (p is applied in steps of 1 / LOSS_MOD)
LOSS_MOD = 10000
_LABS = itertools.count()


def netns_reason() -> str | None:
    """Why network namespaces cannot be made here (None: they can): root, ip(8), ``ip netns add``."""
    if os.geteuid() != 0:
        return "needs root to build network namespaces"
    if not Path(IP).exists():
        return "no ip(8) on this machine"
    name = f"pkprobe{os.getpid()}"
    r = subprocess.run([IP, "netns", "add", name], capture_output=True, text=True, timeout=10)
    if r.returncode != 0:
        return f"`ip netns add` does not work here: {r.stderr.strip()}"
    subprocess.run([IP, "netns", "del", name], capture_output=True, timeout=10)
    return None


def reason_unavailable() -> str | None:
    """Why a lab cannot be built here (None: it can): network namespaces, and pyroute2."""
    if importlib.util.find_spec("pyroute2") is None:
        return "pyroute2 is not installed"
    return netns_reason()


class Lab:
    """The namespaces of one lab; ``up()`` builds them, ``down()`` removes all (idempotent)."""

    def __init__(self, n_robots: int, tag: str = "", groups: list[list[int]] | None = None):
        """``groups``: robots whose radio veths share a bridge; the group bridges are chained by
        trunk veths (``cut_groups``: a partition of exactly these groups). Default: one group."""
        base = f"pkr{os.getpid() % 100000}{tag or next(_LABS)}"
        self.n = int(n_robots)
        self.hub = f"{base}h"
        self.robots = {i: f"{base}r{i}" for i in range(1, self.n + 1)}
        self.groups = groups or [list(self.robots)]
        if sorted(i for g in self.groups for i in g) != list(self.robots):
            raise ValueError(f"groups must hold each of robots 1..{self.n} once, not {self.groups}")
        self._helper: subprocess.Popen[str] | None = None  # sets the nftables rules (``serve``)

    # ---- plumbing
    def ip(self, ns: str, *args: str) -> str:
        r = subprocess.run([IP, "-n", ns, *args], capture_output=True, text=True, timeout=10)
        if r.returncode != 0:
            raise RuntimeError(f"ip -n {ns} {' '.join(args)}: {r.stderr.strip()}")
        return r.stdout

    def _mac(self, ns: str, dev: str) -> str:
        return json.loads(self.ip(ns, "-j", "link", "show", "dev", dev))[0]["address"]

    def up(self) -> Lab:
        for ns in [self.hub, *self.robots.values()]:
            subprocess.run([IP, "netns", "add", ns], check=True, capture_output=True, timeout=10)
            self.ip(ns, "link", "set", "lo", "up")
        self._bridges()
        group_of = {i: g for g, members in enumerate(self.groups, 1) for i in members}
        for i, ns in self.robots.items():
            for br, net, pre, dev in (("br0", CONTROL_NET, "c", "eth0"),
                                      (f"br{group_of[i]}", RADIO_NET, "q", RADIO_IF)):
                self.ip(self.hub, "link", "add", f"{pre}{i}", "type", "veth", "peer", "name", dev, "netns", ns)
                self.ip(self.hub, "link", "set", f"{pre}{i}", "master", br)
                self.ip(self.hub, "link", "set", f"{pre}{i}", "up")
                self.ip(ns, "addr", "add", f"{net}.{i + 1}/24", "dev", dev)
                self.ip(ns, "link", "set", dev, "up")
        self._neighbours()
        self.clear()  # starts the rule helper now, so that a later loss() takes effect within ms
        return self

    def _bridges(self) -> None:
        """br0 (control) and one radio bridge per group (br1, br2, ...), the radio ones chained by
        trunk veths (t<g>a on br<g-1>, t<g>b on br<g>); the hub's radio address is on br1. Fixed
        addresses: a bridge would otherwise take its ports' lowest as each is added, and a change
        of address flushes the neighbour entries on it, permanent ones too."""
        nets = [("br0", CONTROL_NET)] + [(f"br{g}", RADIO_NET if g == 1 else "")
                                          for g in range(1, len(self.groups) + 1)]
        for k, (br, net) in enumerate(nets):
            self.ip(self.hub, "link", "add", br, "address", f"02:00:00:00:00:{k + 1:02x}", "type", "bridge",
                    "forward_delay", "0")
            if net:
                self.ip(self.hub, "addr", "add", f"{net}.1/24", "dev", br)
            self.ip(self.hub, "link", "set", br, "up")
        for g in range(2, len(self.groups) + 1):
            self.ip(self.hub, "link", "add", f"t{g}a", "type", "veth", "peer", "name", f"t{g}b")
            for end, br in ((f"t{g}a", f"br{g - 1}"), (f"t{g}b", f"br{g}")):
                self.ip(self.hub, "link", "set", end, "master", br)
                self.ip(self.hub, "link", "set", end, "up")

    def _neighbours(self) -> None:
        """Permanent neighbour entries: robot <-> hub on both planes, robot <-> robot on the radio
        (a mesh). A cut flushes dynamic ones, and resolving again after a mend would stall every
        stream for retrans_time (1 s; docs/multihost.md)."""
        macs = {i: self._mac(ns, RADIO_IF) for i, ns in self.robots.items()}
        for i, ns in self.robots.items():
            for br, net, dev in (("br0", CONTROL_NET, "eth0"), ("br1", RADIO_NET, RADIO_IF)):
                self.ip(ns, "neigh", "replace", f"{net}.1", "lladdr", self._mac(self.hub, br), "dev", dev,
                        "nud", "permanent")
                self.ip(self.hub, "neigh", "replace", f"{net}.{i + 1}", "lladdr", self._mac(ns, dev), "dev", br,
                        "nud", "permanent")
            for j, mac in macs.items():
                if j != i:
                    self.ip(ns, "neigh", "replace", f"{RADIO_NET}.{j + 1}", "lladdr", mac, "dev", RADIO_IF,
                            "nud", "permanent")

    def down(self) -> None:
        if self._helper is not None:
            self._helper.kill()
            self._helper.wait(10)
            self._helper = None
        for ns in [self.hub, *self.robots.values()]:
            subprocess.run([IP, "netns", "del", ns], capture_output=True, timeout=10)

    def exists(self) -> list[str]:
        """The lab's namespaces that exist now."""
        out = subprocess.run([IP, "netns", "list"], capture_output=True, text=True, timeout=10).stdout
        have = {line.split()[0] for line in out.splitlines() if line.strip()}
        return [ns for ns in [self.hub, *self.robots.values()] if ns in have]

    def exec(self, ns: str) -> list[str]:
        return [IP, "netns", "exec", ns]

    def run_args(self, radio_link: str, mesh: bool = False) -> list[str]:
        """``picket run`` options of a run in the lab (the launcher itself in the hub): the control
        router on br0, the radio router on br1 (``mesh``: each robot's radio endpoint instead),
        each robot in its namespace."""
        args = ["--listen", f"tcp/{CONTROL_NET}.1:{CONTROL_PORT}"]
        if mesh:
            for i in self.robots:
                args += ["--radio-listen", f"r{i}={radio_link}/{RADIO_NET}.{i + 1}:{RADIO_PORT}"]
        else:
            args += ["--radio-listen", f"{radio_link}/{RADIO_NET}.1:{RADIO_PORT}"]
        for i, ns in self.robots.items():
            args += ["--place", f"r{i}=ip netns exec {ns}"]
        return args

    # ---- impairment
    def loss(self, p: float, robots: list[int] | None = None) -> None:
        """Random loss p of every radio packet into these robots (default all), from now on: a
        helper that has imported pyroute2 already sets every namespace's rule (ms for all)."""
        self._nft("loss", int(round(p * LOSS_MOD)), robots)

    def clear(self, robots: list[int] | None = None) -> None:
        self._nft("clear", 0, robots)

    def _nft(self, action: str, threshold: int, robots: list[int] | None) -> None:
        if self._helper is None or self._helper.poll() is not None:
            self._helper = subprocess.Popen([sys.executable, "-m", "launch_scripts.studies.radiolab", "serve"],
                                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        h = self._helper
        assert h.stdin is not None and h.stdout is not None
        h.stdin.write(" ".join([action, str(threshold), *[self.robots[i] for i in robots or list(self.robots)]]) + "\n")
        h.stdin.flush()
        reply = h.stdout.readline().strip()
        if reply != "ok":
            raise RuntimeError(f"radiolab {action}: {reply or 'the helper died'}")

    def rate(self, bits_per_s: int) -> None:
        """A token bucket of ``bits_per_s`` on every radio link, hub -> robot."""
        for i in self.robots:
            subprocess.run([*self.exec(self.hub), "tc", "qdisc", "replace", "dev", f"q{i}", "root", "tbf", "rate",
                            f"{int(bits_per_s)}bit", "burst", "4kb", "latency", "50ms"], check=True,
                           capture_output=True, timeout=10)

    def cut(self, robots: list[int]) -> None:
        for i in robots:
            self.ip(self.hub, "link", "set", f"q{i}", "down")

    def mend(self, robots: list[int]) -> None:
        for i in robots:
            self.ip(self.hub, "link", "set", f"q{i}", "up")

    def cut_groups(self) -> None:
        """The trunks between the group bridges down: the radio partitioned into ``groups``."""
        for g in range(2, len(self.groups) + 1):
            self.ip(self.hub, "link", "set", f"t{g}a", "down")

    def mend_groups(self) -> None:
        for g in range(2, len(self.groups) + 1):
            self.ip(self.hub, "link", "set", f"t{g}a", "up")

    def has_netem(self) -> bool:
        r = subprocess.run([*self.exec(self.hub), "tc", "qdisc", "add", "dev", "q1", "root", "netem", "loss", "1%"],
                           capture_output=True, timeout=10)
        if r.returncode == 0:
            subprocess.run([*self.exec(self.hub), "tc", "qdisc", "del", "dev", "q1", "root"], capture_output=True,
                           timeout=10)
        return r.returncode == 0


TABLE, CHAIN = "picket_radio", "loss"


def loss_rule(ifname: str, threshold: int) -> list[Any]:
    """The nftables expressions of ``iifname IFNAME numgen random mod LOSS_MOD < THRESHOLD drop``
    (with a counter), as pyroute2 encodes them: the number drawn is in host order, so it is
    turned to network order before the comparison, which the kernel makes byte by byte."""
    from pyroute2.nftables.expressions import genex, verdict  # noqa: PLC0415 - pyroute2: optional, Linux only (reason_unavailable says so)

    def expr(name: str, attrs: list[tuple[str, Any]]) -> list[dict[str, Any]]:
        return [{"attrs": [("NFTA_EXPR_NAME", name), ("NFTA_EXPR_DATA", {"attrs": attrs})]}]

    name = ifname.encode().ljust(16, b"\0")
    return [
        [genex("meta", OrderedDict(dreg=1, key=6))],  # NFT_META_IIFNAME -> reg 1
        [genex("cmp", OrderedDict(sreg=1, op=0, data={"attrs": [("NFTA_DATA_VALUE", name)]}))],
        expr("numgen", [("NFTA_NG_DREG", 1), ("NFTA_NG_MODULUS", LOSS_MOD), ("NFTA_NG_TYPE", 1),
                        ("NFTA_NG_OFFSET", 0)]),  # NFT_NG_RANDOM
        [genex("byteorder", OrderedDict(sreg=1, dreg=1, op=1, len=4, size=4))],  # hton
        [genex("cmp", OrderedDict(sreg=1, op=2, data={"attrs": [("NFTA_DATA_VALUE", struct.pack(">I", threshold))]}))],
        [genex("counter", OrderedDict(bytes=0, packets=0))],
        verdict(code=0),  # NF_DROP
    ]


def _set_rule(ns: str, threshold: int | None) -> None:
    """The radio's loss rule on ``RADIO_IF`` in namespace ``ns`` with ``threshold`` (of LOSS_MOD),
    replacing any earlier one; None: no rule. This process enters ``ns`` (by name: from any
    namespace) and opens its netlink socket there."""
    from pyroute2.netns import setns  # noqa: PLC0415 - pyroute2: optional, Linux only
    from pyroute2.nftables.main import NFTables  # noqa: PLC0415 - pyroute2: optional, Linux only

    setns(ns)
    nft = NFTables(nfgen_family=2)  # ip
    try:
        if TABLE in [t.get("NFTA_TABLE_NAME") for t in nft.get_tables()]:
            nft.table("del", name=TABLE)
        if threshold is not None:
            nft.table("add", name=TABLE)
            nft.chain("add", table=TABLE, name=CHAIN, hook="input", type="filter", priority=0, policy=1)
            nft.rule("add", table=TABLE, chain=CHAIN, expressions=loss_rule(RADIO_IF, threshold))
    finally:
        nft.close()


def main(argv: list[str] | None = None) -> int:
    """``python -m launch_scripts.studies.radiolab serve`` (root): one request a line on stdin, ``loss
    THRESHOLD NS...`` (THRESHOLD of LOSS_MOD) or ``clear 0 NS...``, each answered ``ok`` (or the
    error) on stdout once every namespace has its rule."""
    importlib.import_module("pyroute2.nftables.main")  # before the first request, not during it

    for line in sys.stdin:
        action, threshold, *namespaces = line.split()
        try:
            for ns in namespaces:
                _set_rule(ns, int(threshold) if action == "loss" else None)
            print("ok", flush=True)
        except Exception as e:
            print(f"{type(e).__name__}: {e}", flush=True)
    return exits.OK


if __name__ == "__main__":
    raise SystemExit(main())
