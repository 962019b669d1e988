"""``picket digests`` (launch_scripts/digests.py) and the software stack every run, sweep and
re-run records (picket/versions.py)."""

import json
import os
import re
import shutil
from pathlib import Path

from conftest import ROOT, SCENARIOS

ONLY = "eps_straight,k1_straight,dropout_eps"  # two short scenarios, one table with rows of real processes
HEX = re.compile(r"^[0-9a-f]{64}$")


def _env(tmp_path: Path) -> dict[str, str]:
    return {**os.environ, "TMPDIR": str(tmp_path)}  # its sweep directories: under the test's (cleaned up)


def test_digests_file_check_tampered_and_jobs(cli, tmp_path):
    """The file's shape; the scenarios' digests are the engine's; ``--check`` of its own file passes
    (exit 0, one summary line); a tampered scenario fails it naming the scenario (exit 1); the file
    is the same with one job and with two."""
    from launch_scripts.run import engine
    from picket.scenarios.load import read, resolve
    from picket.versions import stack

    f1, f2 = tmp_path / "d1" / "digests.json", tmp_path / "d2" / "digests.json"  # --out DIR writes DIR/digests.json
    r = cli.run("digests", "--only", ONLY, "--rows", "1", "--jobs", "2", "--out", str(f2.parent), timeout=180,
                env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    d = json.loads(f2.read_text())
    assert set(d) == {"versions", "scenarios", "rows"} and d["versions"] == stack()
    assert set(d["scenarios"]) == {"eps_straight", "k1_straight"}
    for name, e in d["scenarios"].items():
        assert set(e) == {"digest", "events_digest", "events"} and HEX.match(e["events_digest"])
        p = SCENARIOS / f"{name}.toml"
        ref = engine.run_inprocess(resolve(read(p), None, p.parent))
        assert e["digest"] == ref["digest"] and e["events"] == len(ref["events"])
    [(key, row)] = d["rows"].items()
    assert key.startswith("dropout_eps/dropout_eps-") and set(row) == {"published", "digest", "match"}
    assert row["match"] is True and row["digest"] == row["published"] and HEX.match(row["digest"])

    r = cli.run("digests", "--only", ONLY, "--rows", "1", "--jobs", "1", "--out", str(f1.parent), timeout=180,
                env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    assert f1.read_text() == f2.read_text()

    r = cli.run("digests", "--only", ONLY, "--rows", "1", "--check", str(f1), timeout=180, env=_env(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.splitlines() == [f"2 scenarios and 1 rows against {f1}: 0 differences"]

    d["scenarios"]["k1_straight"]["events_digest"] = "0" * 64
    d["versions"]["numpy"] = "0.0.1"
    (tmp_path / "t.json").write_text(json.dumps(d))
    r = cli.run("digests", "--only", ONLY, "--rows", "1", "--check", str(tmp_path / "t.json"), timeout=180,
                env=_env(tmp_path))
    assert r.returncode == 1, r.stdout + r.stderr
    out = r.stdout.splitlines()
    assert out[0].startswith("note: versions differ: numpy 0.0.1 (saved) vs ")
    assert out[1].startswith("scenario k1_straight: events_digest 000") and len(out) == 3
    assert out[-1].endswith(": 1 differences")


def test_bad_input_is_one_line_and_exit_2(cli, tmp_path):
    """A missing, malformed or foreign --check file, a bad flag, an unknown --only name: one line,
    exit 2, and nothing run."""
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "other.json").write_text(json.dumps({"scenarios": [], "rows": {}}))
    cases = [(["--check", str(tmp_path / "none.json")], "cannot read"), (["--check", str(tmp_path / "bad.json")],
             "is not JSON"), (["--check", str(tmp_path / "other.json")], "is not a digests file"),
             (["--rows", "x"], "--rows"), (["--jobs", "0"], "--jobs >= 1"), (["--frob"], "unrecognized"),
             (["--only", "eps_straight,nope"], "nope"), (["--out", str(tmp_path / "x.json")], "--out")]
    for args, what in cases:
        r = cli.run("digests", *args, timeout=60, env=_env(tmp_path))
        assert r.returncode == 2 and r.stdout == "", (args, r.stdout, r.stderr)
        [line] = r.stderr.splitlines()
        assert line.startswith("picket: error: ") and what in line, (args, line)


def test_sample_is_a_function_of_the_table_and_the_ids():
    from launch_scripts.digests import sample

    ids = [f"t-abcdef12-s{s}" for s in range(50)]
    a = sample("t", ids, 4)
    assert len(a) == 4 and a == sample("t", list(reversed(ids)), 4) and a[:2] == sample("t", ids, 2)
    assert sample("t", ids, 0) == [] and sample("u", ids, 4) != a


def test_check_keeps_known_mismatches_and_flags_new_ones():
    """A row that does not reproduce its published digest fails the check, unless the saved file
    has it not reproducing with the same digest (listed as known); a scenario or row in one file
    only is a difference; other versions are a note, not a difference."""
    from launch_scripts.digests import compare

    def doc(digest, numpy="1"):
        return {"versions": {"numpy": numpy}, "scenarios": {"a": {"digest": "x", "events_digest": "y", "events": 1}},
                "rows": {"t/r": {"published": "p", "digest": digest, "match": digest == "p"}}}

    assert compare(doc("q"), doc("q"), "F")[0] == []
    diffs, known, notes = compare(doc("q", "1"), doc("q", "2"), "F")
    assert diffs == [] and known == ["row t/r: known: does not reproduce its published digest p (gives q, as in F)"]
    assert notes == ["note: versions differ: numpy 1 (saved) vs 2 (here)"]
    diffs, known, _ = compare(doc("p"), doc("q"), "F")
    assert known == [] and diffs == ["row t/r: digest p != q (saved != here); here it does not reproduce its "
                                     "published digest p"]
    assert compare(doc("z"), doc("q"), "F")[0][0].startswith("row t/r: digest z != q")
    assert compare(doc("q"), doc("p"), "F")[0] == ["row t/r: digest q != p (saved != here)"]
    less = doc("p")
    del less["scenarios"]["a"]
    assert compare(less, doc("p"), "F")[0] == ["scenario a: not in F"]
    assert compare(doc("p"), less, "F")[0] == ["scenario a: in F, not run here"]


# --------------------------------------------------------------------------- versions


def test_versions_stack_and_differences():
    from importlib import metadata

    from picket.versions import differences, stack

    s = stack()
    assert list(s) == ["python", "picket", "numpy", "scipy", "pymavlink", "eclipse-zenoh", "rerun-sdk"]
    assert s["numpy"] == metadata.version("numpy") and s["python"].count(".") == 2
    assert differences(s, s) == []
    assert differences({**s, "numpy": "2.3.1"}, {**s, "numpy": "2.3.2"}) == ["numpy 2.3.1 (row) vs 2.3.2 (here)"]
    assert differences({"numpy": "1"}, {}, ("A", "B")) == ["numpy 1 (A) vs (none) (B)"]


def test_summary_and_manifest_record_versions(tmp_path):
    """(a) a run's summary.json, (b) a sweep's manifest.json have ``"versions"``."""
    from launch_scripts.run import engine
    from launch_scripts.sweep.experiment import read_experiment
    from launch_scripts.sweep.runner import prepare
    from picket.versions import stack

    s = engine.run_to_dir(str(SCENARIOS / "eps_straight.toml"), 1, str(tmp_path / "runs"), "x")
    assert s["versions"] == stack()
    assert json.loads((tmp_path / "runs" / "x" / "summary.json").read_text())["versions"] == stack()
    sd = prepare(read_experiment(ROOT / "experiments" / "smoke.toml"), tmp_path / "sw", False, None, ("csv",), None)
    assert json.loads((sd / "manifest.json").read_text())["versions"] == stack()


def test_rerun_and_compare_warn_when_versions_differ(cli, tmp_path):
    """(c) ``picket rerun`` warns when the row's recorded versions are not this stack's, and says
    nothing for a row that records none (an older sweep); ``picket compare`` warns when its two
    sweeps' differ."""
    from launch_scripts.digests import prepare_table, sample, tables
    from launch_scripts.sweep import table as T
    from picket.versions import stack

    t = next(t for t in tables() if t.name == "dropout_eps")
    sd = prepare_table(t, tmp_path)
    [rid] = sample(t.name, [r["run_id"] for r in T.read_rows(sd / "results.csv")], 1)
    man = json.loads((sd / "manifest.json").read_text())
    assert man["versions"] == stack()
    (sd / "manifest.json").write_text(json.dumps({**man, "versions": {**stack(), "numpy": "0.0.1"}}))
    r = cli.run("rerun", str(sd), rid, "--engine", "inprocess", timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stderr.splitlines() == [f"picket: warning: versions differ from the row's: numpy 0.0.1 (row) vs "
                                     f"{stack()['numpy']} (here)"]
    del man["versions"]
    (sd / "manifest.json").write_text(json.dumps(man))
    r = cli.run("rerun", str(sd), rid, "--engine", "inprocess", timeout=120)
    assert r.returncode == 0 and r.stderr == "", r.stdout + r.stderr
    other = tmp_path / "other"
    other.mkdir()
    shutil.copyfile(sd / "results.csv", other / "results.csv")
    r = cli.run("compare", str(sd), str(other), timeout=60)  # neither records versions: nothing said
    assert r.returncode == 0 and r.stderr == "", r.stderr
    (sd / "manifest.json").write_text(json.dumps({**man, "versions": stack()}))
    (other / "manifest.json").write_text(json.dumps({**man, "versions": {**stack(), "scipy": "0.1"}}))
    r = cli.run("compare", str(sd), str(other), timeout=60)
    assert r.returncode == 0 and r.stderr.splitlines() == [
        f"picket: warning: versions differ between the sweeps: scipy {stack()['scipy']} (A) vs 0.1 (B)"], r.stderr
