import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from comms import mavlink as M
from comms.mavlink import mav


def test_dialect_generated_with_our_messages():
    assert {"ROBOT_OBS", "NEIGHBOUR_STATE", "CURVE_CMD", "INTRUDER_SIGHTING", "PICKET_TICK",
            "VELOCITY_CMD", "UNICYCLE_CMD", "CELL_SCAN", "RANGE_SCAN", "CHAIN_WAYPOINT",
            "FAULT_EVENT"} <= set(M.MSG_IDS)
    assert mav.WIRE_PROTOCOL_VERSION == "2.0"


def test_roundtrip_batch_and_sequence():
    e = M.Encoder(7)
    msgs = [mav.MAVLink_neighbour_state_message(12, 3, 0, 4.25, 4.25, 0.0, 0.0, -3.0),
            mav.MAVLink_curve_cmd_message(12, -3.0, 1)]
    b = e.batch(msgs)
    assert b[0] == 0xFD  # MAVLink v2 magic
    assert e.seq == 2
    d = M.Decoder()
    out = d.decode(b)
    assert [m.get_type() for m in out] == ["NEIGHBOUR_STATE", "CURVE_CMD"]
    assert out[0].c == 4.25 and out[0].get_srcSystem() == 7 and [m.get_seq() for m in out] == [0, 1]
    assert d.stats.frames_ok == 2 and d.stats.bad_frames == 0


def test_garbage_truncated_and_bad_crc_are_counted_not_raised():
    e = M.Encoder(3)
    f = e.pack(mav.MAVLink_curve_cmd_message(1, 1.0, 0))
    d = M.Decoder()
    assert d.decode(b"\x00garbage\xff") == []
    assert d.decode(f[:-3]) == []
    bad = bytearray(f)
    bad[-1] ^= 0xFF
    assert d.decode(bytes(bad)) == []
    assert d.decode(b"x" * (M.MAX_BATCH + 1)) == [] and d.stats.oversize == 1
    assert d.stats.bad_frames >= 3
    assert len(d.decode(f)) == 1  # the decoder still works afterwards


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=600))
def test_decoder_never_raises(data):
    d = M.Decoder()
    out = d.decode(data)
    st_ = d.stats
    assert len(out) == st_.frames_ok
    for m in out:
        assert m.get_type() != "BAD_DATA"


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_a_non_finite_value_is_counted_and_dropped_by_the_decoder(bad):
    e = M.Encoder(2)
    d = M.Decoder()
    good = mav.MAVLink_curve_cmd_message(1, 0.25, 0)
    scan = mav.MAVLink_range_scan_message(1, 0, 180, 0.0, 0.0349, [1.0] * 31 + [bad])
    out = d.decode(e.batch([mav.MAVLink_curve_cmd_message(1, bad, 0), good, scan]))
    assert [m.get_type() for m in out] == ["CURVE_CMD"] and out[0].u == 0.25
    assert d.stats.bad_values == 2 and d.stats.by_reason == {"non_finite": 2}


KEY, OTHER = bytes(range(32)), bytes(range(1, 33))


def _cmd(tick: int = 1) -> object:
    return mav.MAVLink_unicycle_cmd_message(tick, 0.5, 0.1, 0)


def test_signed_frames_pass_and_a_nodes_streams_share_one_timestamp():
    sg = M.new_signing(KEY)
    a, b = M.Encoder(3, signing=sg), M.Encoder(3, signing=sg)  # two keys of one node
    d = M.Decoder(KEY)
    frames = [a.pack(_cmd()), b.pack(_cmd()), a.pack(_cmd()), b.pack(_cmd())]
    assert all(len(f) == len(frames[0]) for f in frames)
    assert [len(d.decode(f)) for f in frames] == [1, 1, 1, 1]
    assert d.stats.auth_rejected_total == 0
    assert all(f[2] & 0x01 for f in frames)  # the MAVLink 2 "signed" incompatibility flag


def test_unsigned_forged_and_replayed_frames_are_rejected_and_counted_per_claimed_sender():
    sg = M.new_signing(KEY)
    e = M.Encoder(3, signing=sg)
    d = M.Decoder(KEY)
    f = e.pack(_cmd())
    assert len(d.decode(f)) == 1
    assert d.decode(f) == []  # replay
    assert d.decode(M.Encoder(3).pack(_cmd())) == []  # unsigned
    assert d.decode(M.Encoder(4, signing=M.new_signing(OTHER)).pack(_cmd())) == []  # wrong key
    assert d.stats.auth_rejected == {3: {"replay": 1, "unsigned": 1}, 4: {"bad_signature": 1}}
    assert d.stats.auth_rejected_total == 3 and d.stats.frames_ok == 1


def test_a_forged_frame_with_a_huge_timestamp_cannot_lock_out_the_genuine_stream():
    sg = M.new_signing(KEY)
    e = M.Encoder(3, signing=sg)
    d = M.Decoder(KEY)
    assert len(d.decode(e.pack(_cmd()))) == 1
    forged = M.new_signing(OTHER)
    forged.timestamp = 2**47  # far in the future
    assert d.decode(M.Encoder(3, signing=forged).pack(_cmd())) == []
    assert len(d.decode(e.pack(_cmd()))) == 1  # pymavlink alone would call this a replay now
    assert d.stats.auth_rejected == {3: {"bad_signature": 1}}


def test_a_signing_key_must_be_32_bytes():
    with pytest.raises(ValueError, match="32 bytes"):
        M.new_signing(b"short")
    with pytest.raises(ValueError, match="32 bytes"):
        M.Decoder(b"short")


def _slow(d: M.Decoder):
    """The decoder with its fast path (whole well-formed batches, docs/performance.md) turned off."""
    d._fast = lambda _payload: None
    return d


@pytest.mark.parametrize("signed", [False, True])
def test_the_fast_path_decodes_exactly_what_the_byte_parser_does(signed):
    """Same messages (every field, seq, sender), same counters, for good batches and for batches
    with a bad frame inside (which fall back to the byte parser, counted the same way)."""
    def enc():
        return M.Encoder(5, signing=M.new_signing(KEY) if signed else None)

    msgs = [mav.MAVLink_picket_tick_message(7, 350000, 3, 1),
            mav.MAVLink_robot_obs_message(7, 2, 0, 1.5, 2.0, 3.25, 0.0, -0.5),
            mav.MAVLink_neighbour_state_message(7, 2, 0, 1.5, 1.5, 0.0, 0.0, 0.25), _cmd()]
    good = enc().batch(msgs)
    bad_mid = bytearray(good)
    bad_mid[len(good) // 2] ^= 0x5A  # a flipped byte inside the second or third frame
    nan = enc().batch([msgs[0], mav.MAVLink_curve_cmd_message(1, float("nan"), 0), msgs[1]])
    for batch in (good, bytes(bad_mid), nan, good[:-4], b"\xfd" + good):
        fast, slow = M.Decoder(KEY if signed else None), _slow(M.Decoder(KEY if signed else None))
        a, b = fast.decode(batch), slow.decode(batch)
        assert [(m.get_type(), m.get_seq(), m.get_srcSystem(), m.to_dict()) for m in a] == \
               [(m.get_type(), m.get_seq(), m.get_srcSystem(), m.to_dict()) for m in b]
        assert fast.stats == slow.stats
    assert len(M.Decoder(KEY if signed else None).decode(good)) == 4


def test_a_batch_that_falls_back_leaves_the_signing_streams_as_they_were():
    """Frames of a batch checked by the fast path before a bad one are parsed again by the byte
    parser: they must not be refused as replays of themselves."""
    e = M.Encoder(3, signing=M.new_signing(KEY))
    batch = e.batch([_cmd(), _cmd()]) + M.Encoder(3).pack(_cmd())  # two signed, one unsigned
    d = M.Decoder(KEY)
    assert len(d.decode(batch)) == 2
    assert d.stats.auth_rejected == {3: {"unsigned": 1}} and d.stats.frames_ok == 2
    assert len(d.decode(e.batch([_cmd()]))) == 1  # the stream goes on
    assert d.decode(batch) == [] and d.stats.auth_rejected[3] == {"unsigned": 2, "replay": 2}
