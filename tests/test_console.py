"""The console's server and API (issues 10, 15; docs/console.md): roles, lease, STOP, checks, signing, TLS.

Two kinds of runtime stand behind the server:

* :class:`FakeRuntime`, a signed UDP responder in a thread (``helideck.io.control_msg``: verified requests,
  replay guard, the runtime's role table, answers signed and matched by ``sid``/``ctr``) whose delays,
  drops and refusals a test sets: the console's own behaviour (non-blocking STOP, HOLD retries, 409/403
  mapping, the set-point schema, TLS, the websocket parser);
* the loopback rig of the runtime tests (simulated drives on Modbus TCP, an MRU stream on UDP,
  :class:`helideck.io.runtime.Runtime` in a thread) with its signed control port, reached through
  :class:`helideck.io.console.RuntimeSource` as ``helideck console --runtime`` does (the ``stack``
  fixture: the tests that take it need the real runtime's control port).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import socket
import ssl
import subprocess
import threading
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helideck.errors import ConfigError, ParameterError
from helideck.io import control_msg as cm
from helideck.io.console import (ConsoleServer, Lease, ReplaySource, RuntimeSource, SimulateSource, Tokens,
                                 parse_client_message, tls_context)
from runtime_harness import Rig, config, free_port


# ------------------------------------------------------------------------------------ a fake runtime
class FakeRuntime:
    """A control port that speaks ``helideck run``'s signed protocol, with knobs: ``delay[cmd]`` (s before
    the answer), ``drop[cmd]`` (the next n such requests get no answer), ``roles`` (the least role per
    command), ``forge`` (a forged and an unsigned answer precede each real one), ``wrong_ctr`` (answers
    echo another counter). ``received``: ``(t_monotonic, cmd, who, role, fields)`` of every authentic
    request; ``unsigned``: datagrams that failed the MAC (never answered)."""

    def __init__(self, key: bytes, state: str = "READY") -> None:
        self.key = key
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.address = f"127.0.0.1:{self.port}"
        self.guard = cm.ReplayGuard()
        self.state, self.latched, self.causes = state, False, []
        self.delay: dict[str, float] = {}
        self.drop: dict[str, int] = {}
        self.roles = dict(cm.ROLE_OF_COMMAND)
        self.forge = False
        self.wrong_ctr = False
        self.received: list = []
        self.unsigned = 0
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def close(self) -> None:
        self._stop.set()
        self._th.join(2.0)
        self.sock.close()

    def of(self, cmd: str) -> list:
        return [r for r in self.received if r[1] == cmd]

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65536)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                continue
            t = time.monotonic()
            try:
                body = cm.verify(self.key, data)
                msg = cm.parse_body(body)
                self.guard.check(msg)
            except cm.AuthError:
                self.unsigned += 1
                continue
            except ParameterError as exc:
                self.received.append((t, "?", None, None, {"error": str(exc)}))
                continue
            fields = msg.model_dump(exclude={"cmd", "who", "role", "sid", "ctr", "t"})
            self.received.append((t, msg.cmd, msg.who, msg.role, fields))
            if self.drop.get(msg.cmd, 0) > 0:
                self.drop[msg.cmd] -= 1
                continue
            ans = self._handle(msg)
            ans.update(sid=msg.sid, ctr=msg.ctr + (1000 if self.wrong_ctr else 0))
            d = self.delay.get(msg.cmd, 0.0)
            if d:
                threading.Timer(d, self._reply, (addr, ans)).start()
            else:
                self._reply(addr, ans)

    def _reply(self, addr, ans: dict) -> None:
        if self.forge:
            self.sock.sendto(cm.sign(b"k" * 32, dict(ans, state="FORGED")), addr)  # another key
            self.sock.sendto(json.dumps(dict(ans, state="UNSIGNED")).encode(), addr)
        try:
            self.sock.sendto(cm.sign(self.key, ans), addr)
        except OSError:
            pass

    def _base(self, ok: bool = True, **kw) -> dict:
        return dict({"state": self.state, "mode": "TRACK" if self.state == "COMPENSATING" else "HOLD_POSITION",
                     "mru": "VALID", "latched": self.latched, "causes": list(self.causes), "ok": ok}, **kw)

    def _handle(self, m) -> dict:
        c = m.cmd
        need = self.roles[c]
        if cm.ROLES.index(m.role) < cm.ROLES.index(need):
            return self._base(False, error=f"{c} needs the {need} role", parameter="role", value=m.role, limit=need)
        if c == "STATUS":
            out = self._base()
            if m.telemetry:
                out["telemetry"] = {"t_run": time.monotonic() - self.t0, "state": self.state, "mode": "HOLD_POSITION",
                                    "latched": self.latched, "causes": list(self.causes),
                                    "deck": {"roll": 0.0, "pitch": 0.0, "heave": 0.0}, "pose": [0, 0, 1.2, 0, 0, 0]}
                out["events"] = []
            if m.info:
                out["info"] = {"geometry": {"a_B": [[1, 0, 0], [0, 1, 0], [-1, 0, 0]]}, "limits": {"alpha_max_rad": 0.2}}
            return out
        if c == "STOP":
            self.state, self.latched, self.causes = "QUICK_STOP", True, ["STOP"]
            return self._base()
        if c in ("START", "HOME") and self.latched:
            return self._base(False, error=f"{c.lower()} ignored in {self.state} (reset first)")
        if c == "START":
            self.state = "COMPENSATING"
        elif c == "HOME":
            self.state = "READY"
        elif c == "RESET":
            self.state, self.latched, self.causes = "OFF", False, []
        elif c == "HOLD":
            if self.state not in ("COMPENSATING", "SETPOINT"):
                return self._base(False, error=f"hold ignored in {self.state}")
            self.state = "HOLD"
        elif c == "SETPOINT":
            if abs(m.alpha_rad) > 0.2:
                return self._base(False, error=f"alpha_rad = {m.alpha_rad} is invalid: must be within +-0.2 rad",
                                  parameter="alpha_rad", value=m.alpha_rad, limit="within +-0.2 rad")
            self.state = "SETPOINT"
        return self._base()


def self_signed(folder: Path) -> tuple[Path, Path]:
    """A self-signed certificate for 127.0.0.1 and localhost (the ``cryptography`` package where
    installed, else the ``openssl`` command)."""
    cert, key = folder / "cert.pem", folder / "key.pem"
    try:
        import datetime
        import ipaddress

        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import NameOID
    except ImportError:
        subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                        "-nodes", "-keyout", str(key), "-out", str(cert), "-days", "2", "-subj", "/CN=localhost",
                        "-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost"], check=True, capture_output=True)
    else:  # pragma: no cover - where cryptography is installed
        k = ec.generate_private_key(ec.SECP256R1())
        name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")])
        now = datetime.datetime.now(datetime.timezone.utc)
        c = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(k.public_key())
             .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=1))
             .not_valid_after(now + datetime.timedelta(days=2))
             .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                         x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), False)
             .add_extension(x509.BasicConstraints(ca=True, path_length=None), True).sign(k, hashes.SHA256()))
        cert.write_bytes(c.public_bytes(serialization.Encoding.PEM))
        key.write_bytes(k.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                        serialization.NoEncryption()))
    os.chmod(key, 0o600)
    return cert, key


def _req(url, path, token=None, body=None, *, raw: bytes | None = None, headers=None, method=None):
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    r = urllib.request.Request(url.rstrip("/") + path, data=data, method=method or ("GET" if data is None else "POST"))
    if token:
        r.add_header("Authorization", "Bearer " + token)
    for k, v in (headers or {}).items():
        r.add_header(k, v)
    try:
        with urllib.request.urlopen(r, timeout=10) as f:
            return f.status, json.loads(f.read() or b"{}")
    except urllib.error.HTTPError as e:
        body = e.read()
        try:
            return e.code, json.loads(body)
        except ValueError:
            return e.code, {"raw": body[:200].decode("latin-1")}


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("console")
    port = free_port()
    key = cm.create_key(tmp / "control.key")
    # the console's tests, not the runtime's timing: 50 Hz (the runtime's loop shares this process with the
    # console's server) and the loop watchdog sized as the console's live simulation sizes it on a shared
    # machine (0.5 s of consecutive late ticks, a tick of half the drives' watchdog)
    cfg = config(tmp, runtime={"commands": ["HOME"], "control_port": port, "fade_s": 0.5, "rate_hz": 50.0,
                               "control_key_file": str(key), "max_overruns": 25, "max_tick_ms": 250.0,
                               "max_late_fraction": 0.5},
                 supervisor={"hold_s": 0.3, "recover_s": 0.5}, drives={"timeout_ms": 100.0, "watchdog_ms": 500, "max_missed": 3})
    rig = Rig(tmp, cfg=cfg, duration_s=150.0).start()
    rig.wait_state("READY", 30.0)
    src = RuntimeSource(f"127.0.0.1:{port}", key)
    src.start()
    tok = Tokens.generate()
    srv = ConsoleServer(src, tok, port=0, lease_ttl_s=1.0)
    url = srv.serve_in_thread()
    yield rig, src, srv, tok, url
    srv.shutdown()
    src.stop()
    rig.rt.request_exit()
    rig.join()


def _state(rig):
    return rig.rt.sup.state.value


def _wait(rig, state, timeout=8.0):
    return rig.wait_state(state, timeout)


def _release(url, tok, srv):
    if srv.lease.held:
        _req(url, "/api/lease/release", tok.engineer, {"lease": srv.lease.id})


def test_tokens_roles_and_rules():
    t = Tokens.generate()
    assert t.role_of(t.viewer) == "viewer" and t.role_of(t.operator) == "operator" and t.role_of(t.engineer) == "engineer"
    assert t.role_of(t.engineer + "x") is None and t.role_of("") is None and t.role_of(None) is None
    assert t.role_of(t.engineer[:-1]) is None
    assert t.viewer not in repr(t) and t.engineer not in repr(t)
    with pytest.raises(ConfigError, match="tokens.viewer"):
        Tokens("short", "o" * 20, "e" * 20)
    with pytest.raises(ConfigError, match="must differ"):
        Tokens("a" * 20, "a" * 20, "e" * 20)


def test_lease_expires_without_heartbeat():
    now = [0.0]
    lease = Lease(2.0, clock=lambda: now[0])
    lid = lease.acquire("operator", None)
    assert lid and lease.acquire("engineer", None) is None  # one at a time
    now[0] = 1.5
    assert lease.heartbeat(lid) and not lease.heartbeat("forged")
    now[0] = 3.4
    assert not lease.expired()
    now[0] = 3.6
    assert lease.expired()


def test_binding_elsewhere_needs_the_flag_and_tokens():
    class Dummy:
        kind, controllable = "x", False

    for host in ("0.0.0.0", "192.168.1.10", "::"):
        with pytest.raises(ConfigError, match="--allow-remote"):
            ConsoleServer(Dummy(), Tokens.generate(), host=host)
        with pytest.raises(ConfigError, match="--tokens"):
            ConsoleServer(Dummy(), Tokens.generate(), host=host, allow_remote=True, tokens_given=False)
    ConsoleServer(Dummy(), Tokens.generate(), host="::1")  # loopback in IPv6 is fine


def test_roles_401_403_and_the_lease_409(stack):
    rig, src, srv, tok, url = stack
    assert _req(url, "/api/info")[0] == 401
    assert _req(url, "/api/info", "not-a-token-at-all")[0] == 401
    st_, info = _req(url, "/api/info", tok.viewer)
    assert st_ == 200 and info["role"] == "viewer" and info["source"] == "runtime" and len(info["geometry"]["a_B"]) == 3
    assert _req(url, "/api/stop", None, {})[0] == 401  # STOP: any role, but a token
    for path, body in (("/api/command", {"cmd": "START", "lease": "x"}), ("/api/lease", {}),
                       ("/api/setpoint", {"lease": "x", "alpha_rad": 0, "beta_rad": 0, "z_m": 1, "duration_s": 1})):
        assert _req(url, path, None, body)[0] == 401, path
        assert _req(url, path, tok.viewer, body)[0] == 403, path
    # an operator may command but not move to a set-point
    assert _req(url, "/api/setpoint", tok.operator, {"lease": "x", "alpha_rad": 0, "beta_rad": 0, "z_m": 1,
                                                     "duration_s": 1})[0] == 403
    # a command needs the lease
    st_, e = _req(url, "/api/command", tok.operator, {"cmd": "START", "lease": "nope"})
    assert st_ == 409 and e["error"]["parameter"] == "lease"
    assert _state(rig) == "READY"


def test_setpoint_moves_the_platform_and_bad_ones_are_refused(stack):
    rig, src, srv, tok, url = stack
    _release(url, tok, srv)
    st_, L = _req(url, "/api/lease", tok.engineer, {})
    assert st_ == 200
    lease = L["lease"]
    assert _req(url, "/api/lease", tok.operator, {})[0] == 409  # one lease at a time
    z = rig.rt.z_home
    # out of range, each named with its limit; nothing moves
    for body, name in (({"alpha_rad": 1.0, "beta_rad": 0.0, "z_m": z, "duration_s": 2.0}, "alpha_rad"),
                       ({"alpha_rad": 0.0, "beta_rad": 0.0, "z_m": z + 5.0, "duration_s": 2.0}, "z_m"),
                       ({"alpha_rad": 0.1, "beta_rad": 0.0, "z_m": z, "duration_s": 0.2}, "duration_s")):
        st_, e = _req(url, "/api/setpoint", tok.engineer, dict(body, lease=lease))
        assert st_ == 422 and e["error"]["parameter"] == name and e["error"]["limit"], e
    assert _state(rig) == "READY"
    a, b = 0.035, -0.017
    st_, _ = _req(url, "/api/setpoint", tok.engineer, {"lease": lease, "alpha_rad": a, "beta_rad": b, "z_m": z,
                                                       "duration_s": 1.5})
    assert st_ == 200
    _wait(rig, "SETPOINT", 3.0)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 10.0:
        assert _req(url, "/api/lease/heartbeat", tok.engineer, {"lease": lease})[0] == 200  # ttl 1 s
        _, f = _req(url, "/api/status", tok.viewer)
        if abs(f["pose"][3] - a) < 2e-4 and abs(f["pose"][4] - b) < 2e-4:
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"pose {f['pose']} never reached alpha={a}, beta={b}: {_state(rig)} {_dump_events(rig)[-8:]}")
    assert time.monotonic() - t0 > 0.8  # it followed the 1.5 s trajectory, it did not jump
    assert abs(f["pose"][2] - z) < 1e-3
    # back home for the next test
    assert _req(url, "/api/command", tok.engineer, {"lease": lease, "cmd": "HOME"})[0] == 200
    _wait(rig, "READY", 15.0)  # HOMING is not a move under the lease's control: no heartbeat needed
    _req(url, "/api/lease/release", tok.engineer, {"lease": lease})


def test_lease_lost_sends_hold_and_stop_needs_no_lease(stack):
    rig, src, srv, tok, url = stack
    _release(url, tok, srv)
    st_, L = _req(url, "/api/lease", tok.operator, {})
    lease = L["lease"]
    assert _req(url, "/api/command", tok.operator, {"lease": lease, "cmd": "START"})[0] == 200
    _wait(rig, "COMPENSATING", 5.0)
    # heartbeats keep it (ttl 1 s)
    for _ in range(4):
        time.sleep(0.4)
        assert _req(url, "/api/lease/heartbeat", tok.operator, {"lease": lease})[0] == 200
    assert _state(rig) == "COMPENSATING"
    # the operator goes silent: the lease expires and the runtime holds
    t_silent = time.monotonic()
    t_hold = _wait(rig, "HOLD", 5.0)
    assert 0.9 < t_hold - t_silent < 2.5, t_hold - t_silent
    t = time.monotonic()
    while time.monotonic() - t < 2.0 and not (srv.lease_events and srv.lease_events[-1]["hold"]):
        time.sleep(0.01)  # the HOLD's answer comes back after the runtime has taken it
    assert not srv.lease.held and srv.lease_events[-1]["hold"], srv.lease_events
    time.sleep(1.0)
    assert _state(rig) == "HOLD"  # an operator hold never resumes on its own
    # the engineer takes the lease and restarts; an operator without the lease stops it
    st_, L = _req(url, "/api/lease", tok.engineer, {})
    assert _req(url, "/api/command", tok.engineer, {"lease": L["lease"], "cmd": "START"})[0] == 200
    _wait(rig, "COMPENSATING", 5.0)
    st_, r = _req(url, "/api/stop", tok.operator, {})
    assert st_ == 200 and r["accepted"]
    t = time.monotonic()
    while time.monotonic() - t < 3.0 and _state(rig) not in ("QUICK_STOP", "FAULT"):
        time.sleep(0.01)
    assert _state(rig) in ("QUICK_STOP", "FAULT") and rig.rt.sup.latched and "STOP" in rig.rt.sup.latch_causes
    # latched: START is refused (409, the runtime's reason) and does nothing until RESET
    st_, e = _req(url, "/api/command", tok.engineer, {"lease": L["lease"], "cmd": "START"})
    assert st_ == 409 and "ignored" in e["error"]["message"], (st_, e)
    time.sleep(0.3)
    assert rig.rt.sup.latched
    assert _req(url, "/api/command", tok.engineer, {"lease": L["lease"], "cmd": "RESET"})[0] == 200
    _wait(rig, "OFF", 5.0)
    assert _req(url, "/api/command", tok.engineer, {"lease": L["lease"], "cmd": "HOME"})[0] == 200
    _wait(rig, "READY", 20.0)
    _req(url, "/api/lease/release", tok.engineer, {"lease": L["lease"]})


def test_size_host_and_origin_checks(stack):
    rig, src, srv, tok, url = stack
    big = json.dumps({"cmd": "START", "lease": "x" * 5000}).encode()
    assert _req(url, "/api/command", tok.operator, raw=big)[0] == 413
    host = url.split("//")[1].rstrip("/")
    assert _req(url, "/api/status", tok.viewer, headers={"Host": "evil.example:80"})[0] == 421
    assert _req(url, "/api/status", tok.viewer, headers={"Host": host})[0] == 200
    assert _req(url, "/api/stop", tok.operator, {}, headers={"Origin": "http://evil.example"})[0] == 403
    assert _state(rig) == "READY"  # the cross-site STOP did nothing
    # the security headers of the page
    r = urllib.request.urlopen(url, timeout=10)
    assert r.headers["X-Frame-Options"] == "DENY" and "default-src 'self'" in r.headers["Content-Security-Policy"]


def test_tokens_never_reach_the_logs(stack, caplog):
    rig, src, srv, tok, url = stack
    caplog.set_level(logging.DEBUG)
    _req(url, "/api/info", tok.engineer)
    _req(url, "/api/info", tok.viewer + "x")
    st_, L = _req(url, "/api/lease", tok.operator, {})
    _req(url, "/api/lease/release", tok.operator, {"lease": L.get("lease", "")})
    _req(url, "/api/command", tok.viewer, {"cmd": "START", "lease": "x"})
    text = caplog.text
    assert "aiohttp.access" in {r.name for r in caplog.records}  # the access log did run
    for secret in (tok.viewer, tok.operator, tok.engineer):
        assert secret not in text


JSONISH = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=40),
                       lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=12), c, max_size=4),
                       max_leaves=12)
FIELDS = st.sampled_from(["cmd", "lease", "alpha_rad", "beta_rad", "z_m", "duration_s", "client", "x", "é", "\u202e"])
BODIES = st.one_of(
    st.binary(max_size=300),  # not JSON, or not UTF-8
    st.text(max_size=200).map(lambda s: s.encode("utf-8", "surrogatepass")),
    JSONISH.map(lambda o: json.dumps(o).encode()),
    st.dictionaries(FIELDS, JSONISH, max_size=6).map(lambda o: json.dumps(o).encode()),
    st.integers(4097, 20000).map(lambda n: b'{"cmd": "' + b"S" * n + b'"}'),  # oversize
)
PATHS = st.sampled_from(["/api/command", "/api/setpoint", "/api/stop", "/api/lease/heartbeat", "/api/lease/release",
                         "/api/lease"])
ROLES_ = st.sampled_from([None, "viewer", "operator", "engineer", "bogus"])


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(path=PATHS, body=BODIES, role=ROLES_)
def test_fuzz_command_api_no_5xx_no_state_change(stack, path, body, role):
    rig, src, srv, tok, url = stack
    token = {"viewer": tok.viewer, "operator": tok.operator, "engineer": tok.engineer, "bogus": "b" * 30}.get(role)
    state0, n0, lease0 = _state(rig), len(rig.rt.events), srv.lease.id
    seq0 = rig.rt.events[-1]["seq"] if rig.rt.events else 0
    if path in ("/api/stop", "/api/lease") and role in ("operator", "engineer") and not body.strip():
        return  # an empty body is {}: the valid STOP, or taking the lease
    if path == "/api/stop" and role == "viewer" and not body.strip():
        return  # a viewer may stop too
    if path == "/api/stop" and role in ("viewer", "operator", "engineer"):
        try:
            if isinstance(json.loads(body), dict) and not json.loads(body):
                return  # the one valid STOP body ({}) would stop (tested above): not an invalid request
        except (ValueError, UnicodeDecodeError):
            pass
    if path == "/api/lease" and role in ("operator", "engineer"):
        try:
            d = json.loads(body)
            if isinstance(d, dict) and set(d) <= {"client"} and d.get("client") is None:
                return  # {} or {"client": null} take the lease: valid
        except (ValueError, UnicodeDecodeError):
            pass
    probe = _StallProbe()
    code, _ = _req(url, path, token, raw=body)
    assert code < 500, (code, path, body[:80])
    assert code >= 400, (code, path, body[:80])
    time.sleep(0.03)  # three ticks of the runtime: a command would have been taken
    stall = probe.stop()
    new = [e for e in list(rig.rt.events) if e["seq"] > seq0]
    assert not [e for e in new if e["code"] in ("COMMAND", "STOP", "SETPOINT", "HOLD")], new
    timing = [e for e in new if e["code"] in ("COMM_LOST", "DRIVE_FAULT", "LOOP_WATCHDOG")]
    if _state(rig) != state0 and timing and stall >= 0.2:
        # the whole process was kept from running for >= 0.2 s (the probe thread too: a stalled VM, seen
        # once in 8 real-time runs while the VM ran 50 % slower) and the runtime stopped on a fault of its
        # own timing (its drives' answers, its loop watchdog), logged, with no command event: not the
        # request's doing. Re-arm it as an operator would and go on
        rig.rt.command("RESET")
        rig.wait_state("OFF", 10.0)
        rig.rt.command("HOME")
        rig.wait_state("READY", 30.0)
        return
    assert _state(rig) == state0 and srv.lease.id == lease0


def test_replay_is_read_only_and_plays_in_order(stack, tmp_path):
    rig, src, srv, tok, url = stack
    folder = rig.cfg.record.folder
    rep = ReplaySource(folder, speed=20.0, loop=False)
    rep.start()
    ts = []
    for _ in range(5):
        f = rep.frame()
        ts.append(f["t_run"])
        assert len(f["legs"]["L"]) == 3 and f["state"] in ("OFF", "HOMING", "READY", "SETPOINT", "COMPENSATING", "HOLD",
                                                           "QUICK_STOP", "FAULT")
        time.sleep(0.05)
    assert ts == sorted(ts) and ts[-1] > ts[0]
    srv2 = ConsoleServer(rep, tok, port=0)
    u2 = srv2.serve_in_thread()
    try:
        assert _req(u2, "/api/stop", tok.operator, {})[0] == 409
        assert _req(u2, "/api/lease", tok.operator, {})[0] == 409
        st_, info = _req(u2, "/api/info", tok.viewer)
        assert st_ == 200 and info["source"] == "replay" and not info["controllable"]
    finally:
        srv2.shutdown()


def _dump_events(rig):
    return [(e["code"], e["text"][:80]) for e in list(rig.rt.events)]


# ------------------------------------------------------------------ against the fake runtime (issue 15)
class Console:
    """A console server in front of a :class:`FakeRuntime` (``fake``), through a real ``RuntimeSource``."""

    def __init__(self, tmp_path: Path, *, timeout_s: float = 0.5, lease_ttl_s: float = 3.0, state: str = "READY",
                 **server) -> None:
        self.key_file = cm.create_key(tmp_path / "control.key")
        self.fake = FakeRuntime(cm.load_key(self.key_file), state=state)
        self.src = RuntimeSource(self.fake.address, self.key_file, timeout_s=timeout_s)
        self.src.start()
        self.tok = Tokens.generate()
        self.srv = ConsoleServer(self.src, self.tok, port=0, lease_ttl_s=lease_ttl_s, **server)
        self.url = self.srv.serve_in_thread()

    def lease(self, role: str = "operator") -> str:
        st_, L = _req(self.url, "/api/lease", getattr(self.tok, role), {})
        assert st_ == 200, L
        return L["lease"]

    def close(self) -> None:
        self.srv.shutdown()
        self.src.stop()
        self.fake.close()


@pytest.fixture
def console(tmp_path):
    c = Console(tmp_path)
    yield c
    c.close()


def test_parse_client_message_refuses_all_that_is_not_a_small_flat_object():
    assert parse_client_message('{"type": "heartbeat", "lease": "x"}') == {"type": "heartbeat", "lease": "x"}
    assert parse_client_message(b'{"a": [1, {"b": 2}]}') == {"a": [1, {"b": 2}]}
    bad = ["[" * 100000, "[" * 4000, '{"a":' * 1000 + "1" + "}" * 1000, "[" * 17 + "]" * 17, '{"a":' * 17 + "1" + "}" * 17, b"\xff\xfe",
           "\ud800", '{"a": NaN}', '{"a": Infinity}', "[1, 2]", '"text"', "null", "", "{", '{"a": 1' + "1" * 4100 + "}",
           b'{"a": 1}' + b" " * 5000, 12, None, ["x"]]
    for d in bad:
        with pytest.raises(ValueError):
            parse_client_message(d)
    # a NaN may reach the schema on REST (which then names its field); still no other exception
    assert math.isnan(parse_client_message('{"a": NaN}', allow_constants=True)["a"])


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.binary(max_size=600), st.text(max_size=300),
                 st.integers(0, 6000).map(lambda n: "[" * n), st.integers(0, 3000).map(lambda n: '{"a":' * n)))
def test_fuzz_parse_client_message_raises_only_value_errors(data):
    try:
        out = parse_client_message(data)
    except ValueError:
        return
    assert isinstance(out, dict)


def test_requests_are_signed_with_the_users_role_and_forged_answers_ignored(console):
    c = console
    time.sleep(0.3)
    polls = c.fake.of("STATUS")
    assert len(polls) >= 4 and {(r[2], r[3]) for r in polls} == {("console:poll", "viewer")}
    # an unsigned request gets no answer: the fake, like the runtime, drops it (the console never sends one)
    assert c.fake.unsigned == 0
    c.fake.forge = True
    lease = c.lease("operator")
    ignored0 = c.src.ignored
    st_, r = _req(c.url, "/api/command", c.tok.operator, {"lease": lease, "cmd": "START"})
    assert st_ == 200 and r["state"] == "COMPENSATING", r  # the signed answer, not the forged nor the unsigned one
    assert c.src.ignored >= ignored0 + 2
    t, cmd, who, role, _ = c.fake.of("START")[-1]
    assert (who, role) == ("console:operator", "operator")
    time.sleep(0.2)
    assert c.src.frame()["state"] == "COMPENSATING"  # the forged STATUS answers never reached the frame


def test_an_answer_to_another_request_is_not_an_answer(console):
    c = console
    lease = c.lease()
    c.fake.wrong_ctr = True
    t0 = time.monotonic()
    st_, e = _req(c.url, "/api/command", c.tok.operator, {"lease": lease, "cmd": "START"})
    assert st_ == 503 and "did not answer START" in e["error"]["message"], (st_, e)
    assert 0.4 < time.monotonic() - t0 < 2.0


def test_a_slow_runtime_delays_no_other_clients_stop(tmp_path):
    c = Console(tmp_path, timeout_s=3.0)
    try:
        lease = c.lease("operator")
        c.fake.delay.update(STATUS=2.0, START=2.0)
        with ThreadPoolExecutor(4) as pool:
            t_start = time.monotonic()
            start = pool.submit(_req, c.url, "/api/command", c.tok.operator, {"lease": lease, "cmd": "START"})
            time.sleep(0.3)  # START sent, its answer 1.7 s away; the poller's STATUS pending too
            assert c.fake.of("START") and not start.done()
            t_stop = time.monotonic()
            st_, r = pool.submit(_req, c.url, "/api/stop", c.tok.viewer, {}).result()
            t_answered = time.monotonic()
            stops = c.fake.of("STOP")
            assert stops and stops[0][0] - t_stop < 0.1, stops[0][0] - t_stop  # on the wire within 100 ms
            assert st_ == 200 and r["accepted"] and r["state"] == "QUICK_STOP", (st_, r)
            assert t_answered - t_stop < 0.3, t_answered - t_stop  # answered promptly
            assert (stops[0][2], stops[0][3]) == ("console:viewer", "viewer")
            # the slow START was awaited, not blocking: it answers when the runtime does
            st_s, _ = start.result(timeout=5)
            assert st_s == 200 and 1.9 < time.monotonic() - t_start < 3.0
            # meanwhile the poller kept its 20 Hz (the runtime's deadman hears the console)
            t = c.fake.t0
            polls = [r_[0] for r_ in c.fake.of("STATUS") if r_[0] > t_start]
            assert len(polls) >= 0.6 * (time.monotonic() - t_start) / 0.05, len(polls)
    finally:
        c.close()


def test_viewer_may_stop_and_stop_needs_a_token(console):
    c = console
    for token in (None, "not-a-token-at-all-xxxx"):
        assert _req(c.url, "/api/stop", token, {})[0] == 401
    assert not c.fake.of("STOP")
    st_, r = _req(c.url, "/api/stop", c.tok.viewer, {})  # no lease needed
    assert st_ == 200 and r["accepted"] and c.fake.latched
    assert c.fake.of("STOP")[-1][3] == "viewer"


def test_start_and_home_while_latched_answer_the_refusal(console):
    c = console
    lease = c.lease("engineer")
    assert _req(c.url, "/api/stop", c.tok.operator, {})[0] == 200
    for cmd in ("START", "HOME"):
        st_, e = _req(c.url, "/api/command", c.tok.engineer, {"lease": lease, "cmd": cmd})
        assert st_ == 409, (cmd, st_, e)
        assert e["error"]["message"] == f"{cmd.lower()} ignored in QUICK_STOP (reset first)" and e["error"]["state"] == "QUICK_STOP"
    assert _req(c.url, "/api/command", c.tok.engineer, {"lease": lease, "cmd": "RESET"})[0] == 200
    assert _req(c.url, "/api/command", c.tok.engineer, {"lease": lease, "cmd": "HOME"})[0] == 200


def test_a_role_the_runtime_refuses_is_403(console):
    c = console
    c.fake.roles["HOME"] = "engineer"  # a runtime stricter than the console
    lease = c.lease("operator")
    st_, e = _req(c.url, "/api/command", c.tok.operator, {"lease": lease, "cmd": "HOME"})
    assert st_ == 403 and e["error"]["parameter"] == "role" and e["error"]["limit"] == "engineer", e
    assert "needs the engineer role" in e["error"]["message"]


@pytest.mark.parametrize("field, raw, shown", [
    ("alpha_rad", "1" * 400, "<integer of 400 digits>"),  # crashed the runtime before issue 15
    ("alpha_rad", "NaN", None),
    ("beta_rad", "Infinity", None),
    ("z_m", "true", True),
    ("duration_s", '"2.0"', "2.0"),
    ("alpha_rad", '{"x": 1}', "<dict>"),
    ("beta_rad", "[0.1]", "<list>"),
    ("z_m", "null", None),
    ("alpha_rad", "1e7", 1e7),
])
def test_setpoint_bodies_are_checked_before_they_are_forwarded(console, field, raw, shown):
    c = console
    lease = c.lease("engineer")
    body = {"alpha_rad": "0.01", "beta_rad": "0.0", "z_m": "1.2", "duration_s": "2.0", field: raw}
    text = '{"lease": "%s", %s}' % (lease, ", ".join(f'"{k}": {v}' for k, v in body.items()))
    st_, e = _req(c.url, "/api/setpoint", c.tok.engineer, raw=text.encode())
    assert st_ == 400, (st_, e)
    assert e["error"]["parameter"] == field and e["error"]["limit"], e
    if shown is not None:
        assert e["error"]["value"] == shown, e
    assert not c.fake.of("SETPOINT")  # nothing reached the runtime


def test_a_valid_setpoint_goes_out_and_the_runtimes_range_refusal_is_422(console):
    c = console
    lease = c.lease("engineer")
    ok = {"alpha_rad": 0.05, "beta_rad": -0.02, "z_m": 1.2, "duration_s": 2}
    st_, r = _req(c.url, "/api/setpoint", c.tok.engineer, dict(ok, lease=lease))
    assert st_ == 200 and r["state"] == "SETPOINT"
    assert c.fake.of("SETPOINT")[-1][4] == ok and c.fake.of("SETPOINT")[-1][2:4] == ("console:engineer", "engineer")
    st_, e = _req(c.url, "/api/setpoint", c.tok.engineer, dict(ok, alpha_rad=0.5, lease=lease))
    assert st_ == 422 and e["error"]["parameter"] == "alpha_rad" and "0.2" in e["error"]["limit"], e


class _StallProbe:
    """A thread that sleeps 5 ms at a time and keeps the largest overshoot: how long this process was
    kept from running (a VM's steal time, a loaded host). Timing bounds in real time are stated as
    nominal + the stall measured in the same run (issue 15's rule (b))."""

    def __init__(self):
        import threading

        self.max_s = 0.0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        while not self._stop.is_set():
            t0 = time.monotonic()
            time.sleep(0.005)
            self.max_s = max(self.max_s, time.monotonic() - t0 - 0.005)

    def stop(self) -> float:
        self._stop.set()
        self._t.join(1.0)
        return self.max_s


def test_lease_end_retries_hold_until_the_runtime_acknowledges(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="helideck.console")
    c = Console(tmp_path, lease_ttl_s=0.5, state="COMPENSATING")
    probe = _StallProbe()
    try:
        time.sleep(0.2)  # the poller has the state
        c.fake.drop["HOLD"] = 3
        lease = c.lease("operator")
        assert lease
        t0 = time.monotonic()  # no heartbeat: the lease expires after 0.5 s
        while time.monotonic() - t0 < 5.0 and not (c.srv.lease_events and c.srv.lease_events[-1]["hold"]):
            time.sleep(0.02)
        ev = c.srv.lease_events[-1]
        assert ev["hold"] and ev["tries"] == 4 and ev["why"] == "no heartbeat", ev
        holds = c.fake.of("HOLD")
        assert len(holds) == 4 and c.fake.state == "HOLD"
        gaps = [b[0] - a[0] for a, b in zip(holds, holds[1:])]
        stall = probe.stop()
        # every 0.2 s: no sooner than 0.15 s, no later than 0.4 s plus what this process lost to a stall
        assert all(0.15 < g < 0.4 + stall for g in gaps), (gaps, stall)
        assert {h[3] for h in holds} == {"operator"}  # the holder's role: the runtime wants operator for HOLD
        assert len([r for r in caplog.records if "not acknowledged" in r.getMessage()]) == 3
    finally:
        probe.stop()
        c.close()


def test_hold_retries_are_bounded(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="helideck.console")
    c = Console(tmp_path, state="COMPENSATING")
    c.srv.hold_for_s = 1.0
    try:
        time.sleep(0.2)
        c.fake.drop["HOLD"] = 10 ** 6
        lease = c.lease("operator")
        assert _req(c.url, "/api/lease/release", c.tok.operator, {"lease": lease})[0] == 200
        time.sleep(1.6)
        ev = c.srv.lease_events[-1]
        assert ev.get("gave_up") and not ev["hold"] and ev["tries"] == 5, ev
        assert len(c.fake.of("HOLD")) == 5
        assert any("never acknowledged" in r.getMessage() for r in caplog.records)
    finally:
        c.close()


def test_the_websocket_survives_deep_and_oversize_messages(console):
    import aiohttp

    c = console
    ws_url = c.url.replace("http", "ws") + "api/ws"

    async def run():
        async with aiohttp.ClientSession() as s:
            # an authentication message nested 4000 deep (within 4 KiB): refused, closed 4401, no traceback
            async with s.ws_connect(ws_url) as ws:
                await ws.send_str("[" * 4000)
                m = await ws.receive_json(timeout=5)
                assert m["type"] == "error" and m["error"]["status"] == 401
                await ws.receive(timeout=5)
                assert ws.close_code == 4401
            async with s.ws_connect(ws_url) as ws:
                await ws.send_json({"type": "auth", "token": c.tok.operator})
                hello = await ws.receive_json(timeout=5)
                assert hello["type"] == "hello" and hello["role"] == "operator"
                for bad in ("[" * 4000, '{"type": "heartbeat", "lease": ' + "[" * 2000 + "]" * 2000 + "}",
                            '{"type": "heartbeat", "lease": NaN}', "\x00\xff"):
                    await ws.send_str(bad)
                # the same socket still serves telemetry afterwards
                n = 0
                while n < 5:
                    m = await ws.receive_json(timeout=5)
                    n += m["type"] == "telemetry"
                assert not ws.closed
            # "[" * 100000: over 4 KiB, the socket closes (1009); the server keeps serving everyone else
            async with s.ws_connect(ws_url) as ws:
                await ws.send_json({"type": "auth", "token": c.tok.viewer})
                await ws.receive_json(timeout=5)
                await ws.send_str("[" * 100000)
                while True:
                    m = await ws.receive(timeout=5)
                    if m.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR):
                        break
                assert ws.close_code == 1009
            async with s.ws_connect(ws_url) as ws:
                await ws.send_json({"type": "auth", "token": c.tok.viewer})
                assert (await ws.receive_json(timeout=5))["type"] == "hello"

    asyncio.run(run())
    assert c.srv.bad_messages >= 5
    assert _req(c.url, "/api/status", c.tok.viewer)[0] == 200


def test_the_holders_websocket_closing_sends_hold(tmp_path):
    import aiohttp

    c = Console(tmp_path, state="COMPENSATING")
    try:
        time.sleep(0.2)
        ws_url = c.url.replace("http", "ws") + "api/ws"

        async def run():
            async with aiohttp.ClientSession() as s:
                async with s.ws_connect(ws_url) as ws:
                    await ws.send_json({"type": "auth", "token": c.tok.operator})
                    hello = await ws.receive_json(timeout=5)
                    st_, L = await asyncio.to_thread(_req, c.url, "/api/lease", c.tok.operator, {"client": hello["client"]})
                    assert st_ == 200

        asyncio.run(run())
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0 and not c.fake.of("HOLD"):
            time.sleep(0.02)
        assert c.fake.of("HOLD") and c.fake.state == "HOLD" and not c.srv.lease.held
    finally:
        c.close()


def test_tls_serves_https_with_hsts_and_refuses_plain_http(tmp_path):
    import aiohttp

    cert, key = self_signed(tmp_path)
    c = Console(tmp_path, allow_remote=True, tls_cert=cert, tls_key=key)  # --allow-remote, bound on loopback
    try:
        assert c.url.startswith("https://127.0.0.1:")
        trust = ssl.create_default_context(cafile=str(cert))

        async def run():
            async with aiohttp.ClientSession() as s:
                async with s.get(c.url + "api/info", ssl=trust, headers={"Authorization": "Bearer " + c.tok.viewer}) as r:
                    assert r.status == 200 and (await r.json())["role"] == "viewer"
                    assert r.headers["Strict-Transport-Security"] == "max-age=31536000"
                async with s.get(c.url + "api/info", ssl=trust) as r:  # an error carries it too
                    assert r.status == 401 and r.headers["Strict-Transport-Security"] == "max-age=31536000"
                async with s.post(c.url + "api/stop", ssl=trust, json={},
                                  headers={"Authorization": "Bearer " + c.tok.viewer}) as r:
                    assert r.status == 200
                with pytest.raises(aiohttp.ClientError):  # plain HTTP to the TLS port
                    async with s.get(c.url.replace("https", "http") + "api/info", headers={"Authorization": "Bearer " + c.tok.viewer}) as r:
                        await r.read()
                with pytest.raises(aiohttp.ClientConnectorCertificateError):  # a client that does not trust it
                    async with s.get(c.url + "api/info", ssl=ssl.create_default_context()) as r:
                        await r.read()

        asyncio.run(run())
        assert c.fake.latched  # the STOP over TLS went through
    finally:
        c.close()


def test_plain_http_has_no_hsts(console):
    with urllib.request.urlopen(console.url, timeout=10) as r:
        assert r.headers.get("Strict-Transport-Security") is None and r.headers["X-Frame-Options"] == "DENY"


def test_remote_needs_tls_and_tls_files_are_checked(tmp_path):
    class Dummy:
        kind, controllable = "x", False

    with pytest.raises(ConfigError, match="--allow-remote is invalid without TLS: must come with --tls-cert"):
        ConsoleServer(Dummy(), Tokens.generate(), host="127.0.0.1", allow_remote=True)
    with pytest.raises(ConfigError, match="--allow-remote is invalid without TLS"):
        ConsoleServer(Dummy(), Tokens.generate(), host="10.1.2.3", allow_remote=True, tokens_given=True)
    cert, key = self_signed(tmp_path)
    with pytest.raises(ConfigError, match="go together"):
        tls_context(cert, None)
    with pytest.raises(ConfigError, match="--tls-key = .* must be a readable PEM file"):
        tls_context(cert, tmp_path / "nope.pem")
    with pytest.raises(ConfigError, match="matching private key"):
        tls_context(cert, cert)
    enc = tmp_path / "enc.pem"
    subprocess.run(["openssl", "pkey", "-in", str(key), "-aes128", "-passout", "pass:secret", "-out", str(enc)],
                   check=True, capture_output=True)
    with pytest.raises(ConfigError, match="unencrypted private key"):
        tls_context(cert, enc)
    assert tls_context(cert, key) is not None and tls_context(None, None) is None


def test_the_control_key_is_required_and_must_be_private(tmp_path):
    with pytest.raises(ConfigError, match="--control-key is needed"):
        RuntimeSource("127.0.0.1:9100")
    k = cm.create_key(tmp_path / "k")
    os.chmod(k, 0o644)
    with pytest.raises(ConfigError, match="chmod 600"):
        RuntimeSource("127.0.0.1:9100", k)
    with pytest.raises(ConfigError, match="an existing key file"):
        RuntimeSource("127.0.0.1:9100", tmp_path / "missing")
    # the wrong key: the runtime drops every request, so the console's start says so
    fake = FakeRuntime(b"r" * 32)
    try:
        with pytest.raises(ConfigError, match="with this --control-key"):
            RuntimeSource(fake.address, b"c" * 32, timeout_s=0.3).start()
        assert fake.unsigned >= 1 and not fake.received
    finally:
        fake.close()


def test_simulate_source_gives_the_runtime_its_key_and_deadman(tmp_path):
    src = SimulateSource("default", folder=tmp_path / "sim", duration_s=60.0)
    rt = src.config["runtime"]
    assert rt["control_key_file"] == str((tmp_path / "sim" / "control.key").resolve())
    assert Path(rt["control_key_file"]).is_absolute() and rt["deadman_s"] == 2.0
    assert not (tmp_path / "sim").exists()  # nothing written before start()
    src.stop()


def test_token_compare_is_constant_time_and_checks_every_role(monkeypatch):
    """B6: the token check goes through hmac.compare_digest for every role, whatever matches (no early
    exit that a timing could tell apart), and never through ==."""
    import hmac as _hmac

    from helideck.io import console as C

    calls = []
    real = _hmac.compare_digest
    monkeypatch.setattr(C.hmac, "compare_digest", lambda a, b: (calls.append((a, b)), real(a, b))[1])
    t = Tokens.generate()
    for tok, role in ((t.viewer, "viewer"), (t.engineer, "engineer"), ("x" * 30, None)):
        calls.clear()
        assert t.role_of(tok) == role
        assert len(calls) == 3 and {b for _, b in calls} == {t.viewer.encode(), t.operator.encode(), t.engineer.encode()}
