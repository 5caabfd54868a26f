"""``helideck console`` as a user starts it (issues 10, 15): a live simulation in its own processes, every
listening socket on loopback, tokens in no log, a clean stop; ``--runtime`` with its control key over
TLS; bad input (a missing or readable key, remote without TLS, bad certificates) is one line and exit 2."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import os
import ssl
import urllib.error

import psutil
import pytest

from helideck.io import control_msg as cm

HELIDECK = str(Path(sys.executable).with_name("helideck"))
TOKENS = {"viewer": "viewer-token-0123456789abcdef", "operator": "operator-token-0123456789abcdef",
          "engineer": "engineer-token-0123456789abcdef"}


def _tokens_file(tmp_path: Path) -> Path:
    p = tmp_path / "tokens.toml"
    p.write_text("".join(f'{k} = "{v}"\n' for k, v in TOKENS.items()))
    return p


@pytest.mark.parametrize("args, needle", [
    (["--simulate", "default", "--host", "0.0.0.0"], "--host = '0.0.0.0' is invalid: must be a loopback address"),
    (["--simulate", "default", "--host", "10.1.2.3", "--allow-remote"], "must come with --tokens FILE"),
    ([], "exactly one of --runtime, --simulate, --replay"),
    (["--simulate", "default", "--replay", "x"], "exactly one of"),
    (["--simulate", "nosuch"], "runtime.scenario = 'nosuch'"),
    (["--replay", "/nonexistent/rec"], "recording folder"),
    (["--runtime", "127.0.0.1:notaport"], "--runtime = '127.0.0.1:notaport'"),
    (["--simulate", "default", "--port", "70000"], "--port = 70000"),
    (["--simulate", "default", "--limits", "nosuch"], "nosuch"),
    (["--runtime", "127.0.0.1:9100"], "--control-key is needed with --runtime"),
    (["--runtime", "127.0.0.1:9100", "--control-key", "/nonexistent.key"],
     "--control-key = '/nonexistent.key' is invalid: must be an existing key file"),
    (["--simulate", "default", "--control-key", "k"], "--control-key = 'k' is invalid: must be given with --runtime only"),
    (["--simulate", "default", "--allow-remote"], "--allow-remote is invalid without TLS: must come with --tls-cert"),
    (["--simulate", "default", "--tls-cert", "/nonexistent.pem"], "--tls-cert and --tls-key go together"),
    (["--simulate", "default", "--tls-cert", "/nonexistent.pem", "--tls-key", "/nonexistent.key"],
     "--tls-cert = '/nonexistent.pem' is invalid: must be a readable PEM file"),
])
def test_bad_input_is_one_line_and_exit_2(args, needle, tmp_path):
    p = subprocess.run([HELIDECK, "console", *args, "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2, (p.returncode, p.stderr[-500:])
    assert p.stderr.startswith("error: ") and p.stderr.count("\n") == 1 and needle in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not list(tmp_path.glob("o/*"))  # nothing started, nothing written


def test_a_control_key_others_can_read_is_refused(tmp_path):
    k = cm.create_key(tmp_path / "control.key")
    os.chmod(k, 0o640)
    p = subprocess.run([HELIDECK, "console", "--runtime", "127.0.0.1:9100", "--control-key", str(k)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "mode 0640; chmod 600" in p.stderr, p.stderr
    assert k.read_text().strip() not in p.stderr + p.stdout  # the key is never echoed


def test_runtime_console_over_tls_signs_for_the_runtime(tmp_path):
    """``--runtime`` with ``--control-key`` against a signed control port (the fake runtime of
    test_console.py), served over TLS with ``--allow-remote`` on loopback: HTTPS with HSTS, a viewer's
    STOP reaching the runtime signed as ``console:viewer``, plain HTTP refused, a clean Ctrl-C."""
    from test_console import FakeRuntime, self_signed

    key = cm.create_key(tmp_path / "control.key")
    fake = FakeRuntime(cm.load_key(key), state="COMPENSATING")
    cert, tls_key = self_signed(tmp_path)
    p = subprocess.Popen([HELIDECK, "console", "--runtime", fake.address, "--control-key", str(key), "--allow-remote",
                          "--tls-cert", str(cert), "--tls-key", str(tls_key), "--tokens", str(_tokens_file(tmp_path)),
                          "--port", "0", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert line, p.stderr.read()[-2000:]
        url = json.loads(line)["url"]
        assert url.startswith("https://127.0.0.1:")
        trust = ssl.create_default_context(cafile=str(cert))
        r = urllib.request.Request(url + "api/info", headers={"Authorization": "Bearer " + TOKENS["viewer"]})
        with urllib.request.urlopen(r, timeout=10, context=trust) as f:
            assert f.status == 200 and json.loads(f.read())["source"] == "runtime"
            assert f.headers["Strict-Transport-Security"] == "max-age=31536000"
        r = urllib.request.Request(url + "api/stop", data=b"{}", method="POST",
                                   headers={"Authorization": "Bearer " + TOKENS["viewer"]})
        with urllib.request.urlopen(r, timeout=10, context=trust) as f:
            assert f.status == 200 and json.loads(f.read())["state"] == "QUICK_STOP"
        assert fake.latched and [s[2:4] for s in fake.of("STOP")][:1] == [("console:viewer", "viewer")]
        assert fake.of("STATUS") and fake.unsigned == 0
        with pytest.raises((urllib.error.URLError, ConnectionError, OSError)):
            urllib.request.urlopen(url.replace("https", "http") + "api/info", timeout=10).read()
    finally:
        p.send_signal(signal.SIGINT)
        try:
            rest, err = p.communicate(timeout=40)
        except subprocess.TimeoutExpired:
            p.kill()
            rest, err = p.communicate()
        fake.close()
    assert p.returncode == 0, err[-2000:]
    assert not any(t in rest + err for t in TOKENS.values())


def test_a_bad_tokens_file_is_refused(tmp_path):
    t = tmp_path / "t.toml"
    t.write_text('viewer = "short"\noperator = "operator-token-0123456789"\nengineer = "engineer-token-0123456789"\n')
    p = subprocess.run([HELIDECK, "console", "--simulate", "default", "--tokens", str(t)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and "tokens.viewer" in p.stderr and "short" not in p.stderr  # never echoed


def _listening(pids):
    out = []
    for pid in pids:
        try:
            for c in psutil.Process(pid).net_connections(kind="inet"):
                if c.type == 1 and c.status == psutil.CONN_LISTEN:  # TCP listening
                    out.append(("tcp", c.laddr.ip, c.laddr.port, pid))
                elif c.type == 2 and c.laddr:  # a bound UDP socket receives from anyone who can reach it
                    out.append(("udp", c.laddr.ip, c.laddr.port, pid))
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.realtime  # the live simulation's control loop and drives run in real time
def test_live_simulation_listens_on_loopback_only_and_stops_cleanly(tmp_path):
    out = tmp_path / "out"
    p = subprocess.Popen([HELIDECK, "console", "--simulate", "default", "--port", "0", "--tokens",
                          str(_tokens_file(tmp_path)), "--out", str(out), "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert line, p.stderr.read()[-2000:]
        url = json.loads(line)["url"]
        assert url.startswith("http://127.0.0.1:")
        # the console, the runtime, the simulated drives and the MRU: wait until every one is up
        t0 = time.monotonic()
        kids = []
        while time.monotonic() - t0 < 30 and len(kids) < 3:
            kids = psutil.Process(p.pid).children(recursive=True)
            time.sleep(0.2)
        assert len(kids) >= 3, kids
        time.sleep(1.0)
        socks = _listening([p.pid] + [k.pid for k in kids])
        http_port = int(url.rsplit(":", 1)[1].strip("/"))
        assert ("tcp", "127.0.0.1", http_port, p.pid) in socks  # the web server found
        assert any(s[0] == "tcp" and s[3] != p.pid for s in socks)  # the drives' Modbus server found
        assert any(s[0] == "udp" for s in socks)  # the runtime's control port and the MRU input found
        bad = [s for s in socks if not s[1].startswith("127.")]
        assert not bad, f"sockets open beyond loopback: {bad}"
        # the page and the API answer
        page = urllib.request.urlopen(url, timeout=10).read().decode()
        assert "<html" in page.lower()
        r = urllib.request.Request(url + "api/info", headers={"Authorization": "Bearer " + TOKENS["viewer"]})
        info = json.loads(urllib.request.urlopen(r, timeout=10).read())
        assert info["source"] == "simulate" and info["role"] == "viewer"
        # the mass the legs carry (statics on the measured forces) is the servo plant's deck and rods at rest
        from helideck.io.runtime import _scenario
        from helideck.studies.simulate import prepare

        pp = prepare(_scenario("default"))
        m_true = pp.deck_mass_kg + 3.0 * pp.legs.rod_mass_kg
        r = urllib.request.Request(url + "api/status", headers={"Authorization": "Bearer " + TOKENS["viewer"]})
        t0 = time.monotonic()
        while time.monotonic() - t0 < 30:
            f = json.loads(urllib.request.urlopen(r, timeout=10).read())
            if f.get("state") == "READY" and f.get("mass_kg"):
                break
            time.sleep(0.3)
        time.sleep(3.0)  # the estimate's 1 s low-pass settles
        f = json.loads(urllib.request.urlopen(r, timeout=10).read())
        assert f["state"] == "READY" and f["mass_kg"] == pytest.approx(m_true, rel=0.01), (f["mass_kg"], m_true)
    finally:
        p.send_signal(signal.SIGINT)
        try:
            rest, err = p.communicate(timeout=40)
        except subprocess.TimeoutExpired:
            p.kill()
            rest, err = p.communicate()
    assert p.returncode == 0, err[-2000:]
    for k in kids:
        assert not psutil.pid_exists(k.pid) or psutil.Process(k.pid).status() == psutil.STATUS_ZOMBIE
    # no token in anything written or printed
    texts = [line, rest, err] + [f.read_text(errors="replace") for f in out.rglob("*.log")]
    for secret in TOKENS.values():
        assert not any(secret in t for t in texts)
