"""The picket MAVLink v2 dialect: generation with mavgen, encoding and robust decoding.

The dialect lives in ``comms/dialect/picket.xml``. On first import it is generated into Python
with pymavlink's ``mavgen`` (wire protocol 2.0) and cached under ``comms/_generated/`` (or the user
cache directory when the package directory is read-only), keyed by a hash of the XML files, so an
edited dialect is regenerated. Generation is atomic (write to a temporary file, then rename), so
many processes starting at once are safe. Nothing here packs bytes by hand.

One Zenoh sample carries a *batch*: one or more whole MAVLink v2 frames, concatenated.
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import importlib.util
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import pymavlink
from pymavlink.generator import mavparse

from comms import codec
from comms.kdf import hkdf_sha256

_DIALECT_DIR = Path(__file__).with_name("dialect")
_XML = _DIALECT_DIR / "picket.xml"
_MODULE_NAME = "picket_mavlink_dialect"

#: A batch larger than this is refused without parsing (hostile input).
MAX_BATCH = 64 * 1024


def _dialect_hash() -> str:
    h = hashlib.sha256()
    for p in sorted(_DIALECT_DIR.glob("*.xml")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    h.update(getattr(pymavlink, "__version__", "?").encode())
    return h.hexdigest()[:16]


def _cache_dirs() -> list[Path]:
    dirs = [Path(__file__).with_name("_generated")]
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    dirs.append(Path(xdg) / "picket")
    dirs.append(Path(tempfile.gettempdir()) / f"picket-{os.getuid()}")
    return dirs


def _generate(target: Path) -> None:
    from pymavlink.generator import mavgen  # noqa: PLC0415 - only when the dialect is not cached yet

    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".gen-", suffix=".py")
    os.close(fd)
    try:
        opts = mavgen.Opts(
            tmp, wire_protocol=mavparse.PROTOCOL_2_0, language="Python3", validate=True
        )
        # mavgen prints progress to stdout; keep our processes' stdout clean.
        saved = sys.stdout
        sys.stdout = open(os.devnull, "w")
        try:
            ok = mavgen.mavgen(opts, [str(_XML)])
        finally:
            sys.stdout.close()
            sys.stdout = saved
        if ok is False:
            raise RuntimeError(f"mavgen failed on {_XML}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _load() -> ModuleType:
    if _MODULE_NAME in sys.modules:
        return sys.modules[_MODULE_NAME]
    name = f"picket_{_dialect_hash()}.py"
    last_err: Exception | None = None
    for d in _cache_dirs():
        path = d / name
        try:
            if not path.exists():
                _generate(path)
            spec = importlib.util.spec_from_file_location(_MODULE_NAME, path)
            assert spec and spec.loader
            mod = importlib.util.module_from_spec(spec)
            sys.modules[_MODULE_NAME] = mod
            spec.loader.exec_module(mod)
            return mod
        except OSError as e:  # read-only directory: try the next one
            sys.modules.pop(_MODULE_NAME, None)
            last_err = e
    raise RuntimeError(f"cannot generate the picket MAVLink dialect: {last_err}")


#: The generated dialect module (``MAVLink``, ``MAVLink_*_message`` classes, enums).
mav: Any = _load()

#: The compiled wire layout of every message of the dialect, by id (comms/codec.py).
LAYOUTS: dict[int, codec.Layout] = codec.build(mav, sorted(_DIALECT_DIR.glob("*.xml")))

#: Message ids of our own dialect, name -> id.
MSG_IDS: dict[str, int] = {
    cls.msgname: cls.id for cls in mav.mavlink_map.values() if cls.id >= 52000
}


class _NullFile:
    def write(self, _b: bytes) -> None:  # pragma: no cover - never used for I/O
        pass


#: Seconds between the Unix epoch and 2015-01-01, the MAVLink 2 signing epoch.
_SIGNING_EPOCH = 1420070400


class SigningClock:
    """One sending node's signing timestamp (10 µs units since 2015-01-01), shared by all of its
    streams so that it never goes back, whichever stream a frame is on."""

    def __init__(self) -> None:
        self.t = int((time.time() - _SIGNING_EPOCH) * 1e5)


#: HKDF salt of the per-key signing secrets (a version label: change it to change every secret).
_KEY_SALT = b"picket/mavlink-key/v1"


@functools.lru_cache(maxsize=4096)
def key_secret(run_key: bytes, keyexpr: str) -> bytes:
    """The 32-byte MAVLink 2 signing secret of frames published on the Zenoh key ``keyexpr``:
    HKDF-SHA256 of the run's key with the key expression as ``info``. A frame signed for one key
    fails the signature check on every other key, so a genuine frame relayed onto another key is
    refused. Cached: a node uses a handful of keys (bounded LRU, hostile keys included)."""
    if len(run_key) != 32:
        raise ValueError(f"the run key must be 32 bytes, not {len(run_key)}")
    return hkdf_sha256(run_key, _KEY_SALT, keyexpr.encode())


def signed_with(frame: bytes | bytearray, secret: bytes) -> bool:
    """Whether the MAVLink 2 signature of the whole signed ``frame`` was made with ``secret``:
    the first 6 bytes of SHA-256(secret + the frame up to its signature), the MAVLink 2 signing
    definition. No timestamp check (that is the stream's business)."""
    return len(frame) > 13 and hmac.compare_digest(
        hashlib.sha256(bytes(secret) + bytes(frame[:-6])).digest()[:6], bytes(frame[-6:]))


def new_signing(key: bytes, link_id: int = 0) -> Any:
    """The signing state of one stream (``link_id`` 0..255) with a 32-byte ``key``.

    MAVLink 2 receivers reject a frame whose 48-bit timestamp is not above the last one seen on
    its stream (link id, system, component). A node publishes on several key expressions, which
    Zenoh does not order among themselves (seen: a frame on a freshly declared key overtaking an
    older one on another key), so each key is its own stream (link id from
    :func:`comms.keys.stream_id` or the order of first use), and a :class:`SigningClock` shared by
    the node's streams keeps every stream's timestamps above anything the node sent before.
    """
    if len(key) != 32:
        raise ValueError(f"MAVLink 2 signing key must be 32 bytes, not {len(key)}")
    s = mav.MAVLinkSigning()
    s.secret_key = bytes(key)
    s.sign_outgoing = True
    s.link_id = int(link_id) & 0xFF
    s.timestamp = int((time.time() - _SIGNING_EPOCH) * 1e5)
    return s


def new_mavlink(sysid: int, compid: int = 1, signing_key: bytes | None = None,
                signing: Any = None) -> Any:
    """A MAVLink v2 endpoint object for one stream. ``sysid`` in 1..255.

    ``signing``: the stream's state from :func:`new_signing`; ``signing_key`` makes one with
    link id 0."""
    if not 1 <= sysid <= 255:
        raise ValueError(f"MAVLink system id out of range: {sysid}")
    m = mav.MAVLink(_NullFile(), srcSystem=sysid, srcComponent=compid)
    m.robust_parsing = True
    if signing is None and signing_key is not None:
        signing = new_signing(signing_key)
    if signing is not None:
        m.signing = signing
    return m


class Encoder:
    """Encodes messages of one stream (one key expression) with its own 8-bit MAVLink sequence.

    ``pack(msg)`` returns the frame bytes and advances the sequence (pymavlink's ``pack`` alone
    does not).
    """

    def __init__(self, sysid: int, compid: int = 1, signing_key: bytes | None = None,
                 signing: Any = None, clock: SigningClock | None = None):
        self._m = new_mavlink(sysid, compid, signing_key, signing)
        self._clock = clock

    @property
    def seq(self) -> int:
        return self._m.seq

    def pack(self, msg: Any) -> bytes:
        sg, clock = self._m.signing, self._clock
        if clock is not None:
            sg.timestamp = max(sg.timestamp, clock.t)
        m = self._m
        frame = codec.pack(LAYOUTS[msg.id], msg, m.seq, m.srcSystem, m.srcComponent, sg)
        if clock is not None:
            clock.t = sg.timestamp
        m.seq = (m.seq + 1) % 256
        return frame

    def batch(self, msgs: list[Any]) -> bytes:
        return b"".join(self.pack(m) for m in msgs)


#: Why a frame failed authentication (MAVLink 2 signing).
AUTH_UNSIGNED, AUTH_BAD_SIGNATURE, AUTH_REPLAY = "unsigned", "bad_signature", "replay"
#: A genuine frame on a key it was not signed for (relayed from another key).
AUTH_WRONG_KEY = "wrong_key"


@dataclass
class DecodeStats:
    """Counters of what a decoder saw. Every input byte string ends in exactly one bucket per frame.

    ``auth_rejected[sysid][reason]``: frames refused by signing, by the system id their header
    claims (not proven: that is the point) and reason (unsigned, bad_signature, replay, wrong_key)."""

    frames_ok: int = 0
    bad_frames: int = 0  # bad CRC, bad magic, truncated, garbage
    unknown_ids: int = 0
    oversize: int = 0  # batches over MAX_BATCH, refused whole
    bad_values: int = 0  # decoded but rejected by a value check (NaN, inf)
    auth_rejected_total: int = 0
    auth_rejected: dict[int, dict[str, int]] = field(default_factory=dict)
    by_reason: dict[str, int] = field(default_factory=dict)

    def count(self, reason: str) -> None:
        self.by_reason[reason] = self.by_reason.get(reason, 0) + 1

    def reject(self, sysid: int, reason: str) -> None:
        self.auth_rejected_total += 1
        d = self.auth_rejected.setdefault(int(sysid), {})
        d[reason] = d.get(reason, 0) + 1
        self.count(reason)

    @property
    def rejected(self) -> int:
        """Every frame or batch refused, whatever the reason."""
        return self.bad_frames + self.unknown_ids + self.oversize + self.bad_values + self.auth_rejected_total


def finite_fields(msg: Any) -> bool:
    """True when every float field of ``msg`` (scalars and arrays) is finite."""
    return LAYOUTS[msg.id].finite(msg)


class Decoder:
    """Stateless-per-batch robust decoder: garbage never raises, it is counted.

    Each call parses one batch from scratch (parser state is reset), so a truncated frame at the
    end of one sample never corrupts the next. With ``signing_key`` every frame must carry a valid
    MAVLink 2 signature with a timestamp above the last one of its stream; unsigned, forged and
    replayed frames are counted per claimed system id (``stats.auth_rejected``) and dropped. A
    message with a NaN or infinite float field is counted (``bad_values``) and dropped.
    """

    def __init__(self, signing_key: bytes | None = None, memo: dict[bytes, list[tuple[Any, bool]]] | None = None,
                 bound: bool = False, origins: Callable[[str, int], Iterable[str]] | None = None):
        """``memo``: a dict shared by the unsigned decoders of one process that all receive the same
        batches (the in-process engine's bus), so each batch is unpacked once; every decoder still
        counts it in its own ``stats``. Ignored when signing (replay state is per receiver).

        ``bound``: ``signing_key`` is the run's key, and each batch must be signed with the secret
        of the Zenoh key it arrived on (:func:`key_secret`; pass it to ``decode``). ``origins(key,
        sysid)``: other keys a frame of that system on ``key`` could have been signed for; a frame
        refused here whose signature holds for one of them is counted ``wrong_key`` (a relay)."""
        self._memo = memo if signing_key is None else None
        self._m = mav.MAVLink(_NullFile(), srcSystem=255, srcComponent=0)
        self._m.robust_parsing = True
        self._sig_reasons: list[str] = []  # why each failed signature check failed, in order
        self._run_key, self._bound, self._origins = signing_key, bound and signing_key is not None, origins
        self._key = ""  # the key of the batch being decoded (bound decoders)
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError(f"MAVLink 2 signing key must be 32 bytes, not {len(signing_key)}")
            self._m.signing.secret_key = bytes(signing_key)
            self._check = self._m.check_signature
            self._m.check_signature = self._checked_signature
        self.signed = signing_key is not None
        self.stats = DecodeStats()

    def _checked_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """pymavlink's check, except that a frame failing it cannot move its stream's timestamp
        (pymavlink stores the timestamp before it checks the signature, so one forged frame with a
        huge timestamp would make every later genuine frame of that stream look like a replay)."""
        sg = self._m.signing
        key = (msgbuf[-13], src_system, src_component)
        had, last, ts0 = key in sg.stream_timestamps, sg.stream_timestamps.get(key), sg.timestamp
        ok = bool(self._check(msgbuf, src_system, src_component))
        if not ok:
            if had:
                sg.stream_timestamps[key] = last
            else:
                sg.stream_timestamps.pop(key, None)
            sg.timestamp = ts0
            self._sig_reasons.append(self._why_refused(msgbuf, src_system))
        return ok

    def _why_refused(self, msgbuf: bytearray, src_system: int) -> str:
        """A refused signed frame: signed with this key's secret (so its timestamp failed: a
        replay), signed for another key of its sender (a relay), or neither (forged)."""
        if signed_with(msgbuf, self._m.signing.secret_key):
            return AUTH_REPLAY
        if self._bound and self._origins is not None:
            for k in self._origins(self._key, src_system):
                if k != self._key and signed_with(msgbuf, key_secret(self._run_key, k)):
                    return AUTH_WRONG_KEY
        return AUTH_BAD_SIGNATURE

    def _reset(self) -> None:
        m = self._m
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = mav.HEADER_LEN_V1 + 2 if hasattr(mav, "HEADER_LEN_V1") else 8
        m.have_prefix_error = False

    def _fast(self, payload: bytes) -> list[Any] | None:
        """:meth:`_split`, then the value check of every message (counted in ``stats``). With a
        memo, a batch another decoder of this process has split already is taken from it."""
        memo = self._memo if type(payload) is bytes else None  # shared with the other decoders
        checked = memo.get(payload) if memo is not None else None
        if checked is None:
            frames = self._split(payload)
            if frames is None:
                return None
            checked = [(msg, finite_fields(msg)) for msg in frames]
            if memo is not None:
                memo[payload] = checked
        return self._counted(checked)

    def _split(self, payload: bytes) -> list[Any] | None:
        """The common case, a batch of whole well-formed MAVLink 2 frames of known ids (and, on a
        signed decoder, valid signatures): split it at the frames' own length bytes and hand each
        frame to the compiled codec (comms/codec.py: its CRC, signature and unpacking), skipping
        the byte-at-a-time parser (docs/performance.md). Anything else — a short or
        garbled batch, an unknown id, a refused signature — returns None with the signing state as
        it was, and the batch goes through the robust parser, which counts it."""
        n = len(payload)
        if n == 0:
            return None
        sg, header = self._m.signing, mav.MAVLink_header
        saved = (dict(sg.stream_timestamps), sg.timestamp) if self.signed else None
        frames: list[Any] = []
        i = 0
        try:
            while i < n:
                if payload[i] != 0xFD or i + 10 > n:
                    raise ValueError
                flen = 12 + payload[i + 1] + (13 if payload[i + 2] & 0x01 else 0)
                if i + flen > n or payload[i + 2] & 0xFE or (self.signed and not payload[i + 2] & 0x01):
                    raise ValueError
                msg = codec.unpack(LAYOUTS, payload[i:i + flen], sg, header)
                if msg is None:
                    raise ValueError
                frames.append(msg)
                i += flen
        except Exception:
            if saved is not None:
                sg.stream_timestamps.clear()
                sg.stream_timestamps.update(saved[0])
                sg.timestamp = saved[1]
            return None
        return frames

    def _value_ok(self, msg: Any) -> bool:
        """Count a decoded message as good, or as a bad value (a NaN or infinite float field)."""
        return bool(self._counted([(msg, finite_fields(msg))]))

    def _counted(self, checked: list[tuple[Any, bool]]) -> list[Any]:
        """The finite messages of (message, finite) pairs; each pair counted in ``stats``."""
        good = [msg for msg, finite in checked if finite]
        st = self.stats
        st.frames_ok += len(good)
        for _ in range(len(checked) - len(good)):
            st.bad_values += 1
            st.count("non_finite")
        return good

    def decode(self, payload: bytes, key: str | None = None) -> list[Any]:
        """Parse one batch that arrived on the Zenoh ``key``; return the good messages. Bad input
        is counted in ``stats``. A bound decoder needs ``key``."""
        st = self.stats
        if self._bound:
            if key is None:
                raise ValueError("a key-bound decoder needs the key each batch arrived on")
            self._key = key
            self._m.signing.secret_key = key_secret(self._run_key, key)
        if len(payload) > MAX_BATCH:
            st.oversize += 1
            st.count("oversize")
            return []
        fast = self._fast(payload)
        if fast is not None:
            return fast
        self._reset()
        self._sig_reasons.clear()
        before = st.rejected
        out: list[Any] = []
        try:
            msgs = self._m.parse_buffer(bytes(payload)) or []
        except Exception as e:  # pymavlink raises on some malformed inputs even when robust
            st.bad_frames += 1
            st.count(type(e).__name__)
            msgs = []
        for msg in msgs:
            t = msg.get_type()
            if t == "BAD_DATA":
                reason = str(getattr(msg, "reason", "bad data") or "bad data")
                if "signature" in reason.lower():
                    data = bytes(getattr(msg, "data", b"") or b"")
                    sysid = data[5] if len(data) > 5 else 0
                    signed = len(data) > 2 and bool(data[2] & 0x01)
                    why = (self._sig_reasons.pop(0) if self._sig_reasons else AUTH_BAD_SIGNATURE) \
                        if signed else AUTH_UNSIGNED
                    st.reject(sysid, why)
                elif "unknown" in reason.lower() and "message" in reason.lower():
                    st.unknown_ids += 1
                    st.count("unknown_id")
                else:
                    st.bad_frames += 1
                    st.count("bad_frame")
                continue
            if t == "UNKNOWN" or msg.get_msgId() < 0:
                st.unknown_ids += 1
                st.count("unknown_id")
                continue
            if self._value_ok(msg):
                out.append(msg)
        # Leftover bytes (a truncated final frame) are bad data too.
        if len(self._m.buf) - self._m.buf_index > 0:
            st.bad_frames += 1
            st.count("truncated")
        if payload and not out and st.rejected == before:
            st.bad_frames += 1  # bytes with no frame in them at all
            st.count("garbage")
        self._reset()
        return out
