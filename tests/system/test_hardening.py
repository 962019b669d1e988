"""Issue #19: input checked before anything is written, plug-ins that misbehave, deaths before the
start, a router that goes away. Real ``picket`` processes; the ``cli`` fixture kills every process
group a test starts."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest
from conftest import ROOT, load_summary, only_run_dir, wait_gone

BASE = (ROOT / "scenarios" / "eps_straight.toml").read_text()
PLUGIN = (ROOT / "scenarios" / "eps_plugin.toml").read_text()


def _short(text: str, duration: float = 1.0) -> str:
    import re

    return re.sub(r"(?m)^duration = .*$", f"duration = {duration}", text, count=1)


def _one_line_exit_2(r: subprocess.CompletedProcess, field: str) -> None:
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in r.stderr, r.stderr


def _plugin(tmp_path: Path, body: str) -> Path:
    (tmp_path / "bad.py").write_text(body)
    sc = tmp_path / "plug.toml"
    sc.write_text(_short(PLUGIN).replace('plugin = "plugins/feint.py"', 'plugin = "bad.py"')
                  .replace('plugin_class = "Feint"', 'plugin_class = "Bad"'))
    return sc


BAD_SCENARIOS = {
    "name too long": ('name = "eps_straight"', f'name = "{"n" * 41}"', "name"),
    "name with a space": ('name = "eps_straight"', 'name = "two words"', "name"),
    "name with ../": ('name = "eps_straight"', 'name = "../up"', "name"),
    "seed with 18 digits": ("seed = 1", "seed = 123456789012345678", "seed"),
    "duration shorter than dt": ("duration = 1.0", "duration = 0.01", "duration"),
    "intruder on S": ("start = [7.0, 9.0]", "start = [7.0, 0.0]", "intruders[0].start"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_a_bad_scenario_is_one_line_and_exit_2_in_validate_and_run_with_nothing_created(cli, tmp_path, case):
    old, new, field = BAD_SCENARIOS[case]
    text = _short(BASE)
    assert old in text, old
    sc = tmp_path / "bad.toml"
    sc.write_text(text.replace(old, new, 1))
    out = tmp_path / "runs"
    _one_line_exit_2(cli.run("validate", str(sc), timeout=60), field)
    _one_line_exit_2(cli.run("run", str(sc), "--out", str(out), timeout=60), field)
    assert not out.exists()


BAD_ARGS = {
    "an 18-digit --seed": (["--seed", "123456789012345678"], "--seed"),
    "--run-id ../../x": (["--run-id", "../../x"], "--run-id"),
    "--run-id with a slash": (["--run-id", "a/b"], "--run-id"),
}


@pytest.mark.parametrize("case", sorted(BAD_ARGS))
def test_a_bad_argument_is_one_line_and_exit_2_with_nothing_created(cli, tmp_path, case):
    args, field = BAD_ARGS[case]
    sc = tmp_path / "ok.toml"
    sc.write_text(_short(BASE))
    out = tmp_path / "deep" / "runs"
    _one_line_exit_2(cli.run("run", str(sc), "--out", str(out), *args, timeout=60), field)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["ok.toml"]  # nothing, not even outside --out


def _unwritable(tmp_path: Path, shape: str) -> str:
    """A ``--out`` this process cannot write in, of the given shape."""
    if shape == "a file":
        (tmp_path / "f").write_text("x")
        return str(tmp_path / "f")
    if shape == "under a file":
        (tmp_path / "f").write_text("x")
        return str(tmp_path / "f" / "runs")
    if shape == "a dangling link":
        os.symlink(tmp_path / "nowhere" / "x", tmp_path / "link")
        (tmp_path / "nowhere").write_text("")  # its target's parent is a file
        return str(tmp_path / "link")
    if shape == "a name too long":
        return str(tmp_path / ("n" * 300))
    if shape == "read-only /proc":
        return "/proc/picket-runs"
    if shape == "read-only /sys":
        return "/sys/picket-runs"
    raise AssertionError(shape)


@pytest.mark.parametrize("shape", ["a file", "under a file", "a dangling link", "a name too long",
                                   "read-only /proc", "read-only /sys"])
def test_an_unwritable_out_is_one_line_and_exit_2(cli, tmp_path, shape):
    sc = tmp_path / "ok.toml"
    sc.write_text(_short(BASE))
    out = _unwritable(tmp_path, shape)
    _one_line_exit_2(cli.run("run", str(sc), "--out", out, timeout=60), "--out")
    assert wait_gone(str(sc), 5) == []


def test_a_reused_run_id_is_one_line_and_exit_2_and_the_first_run_is_untouched(cli, tmp_path):
    sc = tmp_path / "ok.toml"
    sc.write_text(_short(BASE))
    out = tmp_path / "runs"
    assert cli.run("run", str(sc), "--out", str(out), "--run-id", "same", "--no-telemetry", timeout=120).returncode == 0
    before = {p: p.stat().st_mtime_ns for p in (out / "same").rglob("*")}
    _one_line_exit_2(cli.run("run", str(sc), "--out", str(out), "--run-id", "same", timeout=60), "--run-id")
    assert {p: p.stat().st_mtime_ns for p in (out / "same").rglob("*")} == before


PLUGINS = {
    "import calls sys.exit(0)": "import sys\nsys.exit(0)\n",
    "import raises KeyboardInterrupt": "raise KeyboardInterrupt\n",
    "__init__ raises": "class Bad:\n    def __init__(self, ctx):\n        raise RuntimeError('no')\n"
                       "    def act(self, obs):\n        return (0.0, 0.0)\n",
    "no act method": "class Bad:\n    def __init__(self, ctx):\n        pass\n",
}


@pytest.mark.parametrize("case", sorted(PLUGINS))
def test_a_plugin_that_fails_to_load_or_build_is_one_line_and_exit_2_before_any_process(cli, tmp_path, case):
    sc = _plugin(tmp_path, PLUGINS[case])
    out = tmp_path / "runs"
    _one_line_exit_2(cli.run("validate", str(sc), timeout=60), "intruders[0].plugin")
    _one_line_exit_2(cli.run("run", str(sc), "--out", str(out), timeout=60), "intruders[0].plugin")
    assert not out.exists()


def _run_act(cli, tmp_path: Path, act_body: str) -> tuple[subprocess.CompletedProcess, dict]:
    """``picket run`` of the plug-in scenario whose policy's act(obs) is ``act_body``."""
    sc = _plugin(tmp_path, "class Bad:\n    def __init__(self, ctx):\n        pass\n"
                           f"    def act(self, obs):\n        {act_body}\n")
    out = tmp_path / "runs"
    r = cli.run("run", str(sc), "--out", str(out), "--no-telemetry", timeout=120)
    return r, load_summary(only_run_dir(out))


def test_a_plugin_that_raises_every_tick_fails_the_run_and_says_so(cli, tmp_path):
    r, s = _run_act(cli, tmp_path, "raise ValueError('every tick')")
    assert r.returncode == 1 and s["status"] == "policy_errors", r.stderr
    calls = s["agents"]["x1"]["policy_calls"]
    assert calls == s["ticks"] and s["agents"]["x1"]["policy_errors"] == calls
    assert f"x1's policy failed on {calls} of {calls} calls (100 %" in r.stderr


def test_a_huge_finite_velocity_is_saturated_and_counted(cli, tmp_path):
    r, s = _run_act(cli, tmp_path, "return (1e39, -1e39)")
    assert r.returncode == 0 and s["status"] == "finished", r.stderr
    x1 = s["agents"]["x1"]
    assert x1["policy_errors"] == 0 and x1["velocity_saturated"] == x1["policy_calls"] == s["ticks"]


def test_the_policy_guard():
    from agents.intruders import PolicyGuard

    g = PolicyGuard(2.0)
    assert g.velocity(lambda: (3.0, 4.0)) == pytest.approx((1.2, 1.6))
    assert g.velocity(lambda: (1.0, 0.5)) == (1.0, 0.5)
    assert g.velocity(lambda: (float("nan"), 0.0)) == (0.0, 0.0)
    assert g.velocity(lambda: 1 / 0) == (0.0, 0.0)
    assert g.report() == {"policy_errors": 2, "policy_calls": 4, "velocity_saturated": 1}


def _tls_files(d: Path) -> tuple[str, str, str]:
    """A throw-away CA and a router certificate for 127.0.0.1 signed by it (PEM files in ``d``)."""
    import datetime
    import ipaddress

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.UTC)
    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "picket-test-ca")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name).public_key(ca_key.public_key())
          .serial_number(1).not_valid_before(now).not_valid_after(now + datetime.timedelta(days=1))
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    cert = (x509.CertificateBuilder().subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "router")]))
            .issuer_name(ca_name).public_key(key.public_key()).serial_number(2).not_valid_before(now)
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    paths = (d / "router.pem", d / "router.key", d / "ca.pem")
    paths[0].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    paths[1].write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    paths[2].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    return tuple(map(str, paths))  # type: ignore[return-value]


def test_a_run_over_tls_and_a_plain_client_refused(cli, tmp_path):
    """--listen tls/127.0.0.1:PORT with a CA and a certificate: every node connects over TLS,
    trusting that CA only, and the run finishes; a plain-TCP client of that port is refused."""
    import zenoh

    from comms.session import ZenohEndpoints, open_session
    from launch_scripts.run.router import free_port

    cert, key, ca = _tls_files(tmp_path)
    port = free_port()
    sc = tmp_path / "ok.toml"
    sc.write_text(_short(BASE, 2.0))
    out = tmp_path / "runs"
    p = cli.start("run", str(sc), "--out", str(out), "--no-telemetry", "--listen", f"tls/127.0.0.1:{port}",
                  "--tls-cert", cert, "--tls-key", key, "--tls-ca", ca)
    deadline = time.monotonic() + 60
    while not list(out.glob("*/runtime.json")):
        assert time.monotonic() < deadline and p.poll() is None, p.communicate()
        time.sleep(0.05)
    with pytest.raises(zenoh.ZError):
        open_session(ZenohEndpoints(connect=(f"tcp/127.0.0.1:{port}",), mode="client", connect_timeout_ms=2000))
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    s = load_summary(only_run_dir(out))
    assert s["status"] == "finished"
    info = json.loads((only_run_dir(out) / "runtime.json").read_text())
    assert info["endpoints"]["connect"] == [f"tls/127.0.0.1:{port}"] and info["endpoints"]["tls_ca"] == ca


def test_tls_files_and_endpoints_go_together(cli, tmp_path):
    sc = tmp_path / "ok.toml"
    sc.write_text(_short(BASE))
    _one_line_exit_2(cli.run("run", str(sc), "--out", str(tmp_path / "r"), "--listen", "tls/127.0.0.1:7999",
                             timeout=60), "--listen")
    _one_line_exit_2(cli.run("run", str(sc), "--out", str(tmp_path / "r"), "--listen", "tls/127.0.0.1:7999",
                             "--tls-cert", "nope.pem", "--tls-key", "k", "--tls-ca", "c", timeout=60), "--tls-cert")
    assert not (tmp_path / "r").exists()


def test_a_robot_dead_before_the_start_fails_the_run_at_once(cli, tmp_path):
    """r3's process exits before it ever joins (its --place prefix ends it): the launcher fails the
    run at once instead of the world waiting out its 60-s start-up timeout."""
    sc = tmp_path / "ok.toml"
    sc.write_text(_short(BASE))
    out = tmp_path / "runs"
    t0 = time.monotonic()
    r = cli.run("run", str(sc), "--out", str(out), "--no-telemetry", "--place", "r3=sh -c 'exit 9' --",
                timeout=120)
    assert r.returncode == 1, r.stderr
    assert time.monotonic() - t0 < 30
    s = load_summary(only_run_dir(out))
    assert s["status"] == "failed" and "r3 exited with code 9 before the run started" in s["reason"], s["reason"]
    assert wait_gone(str(tmp_path), 10) == []


def test_an_external_router_that_dies_is_named(cli, tmp_path):
    from launch_scripts.run.router import free_port

    port = free_port()
    router = cli.start("router", "--listen", f"tcp/127.0.0.1:{port}")
    sc = tmp_path / "long.toml"
    sc.write_text(_short(BASE, 60.0).replace("[robots]", "[runtime]\nreal_time = 0.25\n[robots]", 1))
    out = tmp_path / "runs"
    p = cli.start("run", str(sc), "--out", str(out), "--no-telemetry", "--router", f"tcp/127.0.0.1:{port}")
    deadline = time.monotonic() + 60
    while not list(out.glob("*/progress.json")):
        assert time.monotonic() < deadline and p.poll() is None, p.communicate()
        time.sleep(0.05)
    router.kill()
    _, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    s = load_summary(only_run_dir(out))
    assert s["reason"].startswith(f"the external router tcp/127.0.0.1:{port} went away"), s["reason"]
    assert wait_gone(str(tmp_path), 10) == []
