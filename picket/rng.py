"""Seeded randomness as pure functions of (seed, ids...).

Every random choice in picket (start configurations, random-walk intruders, fault decisions) is a
pure function of the run seed and the ids involved, never of timing or call order.
"""

from __future__ import annotations

import hashlib
import struct

import numpy as np

_SCALE = 1.0 / float(1 << 53)


def _digest(parts: tuple) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for p in parts:
        b = repr(p).encode()
        h.update(struct.pack("<I", len(b)))
        h.update(b)
    return h.digest()


def uniform(*parts) -> float:
    """A uniform number in [0, 1) determined only by ``parts`` (ints, strings, floats)."""
    v = int.from_bytes(_digest(parts)[:8], "little") >> 11
    return v * _SCALE


def seed_int(*parts) -> int:
    """A 63-bit integer seed determined only by ``parts``."""
    return int.from_bytes(_digest(parts)[:8], "little") >> 1


def generator(*parts) -> np.random.Generator:
    """A numpy Generator seeded only by ``parts``."""
    return np.random.default_rng(seed_int(*parts))
