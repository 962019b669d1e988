import math

from hypothesis import given, settings, strategies as st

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


def test_nan_survives_the_codec_and_is_left_to_the_receiver():
    e = M.Encoder(2)
    out = M.Decoder().decode(e.pack(mav.MAVLink_curve_cmd_message(1, float("nan"), 0)))
    assert math.isnan(out[0].u)
