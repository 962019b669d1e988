"""Seeded randomness as pure functions of (seed, ids...).

Every random choice in picket (start configurations, random-walk intruders, fault decisions) is a
pure function of the run seed and the ids involved, never of timing or call order.
"""

from __future__ import annotations

import hashlib
import struct

import numpy as np

_SCALE = 1.0 / float(1 << 53)

#: What each draw tag (the first id after the seed) samples — the words the reports use to say what
#: the seed varies — and whether it is drawn per tick (at another dt such a draw is another sample:
#: a verdict that moves with dt there is not a time-step effect). A tag not listed here (a
#: plug-in's own) is reported by its name.
DRAWS: dict[str, tuple[str, bool]] = {
    "robots.start": ("robot starts", False),
    "intruder.start": ("intruder start", False),
    "study": ("robot starts (study configurations)", False),
    "random_walk": ("random-walk intruder steps", True),
    "igd.appear": ("intruder appearance time", False),
    "igd.entry": ("random entry point", False),
    "igd.deploy": ("Poisson deployment cells", False),
    "igd.wander": ("deployment wander", False),
    "nav.field": ("random obstacle field", False),
    "nav.noise": ("range-sensor noise", True),
    "nav.obstacle_turn": ("obstacle headings", False),
    "drop": ("fault draws (Bernoulli dropout)", True),
    "ge": ("fault draws (Gilbert–Elliott state)", True),
    "ge-loss": ("fault draws (Gilbert–Elliott loss)", True),
    "latency": ("fault draws (latency jitter)", True),
}

_drawn: set[str] = set()


def _note(parts: tuple[object, ...]) -> None:
    if len(parts) > 1 and isinstance(parts[1], str):
        _drawn.add(parts[1])


def drawn() -> list[str]:
    """The draw tags this process has used since the last :func:`reset_drawn` (sorted)."""
    return sorted(_drawn)


def reset_drawn() -> None:
    _drawn.clear()


def describe(tags: list[str] | set[str]) -> list[str]:
    """The words for draw tags (DRAWS), duplicates merged, in a stable order."""
    out: list[str] = []
    for t in sorted(tags):
        w = DRAWS[t][0] if t in DRAWS else f"plug-in draws ({t!r})"
        if w not in out:
            out.append(w)
    return out


def per_tick(tags: list[str] | set[str]) -> list[str]:
    """The tags among ``tags`` drawn per tick (unknown tags count as per tick: a plug-in's own)."""
    return sorted(t for t in tags if DRAWS.get(t, ("", True))[1])


def _digest(parts: tuple[object, ...]) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for p in parts:
        b = repr(p).encode()
        h.update(struct.pack("<I", len(b)))
        h.update(b)
    return h.digest()


def uniform(*parts: object) -> float:
    """A uniform number in [0, 1) determined only by ``parts`` (ints, strings, floats)."""
    _note(parts)
    v = int.from_bytes(_digest(parts)[:8], "little") >> 11
    return v * _SCALE


def seed_int(*parts: object) -> int:
    """A 63-bit integer seed determined only by ``parts``."""
    _note(parts)
    return int.from_bytes(_digest(parts)[:8], "little") >> 1


def generator(*parts: object) -> np.random.Generator:
    """A numpy Generator seeded only by ``parts``."""
    return np.random.default_rng(seed_int(*parts))
