"""The compiled MAVLink v2 codec of the picket dialect: one ``struct`` layout per message.

Each layout is built once, at import, from the dialect XML as pymavlink's own parser
(``mavparse``) reads it: the message id, the CRC extra, the fields in wire order with their
types and array lengths. Nothing is hand-packed: a frame is the layout's ``struct`` over the
message's fields, trailing zeros cut, the v2 header, CRC-16/MCRF4XX (``fastcrc``) and, on a
signed stream, the MAVLink 2 signature (SHA-256 with ``hashlib``).

What it must equal, and where that is checked: :func:`pack` gives pymavlink's bytes, and
:func:`unpack` pymavlink's message object (same class, same fields, same header), for every
message of the dialect, signed and unsigned (tests/comms/test_codec.py, a property test). Decoded
messages are pymavlink's own classes, so every reader of a message is unchanged.

Why custom code and not pymavlink's ``pack``/``decode``: they build a header object, several
``bytearray`` copies and the message through its constructor for every frame; this path does
one ``struct`` call each way. Measured in docs/performance.md (µs per frame, both ways).
:func:`unpack` is a fast path only: any frame it does not accept whole (bad CRC, unknown id,
refused signature) returns None, and the caller's robust parser (comms/mavlink.py) counts it.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Callable
from dataclasses import dataclass
from math import isfinite
from operator import attrgetter, itemgetter
from pathlib import Path
from typing import Any

from fastcrc.crc16 import mcrf4xx
from pymavlink.generator import mavparse

#: MAVLink v2 header: magic, payload length, incompat flags, compat flags, seq, system,
#: component, message id (low 16 bits, high 8 bits).
HEADER = struct.Struct("<BBBBBBBHB")
MAGIC_V2 = 0xFD
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13  # link id (1) + timestamp (6) + signature (6)
#: A new signed stream may start at most this far (10 µs units: one minute) behind our clock.
NEW_STREAM_SLACK = 6000 * 1000

_TYPE_CODE = {"float": "f", "double": "d", "char": "s", "int8_t": "b", "uint8_t": "B",
              "uint8_t_mavlink_version": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i",
              "uint32_t": "I", "int64_t": "q", "uint64_t": "Q"}
_U16, _TS = struct.Struct("<H"), struct.Struct("<BQ")


@dataclass(frozen=True)
class Layout:
    """One message's wire layout. ``body``: the payload's struct (wire order, full length);
    ``values(msg)``: the struct's arguments from a message; ``fields(t)``: the unpacked tuple
    to the message's fields in XML order (arrays as lists, strings with their NULs cut)."""

    cls: type
    msgid: int
    crc_extra: int
    body: struct.Struct
    values: Callable[[Any], tuple[Any, ...]]
    fields: Callable[[tuple[Any, ...]], list[Any]]
    #: whether every float field of a message (scalars and arrays) is finite
    finite: Callable[[Any], bool]


def _wire(xml_paths: list[Path]) -> dict[int, Any]:
    """Every message of the dialect files, by id, as pymavlink's parser reads it (v2)."""
    out: dict[int, Any] = {}
    for p in xml_paths:
        for m in mavparse.MAVXML(str(p), mavparse.PROTOCOL_2_0).message:
            out[m.id] = m
    return out


def _values(wire: Any) -> Callable[[Any], tuple[Any, ...]]:
    """The struct arguments of a message in wire order: scalars as they are, numeric arrays
    spread, char arrays as their raw bytes (pymavlink keeps those in ``_<name>_raw``)."""
    names, spread = [], []
    for f in wire.ordered_fields:
        char = f.type == "char" and f.array_length
        names.append(f"_{f.name}_raw" if char else f.name)
        spread.append(bool(f.array_length) and not char)
    get = attrgetter(*names)
    if not any(spread):
        return (lambda msg: (get(msg),)) if len(names) == 1 else get
    flags = tuple(spread)

    def values(msg: Any) -> tuple[Any, ...]:
        got = get(msg) if len(names) > 1 else (get(msg),)
        out: list[Any] = []
        for v, s in zip(got, flags):
            if s:
                out.extend(v)
            else:
                out.append(v)
        return tuple(out)
    return values


def _fields(wire: Any) -> Callable[[tuple[Any, ...]], list[Any]]:
    """The unpacked wire tuple to the fields in XML order."""
    slot, at = {}, 0
    for f in wire.ordered_fields:
        char = f.type == "char" and f.array_length
        n = 1 if char or not f.array_length else f.array_length
        slot[f.name] = (at, n, bool(char))
        at += n
    order = [slot[f.name] for f in wire.fields]
    if all(n == 1 and not c for _, n, c in order):
        idx = [a for a, _, _ in order]
        pick = itemgetter(*idx)
        return (lambda t: [t[idx[0]]]) if len(idx) == 1 else (lambda t: list(pick(t)))

    def fields(t: tuple[Any, ...]) -> list[Any]:
        return [t[a].rstrip(b"\x00") if c else (list(t[a:a + n]) if n > 1 else t[a])
                for a, n, c in order]
    return fields


def _finite(wire: Any) -> Callable[[Any], bool]:
    """A check that every float field (scalars and arrays) of a message is finite."""
    floats = [f for f in wire.fields if f.type in ("float", "double")]
    scalars = [f.name for f in floats if not f.array_length]
    arrays = [f.name for f in floats if f.array_length]
    if not floats:
        return lambda msg: True
    if len(scalars) == 1 and not arrays:
        name = scalars[0]
        return lambda msg: isfinite(getattr(msg, name))
    get = attrgetter(*scalars) if len(scalars) > 1 else (lambda msg: (getattr(msg, scalars[0]),) if scalars else ())

    def finite(msg: Any) -> bool:
        return all(map(isfinite, get(msg))) and all(all(map(isfinite, getattr(msg, a))) for a in arrays)
    return finite


def _format(wire: Any) -> str:
    return "<" + "".join(f"{f.array_length or ''}{_TYPE_CODE[f.type]}" for f in wire.ordered_fields)


def build(mav: Any, xml_paths: list[Path]) -> dict[int, Layout]:
    """The layout of every message class of the generated dialect module ``mav``, by id."""
    wire = _wire(xml_paths)
    out: dict[int, Layout] = {}
    for msgid, cls in mav.mavlink_map.items():
        w = wire[msgid]
        out[msgid] = Layout(cls, msgid, int(w.crc_extra), struct.Struct(_format(w)), _values(w), _fields(w),
                            _finite(w))
    return out


def pack(layout: Layout, msg: Any, seq: int, sysid: int, compid: int, signing: Any) -> bytes:
    """One frame of ``msg`` (MAVLink v2, protocol as pymavlink's ``MAVLink_message.pack``).
    ``signing``: the stream's pymavlink ``MAVLinkSigning``; its timestamp advances by one for
    a signed frame."""
    payload = layout.body.pack(*layout.values(msg))
    plen = max(1, len(payload.rstrip(b"\x00")))
    signed = bool(signing.sign_outgoing)
    msgid = layout.msgid
    head = HEADER.pack(MAGIC_V2, plen, IFLAG_SIGNED if signed else 0, 0, seq, sysid, compid,
                       msgid & 0xFFFF, msgid >> 16) + payload[:plen]
    crc = mcrf4xx(bytes((layout.crc_extra,)), mcrf4xx(head[1:]))
    frame = head + _U16.pack(crc)
    if signed:
        frame += _TS.pack(signing.link_id, signing.timestamp)[:7]
        frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
        signing.timestamp += 1
    return frame


def _signature_ok(frame: bytes, sysid: int, compid: int, signing: Any) -> bool:
    """pymavlink's ``check_signature``, on a success only: the timestamp above the stream's last
    (or, for a new stream, at most a minute behind our clock), then the signature. Moves the
    stream's timestamp and our clock as pymavlink does; the caller restores both on False."""
    ts = int.from_bytes(frame[-12:-6], "little")
    key = (frame[-13], sysid, compid)
    last = signing.stream_timestamps.get(key)
    if (ts <= last) if last is not None else (ts + NEW_STREAM_SLACK < signing.timestamp):
        return False
    signing.stream_timestamps[key] = ts
    if hashlib.sha256(signing.secret_key + frame[:-6]).digest()[:6] != frame[-6:]:
        return False
    if ts > signing.timestamp:
        signing.timestamp = ts
    return True


def unpack(layouts: dict[int, Layout], frame: bytes, signing: Any, header_cls: type) -> Any:
    """One whole frame to its pymavlink message (as ``MAVLink.decode`` builds it), or None when
    this fast path does not take it: not v2, a length that disagrees, an unknown id, a bad CRC,
    an unsigned frame where a key is set, or a refused signature. ``signing``: the receiver's
    ``MAVLinkSigning`` (a key, or None: signatures not checked); ``header_cls``: pymavlink's
    ``MAVLink_header``."""
    if len(frame) < 12:
        return None
    magic, mlen, incompat, compat, seq, sysid, compid, lo, hi = HEADER.unpack_from(frame)
    siglen = SIGNATURE_LEN if incompat & IFLAG_SIGNED else 0
    layout = layouts.get(lo | (hi << 16))
    if magic != MAGIC_V2 or layout is None or mlen != len(frame) - 12 - siglen:
        return None
    end = 10 + mlen
    if _U16.unpack_from(frame, end)[0] != mcrf4xx(bytes((layout.crc_extra,)), mcrf4xx(frame[1:end])):
        return None
    if siglen:
        signing.sig_count += 1
    sig_ok = False
    if signing.secret_key is not None:
        if not siglen or not _signature_ok(frame, sysid, compid, signing):
            return None
        signing.goodsig_count += 1
        sig_ok = True
    size = layout.body.size
    body = frame[10:end]
    values = layout.fields(layout.body.unpack(body[:size] if mlen >= size else body + bytes(size - mlen)))
    m = layout.cls(*values)  # the constructor: faster than filling __dict__ (3.11 inline values)
    m._signed = sig_ok
    m._link_id = frame[-13] if sig_ok else None
    buf = bytearray(frame)
    m._msgbuf = buf
    m._payload = buf[6:len(buf) - 2 - siglen]
    m._crc = _U16.unpack_from(frame, end)[0]
    m._header = header_cls(layout.msgid, incompat, compat, mlen, seq, sysid, compid)
    return m
