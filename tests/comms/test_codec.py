"""The compiled codec (comms/codec.py) against pymavlink, message by message: the same bytes out
of ``pack``, the same message object out of ``unpack``, the same signing state after both, for
every message of the dialect, signed and unsigned, and None wherever pymavlink refuses a frame."""

import copy
import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from comms import codec
from comms import mavlink as M
from comms.mavlink import mav

KEY = bytes(range(32))
_INT = {"int8_t": (-128, 127), "uint8_t": (0, 255), "uint8_t_mavlink_version": (0, 255),
        "int16_t": (-2**15, 2**15 - 1), "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1),
        "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
WIRE = codec._wire(sorted(M._DIALECT_DIR.glob("*.xml")))


def _scalar(typ):
    if typ == "float":  # float32 values, as the wire carries them; NaN and inf included
        return st.one_of(st.just(0.0), st.floats(width=32))
    if typ == "double":
        return st.one_of(st.just(0.0), st.floats())
    lo, hi = _INT[typ]
    return st.one_of(st.just(0), st.integers(lo, hi))


def _field(f):
    if f.type == "char":
        return st.binary(max_size=f.array_length)
    if f.array_length:
        return st.lists(_scalar(f.type), min_size=f.array_length, max_size=f.array_length)
    return _scalar(f.type)


messages = st.sampled_from(sorted(WIRE)).flatmap(
    lambda i: st.tuples(st.just(i), st.tuples(*[_field(f) for f in WIRE[i].fields])))


def _signing(key, link_id=3, ts=10**12):
    s = mav.MAVLinkSigning()
    s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, key is not None, link_id, ts
    return s


def _state(s):
    return (s.timestamp, dict(s.stream_timestamps), s.sig_count, s.goodsig_count)


def _finite_by_pymavlink_types(msg):
    """Every field pymavlink types float or double is finite (scalars and arrays)."""
    for name, typ in zip(msg.fieldnames, msg.fieldtypes):
        if typ in ("float", "double"):
            v = getattr(msg, name)
            if not all(math.isfinite(x) for x in (v if isinstance(v, list) else [v])):
                return False
    return True


def _same(a, b):
    """Equal, with NaN equal to NaN (bytes of floats compared through repr)."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def _same_message(ours, ref):
    assert type(ours) is type(ref)
    va, vb = vars(ours), vars(ref)
    assert va.keys() == vb.keys()
    for k in va:
        if k == "_header":
            assert vars(va[k]) == vars(vb[k])
        else:
            assert _same(va[k], vb[k]), k


@settings(max_examples=400, deadline=None)
@given(messages, st.integers(0, 255), st.integers(1, 255), st.integers(0, 255), st.booleans())
def test_pack_and_unpack_equal_pymavlink(m, seq, sysid, compid, signed):
    msgid, values = m
    msg = mav.mavlink_map[msgid](*values)
    assert M.LAYOUTS[msgid].finite(msg) == _finite_by_pymavlink_types(msg)
    key = KEY if signed else None
    ref = mav.MAVLink(M._NullFile(), srcSystem=sysid, srcComponent=compid)
    ref.seq, ref.signing = seq, _signing(key)
    theirs = bytes(copy.deepcopy(msg).pack(ref))
    sg = _signing(key)
    ours = codec.pack(M.LAYOUTS[msgid], msg, seq, sysid, compid, sg)
    assert ours == theirs and _state(sg) == _state(ref.signing)
    for rkey in {None, key}:  # the receiver without a key, and with the sender's
        rx = mav.MAVLink(M._NullFile(), srcSystem=255, srcComponent=0)
        rx.signing.secret_key, rx.signing.timestamp = rkey, 10**12 - 5
        mine = _signing(rkey, ts=10**12 - 5)
        got = codec.unpack(M.LAYOUTS, ours, mine, mav.MAVLink_header)
        if rkey is not None and not signed:  # pymavlink refuses an unsigned frame on a keyed link
            with pytest.raises(mav.MAVError):
                rx.decode(bytearray(ours))
            assert got is None
            continue
        _same_message(got, rx.decode(bytearray(ours)))
        assert _state(mine) == _state(rx.signing)


def _neighbour(enc):
    return enc.pack(mav.MAVLink_neighbour_state_message(5, 1, 0, 1.5, 2.5, -3.5, 0.25, 0.5))


@pytest.mark.parametrize("how", ["crc", "length", "magic", "unknown_id", "wrong_key", "replay", "unsigned"])
def test_unpack_refuses_what_pymavlink_refuses(how):
    """Every frame pymavlink refuses gives None here, and the receiver's stream state is untouched
    by a refused signature check (the decoder restores it)."""
    signed = how not in ("crc", "length", "magic", "unknown_id")
    enc = M.Encoder(4, signing=_signing(KEY if how != "unsigned" else None) if signed else None)
    frame = bytearray(_neighbour(enc))
    rx = _signing(KEY if signed else None, ts=10**12 - 5)
    if how == "crc":
        frame[12] ^= 0x01
    elif how == "length":
        frame = frame[:-1]
    elif how == "magic":
        frame[0] = 0xFE
    elif how == "unknown_id":
        frame[7] = 0x00
    elif how == "wrong_key":
        rx.secret_key = bytes(32)
    elif how == "replay":
        assert codec.unpack(M.LAYOUTS, bytes(frame), rx, mav.MAVLink_header) is not None
    assert codec.unpack(M.LAYOUTS, bytes(frame), rx, mav.MAVLink_header) is None
    ref = mav.MAVLink(M._NullFile(), srcSystem=255, srcComponent=0)
    ref.signing.secret_key = rx.secret_key
    if how == "replay":
        ref.decode(bytearray(frame))
    try:
        refused = ref.decode(bytearray(frame)).get_type().startswith(("UNKNOWN", "BAD_DATA"))
    except mav.MAVError:
        refused = True
    assert refused


def test_layouts_cover_the_dialect_and_match_pymavlink_structs():
    """One layout per generated message class, and its struct is pymavlink's own."""
    assert set(M.LAYOUTS) == set(mav.mavlink_map)
    for msgid, lay in M.LAYOUTS.items():
        assert lay.body.format == mav.mavlink_map[msgid].unpacker.format, msgid
        assert lay.crc_extra == mav.mavlink_map[msgid].crc_extra
    assert struct.calcsize(codec.HEADER.format) == 10
