"""The siege-ring laws of thesis Ch. 5–6 as pure functions (picket/siege.py for the geometry).

Robot i knows its own global coordinate s_i, those of its neighbours on its half, and every
intruder's position (from the world's sensing). On its half it is a Ch. 3 robot: it moves at
V_R towards the more dangerous of its half-cells. ``s2_sign``:

- ``physical`` (default): on both halves u > 0 moves towards the "+" half-cell (anticlockwise).
  The flipped signs of (5.21)/(6.27) are then the thesis's velocity on S2 being measured from P1
  (c(P1) = 0, c(P2) = L "in either side"), i.e. clockwise: the same motion.
- ``literal``: (5.21)/(6.27) applied to the half coordinate σ (from P2) the Ĥ numbers are
  written in — every S2 robot moves away from its more dangerous half-cell. Kept as an ablation.

Commands are returned as ṡ (m/s) in the global anticlockwise coordinate.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from agents.intercept.laws import LawOutput, _bang
from picket.siege import ETA_MODES, Mode, Ring, eta, h_numbers, half_cell_ends


@dataclass(frozen=True)
class SiegeInput:
    """What robot i knows at one tick.

    i: global index (1-based); n: team size; m1: robots on S1 (1..m1); c: global coordinates (m)
    it knows, keyed by index (own and same-half neighbours); x: intruders (m, 2) m (those seen);
    v_r, v_i: speed bounds (m/s); mode: the intruders' distance g, one of picket.siege.ETA_MODES
    (η of (6.9) ``thesis``, min_k α_k ``nearest``, (6.9) with ψ_k ≡ 1/2 ``half``);
    d_r: D_R of (6.7) (m); sup_step: sampling of the general law's sup (m)."""

    i: int
    n: int
    m1: int
    c: Mapping[int, float]
    x: tuple[tuple[float, float], ...]
    v_r: float
    v_i: float
    mode: Mode = "thesis"
    d_r: float = 20.0
    s2_sign: Literal["physical", "literal"] = "physical"
    sup_step: float = 0.02

    def __post_init__(self) -> None:
        if self.mode not in ETA_MODES:
            raise ValueError(f"unknown eta mode {self.mode!r} (one of {list(ETA_MODES)})")


def _half(inp: SiegeInput, ring: Ring) -> tuple[int, list[float], int]:
    """(half, the half's known robot coordinates in the half coordinate, own 0-based index)."""
    h = 1 if inp.i <= inp.m1 else 2
    lo, hi = (1, inp.m1) if h == 1 else (inp.m1 + 1, inp.n)
    ids = [j for j in (inp.i - 1, inp.i, inp.i + 1) if lo <= j <= hi and j in inp.c]
    off = 0.0 if h == 1 else ring.L
    cs = [inp.c[j] - off for j in ids]
    return h, cs, ids.index(inp.i)


def _command(inp: SiegeInput, h: int, m_minus: float, m_plus: float) -> float:
    u = _bang(m_minus, m_plus, inp.v_r)  # (5.9)/(5.20)/(6.13)/(6.26): towards the "+" cell when it is worse
    if h == 2 and inp.s2_sign == "literal":
        u = -u  # (5.21)/(6.27) read on the half coordinate σ
    return u


def siege_simplified(inp: SiegeInput, ring: Ring) -> LawOutput:
    """The simplified law under V_I ≥ V_R (Assumption 5.1/6.1): points D_i^± (5.16)–(5.17)/
    (6.21)–(6.22), numbers H_i^±, Ĥ_i^± (5.18)–(5.19)/(6.23)–(6.24), commands (5.20)–(5.21)/
    (6.26)–(6.27). With one intruder and ``mode = "nearest"`` it is the ε-law (3.13)–(3.15) on
    the robot's half. m_minus/m_plus: H^∓; s_minus/s_plus: D^∓ in global coordinates."""
    h, cs, k = _half(inp, ring)
    x = np.asarray(inp.x, float).reshape(-1, 2)
    if not len(x):
        return LawOutput(0.0, math.nan, math.nan, math.nan, math.nan)
    hm, hp, dm, dp = h_numbers(ring, h, cs, k, x, inp.v_r / inp.v_i, inp.mode, inp.d_r)
    off = 0.0 if h == 1 else ring.L
    return LawOutput(_command(inp, h, hm, hp), hm, hp, dm + off, dp + off)


def siege_general(inp: SiegeInput, ring: Ring) -> LawOutput:
    """The general law (5.8)–(5.9)/(6.12)–(6.13): M_i^± as the sup over each half-cell of
    ξ(P) − g(P)·V_R/V_I (g = α for one intruder, η for several), sampled at ``sup_step``."""
    h, cs, k = _half(inp, ring)
    x = np.asarray(inp.x, float).reshape(-1, 2)
    if not len(x):
        return LawOutput(0.0, math.nan, math.nan, math.nan, math.nan)
    arc = ring.half(h)
    dm, dp = half_cell_ends(cs, k, arc.length)
    ci, r = cs[k], inp.v_r / inp.v_i
    out = []
    for lo, hi in ((dm, ci), (ci, dp)):
        m = max(2, int(math.ceil((hi - lo) / inp.sup_step)) + 1) if hi > lo else 1
        s = np.linspace(lo, hi, m)
        f = np.abs(ci - s) - r * eta(x, arc.point(s), inp.mode, inp.d_r)
        j = int(np.argmax(f))
        out.append((float(f[j]), float(s[j])))
    (mm, sm), (mp, sp) = out
    off = 0.0 if h == 1 else ring.L
    return LawOutput(_command(inp, h, mm, mp), mm, mp, sm + off, sp + off)
