// helideck operator console: the browser side of docs/console.md (API version 1).
// No build step: an ES module importing the vendored three.js and uPlot. The API speaks SI and radians;
// degrees appear only here, on the screen.

import * as THREE from "./vendor/three.module.js";
import uPlot from "./vendor/uPlot.esm.js";

const DEG = 180 / Math.PI;
const RAD = Math.PI / 180;
const WINDOW_S = 60;              // plotted history
const TOKEN_KEY = "helideck.console.token";
const LEG_COLOURS = ["#f08c00", "#4dabf7", "#da77f2"];   // legs 1..3, the same in the 3-D view and the plots

const $ = (id) => document.getElementById(id);

// ---------------------------------------------------------------------------------------------------------
// state exposed for tests and for the curious (window.helideck)

const lease = { id: null, ttl_s: null, held: false, role: null, mine: false };
const hd = { lastFrame: null, info: null, connected: false, lease, events: [], client: null, renders: 0, legs3d: [null, null, null], legs3dOf: null };
window.helideck = hd;

let token = null;

// ---------------------------------------------------------------------------------------------------------
// token: from the URL fragment (never sent to the server), kept for this tab in sessionStorage

function readToken() {
  const m = /(?:^#|&)token=([^&]+)/.exec(location.hash);
  if (m) {
    const t = decodeURIComponent(m[1]);
    sessionStorage.setItem(TOKEN_KEY, t);
    history.replaceState(null, "", location.pathname + location.search);
    return t;
  }
  return sessionStorage.getItem(TOKEN_KEY);
}

function showLogin(err) {
  setConn("down", "no token");
  $("login").hidden = false;
  $("login-err").textContent = err || "";
  $("login-token").focus();
}

$("login-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const t = $("login-token").value.trim();
  if (!t) return;
  sessionStorage.setItem(TOKEN_KEY, t);
  token = t;
  $("login").hidden = true;
  start();
});

$("sign-out").addEventListener("click", () => {
  releaseLease(true);
  sessionStorage.removeItem(TOKEN_KEY);
  location.reload();
});

// ---------------------------------------------------------------------------------------------------------
// message line (never alert())

let msgTimer = null;
function say(text, kind = "info", sticky = false) {
  const el = $("message");
  el.textContent = text;
  el.dataset.kind = text ? kind : "none";
  clearTimeout(msgTimer);
  if (text && !sticky) msgTimer = setTimeout(() => say(""), kind === "error" || kind === "warn" ? 15000 : 6000);
}

function describeError(status, body, what) {
  // the console answers {"error": {"message", "parameter", "value", "limit"}} (or a plain string)
  const e = body && body.error;
  let detail = "";
  if (e && typeof e === "object") {
    detail = e.message ? String(e.message) : "";
    if (status === 422 && e.parameter !== undefined) {
      const v = e.value !== undefined ? ` = ${fmtAny(e.value)}` : "";
      const l = e.limit !== undefined ? `, limit ${fmtAny(e.limit)}` : "";
      const p = `${e.parameter}${v}${l}`;
      if (!detail.includes(String(e.parameter))) detail = detail ? `${detail} (${p})` : p;
    }
  } else if (typeof e === "string") {
    detail = e;
  }
  const holder = (body && body.holder_role) || (e && typeof e === "object" && e.holder_role);
  if (holder && !detail.includes(holder)) detail += (detail ? "; " : "") + `the lease is held by the ${holder}`;
  const why = {
    401: "the token was not accepted",
    403: "not allowed",
    409: "refused",
    413: "request too large",
    421: "wrong host",
    422: "invalid request",
    503: "the source cannot do this now",
  }[status] || `HTTP ${status}`;
  return `${what}: ${why}${detail ? " \u2014 " + detail : ""}`;
}

function fmtAny(v) {
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toPrecision(4);
  if (v === undefined) return "?";
  return JSON.stringify(v);
}

// ---------------------------------------------------------------------------------------------------------
// REST

async function api(method, path, body, what) {
  const opt = { method, headers: { Authorization: `Bearer ${token}` } };
  if (body !== undefined) {
    opt.headers["Content-Type"] = "application/json";
    opt.body = JSON.stringify(body);
  }
  let r;
  try {
    r = await fetch(path, opt);
  } catch (err) {
    const e = new Error(`${what || path}: no answer from the console (${err.message})`);
    e.status = 0;
    throw e;
  }
  let data = null;
  try { data = await r.json(); } catch { /* empty or not JSON */ }
  if (!r.ok) {
    const e = new Error(describeError(r.status, data, what || path));
    e.status = r.status;
    e.body = data;
    throw e;
  }
  return data;
}

// ---------------------------------------------------------------------------------------------------------
// lease: take, heartbeat every second, release

let hbTimer = null;

function setLease(id, ttl) {
  lease.id = id;
  lease.ttl_s = ttl ?? null;
  lease.mine = id !== null;
  if (lease.mine) { lease.held = true; lease.role = hd.info ? hd.info.role : lease.role; }
  clearInterval(hbTimer);
  hbTimer = null;
  if (id !== null) hbTimer = setInterval(heartbeat, 1000);
  updateControls();
}

async function takeLease() {
  try {
    // the websocket's client id (from hello) ties the lease to this page: it ends when the page closes
    let r;
    try {
      r = await api("POST", "/api/lease", hd.client ? { client: hd.client } : {}, "Take control");
    } catch (e) {
      if (!(hd.client && e.status === 422)) throw e;
      r = await api("POST", "/api/lease", {}, "Take control");   // a console that takes no client id
    }
    setLease(r.lease, r.ttl_s);
    say("You have control (lease held; it is kept alive every second while this page is open).", "ok");
  } catch (e) {
    say(e.message, "error");
  }
}

async function heartbeat() {
  if (lease.id === null) return;
  const id = lease.id;
  try {
    const r = await api("POST", "/api/lease/heartbeat", { lease: id }, "Lease heartbeat");
    if (r && r.ttl_s) lease.ttl_s = r.ttl_s;
  } catch (e) {
    if (lease.id !== id) return;
    if (e.status === 0) return;          // no answer: keep trying until the server's ttl ends it
    setLease(null);
    say(`Control lost: ${e.message}`, "error", true);
  }
}

async function releaseLease(quiet = false) {
  const id = lease.id;
  if (id === null) return;
  setLease(null);
  try {
    await api("POST", "/api/lease/release", { lease: id }, "Release");
    if (!quiet) say("Control released.", "info");
  } catch (e) {
    if (!quiet) say(e.message, "error");
  }
}

// the page goes away: hand the lease back (keepalive lets the request outlive the page)
window.addEventListener("pagehide", () => {
  if (lease.id === null || !token) return;
  try {
    fetch("/api/lease/release", {
      method: "POST", keepalive: true,
      headers: { Authorization: `Bearer ${token}`, "Content-Type": "application/json" },
      body: JSON.stringify({ lease: lease.id }),
    });
  } catch { /* best effort: the websocket's close ends the lease anyway */ }
});

async function command(cmd) {
  if (lease.id === null) { say(`${cmd}: take control first.`, "error"); return; }
  try {
    await api("POST", "/api/command", { lease: lease.id, cmd }, cmd);
    say(`${cmd} accepted.`, "ok");
  } catch (e) {
    say(e.message, "error");
    if (e.status === 409 && /lease/i.test(JSON.stringify(e.body || ""))) setLease(null);
  }
}

async function stop() {
  try {
    await api("POST", "/api/stop", {}, "STOP");
    say("STOP requested: the platform stops and stays latched until RESET.", "warn");
  } catch (e) {
    say(e.message, "error", true);
  }
}

$("stop").addEventListener("click", stop);
$("take-lease").addEventListener("click", takeLease);
$("release-lease").addEventListener("click", () => releaseLease(false));
for (const c of ["home", "start", "hold", "reset"]) $(`cmd-${c}`).addEventListener("click", () => command(c.toUpperCase()));

// ---------------------------------------------------------------------------------------------------------
// set-point panel (engineer)

function spRanges() {
  const L = (hd.info && hd.info.limits) || {};
  return {
    alpha: [-(L.alpha_max_rad ?? 0) * DEG, (L.alpha_max_rad ?? 0) * DEG],
    beta: [-(L.beta_max_rad ?? 0) * DEG, (L.beta_max_rad ?? 0) * DEG],
    z: [L.z_min_m, L.z_max_m],
    duration: [L.duration_min_s, L.duration_max_s],
  };
}

function setupSetpoint() {
  const R = spRanges();
  const digits = { alpha: 1, beta: 1, z: 3, duration: 1 };
  for (const k of Object.keys(R)) {
    const [lo, hi] = R[k];
    const inp = $(`sp-${k}`);
    if (Number.isFinite(lo)) inp.min = String(+lo.toFixed(6));
    if (Number.isFinite(hi)) inp.max = String(+hi.toFixed(6));
    $(`sp-${k}-range`).textContent = Number.isFinite(lo) && Number.isFinite(hi)
      ? `${lo.toFixed(digits[k])} \u2026 ${hi.toFixed(digits[k])}` : "";
  }
  const g = hd.info && hd.info.geometry;
  if ($("sp-z").value === "" && g && g.home_pose) {
    let z = g.home_pose[2];
    if (Number.isFinite(R.z[0])) z = Math.max(z, R.z[0]);
    if (Number.isFinite(R.z[1])) z = Math.min(z, R.z[1]);
    $("sp-z").value = z.toFixed(3);
  }
  const d = +$("sp-duration").value;
  if (Number.isFinite(R.duration[0]) && d < R.duration[0]) $("sp-duration").value = R.duration[0];
  if (Number.isFinite(R.duration[1]) && d > R.duration[1]) $("sp-duration").value = R.duration[1];
}

$("sp-current").addEventListener("click", () => {
  const f = hd.lastFrame;
  if (!f || !f.pose) { say("No pose yet.", "error"); return; }
  $("sp-alpha").value = (f.pose[3] * DEG).toFixed(2);
  $("sp-beta").value = (f.pose[4] * DEG).toFixed(2);
  $("sp-z").value = f.pose[2].toFixed(3);
});

$("sp-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  if (lease.id === null) { say("Move: take control first.", "error"); return; }
  const R = spRanges();
  const names = { alpha: "roll \u03b1", beta: "pitch \u03b2", z: "heave z", duration: "duration" };
  const units = { alpha: "deg", beta: "deg", z: "m", duration: "s" };
  const v = {};
  for (const k of Object.keys(R)) {
    const x = parseFloat($(`sp-${k}`).value);
    if (!Number.isFinite(x)) { say(`Move: ${names[k]} is not a number.`, "error"); return; }
    const [lo, hi] = R[k];
    if ((Number.isFinite(lo) && x < lo - 1e-9) || (Number.isFinite(hi) && x > hi + 1e-9)) {
      say(`Move: ${names[k]} = ${x} ${units[k]} is outside ${lo.toFixed(3)} \u2026 ${hi.toFixed(3)} ${units[k]}.`, "error");
      return;
    }
    v[k] = x;
  }
  const body = { lease: lease.id, alpha_rad: v.alpha * RAD, beta_rad: v.beta * RAD, z_m: v.z, duration_s: v.duration };
  try {
    await api("POST", "/api/setpoint", body, "Move");
    say(`Moving to \u03b1 ${v.alpha.toFixed(2)}\u00b0, \u03b2 ${v.beta.toFixed(2)}\u00b0, z ${v.z.toFixed(3)} m in ${v.duration} s.`, "ok");
  } catch (e) {
    say(e.message, "error");
  }
});

// ---------------------------------------------------------------------------------------------------------
// controls' enabled state

function updateControls() {
  const info = hd.info;
  const role = info ? info.role : null;
  const canControl = role === "operator" || role === "engineer";
  const controllable = info ? info.controllable !== false : false;
  setHidden($("control-panel"), !canControl);
  setHidden($("setpoint-panel"), role !== "engineer");
  const mine = lease.id !== null;
  setDisabled($("take-lease"), mine || !controllable);
  setDisabled($("release-lease"), !mine);
  for (const c of ["home", "start", "hold", "reset"]) setDisabled($(`cmd-${c}`), !mine);
  setDisabled($("sp-move"), !mine);
  // STOP for every role, viewer included: anyone who can see the deck can stop it (REFERENCES.md section 6)
  const stopOk = role !== null && controllable;
  setDisabled($("stop"), !stopOk);
  const stopTitle = stopOk
    ? "Software stop request: the platform makes a quick stop and stays latched until RESET. It does not replace the hardwired emergency stop."
    : (!controllable ? "This source (a replay) has no control." : "Not connected yet.");
  if ($("stop").title !== stopTitle) $("stop").title = stopTitle;

  let who;
  if (!info) who = "\u2013";
  else if (mine) who = "you hold the lease";
  else if (lease.held) who = `held by ${lease.role ? "an " + lease.role : "another client"}`;
  else who = "free";
  if (!controllable && info) who = "read-only source";
  setText($("lease-text"), who);
  setData($("lease-text"), "mine", mine ? "yes" : "no");

  let hint;
  if (!controllable) hint = "This source has no control (a replay is read-only).";
  else if (mine) hint = "You have control. HOME \u2192 READY, START compensates, HOLD holds, RESET clears a latched stop.";
  else if (lease.held) hint = `Another client (${lease.role || "unknown role"}) has control; STOP is always available.`;
  else hint = "Take control to command the platform.";
  setText($("cmd-hint"), hint);
  setText($("lease-info"), mine ? "" : (lease.held ? `The lease is held by ${lease.role ? "an " + lease.role : "another client"}.` : ""));
}

// ---------------------------------------------------------------------------------------------------------
// 3-D view (three.js, z up)

const view = { el: $("view3d") };

function rotXY(roll, pitch) { return new THREE.Euler(roll, pitch, 0, "XYZ"); }  // Rx(roll) Ry(pitch)

function makeDeckTexture() {
  const c = document.createElement("canvas");
  c.width = c.height = 512;
  const g = c.getContext("2d");
  g.fillStyle = "#2f3b36";
  g.beginPath(); g.arc(256, 256, 256, 0, 2 * Math.PI); g.fill();
  g.strokeStyle = "#f1f3f5"; g.lineWidth = 14;
  g.beginPath(); g.arc(256, 256, 242, 0, 2 * Math.PI); g.stroke();
  g.strokeStyle = "#fcc419"; g.lineWidth = 22;                  // touchdown/positioning circle
  g.beginPath(); g.arc(256, 256, 150, 0, 2 * Math.PI); g.stroke();
  g.fillStyle = "#f8f9fa";                                      // the H, its bars along the platform's x
  g.fillRect(176, 196, 160, 30);
  g.fillRect(176, 286, 160, 30);
  g.fillRect(240, 196, 32, 120);
  const t = new THREE.CanvasTexture(c);
  t.colorSpace = THREE.SRGBColorSpace;
  t.anisotropy = 4;
  return t;
}

function helicopter(h, mat) {
  // a simple helicopter inside the box length x width x height given by the server, nose to +x
  const grp = new THREE.Group();
  const L = h.length_m, W = h.width_m, H = h.height_m;
  const box = (sx, sy, sz, x, y, z, m = mat.body) => {
    const b = new THREE.Mesh(new THREE.BoxGeometry(sx, sy, sz), m);
    b.position.set(x, y, z);
    grp.add(b);
    return b;
  };
  const gearH = 0.18 * H;
  // wheels: the nose wheel and two mains, on the gear's wheelbase and track where the server gives them
  const wb = h.wheelbase_m ?? 0.45 * L, tr = h.track_m ?? 0.9 * W;
  const wheel = Math.max(0.06 * W, 0.05);
  box(wheel, wheel, gearH, 0.5 * wb, 0, gearH / 2, mat.dark);
  box(wheel, wheel, gearH, -0.5 * wb, 0.5 * tr, gearH / 2, mat.dark);
  box(wheel, wheel, gearH, -0.5 * wb, -0.5 * tr, gearH / 2, mat.dark);
  // cabin, nose glazing, tail boom, fin
  box(0.6 * L, 0.6 * W, 0.5 * H, 0.15 * L, 0, gearH + 0.25 * H);
  box(0.12 * L, 0.5 * W, 0.3 * H, 0.48 * L, 0, gearH + 0.2 * H, mat.glass);
  box(0.45 * L, 0.14 * W, 0.14 * H, -0.35 * L, 0, gearH + 0.38 * H);
  box(0.1 * L, 0.06 * W, 0.35 * H, -0.53 * L, 0, gearH + 0.5 * H);
  // mast and rotor disc
  box(0.05 * L, 0.05 * L, 0.12 * H, 0.12 * L, 0, gearH + 0.56 * H, mat.dark);
  const rotor = new THREE.Mesh(new THREE.CylinderGeometry(0.55 * L, 0.55 * L, 0.01 * H, 48), mat.rotor);
  rotor.rotation.x = Math.PI / 2;
  rotor.position.set(0.12 * L, 0, Math.min(H, gearH + 0.64 * H));
  grp.add(rotor);
  return grp;
}

function buildScene(geom) {
  if (view.renderer) { view.renderer.dispose(); view.renderer.domElement.remove(); }
  const el = view.el;
  let renderer;
  detectRenderer();
  try {
    // preserveDrawingBuffer: a screenshot of the canvas is never blank
    renderer = new THREE.WebGLRenderer({ antialias: !display.software, preserveDrawingBuffer: true });
  } catch (e) {
    $("view-msg").hidden = false;
    $("view-msg").textContent = `3-D view unavailable (WebGL: ${e.message})`;
    return;
  }
  renderer.setPixelRatio(display.software ? 0.75 : Math.min(window.devicePixelRatio || 1, 2));
  el.prepend(renderer.domElement);
  view.renderer = renderer;

  const aB = geom.a_B, bP = geom.b_P;
  const R = geom.deck_radius_m;
  const zHome = geom.home_pose ? geom.home_pose[2] : 1;
  const baseR = Math.max(...aB.map((a) => Math.hypot(a[0], a[1])));
  const S = Math.max(R, baseR, zHome);      // the scene's size, metres
  view.S = S;

  const scene = new THREE.Scene();
  scene.background = new THREE.Color("#9fb7c9");
  scene.fog = new THREE.Fog("#9fb7c9", 12 * S, 40 * S);
  view.scene = scene;

  scene.add(new THREE.HemisphereLight("#e7f5ff", "#2b3a4a", 1.6));
  const sun = new THREE.DirectionalLight("#ffffff", 1.8);
  sun.position.set(-3 * S, -4 * S, 8 * S);
  scene.add(sun);

  // sea: fixed in the world, below the ship's deck
  const seaZ = -1.2 * S;
  const sea = new THREE.Mesh(new THREE.PlaneGeometry(120 * S, 120 * S, 1, 1),
    new THREE.MeshPhongMaterial({ color: "#1c5b7a", shininess: 60, specular: "#6aa9c9" }));
  sea.position.z = seaZ;
  scene.add(sea);
  const grid = new THREE.GridHelper(60 * S, 60, "#2f7396", "#2f7396");
  grid.rotation.x = Math.PI / 2;            // GridHelper lies in x-z; turn it into x-y (z up)
  grid.position.z = seaZ + 0.002 * S;
  grid.material.transparent = true; grid.material.opacity = 0.35;
  scene.add(grid);

  // the ship (frame B at its deck): moves with the MRU's roll, pitch and heave
  const ship = new THREE.Group();
  scene.add(ship);
  view.ship = ship;
  const steel = new THREE.MeshLambertMaterial({ color: "#8d99a6" });
  // the helideck sits aft: most of the hull and a deckhouse lie forward (+x) of it
  const hullDepth = 2.0 * S, hullX = 1.4 * S, hullL = 7.4 * S, hullB = 3.2 * S;
  const hull = new THREE.Mesh(new THREE.BoxGeometry(hullL, hullB, hullDepth), steel);
  hull.position.set(hullX, 0, -hullDepth / 2 - 0.01 * S);
  ship.add(hull);
  const deckTop = new THREE.Mesh(new THREE.PlaneGeometry(hullL, hullB),
    new THREE.MeshLambertMaterial({ color: "#6b7682" }));
  deckTop.position.set(hullX, 0, 0);
  ship.add(deckTop);
  const house = new THREE.Mesh(new THREE.BoxGeometry(1.6 * S, 2.4 * S, 1.3 * S),
    new THREE.MeshLambertMaterial({ color: "#ced4da" }));
  house.position.set(hullX + 0.5 * hullL - 1.4 * S, 0, 0.65 * S);
  ship.add(house);
  const fwd = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(1.6 * S, 0, 0.01 * S), 0.8 * S,
    "#ffd43b", 0.25 * S, 0.18 * S);
  ship.add(fwd);                            // the ship's bow (+x)

  // base triangle at a_B
  const tri = (pts, z, mat) => {
    const shape = new THREE.Shape(pts.map((p) => new THREE.Vector2(p[0], p[1])));
    const m = new THREE.Mesh(new THREE.ShapeGeometry(shape), mat);
    m.position.z = z;
    return m;
  };
  const baseMat = new THREE.MeshLambertMaterial({ color: "#495057", side: THREE.DoubleSide });
  ship.add(tri(aB, 0.004 * S, baseMat));
  const jointGeo = new THREE.SphereGeometry(0.045 * S, 16, 12);
  const jointMat = new THREE.MeshLambertMaterial({ color: "#343a40" });
  for (const a of aB) {
    const j = new THREE.Mesh(jointGeo, jointMat);
    j.position.set(a[0], a[1], a[2]);
    ship.add(j);
  }

  // legs: cylinders A_i -> B_i in B
  view.legs = LEG_COLOURS.map((c) => {
    const m = new THREE.Mesh(new THREE.CylinderGeometry(0.035 * S, 0.035 * S, 1, 16),
      new THREE.MeshLambertMaterial({ color: c }));
    ship.add(m);
    return m;
  });

  // platform P in B, with the landing deck disk, its H, and the helicopter
  const plat = new THREE.Group();
  ship.add(plat);
  view.plat = plat;
  const platMat = new THREE.MeshLambertMaterial({ color: "#adb5bd", side: THREE.DoubleSide });
  plat.add(tri(bP, -0.01 * S, platMat));
  for (const b of bP) {
    const j = new THREE.Mesh(jointGeo, jointMat);
    j.position.set(b[0], b[1], b[2]);
    plat.add(j);
  }
  const thick = Math.max(0.03 * R, 0.01);
  const disk = new THREE.Mesh(new THREE.CylinderGeometry(R, R, thick, 72),
    new THREE.MeshLambertMaterial({ color: "#495057" }));
  disk.rotation.x = Math.PI / 2;             // cylinder axis y -> z
  disk.position.z = thick / 2;
  plat.add(disk);
  const top = new THREE.Mesh(new THREE.CircleGeometry(R, 72), new THREE.MeshLambertMaterial({ map: makeDeckTexture() }));
  top.position.z = thick + 0.002 * S;
  plat.add(top);
  if (geom.helicopter) {
    const hm = {
      body: new THREE.MeshLambertMaterial({ color: "#5c6b3f" }),
      dark: new THREE.MeshLambertMaterial({ color: "#212529" }),
      glass: new THREE.MeshLambertMaterial({ color: "#74c0fc" }),
      rotor: new THREE.MeshLambertMaterial({ color: "#343a40", transparent: true, opacity: 0.35 }),
    };
    const heli = helicopter(geom.helicopter, hm);
    heli.position.z = thick + 0.003 * S;
    plat.add(heli);
  }

  const cam = new THREE.PerspectiveCamera(40, 1, 0.02 * S, 200 * S);
  cam.up.set(0, 0, 1);
  view.cam = cam;
  view.target = new THREE.Vector3(0, 0, 0.6 * zHome);
  view.orbit = { az: -2.2, el: 0.36, dist: 4.6 * S };
  view.home = { ...view.orbit };
  placeCamera();
  view.aB = aB; view.bP = bP;
  view.dirty = true;
  resizeView();
  applyPose(hd.lastFrame);
}

function placeCamera() {
  const o = view.orbit, t = view.target;
  view.cam.position.set(
    t.x + o.dist * Math.cos(o.el) * Math.cos(o.az),
    t.y + o.dist * Math.cos(o.el) * Math.sin(o.az),
    t.z + o.dist * Math.sin(o.el));
  view.cam.lookAt(t);
  view.dirty = true;
}

function resizeView() {
  if (!view.renderer) return;
  const w = Math.max(view.el.clientWidth, 10), h = Math.max(view.el.clientHeight, 10);
  view.renderer.setSize(w, h, true);
  view.cam.aspect = w / h;
  view.cam.updateProjectionMatrix();
  view.dirty = true;
}
new ResizeObserver(resizeView).observe(view.el);

// a small hand-written orbit control: drag rotates, wheel zooms, double-click resets
{
  let drag = null;
  view.el.addEventListener("pointerdown", (e) => {
    if (!view.orbit) return;
    drag = { x: e.clientX, y: e.clientY, az: view.orbit.az, el: view.orbit.el };
    view.el.setPointerCapture(e.pointerId);
  });
  view.el.addEventListener("pointermove", (e) => {
    if (!drag) return;
    view.orbit.az = drag.az - (e.clientX - drag.x) * 0.008;
    view.orbit.el = Math.min(1.5, Math.max(-0.15, drag.el + (e.clientY - drag.y) * 0.006));
    placeCamera();
  });
  const end = () => { drag = null; };
  view.el.addEventListener("pointerup", end);
  view.el.addEventListener("pointercancel", end);
  view.el.addEventListener("wheel", (e) => {
    if (!view.orbit) return;
    e.preventDefault();
    view.orbit.dist = Math.min(15 * view.S, Math.max(0.6 * view.S, view.orbit.dist * Math.exp(e.deltaY * 0.001)));
    placeCamera();
  }, { passive: false });
  view.el.addEventListener("dblclick", () => { if (view.home) { view.orbit = { ...view.home }; placeCamera(); } });
}

const _a = new THREE.Vector3(), _b = new THREE.Vector3(), _d = new THREE.Vector3();
const _yAxis = new THREE.Vector3(0, 1, 0);

function applyPose(f) {
  if (!view.ship || !f) return;
  const m = f.mru || {};
  view.ship.position.set(0, 0, m.heave ?? 0);
  view.ship.rotation.copy(rotXY(m.roll ?? 0, m.pitch ?? 0));
  const p = f.pose;
  if (p && p.length === 6) {
    view.plat.position.set(p[0], p[1], p[2]);
    view.plat.rotation.set(p[3], p[4], p[5], "XYZ");     // R = Rx(a) Ry(b) Rz(g)
    view.plat.updateMatrix();
    for (let i = 0; i < 3; i++) {
      const a = view.aB[i], b = view.bP[i];
      _a.set(a[0], a[1], a[2]);
      _b.set(b[0], b[1], b[2]).applyMatrix4(view.plat.matrix);   // B_i = p + R b_i
      _d.subVectors(_b, _a);
      const len = _d.length();
      const leg = view.legs[i];
      leg.position.addVectors(_a, _b).multiplyScalar(0.5);
      leg.scale.set(1, Math.max(len, 1e-6), 1);
      leg.quaternion.setFromUnitVectors(_yAxis, _d.normalize());
      hd.legs3d[i] = len;
    }
    hd.legs3dOf = f;
  }
  view.dirty = true;
}

// One display loop paints everything in the same animation frame, so the page composites once per tick:
// the 3-D view every tick, the text and the plots every fourth. A browser without a GPU (a software
// WebGL such as SwiftShader or llvmpipe) pays for every composited frame with CPU, which the control
// runtime may need on a small machine, so it ticks at 4 Hz instead of 20 Hz and redraws the plots
// every tick. The loop never stops: the 3-D view is redrawn at least once a second even when idle.
const display = { tickMs: 50, textEvery: 4, software: false, renderer: "" };
let lastTick = 0, tickN = 0, lastRender = 0, framePending = false;
function loop(now) {
  requestAnimationFrame(loop);
  if (now - lastTick < display.tickMs - 2) return;
  lastTick = now;
  tickN++;
  const f = hd.lastFrame;
  if (framePending && f) applyPose(f);
  if (tickN % display.textEvery === 0) {
    if (framePending && f) paintText(f);
    paintPlots();
    framePending = false;
  }
  if (view.renderer && (view.dirty || now - lastRender > 1000)) {
    view.renderer.render(view.scene, view.cam);
    view.dirty = false;
    lastRender = now;
    hd.renders++;
  }
}
requestAnimationFrame(loop);

function detectRenderer() {
  // which WebGL implementation this browser has, from a throw-away context
  if (display.renderer) return;
  try {
    const gl = document.createElement("canvas").getContext("webgl2") || document.createElement("canvas").getContext("webgl");
    const ext = gl.getExtension("WEBGL_debug_renderer_info");
    display.renderer = String(ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER));
    const lose = gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();
  } catch { display.renderer = "unknown"; }
  display.software = /swiftshader|llvmpipe|softpipe|software/i.test(display.renderer);
  // software WebGL: fewer frames, no multisampling and 3/4 resolution (each frame costs CPU)
  if (display.software) { display.tickMs = 250; display.textEvery = 1; }
  hd.display = display;
}

// ---------------------------------------------------------------------------------------------------------
// plots (uPlot), the last 60 s

const plots = {};

function makePlot(key, el, series, opts = {}) {
  const data = [[]];
  for (let i = 0; i < series.length; i++) data.push([]);
  const axisStyle = { stroke: "#adb5bd", grid: { stroke: "#2c3440", width: 1 }, ticks: { stroke: "#2c3440" } };
  const u = new uPlot({
    width: Math.max(el.clientWidth, 200),
    height: 170,
    legend: { show: true, live: false },
    cursor: { drag: { x: false, y: false } },
    scales: { x: { time: false }, y: opts.yRange ? { range: opts.yRange } : { auto: true } },
    axes: [
      { ...axisStyle, label: "t [s]", labelSize: 14, size: 30 },
      { ...axisStyle, size: 52, values: opts.yValues },
    ],
    series: [{ label: "t", value: (u, v) => (v == null ? "\u2013" : v.toFixed(1)) }, ...series],
    hooks: opts.hooks || {},
  }, data, el);
  plots[key] = { u, data, el, dirty: false };
  new ResizeObserver(() => u.setSize({ width: Math.max(el.clientWidth, 200), height: 170 })).observe(el);
}

function line(label, stroke, dash, width = 1.6, digits = 2) {
  const s = { label, stroke, width, value: (u, v) => (v == null ? "\u2013" : v.toFixed(digits)) };
  if (dash) s.dash = dash;
  return s;
}

function setupPlots(geom) {
  for (const k of Object.keys(plots)) { plots[k].u.destroy(); delete plots[k]; }
  for (const id of ["plot-att", "plot-legs", "plot-force", "plot-mass"]) $(id).textContent = "";
  makePlot("att", $("plot-att"), [
    line("ship roll", "#74c0fc", [6, 4], 1.4),
    line("ship pitch", "#ffa94d", [6, 4], 1.4),
    line("deck roll", "#1c7ed6", null, 2.2),
    line("deck pitch", "#e8590c", null, 2.2),
  ]);
  const legSeries = [];
  for (let i = 0; i < 3; i++) legSeries.push(line(`L${i + 1}`, LEG_COLOURS[i], null, 2, 3));
  for (let i = 0; i < 3; i++) legSeries.push(line(`Lcmd${i + 1}`, LEG_COLOURS[i], [4, 4], 1.2, 3));
  const lo = geom && geom.leg_min_m, hi = geom && geom.leg_max_m;
  const legOpts = {};
  if (Number.isFinite(lo) && Number.isFinite(hi) && hi > lo) {
    const pad = 0.06 * (hi - lo);
    legOpts.yRange = [lo - pad, hi + pad];
    legOpts.hooks = {
      draw: [(u) => {
        const ctx = u.ctx;
        ctx.save();
        ctx.strokeStyle = "#fa5252"; ctx.setLineDash([3, 5]); ctx.lineWidth = 1.2 * devicePixelRatio;
        for (const y of [lo, hi]) {
          const py = u.valToPos(y, "y", true);
          ctx.beginPath(); ctx.moveTo(u.bbox.left, py); ctx.lineTo(u.bbox.left + u.bbox.width, py); ctx.stroke();
        }
        ctx.restore();
      }],
    };
  }
  makePlot("legs", $("plot-legs"), legSeries, legOpts);
  makePlot("force", $("plot-force"), [0, 1, 2].map((i) => line(`F${i + 1}`, LEG_COLOURS[i], null, 1.8, 1)));
  makePlot("mass", $("plot-mass"), [line("mass", "#ced4da", null, 2, 0)]);
}

function pushPlots(f) {
  const t = frameTime(f);
  if (!Number.isFinite(t) || !plots.att) return;
  const att = plots.att.data;
  if (att[0].length && t < att[0][att[0].length - 1]) {       // time went back (a new run, a replay's loop)
    for (const k of Object.keys(plots)) for (const a of plots[k].data) a.length = 0;
  }
  const m = f.mru || {}, d = f.deck || {}, L = (f.legs && f.legs.L) || [], Lc = (f.legs && f.legs.Lcmd) || [];
  const F = (f.legs && f.legs.F) || [];
  const deg = (x) => (Number.isFinite(x) ? x * DEG : null);
  const num = (x) => (Number.isFinite(x) ? x : null);
  const rows = {
    att: [t, deg(m.roll), deg(m.pitch), deg(d.roll), deg(d.pitch)],
    legs: [t, num(L[0]), num(L[1]), num(L[2]), num(Lc[0]), num(Lc[1]), num(Lc[2])],
    force: [t, ...[0, 1, 2].map((i) => (Number.isFinite(F[i]) ? F[i] / 1000 : null))],
    mass: [t, num(f.mass_kg)],
  };
  for (const k of Object.keys(rows)) {
    const data = plots[k].data;
    rows[k].forEach((v, i) => data[i].push(v));
    let n = 0;
    while (n < data[0].length && data[0][n] < t - WINDOW_S) n++;
    if (n > 0) for (const a of data) a.splice(0, n);
    plots[k].dirty = true;
  }
}

function paintPlots() {
  if (document.hidden) return;
  for (const k of Object.keys(plots)) {
    const p = plots[k];
    if (!p.dirty) continue;
    p.dirty = false;
    p.u.setData(p.data);
  }
}

// ---------------------------------------------------------------------------------------------------------
// telemetry and events on the page

const STATE_HELP = {
  OFF: "drives off",
  HOMING: "homing",
  READY: "homed, level, not compensating",
  COMPENSATING: "levelling the deck",
  SETPOINT: "moving to a set-point",
  HOLD: "holding / ramping to neutral",
  QUICK_STOP: "quick stop: latched",
  FAULT: "fault: latched",
};

// the frame's time: "t" (docs/console.md); "t_run" as a fallback
function frameTime(f) {
  return Number.isFinite(f.t) ? f.t : (Number.isFinite(f.t_run) ? f.t_run : NaN);
}

// an event's time on the frames' clock: "t_run" where given (the runtime's run time), else "t"
function eventTime(e) {
  return Number.isFinite(e.t_run) ? e.t_run : e.t;
}

function critUnit(c) {
  // the unit shown: "display_unit" where the criterion names one, else guessed from its SI unit or key
  if (c.display_unit) return c.display_unit;
  if (c.unit === "rad") return "deg";
  if (c.unit) return c.unit;
  const k = String(c.key || "").toLowerCase();
  if (/roll|pitch|incl|angle|tilt/.test(k)) return "deg";
  if (/shr|rate|velocity|speed/.test(k)) return "m/s";
  if (/heave|height|disp/.test(k)) return "m";
  return "";
}

function critFmt(v, unit, c) {
  if (!Number.isFinite(v)) return "\u2013";
  if (unit === "deg") {
    const f = (c && c.display_unit === "deg" && Number.isFinite(c.display_factor)) ? c.display_factor : RAD;
    return `${(v / f).toFixed(2)}\u00b0`;
  }
  const f = (c && c.display_unit && c.display_unit === unit && Number.isFinite(c.display_factor)) ? c.display_factor : 1;
  return unit ? `${(v / f).toFixed(2)} ${unit}` : v.toPrecision(3);
}

const CRIT_NAMES = { roll: "roll", pitch: "pitch", inclination: "inclination", shr: "heave rate (SHR)",
  deck_vertical_velocity: "deck vertical speed", heave_rate: "heave rate" };

const LIGHT_WORDS = { green: "GREEN", amber: "AMBER", red: "RED" };
const LIGHT_SUB = { green: "within the helideck limits", amber: "near a limit", red: "a limit is exceeded" };

function fmtT(t) {
  if (!Number.isFinite(t)) return "";
  const s = Math.max(t, 0);
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = s % 60;
  return `${h > 0 ? h + ":" : ""}${String(m).padStart(2, "0")}:${sec.toFixed(1).padStart(4, "0")}`;
}

function onTelemetry(f) {
  hd.lastFrame = f;
  lastFrameAt = performance.now();
  // lease as the server sees it
  if (f.lease) {
    lease.held = !!f.lease.held || lease.id !== null;
    lease.role = f.lease.held ? (f.lease.role ?? null) : (lease.id !== null ? lease.role : null);
  }
  const st = String(f.state || "");
  const badge = $("state");
  if (badge.dataset.state !== st) {
    badge.dataset.state = st;
    badge.textContent = st.replace("_", " ") || "\u2013";
    badge.title = STATE_HELP[st] || "";
    updateControls();
  }
  let banner = "";
  if (f.latched) {
    const c = (f.causes && f.causes.length) ? f.causes.join(", ") : "no cause given";
    banner = `LATCHED STOP \u2014 causes: ${c}. Nothing moves until RESET, then HOME.`;
  } else if (f.causes && f.causes.length) {
    banner = `Active causes: ${f.causes.join(", ")}`;
  }
  if (f.error) banner = (banner ? banner + " " : "") + `Source: ${f.error}`;   // e.g. a simulation process ended
  setText($("causes"), banner);
  setHidden($("causes"), !banner);
  pushPlots(f);
  framePending = true;
}

// the slower text: mode, traffic light, criteria, readout, status (from the display loop)
function paintText(f) {
  setText($("mode"), f.mode ? `mode ${f.mode}` : "");
  updateControls();

  // traffic light
  const lim = f.limits || {};
  const light = lim.light || "none";
  setData($("light"), "light", light);
  setText($("light-word"), LIGHT_WORDS[light] || "no data");
  setText($("light-sub"), (LIGHT_SUB[light] || "")
    + (Number.isFinite(lim.window_s) ? ` (window ${lim.window_s >= 120 ? (lim.window_s / 60).toFixed(0) + " min" : lim.window_s + " s"})` : ""));
  const rows = (lim.criteria || []).map((c) => {
    const u = critUnit(c);
    const l = c.light || "none";
    const tip = [c.name, c.description, c.window_s ? `window ${c.window_s} s` : "",
      c.complete === false ? "the window is not full yet" : ""].filter(Boolean).join("; ");
    const partial = c.complete === false ? ' <span class="partial" title="the window is not full yet">partial</span>' : "";
    return `<tr data-light="${esc(l)}" title="${esc(tip)}"><td>${esc(CRIT_NAMES[c.key] || c.name || c.key)}${partial}</td>`
      + `<td class="num">${critFmt(c.value, u, c)}</td><td class="num">${critFmt(c.limit, u, c)}</td>`
      + `<td><span class="dot" data-light="${esc(l)}" title="${esc(l)}"></span></td></tr>`;
  });
  setHTML($("criteria"), rows.length ? rows.join("") : `<tr><td colspan="4" class="muted">no criteria</td></tr>`);

  // readout over the 3-D view and the status list
  const m = f.mru || {}, d = f.deck || {}, p = f.pose || [];
  const dg = (x) => (Number.isFinite(x) ? `${(x * DEG).toFixed(2)}\u00b0` : "\u2013");
  const mm = (x) => (Number.isFinite(x) ? `${x.toFixed(3)} m` : "\u2013");
  setHTML($("readout"),
    `<table><tr><th></th><th>roll</th><th>pitch</th><th>heave / z</th></tr>`
    + `<tr><td>ship (MRU)</td><td>${dg(m.roll)}</td><td>${dg(m.pitch)}</td><td>${mm(m.heave)}</td></tr>`
    + `<tr class="strong"><td>landing deck</td><td>${dg(d.roll)}</td><td>${dg(d.pitch)}</td><td>${mm(d.heave)}</td></tr>`
    + `<tr><td>platform &alpha; &beta; z</td><td>${dg(p[3])}</td><td>${dg(p[4])}</td><td>${mm(p[2])}</td></tr></table>`);
  const loopTxt = f.loop ? `${f.loop.rate_hz ?? "?"} Hz, ${f.loop.overruns ?? "?"} overruns` : "\u2013";
  const verdict = m.verdict || "\u2013";
  const items = [
    ["run time", fmtT(frameTime(f)) || "\u2013"],
    ["MRU", `<span class="verdict" data-ok="${verdict === "VALID"}">${esc(verdict)}</span>`],
    ["mode", esc(f.mode || "\u2013")],
    ["latched", f.latched ? '<span class="bad">yes</span>' : "no"],
    ["mass", Number.isFinite(f.mass_kg) ? `${f.mass_kg.toFixed(0)} kg` : "\u2013"],
    ["loop", esc(loopTxt)],
  ];
  setHTML($("status-list"), items.map(([k, v]) => `<dt>${k}</dt><dd>${v}</dd>`).join(""));
}

// DOM writes only when something changed: every write repaints, and a software-rendered page (no GPU)
// pays for each repaint
function setText(el, text) { if (el.textContent !== text) el.textContent = text; }
function setHTML(el, html) { if (el._html !== html) { el._html = html; el.innerHTML = html; } }
function setHidden(el, hidden) { if (el.hidden !== hidden) el.hidden = hidden; }
function setData(el, key, value) { if (el.dataset[key] !== value) el.dataset[key] = value; }
function setDisabled(el, d) { if (el.disabled !== d) el.disabled = d; }

function esc(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
}

const seenSeq = new Set();
function onEvent(e, render = true) {
  if (e.seq !== undefined) {
    if (seenSeq.has(e.seq)) return;
    seenSeq.add(e.seq);
  }
  if (render) e._rx = new Date().toLocaleTimeString();   // a live event: when it arrived here
  hd.events.push(e);
  if (hd.events.length > 300) hd.events.splice(0, hd.events.length - 300);
  if (render) renderEvents();
}

function renderEvents() {
  const evs = hd.events.slice().sort((a, b) => (b.seq ?? 0) - (a.seq ?? 0) || (b.t ?? 0) - (a.t ?? 0)).slice(0, 200);
  setHTML($("events"), evs.map((e) =>
    `<li data-severity="${esc(e.severity || "info")}"${e._rx ? ` title="received ${esc(e._rx)}"` : ""}><span class="ev-t">${fmtT(eventTime(e))}</span>`
    + `<span class="ev-code">${esc(e.code || "")}</span><span class="ev-text">${esc(e.text || "")}</span></li>`).join("")
    || `<li class="muted">no events yet</li>`);
}

// ---------------------------------------------------------------------------------------------------------
// websocket: auth first, then hello / telemetry / event; reconnect with backoff

let ws = null, backoff = 500, lastFrameAt = 0, wsTimer = null;

function setConn(kind, text) {
  const el = $("conn");
  setData(el, "conn", kind);
  setText(el, text);
}

function connect() {
  clearTimeout(wsTimer);
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/ws`;
  setConn("down", "connecting\u2026");
  let sock;
  try { sock = new WebSocket(url); } catch (e) { scheduleReconnect(); return; }
  ws = sock;
  let greeted = false;
  sock.onopen = () => sock.send(JSON.stringify({ type: "auth", token }));
  sock.onmessage = (ev) => {
    let msg;
    try { msg = JSON.parse(ev.data); } catch { return; }
    if (msg.type === "telemetry") onTelemetry(msg);
    else if (msg.type === "event") onEvent(msg);
    else if (msg.type === "hello") {
      greeted = true;
      backoff = 500;
      hd.connected = true;
      setConn("up", "live");
      // hello carries info, nested ({"info": {...}}) or flat (its fields beside "type")
      const info = msg.info || (msg.geometry ? msg : null);
      if (info && info.geometry) setInfo(info);
      hd.client = msg.client ?? null;
      for (const e of msg.events || []) onEvent(e, false);
      renderEvents();
    } else if (msg.type === "error") {
      say(`Console: ${typeof msg.error === "string" ? msg.error : JSON.stringify(msg.error)}`, "error");
    }
  };
  sock.onclose = (ev) => {
    if (ws !== sock) return;
    hd.connected = false;
    ws = null;
    if (!greeted && (ev.code === 4401 || ev.code === 4403 || ev.code === 1008)) {
      setConn("down", "token refused");
      say("The telemetry connection refused the token.", "error", true);
    }
    scheduleReconnect();
  };
  sock.onerror = () => { /* onclose follows */ };
}

function scheduleReconnect() {
  hd.connected = false;
  const wait = backoff;
  backoff = Math.min(backoff * 2, 10000);
  setConn("down", `disconnected \u2014 retrying in ${(wait / 1000).toFixed(1)} s`);
  wsTimer = setTimeout(connect, wait);
}

// stale telemetry: connected but nothing for a second
setInterval(() => {
  if (!hd.connected) return;
  const stale = performance.now() - lastFrameAt > 1500;
  setConn(stale ? "stale" : "up", stale ? "connected, no telemetry" : "live");
}, 500);

// ---------------------------------------------------------------------------------------------------------
// start

let infoKey = null;
function setInfo(info) {
  hd.info = info;
  const key = JSON.stringify(info.geometry);
  $("source").textContent = `source: ${info.source || "?"}`;
  $("source").dataset.source = info.source || "";
  $("role").textContent = info.role || "?";
  document.body.dataset.role = info.role || "";
  if (key !== infoKey) {
    infoKey = key;
    buildScene(info.geometry);
    setupPlots(info.geometry);
  }
  setupSetpoint();
  updateControls();
}

async function start() {
  try {
    const info = await api("GET", "/api/info", undefined, "Console");
    setInfo(info);
  } catch (e) {
    if (e.status === 401 || e.status === 403) {
      sessionStorage.removeItem(TOKEN_KEY);
      showLogin("That token was not accepted.");
      return;
    }
    say(`${e.message}; retrying\u2026`, "error");
    setTimeout(start, 2000);
    return;
  }
  renderEvents();
  connect();
}

token = readToken();
updateControls();
if (token) start();
else showLogin();
