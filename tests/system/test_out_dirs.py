"""``--out DIR`` is the parent directory for outputs in every command: bench, soak, bench-comms,
nav-tables and the studies write DIR/<fixed name>, and a file-looking --out is a one-line usage
error (exit 2) before any work. Fast: the measuring functions are replaced by stubs."""

from __future__ import annotations

import json

import pytest

from launch_scripts.bench import bench, bench_comms, soak
from launch_scripts.run import outdir
from launch_scripts.studies import nav_tables, studies

FAKE = {"fake": 1}


def _no_work(*a, **kw):
    raise AssertionError("the command did work before checking --out")


def _soak_result(out):
    return {"ticks": 1, "robots": 1, "status": "finished", "wall_s": 0.0, "tick_rate_hz": 1.0, "samples": 0,
            "sample_period_s": 1.0, "per_process": {}, "total_growth": None, "total_start_kib": None,
            "total_end_kib": None, "target_met": False, "out": out}


def _comms_result(n):
    return {"pings": n, "payload_bytes": 1, **{f"rtt_{p}_us": 1.0 for p in ("p50", "p90", "p99", "max")}}


def _frames_result(n):
    return {f"{m}_{k}_{u}": 1.0 for k in ("unsigned", "signed") for m, u in (("frame", "bytes"), ("encode", "us"),
                                                                          ("decode", "us"))}


def test_out_file_resolves_a_directory_and_creates_it(tmp_path):
    d = tmp_path / "a" / "b"
    assert outdir.out_file(d, "x.json") == d / "x.json" and d.is_dir()
    assert outdir.out_file(str(tmp_path / "runs.v2"), "x.json") == tmp_path / "runs.v2" / "x.json"
    assert outdir.out_file(None, "x.json") is None


@pytest.mark.parametrize("bad", ["bench.json", "tables.MD", "existing_file"])
def test_out_file_rejects_a_file_path(tmp_path, capsys, bad):
    (tmp_path / "existing_file").write_text("")
    with pytest.raises(SystemExit) as e:
        outdir.out_file(tmp_path / bad, "bench.json")
    assert e.value.code == 2
    assert capsys.readouterr().err.splitlines() == [
        f"picket: error: --out is the parent directory for outputs (got {tmp_path / bad}); "
        "the file is written as DIR/bench.json"]
    assert not (tmp_path / bad).is_dir()


def test_bench_writes_dir_bench_json(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "bench", lambda *a, **kw: FAKE)
    monkeypatch.setattr(bench, "print_table", lambda res, *a, **kw: None)
    assert bench.main(["--out", str(tmp_path / "res")]) == 0
    assert json.loads((tmp_path / "res" / "bench.json").read_text()) == FAKE


def test_soak_writes_dir_soak_json(tmp_path, monkeypatch):
    seen = []
    monkeypatch.setattr(soak, "soak", lambda ticks, robots, tel, out, period: seen.append(out) or _soak_result(out))
    assert soak.main(["--out", str(tmp_path)]) == 0 and soak.main([]) == 0
    assert seen == [tmp_path / "soak.json", None]


def test_bench_comms_writes_dir_bench_comms_json(tmp_path, monkeypatch):
    monkeypatch.setattr(bench_comms, "_rtt", _comms_result)
    monkeypatch.setattr(bench_comms, "_frame_costs", _frames_result)
    monkeypatch.setattr(bench_comms, "codec_against_pymavlink", lambda n: {
        f"{lib}_{op}_{k}_us": 1.0 for lib in ("pymavlink", "codec") for op in ("encode", "decode")
        for k in ("unsigned", "signed")})
    assert bench_comms.main(["--pings", "3", "--out", str(tmp_path / "c")]) == 0
    assert json.loads((tmp_path / "c" / "bench_comms.json").read_text())["pings"] == 3


def test_nav_tables_writes_dir_obstacles_tables_md_or_stdout(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(nav_tables, "render", lambda factors: ("# tables\n", 0.1))
    assert nav_tables.main(["--out", str(tmp_path), "--dt-factors", ""]) == 0
    assert (tmp_path / "obstacles_tables.md").read_text().startswith("# tables")
    assert nav_tables.main(["--dt-factors", ""]) == 0  # no --out: stdout, as before
    assert capsys.readouterr().out.startswith("# tables")


def test_studies_write_dir_name_default_docs_results(tmp_path, monkeypatch):
    monkeypatch.setattr(studies, "intercept_study", lambda *a, **kw: {"study": "intercept"})
    monkeypatch.setattr(studies, "dropout_study", lambda *a, **kw: {"study": "dropout"})
    monkeypatch.setattr(studies, "igd_table", lambda *a, **kw: {"study": "igd"})
    monkeypatch.chdir(tmp_path)
    assert studies.main(["intercept"]) == 0  # default DIR: docs/results (relative to the working directory)
    assert json.loads((tmp_path / "docs/results/intercept.json").read_text()) == {"study": "intercept"}
    for study, name in (("intercept", "intercept.json"), ("dropout", "dropout_inprocess.json"),
                        ("igd", "igd_inprocess.json")):
        assert studies.main([study, "--out", str(tmp_path / "o")]) == 0
        assert json.loads((tmp_path / "o" / name).read_text()) == {"study": study}
    monkeypatch.setattr(studies, "intercept_study", _no_work)
    assert studies.main(["intercept", "--from-json", "--out", str(tmp_path / "o")]) == 0  # reads DIR/intercept.json


@pytest.mark.parametrize("mod, work, argv, name", [
    (bench, "bench", [], "bench.json"),
    (soak, "soak", [], "soak.json"),
    (bench_comms, "_rtt", [], "bench_comms.json"),
    (nav_tables, "render", [], "obstacles_tables.md"),
    (studies, "intercept_study", ["intercept"], "intercept.json"),
    (studies, "dropout_study", ["dropout"], "dropout_inprocess.json"),
    (studies, "igd_table", ["igd"], "igd_inprocess.json"),
], ids=["bench", "soak", "bench-comms", "nav-tables", "intercept", "dropout", "igd"])
def test_every_command_rejects_a_file_out_before_working(tmp_path, monkeypatch, capsys, mod, work, argv, name):
    monkeypatch.setattr(mod, work, _no_work)
    bad = tmp_path / "results" / "out.json"
    with pytest.raises(SystemExit) as e:
        mod.main(argv + ["--out", str(bad)])
    assert e.value.code == 2
    assert capsys.readouterr().err.splitlines() == [
        f"picket: error: --out is the parent directory for outputs (got {bad}); the file is written as DIR/{name}"]
    assert not bad.exists()
