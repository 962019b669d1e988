"""Coverage-guided fuzzing of the frame decoder and the link layer with atheris (libFuzzer).

    python tests/comms/fuzz_atheris.py CORPUS_DIR -runs=20000 -seed=1

tests/comms/test_fuzz.py writes a seed corpus of real batches (signed with the run's key, with another
key, unsigned; six message types) and runs this harness as a subprocess. Each input: its first
byte picks a signed or unsigned receiver and the key it arrives on, the rest is the batch. The
harness fails (libFuzzer reports a crash, exit code != 0) when anything raises or when a batch is
not accounted for: every good frame delivered, dropped or held and counted, or the batch counted as
bad, unauthentic, from an unknown sender or on a key its sender does not own. (That nothing unsigned
or forged reaches a signed receiver is checked by the hypothesis test, which knows how each input
was made.)
"""

from __future__ import annotations

import sys

import atheris

with atheris.instrument_imports():
    from comms.link import Link, MemoryBus, MemoryTransport
    from picket import nodes

TABLE = nodes.sysid_table(5, 1)
KEY = bytes(range(32))
TOPICS = ["picket/t/nbr/idx/2", "picket/t/nbr/idx/3", "picket/t/nbr/idx/1", "picket/t/cmd/r2"]


class Unaccounted(AssertionError):
    pass


def one_input(data: bytes) -> None:
    if not data:
        return
    head, payload = data[0], data[1:]
    signed = bool(head & 1)
    bus = MemoryBus()
    rx = Link(MemoryTransport(bus), "r1", 2, TABLE, signing_key=KEY if signed else None)
    rx.subscribe("picket/t/nbr/idx/*", faulty=True)
    rx.subscribe("picket/t/cmd/*", faulty=False)
    bus.publish(TOPICS[(head >> 1) % len(TOPICS)], payload)
    arrivals = []
    while (a := rx.recv(0.0)) is not None:
        arrivals.append(a)
    arrivals += rx.advance(1 << 30, (0.0, 0.0))
    st = rx.decode_stats
    accounted = sum(len(a.delivered) + a.dropped + a.held for a in arrivals)
    outside = rx.unknown_sender + sum(rx.wrong_key.values())
    if payload and st.frames_ok + st.rejected == 0:
        raise Unaccounted("a batch in no bucket")
    if outside and accounted:
        raise Unaccounted("a frame from outside reached the node")
    if not outside and accounted != st.frames_ok:
        raise Unaccounted(f"{st.frames_ok} good frames, {accounted} accounted for")


if __name__ == "__main__":
    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()
