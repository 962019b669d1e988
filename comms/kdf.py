"""HKDF-SHA256 (RFC 5869), the one key derivation of picket: the MAVLink signing secrets
(comms/mavlink.py) and the Zenoh passwords (comms/access.py) come from the run key through it.
Standard library only, so that deriving a password does not load the MAVLink dialect."""

from __future__ import annotations

import hashlib
import hmac


def hkdf_sha256(ikm: bytes, salt: bytes, info: bytes, length: int = 32) -> bytes:
    """HKDF (RFC 5869) with SHA-256: extract a pseudorandom key from ``ikm`` with ``salt``, expand
    it to ``length`` bytes (<= 8160) bound to ``info``. Exact (stdlib ``hmac``); tested against the
    RFC's test vectors."""
    if not 0 < length <= 255 * 32:
        raise ValueError(f"HKDF-SHA256 length must be 1..8160, not {length}")
    prk = hmac.new(salt or bytes(32), ikm, hashlib.sha256).digest()
    out, block = b"", b""
    for i in range(1, -(-length // 32) + 1):
        block = hmac.new(prk, block + info + bytes([i]), hashlib.sha256).digest()
        out += block
    return out[:length]
