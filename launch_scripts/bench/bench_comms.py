"""The comms floor (a benchmark, the first figure of `picket bench`): what one hop and one frame cost.

    picket bench-comms [--pings 2000] [--frames 20000] [--out DIR]

- Zenoh round trip between two processes: this process hosts a router on a free loopback port
  (as the launcher does), a second process (this module with ``--pong``) connects as a client,
  and each ping — one signed NEIGHBOUR_STATE batch — is answered with the same bytes. Both ends
  publish from their main thread (never inside a Zenoh callback). p50 / p90 / p99 / max, µs.
- MAVLink encode and decode (our dialect, through ``Encoder``/``Decoder``): µs per frame for a
  NEIGHBOUR_STATE, unsigned and signed; and one frame's pack and unpack, pymavlink's against the
  compiled codec's (comms/codec.py), best of 5.

Prints both; with ``--out DIR`` also writes them as JSON to ``DIR/bench_comms.json`` (``DIR``
created if missing).
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import statistics
import subprocess
import sys
import time
import timeit
from typing import Any

from comms import codec
from comms import mavlink as M
from comms.link import ZenohTransport
from comms.mavlink import mav
from comms.session import ZenohEndpoints, open_session
from launch_scripts import exits
from launch_scripts.run.outdir import help_text, out_file
from launch_scripts.run.router import free_port
from picket.proc import end_group

PING, PONG = "picket/bench/ping", "picket/bench/pong"
#: the file ``--out DIR`` writes: DIR/bench_comms.json
OUT_NAME = "bench_comms.json"


def _frame_costs(n: int) -> dict[str, float]:
    key = bytes(range(32))
    out: dict[str, float] = {}
    for name, enc, dec in (("unsigned", M.Encoder(2), M.Decoder()),
                           ("signed", M.Encoder(2, signing=M.new_signing(key), clock=M.SigningClock()),
                            M.Decoder(key))):
        msg = mav.MAVLink_neighbour_state_message(1, 1, 0, 1.5, 2.5, -3.5, 0.25, 0.5)
        t0 = time.perf_counter()
        frames = [enc.pack(msg) for _ in range(n)]
        t1 = time.perf_counter()
        for f in frames:
            dec.decode(f)
        t2 = time.perf_counter()
        assert dec.stats.frames_ok == n, dec.stats
        out[f"encode_{name}_us"] = 1e6 * (t1 - t0) / n
        out[f"decode_{name}_us"] = 1e6 * (t2 - t1) / n
        out[f"frame_{name}_bytes"] = len(frames[0])
    return out


def codec_against_pymavlink(n: int = 20000, repeat: int = 5) -> dict[str, float]:
    """µs per NEIGHBOUR_STATE frame, best of ``repeat`` × ``n`` calls in this process: pymavlink's
    ``MAVLink_message.pack`` / ``MAVLink.decode`` against the compiled codec's ``pack`` / ``unpack``
    (comms/codec.py), unsigned and signed (the receiver's replay state cleared before each call)."""
    key = bytes(range(32))
    msg = mav.MAVLink_neighbour_state_message(1, 1, 0, 1.5, 2.5, -3.5, 0.25, 0.5)
    lay = M.LAYOUTS[msg.id]
    out: dict[str, float] = {}
    for name, k in (("unsigned", None), ("signed", key)):
        ref = mav.MAVLink(M._NullFile(), srcSystem=2, srcComponent=1)
        ref.signing = M.new_signing(key) if k else ref.signing
        sg = M.new_signing(key) if k else mav.MAVLinkSigning()
        frame = bytes(msg.pack(ref))
        rx = mav.MAVLink(M._NullFile(), srcSystem=255, srcComponent=0)
        rx.signing.secret_key = k
        mine = mav.MAVLinkSigning()
        mine.secret_key = k

        def best(f: Any) -> float:
            return round(min(timeit.repeat(f, number=n, repeat=repeat)) / n * 1e6, 3)
        out[f"pymavlink_encode_{name}_us"] = best(lambda: msg.pack(ref))  # noqa: B023 - timed at once, in this iteration
        out[f"codec_encode_{name}_us"] = best(lambda: codec.pack(lay, msg, 0, 2, 1, sg))  # noqa: B023 - timed at once, in this iteration
        out[f"pymavlink_decode_{name}_us"] = best(lambda: (rx.signing.stream_timestamps.clear(),  # noqa: B023 - timed at once, in this iteration
                                                           rx.decode(bytearray(frame))))  # noqa: B023 - timed at once, in this iteration
        out[f"codec_decode_{name}_us"] = best(lambda: (mine.stream_timestamps.clear(),  # noqa: B023 - timed at once, in this iteration
                                                       codec.unpack(M.LAYOUTS, frame, mine, mav.MAVLink_header)))  # noqa: B023 - timed at once, in this iteration
    return out


def _pong(endpoint: str) -> int:
    q: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    with open_session(ZenohEndpoints(connect=(endpoint,), mode="client")) as s:
        tr = ZenohTransport(s)
        tr.subscribe(PING, lambda _k, p: q.put(p))
        tr.publish(PONG, b"ready")
        while True:
            p = q.get()
            if p == b"stop":
                break
            tr.publish(PONG, p)
        tr.close()
    return exits.OK


def _rtt(pings: int) -> dict[str, Any]:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    q: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    enc = M.Encoder(2, signing=M.new_signing(bytes(range(32))), clock=M.SigningClock())
    payload = enc.pack(mav.MAVLink_neighbour_state_message(1, 1, 0, 1.5, 2.5, -3.5, 0.25, 0.5))
    with open_session(ZenohEndpoints(listen=(ep,), mode="router")) as s:
        tr = ZenohTransport(s)
        tr.subscribe(PONG, lambda _k, p: q.put(p))
        child = subprocess.Popen([sys.executable, "-m", "launch_scripts.bench.bench_comms", "--pong", ep],
                                 stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            deadline = time.monotonic() + 30
            while True:  # until the pong side is up: it says ready, then answers pings
                try:
                    if q.get(timeout=0.1) == b"ready":
                        break
                except queue.Empty:
                    pass
                if time.monotonic() > deadline or child.poll() is not None:
                    raise RuntimeError("the pong process did not come up")
            for _ in range(50):  # warm-up
                tr.publish(PING, payload)
                q.get(timeout=5)
            rtts = []
            for _ in range(pings):
                t0 = time.perf_counter()
                tr.publish(PING, payload)
                q.get(timeout=5)
                rtts.append(1e6 * (time.perf_counter() - t0))
            tr.publish(PING, b"stop")
            child.wait(10)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait(5)
            end_group(child.pid)
            tr.close()
    rtts.sort()

    def pct(p: float) -> float:
        return rtts[min(len(rtts) - 1, int(p * len(rtts)))]

    return {"pings": pings, "payload_bytes": len(payload), "rtt_p50_us": pct(0.5), "rtt_p90_us": pct(0.9),
            "rtt_p99_us": pct(0.99), "rtt_max_us": rtts[-1], "rtt_mean_us": statistics.fmean(rtts)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="picket bench-comms", description=__doc__.split("\n\n")[0])
    ap.add_argument("--pings", type=int, default=2000)
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--out", metavar="DIR", default=None, help=help_text(OUT_NAME))
    ap.add_argument("--pong", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.pong:
        return _pong(a.pong)
    out = out_file(a.out, OUT_NAME)
    res = {"benchmark": "comms_floor", "cpus": os.cpu_count(), **_rtt(a.pings), **_frame_costs(a.frames),
           **codec_against_pymavlink(a.frames)}
    print(f"Zenoh round trip, 2 processes via a loopback router, {res['payload_bytes']}-byte signed frame, "
          f"{res['pings']} pings: p50 {res['rtt_p50_us']:.0f} µs, p90 {res['rtt_p90_us']:.0f} µs, "
          f"p99 {res['rtt_p99_us']:.0f} µs, max {res['rtt_max_us']:.0f} µs")
    for k in ("unsigned", "signed"):
        print(f"MAVLink NEIGHBOUR_STATE {k} ({res[f'frame_{k}_bytes']} B): encode {res[f'encode_{k}_us']:.1f} µs, "
              f"decode {res[f'decode_{k}_us']:.1f} µs; one frame, pymavlink → codec: encode "
              f"{res[f'pymavlink_encode_{k}_us']:.2f} → {res[f'codec_encode_{k}_us']:.2f} µs, decode "
              f"{res[f'pymavlink_decode_{k}_us']:.2f} → {res[f'codec_decode_{k}_us']:.2f} µs")
    if out is not None:
        out.write_text(json.dumps(res, indent=1))
    return exits.OK


if __name__ == "__main__":
    sys.exit(main())
