"""The link layer over the in-memory transport: counters, sequence gaps, the fault-model hook."""

from comms.link import Link, MemoryBus, MemoryTransport, Verdict
from comms.mavlink import mav
from picket import rng

TABLE = {1: "world", 2: "r1", 3: "r2"}


def st(tick, i=1):
    return mav.MAVLink_neighbour_state_message(tick, i, 0, float(tick), 0.0, 0.0, 0.0, 0.0)


class DropHalf:
    """A pure fault model: drops when uniform(seed, sender, receiver, msg, ordinal, tick) < 0.5."""

    def __init__(self, seed):
        self.seed = seed

    def verdict(self, sender, receiver, msg, ordinal, tick, rx_pos=None, tx_pos=None):
        if rng.uniform(self.seed, sender, receiver, msg.get_msgId(), ordinal, tick) < 0.5:
            return Verdict(False, reason="drop")
        return Verdict()


class Delay2:
    def verdict(self, sender, receiver, msg, ordinal, tick, rx_pos=None, tx_pos=None):
        return Verdict(True, delay=2)


def pair(fault=None):
    bus = MemoryBus()
    a = Link(MemoryTransport(bus), "r1", 2, TABLE)
    b = Link(MemoryTransport(bus), "r2", 3, TABLE, fault)
    b.subscribe("picket/t/nbr/idx/1", faulty=True)
    b.advance(10**6, (0.0, 0.0))  # the receiver is ahead of every frame: nothing is deferred
    return a, b


def drain(lk):
    out = []
    while (x := lk.recv(0.0)) is not None:
        out.append(x)
    return out


def test_counters_and_sequence():
    a, b = pair()
    for t in range(5):
        a.send("picket/t/nbr/idx/1", [st(t)])
    arr = drain(b)
    assert [x.tick for x in arr] == [0, 1, 2, 3, 4]
    c = b.links["r1"]
    assert (c.sent, c.delivered, c.lost) == (5, 5, 0)
    assert a.published == {"picket/t/nbr/idx/1": 5}


def test_sequence_gap_is_lost_in_transport():
    a, b = pair()
    a.send("picket/t/nbr/idx/1", [st(0)])
    a._encoders["picket/t/nbr/idx/1"]._m.seq = 4  # three frames vanish on the wire
    a.send("picket/t/nbr/idx/1", [st(4)])
    drain(b)
    c = b.links["r1"]
    assert (c.sent, c.delivered, c.lost) == (5, 2, 3)


def test_lost_start_up_heartbeats_are_not_lost_frames():
    """Heartbeats share their stream's sequence numbers and may be dropped under congestion (their
    number is timing): a gap between the last heartbeat seen and the first ticked frame is not a
    loss, so the counters stay a function of the seed. Gaps after it still are."""
    hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GROUND_ROVER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                       mav.MAV_STATE_STANDBY, 3)
    a, b = pair()
    key = "picket/t/nbr/idx/1"
    a.send(key, [hb])
    a._encoders[key]._m.seq += 2  # two later heartbeats dropped
    a.send(key, [st(0)])
    a.send(key, [st(1)])
    a._encoders[key]._m.seq += 1  # one ticked frame vanishes
    a.send(key, [st(3)])
    drain(b)
    c = b.links["r1"]
    assert (c.handshake, c.sent, c.delivered, c.lost) == (1, 4, 3, 1)


def test_fault_model_is_deterministic_and_accounted():
    runs = []
    for _ in range(2):
        a, b = pair(DropHalf(42))
        got = []
        for t in range(400):
            a.send("picket/t/nbr/idx/1", [st(t)])
            got += [m.tick for x in drain(b) for m in x.delivered]
        runs.append(got)
        c = b.links["r1"]
        assert c.sent == 400 == c.delivered + c.dropped["drop"] + c.lost + b.in_flight()
        assert 150 < c.dropped["drop"] < 250
    assert runs[0] == runs[1]


def test_latency_holds_then_releases():
    a, b = pair(Delay2())
    a.send("picket/t/nbr/idx/1", [st(10)])
    arr = drain(b)
    assert arr[0].delivered == [] and arr[0].held == 1 and b.in_flight() == 1
    assert b.release(11) == []
    rel = b.release(12)
    assert len(rel) == 1 and rel[0][2].tick == 10 and b.links["r1"].delivered == 1


def test_unknown_sender_and_garbage_are_counted():
    bus = MemoryBus()
    b = Link(MemoryTransport(bus), "r2", 3, TABLE)
    b.subscribe("picket/t/**")
    rogue = Link(MemoryTransport(bus), "rogue", 99, {})
    rogue.send("picket/t/nbr/idx/1", [st(0)])
    bus.publish("picket/t/nbr/idx/1", b"\x01\x02garbage")
    assert drain(b) == []
    assert b.unknown_sender == 1 and b.decode_stats.bad_frames >= 1


def test_frames_of_a_future_tick_wait_for_the_receiver():
    a, b = pair(DropHalf(1))
    b.tick = 4
    a.send("picket/t/nbr/idx/1", [st(5)])
    assert drain(b) == []  # deferred: the receiver is still at tick 4
    arr = b.advance(5, (1.0, 2.0))
    assert len(arr) == 1 and arr[0].tick == 5


# ---- signing and the publisher check

KEY = bytes(range(32))


class _Capture:
    """A transport that keeps what is published, to deliver it later in any order."""

    def __init__(self):
        self.sent = []

    def publish(self, key, payload):
        self.sent.append((key, payload))

    def subscribe(self, keyexpr, callback):
        pass

    def close(self):
        pass


def _rx(signed=True):
    bus = MemoryBus()
    rx = Link(MemoryTransport(bus), "r1", 2, TABLE, signing_key=KEY if signed else None)
    rx.subscribe("picket/t/obs/r1")
    rx.subscribe("picket/t/ctl")
    rx.subscribe("picket/t/nbr/idx/*", faulty=False)
    return bus, rx


def test_a_nodes_keys_are_separate_signing_streams_so_reordering_across_keys_is_not_a_replay():
    """Zenoh orders a publisher's samples, not different keys': a frame on the world's ctl key may
    overtake an earlier observation. Both must be accepted (the bug that made a runtime kill drop an
    intruder's observation in the first version)."""
    cap = _Capture()
    world = Link(cap, "world", 1, TABLE, signing_key=KEY)
    world.send("picket/t/obs/r1", [mav.MAVLink_picket_tick_message(1, 0, 0, 0)])
    world.send("picket/t/obs/r1", [mav.MAVLink_picket_tick_message(2, 0, 0, 0)])
    world.send("picket/t/ctl", [mav.MAVLink_run_control_message(2, 1, 0)])
    bus, rx = _rx()
    for key, payload in [cap.sent[2], cap.sent[0], cap.sent[1]]:  # ctl first
        bus.publish(key, payload)
    got = drain(rx)
    assert len(got) == 3 and rx.security()["rejected_total"] == 0
    bus.publish(*cap.sent[1])  # a genuine replay on one key is still one
    assert drain(rx) == [] and rx.security()["rejected"] == {"world": {"replay": 1}}


def test_a_frame_on_a_key_its_sender_does_not_own_is_dropped_and_counted():
    cap = _Capture()
    r2 = Link(cap, "r2", 3, TABLE, signing_key=KEY)  # a swarm member, with the run's key
    r2.send("picket/t/nbr/idx/1", [st(0, 1)])  # pretending to be r1's state
    r2.send("picket/t/obs/r1", [mav.MAVLink_picket_tick_message(1, 0, 0, 0)])  # pretending to be the world
    r2.send("picket/t/nbr/idx/2", [st(0, 2)])  # its own key: fine
    bus, rx = _rx()
    for k, p in cap.sent:
        bus.publish(k, p)
    got = drain(rx)
    assert [a.key for a in got] == ["picket/t/nbr/idx/2"]
    assert rx.security()["rejected"] == {"r2": {"wrong_key": 2}}


def test_a_genuine_frame_relayed_onto_another_key_is_refused_as_wrong_key():
    """Issue #19: the world's signed observation of r2, republished on r1's key by someone without
    the run key, fails there (each key has its own HKDF secret) and is counted ``wrong_key``; the
    same for a relay of a robot's neighbour state onto another robot's index key, and for a
    frame signed with the run key itself (the old scheme)."""
    from comms import mavlink as M

    cap = _Capture()
    world = Link(cap, "world", 1, TABLE, signing_key=KEY)
    world.send("picket/t/obs/r2", [mav.MAVLink_picket_tick_message(1, 0, 0, 0)])
    r1 = Link(cap, "r1", 2, TABLE, signing_key=KEY)
    r1.send("picket/t/nbr/idx/1", [st(1, 1)])
    old = M.Encoder(1, signing=M.new_signing(KEY, 9)).pack(mav.MAVLink_picket_tick_message(1, 0, 0, 0))
    bus = MemoryBus()
    rx = Link(MemoryTransport(bus), "r2", 3, TABLE, signing_key=KEY)
    rx.subscribe("picket/t/obs/r1")
    rx.subscribe("picket/t/nbr/idx/*")
    bus.publish("picket/t/obs/r1", cap.sent[0][1])  # r2's observation on r1's key
    bus.publish("picket/t/nbr/idx/3", cap.sent[1][1])  # r1's state on r3's index key
    bus.publish("picket/t/obs/r1", old)
    assert drain(rx) == []
    assert rx.security()["rejected"] == {"r1": {"wrong_key": 1}, "world": {"bad_signature": 1, "wrong_key": 1}}
    bus.publish(*cap.sent[1])  # the genuine frame on its own key still gets through
    assert [a.key for a in drain(rx)] == ["picket/t/nbr/idx/1"]


def test_hkdf_sha256_matches_rfc_5869_and_each_key_has_its_own_secret():
    from comms import mavlink as M

    okm = M.hkdf_sha256(bytes([0x0B] * 22), bytes(range(13)), bytes(range(0xF0, 0xFA)), 42)
    assert okm.hex() == ("3cb25f25faacd57a90434f64d0362f2a2d2d0a90cf1a5a4c5db02d56ecc4c5bf"
                         "34007208d5b887185865")  # RFC 5869 A.1
    okm3 = M.hkdf_sha256(bytes([0x0B] * 22), b"", b"", 42)
    assert okm3.hex() == ("8da4e775a563c18f715f802a063c5a31b8a11f5c5ee1879ec3454e5f3c738d2d"
                          "9d201395faa4b61a96c8")  # RFC 5869 A.3
    a, b = M.key_secret(KEY, "picket/t/obs/r1"), M.key_secret(KEY, "picket/t/obs/r2")
    assert len(a) == 32 and a != b and a == M.key_secret(KEY, "picket/t/obs/r1")


def test_a_robot_refuses_an_observation_naming_another_robot():
    from agents.dispatch import _addressed_to

    obs = [mav.MAVLink_picket_tick_message(1, 0, 0, 0), mav.MAVLink_robot_obs_message(1, 2, 0, 0.0, 0.0, 0.0, 0.0, 0.0)]
    assert _addressed_to("r2", obs) and not _addressed_to("r1", obs)
    assert _addressed_to("x1", obs[:1]) and not _addressed_to("x1", obs)


def test_origins_of_a_refused_frame():
    from comms import keys

    names = ("world", "r1", "r2", "x1", "operator")
    assert keys.origins("picket/t/obs/r1", "world", names) == [
        "picket/t/obs/r1", "picket/t/obs/r2", "picket/t/obs/x1", "picket/t/ctl", "picket/t/fault_ack"]
    assert keys.origins("picket/t/cmd/r2", "r1", names) == ["picket/t/cmd/r1", "picket/t/nbr/idx/1"]
    assert keys.origins("picket/t/nbr/idx/2", "x1", names) == ["picket/t/cmd/x1"]
    assert keys.origins("elsewhere", "r1", names) == []


def test_owner_of_every_key_of_the_scheme():
    from comms import keys

    assert keys.owner(keys.obs("t", "r3")) == "world" and keys.owner(keys.ctl("t")) == "world"
    assert keys.owner(keys.cmd("t", "x2")) == "x2" and keys.owner(keys.nbr_idx("t", 4)) == "r4"
    assert keys.owner(keys.fault("t")) == "operator" and keys.owner(keys.fault_ack("t")) == "world"
    assert keys.owner(keys.alive("t", "r1")) == "r1"
    assert keys.owner("picket/t/whatever/r1") == "" and keys.owner("other/t/obs/r1") is None
    assert keys.owner("picket/t/nbr/idx/x") == ""  # not a robot's index: nobody's


def test_zenoh_publisher_matches_only_once_a_subscriber_is_known():
    """The world's start-up condition (world/process.py): ``ZenohTransport.matched`` is False while
    no session subscribes to the key, and turns True once one does (real sessions, loopback)."""
    import time

    from comms.link import ZenohTransport
    from comms.session import ZenohEndpoints, open_session
    from launch_scripts.run.router import free_port

    port = free_port()
    ep = ZenohEndpoints(connect=(f"tcp/127.0.0.1:{port}",), mode="client")
    router = open_session(ZenohEndpoints(listen=(f"tcp/127.0.0.1:{port}",), mode="router"))
    a, b = open_session(ep), open_session(ep)
    ta, tb = ZenohTransport(a), ZenohTransport(b)
    try:
        key = "picket/t/obs/r1"
        t_end = time.monotonic() + 0.3
        while time.monotonic() < t_end:
            assert not ta.matched(key)
            time.sleep(0.01)
        tb.subscribe(key, lambda k, p: None)
        deadline = time.monotonic() + 10.0
        while not ta.matched(key):
            assert time.monotonic() < deadline, "no match 10 s after the subscriber was declared"
            time.sleep(0.005)
        assert not ta.matched("picket/t/obs/r2")  # another key: still nobody
    finally:
        for t, s in ((ta, a), (tb, b)):
            t.close()
            s.close()
        router.close()
