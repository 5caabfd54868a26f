"""The console's server and API (issue 10; docs/console.md): roles, lease, STOP, checks, fuzzing.

The server stands in front of a real runtime: the loopback rig of the runtime tests (simulated drives on
Modbus TCP, an MRU stream on UDP, :class:`helideck.io.runtime.Runtime` in a thread) with its control
port, reached through :class:`helideck.io.console.RuntimeSource` as ``helideck console --runtime`` does.
"""

from __future__ import annotations

import json
import logging
import time
import urllib.error
import urllib.request

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helideck.errors import ConfigError
from helideck.io.console import ConsoleServer, Lease, ReplaySource, RuntimeSource, Tokens
from runtime_harness import Rig, config, free_port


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
    # the console's tests, not the runtime's timing: 100 Hz and a drive timeout with room for a loaded machine
    cfg = config(tmp, runtime={"commands": ["HOME"], "control_port": port, "fade_s": 0.5, "rate_hz": 100.0},
                 supervisor={"hold_s": 0.3, "recover_s": 0.5}, drives={"timeout_ms": 100.0, "watchdog_ms": 500, "max_missed": 3})
    rig = Rig(tmp, cfg=cfg, duration_s=150.0).start()
    rig.wait_state("READY", 30.0)
    src = RuntimeSource(f"127.0.0.1:{port}")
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
    for path, body in (("/api/command", {"cmd": "START", "lease": "x"}), ("/api/stop", {}), ("/api/lease", {}),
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
    # latched: START does nothing until RESET
    _req(url, "/api/command", tok.engineer, {"lease": L["lease"], "cmd": "START"})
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
    if path == "/api/stop" and role in ("operator", "engineer"):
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
    code, _ = _req(url, path, token, raw=body)
    assert code < 500, (code, path, body[:80])
    assert code >= 400, (code, path, body[:80])
    time.sleep(0.03)  # three ticks of the runtime: a command would have been taken
    new = [e for e in list(rig.rt.events) if e["seq"] > seq0]
    assert _state(rig) == state0 and srv.lease.id == lease0
    assert not [e for e in new if e["code"] in ("COMMAND", "STOP", "SETPOINT", "HOLD")], new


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
