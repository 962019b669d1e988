"""``picket radio-study``: does picket's injected loss predict what a real lossy radio does to IGD?
(docs/results/radio.md; needs root: the radio lab, launch_scripts/studies/radiolab.py)

For each loss p and seed, the same scenario (IGD, k = 1: 6 robots, 30 directed radio links) runs
twice from tick MARK on:

- **injected**: the shared plane on loopback, a ``drop`` fault of probability p on every link
  (a Bernoulli draw per frame, a pure function of the seed);
- **real**: the separate radio plane over UDP in the lab, nftables dropping each radio packet
  into each robot with probability p (the kernel's random numbers: not a function of the seed).

Per run: the IGD outcome (detected), the epochs each robot played cooperatively, non-cooperatively
or alone, the mean epochs per period; per real run, each directed link's delivery trace from
``loss_start`` on: its loss rate, its burst lengths and the Gilbert model fitted to it. Rates get
Wilson intervals, means t intervals, real − injected the paired difference by seed.

    picket radio-study [--p 0.1,0.3,0.5] [--seeds 8] [--duration 60] [--out docs/results]
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.studies import radio_report
from launch_scripts.studies.radio_report import MODES
from launch_scripts.studies.radiolab import Lab, reason_unavailable

ROOT = Path(__file__).resolve().parents[2]
MARK = 20  # loss from tick MARK (the marker fault's) on; link statistics from loss_start


def scenario(p: float, real: bool, duration: float, deadline: float, link: str = "udp") -> str:
    """The study's scenario text: igd_k1 for ``duration`` s, the whole mission, a marker at MARK,
    and (injected) the drop fault of p from the marker on, or (real) the radio plane on ``link``."""
    text = (ROOT / "scenarios" / "igd_k1.toml").read_text().replace('name = "igd_k1"', 'name = "radio_study"') \
        .replace("duration = 120.0", f"duration = {duration}")
    text += f"\n[runtime]\nstop_when_done = false\nneighbour_deadline = {deadline}\n"
    if real:
        text += f'radio = "separate"\nradio_link = "{link}"\n'
    text += f'\n[[faults]]\nkind = "drop"\np = 0.0\nstart = {MARK * 0.05}\nend = {MARK * 0.05 + 0.05}\n'
    if not real and p > 0:
        text += f'\n[[faults]]\nkind = "drop"\np = {p}\nstart = {MARK * 0.05}\n'
    return text


def loss_start(run_dir: Path) -> int:
    """The first tick whose statistics count: two after the first batch any robot lost (the rules
    are set a few ms after the marker tick's event; the first loss's own tick is left out, as it
    is chosen by having one)."""
    first = None
    for f in (run_dir / "results").glob("r*.json"):
        for _j, t in json.loads(f.read_text()).get("radio_lost") or []:
            first = int(t) if first is None else min(first, int(t))
    return (MARK if first is None else first) + 2


def link_traces(run_dir: Path, start: int) -> dict[str, list[int]]:
    """Each directed radio link's trace (1 = its batch lost) from tick ``start`` on, read from the
    robots' results (``radio_lost``: [sender, tick])."""
    out = {}
    for f in sorted((run_dir / "results").glob("r*.json")):
        r = json.loads(f.read_text())
        if "radio_lost" not in r:
            continue
        lost = {(j, int(t)) for j, t in r["radio_lost"]}
        senders = sorted({g.stem for g in (run_dir / "results").glob("r*.json")} - {f.stem})
        for j in senders:
            out[f"{j}->{f.stem}"] = [1 if (j, t) in lost else 0 for t in range(start, int(r["ticks"]))]
    return out


def outcome(run_dir: Path) -> dict[str, Any]:
    """One run's row: detected, the shares of the robots' epoch decisions, epochs per period, and
    (a real radio) its losses and late batches."""
    s = json.loads((run_dir / "summary.json").read_text())
    modes = {m: sum(int((a.get("modes") or {}).get(m, 0)) for n, a in s["agents"].items() if n.startswith("r"))
             for m in MODES}
    total = sum(modes.values()) or 1
    radio = s.get("radio") or {}
    return {"digest": s["trajectory_digest"], "ticks": s["ticks"], "wall_s": s["wall_s"],
            "detected": bool(s["igd"]["detected"]), "epochs_per_period": s["igd"]["mean_epochs_per_period"],
            **{f"{m}_share": modes[m] / total for m in MODES},
            "radio_lost": radio.get("lost"), "radio_late": radio.get("late")}


def _run(text: str, seed: int, out: Path) -> Path:
    """An injected run: the shared plane, on loopback."""
    sc = out.with_suffix(".toml")
    sc.write_text(text)
    r = subprocess.run([sys.executable, "-m", "launch_scripts.cli", "run", str(sc), "--seed", str(seed),
                        "--out", str(out), "--no-telemetry", "--run-id", "run"], cwd=ROOT,
                       capture_output=True, text=True, timeout=3600)
    if r.returncode != exits.OK:
        raise RuntimeError(f"{out.name}: {r.stderr.strip()[-400:]}")
    return out / "run"


def _real(lab: Any, text: str, p: float, seed: int, out: Path, link: str = "udp") -> Path:
    """A real-radio run in the lab: the loss rules are set when the marker tick's event appears."""
    sc = out.with_suffix(".toml")
    sc.write_text(text)
    argv = [*lab.exec(lab.hub), sys.executable, "-m", "launch_scripts.cli", "run", str(sc), "--seed", str(seed),
            "--out", str(out), "--no-telemetry", "--run-id", "run", *lab.run_args(link)]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    ev, deadline = out / "run" / "events.jsonl", time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if ev.exists() and f'"tick": {MARK}, "type": "fault_start"' in ev.read_text():
            break
        time.sleep(0.005)
    lab.loss(p)
    _, err = proc.communicate(timeout=3600)
    lab.clear()
    if proc.returncode != exits.OK:
        raise RuntimeError(f"{out.name}: {err.strip()[-400:]}")
    return out / "run"


def _done(d: Path) -> bool:
    """Whether ``d`` holds a finished run (a study run again reuses it: an interrupted study resumes)."""
    try:
        return json.loads((d / "summary.json").read_text()).get("status") == "finished"
    except (OSError, ValueError):
        return False


class _Runs:
    """The study's runs under ``work``, each made once: a finished one is reused; the lab is built
    when the first real run is needed and taken down by ``close``."""

    def __init__(self, work: Path, duration: float, deadline: float):
        self.work, self.duration, self.deadline = work, duration, deadline
        self.lab: Any = None

    def get(self, tag: str, p: float, seed: int, real: bool, link: str = "udp") -> Path:
        d = self.work / tag / "run"
        if _done(d):
            return d
        if d.parent.exists():
            shutil.rmtree(d.parent)
        text = scenario(p, real, self.duration, self.deadline, link)
        if not real:
            return _run(text, seed, self.work / tag)
        if self.lab is None:
            self.lab = Lab(6).up()
        return _real(self.lab, text, p, seed, self.work / tag, link)

    def close(self) -> None:
        if self.lab is not None:
            self.lab.down()


def study(ps: list[float], seeds: int, runs: _Runs) -> tuple[
        list[dict[str, Any]], dict[tuple[float, int], dict[str, list[int]]], dict[str, dict[str, Any]]]:
    """Every (p, seed, arm) row, each real run's link traces, and the transport comparison."""
    rows, traces, transport = [], {}, {}
    for p in ps:
        for seed in range(1, seeds + 1):
            for real in (False, True):
                tag = f"p{p}_s{seed}_{'real' if real else 'injected'}"
                d = runs.get(tag, p, seed, real)
                rows.append({"p": p, "seed": seed, "arm": "real" if real else "injected", **outcome(d)})
                if real:
                    traces[(p, seed)] = link_traces(d, loss_start(d))
                print(f"picket: radio-study: {tag}: {rows[-1]}", file=sys.stderr)
    mid = ps[len(ps) // 2]
    for link in ("tcp", "udp"):  # the transport's difference, one run each at the middle p
        d = runs.get(f"transport_{link}", mid, 1, True, link)
        transport[link] = {"p": mid, **outcome(d), "loss": _pooled(link_traces(d, loss_start(d)))}
    return rows, traces, transport


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="picket radio-study", description=__doc__.split("\n\n")[0])
    ap.add_argument("--p", default="0.1,0.3,0.5", help="loss probabilities")
    ap.add_argument("--seeds", type=int, default=8, help="seeds 1..N per p (the seed varies the intruder's appearance)")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated s per run")
    ap.add_argument("--deadline", type=float, default=0.05, help="runtime.neighbour_deadline, s")
    ap.add_argument("--work", default="/tmp/picket-radio-study",
                    help="where the runs go; the finished ones there are reused (a study resumes)")
    ap.add_argument("--out", default=None, metavar="DIR", help="writes DIR/radio.md and DIR/radio.json")
    a = ap.parse_args(argv)
    why = reason_unavailable()
    if why:
        print(f"picket: radio-study: {why}", file=sys.stderr)
        return exits.BAD_INPUT
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(exits.TERMINATED))  # so that the lab is taken down
    runs = _Runs(Path(a.work), a.duration, a.deadline)
    runs.work.mkdir(parents=True, exist_ok=True)
    try:
        rows, traces, transport = study([float(x) for x in a.p.split(",")], a.seeds, runs)
    finally:
        runs.close()
    data = radio_report.summarise(rows, traces, transport, {**vars(a), "mark": MARK})
    text = radio_report.markdown(data)
    if a.out:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "radio.json").write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
        (out / "radio.md").write_text(text)
    print(text)
    return exits.OK


def _pooled(tr: dict[str, list[int]]) -> float:
    n = sum(len(v) for v in tr.values())
    return sum(sum(v) for v in tr.values()) / n if n else float("nan")
