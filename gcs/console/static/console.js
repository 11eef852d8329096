// infoswarm console: the frames from /ws drawn on canvases, the controls posted to /api/command.
// Plain JS, no library. One frame is drawn per animation frame at most (a newer frame
// replaces one not drawn yet); the time each draw takes is kept in window.infoswarmConsole.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const COLORS = { camera: "#4cc2ff", lidar: "#c28cff", offline: "#6b7380", slot: "#e6e6e6",
    target: "#ffd166", truth: "#ff8c42", trail: "rgba(200,210,225,0.28)", grid: "#1e262f",
    gridText: "#56606d", bad: "#ff5c5c" };
  const CHI2_95_2D = 5.991; // the 95 % ellipse of a 2-D Gaussian
  const TRAIL_MAX = 300;

  const st = {
    info: null, frame: null, pending: null, trails: new Map(), drawScheduled: false,
    view: null, replay: null, seekBusy: false, playing: false, playT: 0, lastPlay: 0,
    rows: new Map(), cmdKey: "", tlKey: "", token: null, ws: null, retry: 500,
  };
  const perf = { frames: 0, received: 0, replaced: 0, renderMs: [], last: null };
  window.infoswarmConsole = {
    perf, state: st,
    stats() {
      const a = perf.renderMs.slice().sort((x, y) => x - y);
      const q = (p) => (a.length ? a[Math.min(a.length - 1, Math.floor(p * a.length))] : null);
      return { frames: perf.frames, received: perf.received, replaced: perf.replaced,
        p50: q(0.5), p95: q(0.95), p99: q(0.99), max: a.length ? a[a.length - 1] : null };
    },
  };

  // ---- token: from the address' fragment (#token=...), kept for this tab only ----------
  function loadToken() {
    const m = /(?:^|[#&])token=([^&]+)/.exec(location.hash);
    if (m) {
      sessionStorage.setItem("infoswarm-token", decodeURIComponent(m[1]));
      history.replaceState(null, "", location.pathname + location.search);
    }
    st.token = sessionStorage.getItem("infoswarm-token");
  }

  // ---- connection ---------------------------------------------------------------------
  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const q = st.info && st.info.view_needs_token && st.token
      ? "?token=" + encodeURIComponent(st.token) : "";
    const ws = new WebSocket(proto + "//" + location.host + "/ws" + q);
    st.ws = ws;
    ws.onopen = () => { setLink(true); st.retry = 500; };
    ws.onclose = (ev) => {
      setLink(false, ev.reason);
      setTimeout(connect, st.retry);
      st.retry = Math.min(5000, st.retry * 2);
    };
    ws.onmessage = (ev) => onMessage(ev.data);
  }

  function setLink(up, why) {
    const el = $("link");
    el.textContent = up ? "connected" : "disconnected" + (why ? ": " + why : "");
    el.className = "badge " + (up ? "on" : "off");
  }

  function onMessage(text) {
    const t0 = performance.now();
    const msg = JSON.parse(text);
    if (msg.type === "trails") {
      st.trails = new Map(Object.entries(msg.trails).map(([k, v]) => [Number(k), v]));
    } else if (msg.type === "replay") {
      setupReplay(msg);
    } else if (msg.type === "frame") {
      perf.received++;
      if (msg.trails) {
        st.snapView = true; // a seek: the view jumps with it
        st.trails = new Map(Object.entries(msg.trails).map(([k, v]) => [Number(k), v]));
      } else {
        for (const u of msg.uavs) {
          if (!u.p) continue;
          let tr = st.trails.get(u.id);
          if (!tr) { tr = []; st.trails.set(u.id, tr); }
          tr.push(u.p);
          if (tr.length > TRAIL_MAX) tr.splice(0, tr.length - TRAIL_MAX);
        }
      }
      if (st.pending) perf.replaced++;
      st.pending = msg;
      st.seekBusy = false;
      if (!st.drawScheduled) { st.drawScheduled = true; requestAnimationFrame(draw); }
    }
    perf.parseMs = performance.now() - t0;
  }

  // ---- drawing --------------------------------------------------------------------------
  function draw() {
    st.drawScheduled = false;
    const f = st.pending;
    st.pending = null;
    if (!f) return;
    const t0 = performance.now();
    st.frame = f;
    drawHeader(f);
    drawMap(f);
    drawSide(f);
    drawTable(f);
    drawFigures(f);
    drawCommands(f);
    drawTimeline(f);
    const dt = performance.now() - t0 + (perf.parseMs || 0);
    perf.frames++;
    perf.last = dt;
    perf.renderMs.push(dt);
    if (perf.renderMs.length > 600) perf.renderMs.shift();
  }

  function text(el, s) { if (el.textContent !== s) el.textContent = s; }
  const fmt = (x, nd) => (x === null || x === undefined ? "-" : Number(x).toFixed(nd));
  const since = (t, t0) => "t+" + Math.max(0, t - t0).toFixed(1) + " s";

  function drawHeader(f) {
    text($("mission"), f.mission ? "mission " + f.mission : "");
    const mode = $("mode");
    text(mode, f.mode);
    mode.className = "badge " + f.mode;
    text($("phase"), f.phase);
    if ($("phase").dataset.phase !== f.phase) $("phase").dataset.phase = f.phase;
    text($("clock"), since(f.t, f.t0));
    if (f.origin) {
      const o = f.origin;
      text($("origin"), "origin " + o.lat_deg.toFixed(6) + "°, " + o.lon_deg.toFixed(6) + "°, "
        + o.alt_m.toFixed(1) + " m (WGS84)");
    }
    if (st.replay) {
      $("slider").value = String(f.t);
      text($("replay-t"), "t+" + fmt(f.t - st.replay.t_first, 1) + " / "
        + fmt(st.replay.t_last - st.replay.t_first, 1) + " s");
    }
  }

  function fitCanvas(c) {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(10, Math.round(c.clientWidth * dpr));
    const h = Math.max(10, Math.round(c.clientHeight * dpr));
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
    const ctx = c.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    return { ctx, w: w / dpr, h: h / dpr };
  }

  function niceStep(x) {
    const p = Math.pow(10, Math.floor(Math.log10(x)));
    for (const m of [1, 2, 5, 10]) if (m * p >= x) return m * p;
    return 10 * p;
  }

  // The view follows what is shown: it grows at once to keep everything in, and shrinks
  // slowly, so that it does not jump with every frame.
  function updateView(f, w, h) {
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    const add = (p) => {
      if (!p) return;
      x0 = Math.min(x0, p[0]); x1 = Math.max(x1, p[0]);
      y0 = Math.min(y0, p[1]); y1 = Math.max(y1, p[1]);
    };
    for (const u of f.uavs) { add(u.p); add(u.slot_p); }
    if (f.target) add(f.target.p);
    add(f.truth);
    if (!isFinite(x0)) { x0 = -20; x1 = 20; y0 = -20; y1 = 20; }
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    const span = Math.max(30, (x1 - x0) * 1.25 + 10, ((y1 - y0) * 1.25 + 10) * w / h);
    const want = { cx, cy, span };
    const v = st.view;
    if (!v || st.snapView) { st.view = want; st.snapView = false; return st.view; }
    const k = want.span > v.span ? 0.5 : 0.05;
    v.span += (want.span - v.span) * k;
    v.cx += (cx - v.cx) * 0.2;
    v.cy += (cy - v.cy) * 0.2;
    return v;
  }

  function drawMap(f) {
    const { ctx, w, h } = fitCanvas($("map"));
    const v = updateView(f, w, h);
    const s = w / v.span; // px per metre
    const X = (x) => w / 2 + (x - v.cx) * s;
    const Y = (y) => h / 2 - (y - v.cy) * s;
    ctx.clearRect(0, 0, w, h);
    // grid
    const step = niceStep(80 / s);
    ctx.strokeStyle = COLORS.grid; ctx.lineWidth = 1; ctx.fillStyle = COLORS.gridText;
    ctx.font = "10px system-ui"; ctx.beginPath();
    const gx0 = Math.floor((v.cx - w / 2 / s) / step) * step;
    const gy0 = Math.floor((v.cy - h / 2 / s) / step) * step;
    for (let x = gx0; X(x) <= w; x += step) { ctx.moveTo(X(x), 0); ctx.lineTo(X(x), h); }
    for (let y = gy0; Y(y) >= 0; y += step) { ctx.moveTo(0, Y(y)); ctx.lineTo(w, Y(y)); }
    ctx.stroke();
    for (let x = gx0; X(x) <= w; x += step) ctx.fillText(String(Math.round(x)), X(x) + 2, h - 4);
    for (let y = gy0; Y(y) >= 0; y += step) ctx.fillText(String(Math.round(y)), 2, Y(y) - 2);
    // origin
    ctx.strokeStyle = "#3a4656"; ctx.beginPath();
    ctx.moveTo(X(0) - 6, Y(0)); ctx.lineTo(X(0) + 6, Y(0));
    ctx.moveTo(X(0), Y(0) - 6); ctx.lineTo(X(0), Y(0) + 6); ctx.stroke();
    const byId = new Map(f.uavs.map((u) => [u.id, u]));
    // trails
    ctx.strokeStyle = COLORS.trail; ctx.lineWidth = 1;
    for (const [id, tr] of st.trails) {
      if (!byId.has(id) || tr.length < 2) continue;
      ctx.beginPath();
      ctx.moveTo(X(tr[0][0]), Y(tr[0][1]));
      for (let i = 1; i < tr.length; i++) ctx.lineTo(X(tr[i][0]), Y(tr[i][1]));
      ctx.stroke();
    }
    // FOV wedges
    for (const u of f.uavs) {
      if (!u.p || u.yaw === null || !u.sensor) continue;
      const fov = f.fov[u.sensor];
      const half = (fov[0] * Math.PI) / 360;
      ctx.fillStyle = u.sensor === "lidar" ? "rgba(194,140,255,0.10)" : "rgba(76,194,255,0.10)";
      ctx.beginPath();
      ctx.moveTo(X(u.p[0]), Y(u.p[1]));
      ctx.arc(X(u.p[0]), Y(u.p[1]), fov[1] * s, -(u.yaw + half), -(u.yaw - half));
      ctx.closePath();
      ctx.fill();
    }
    // communication graph, coloured by SINR against the floor
    ctx.lineWidth = 2;
    for (const [a, b, db] of f.links) {
      const ua = byId.get(a), ub = byId.get(b);
      if (!ua || !ub || !ua.p || !ub.p) continue;
      ctx.strokeStyle = sinrColor(db, f.sinr_floor_db);
      ctx.beginPath(); ctx.moveTo(X(ua.p[0]), Y(ua.p[1])); ctx.lineTo(X(ub.p[0]), Y(ub.p[1]));
      ctx.stroke();
    }
    // slots
    ctx.lineWidth = 1;
    for (const u of f.uavs) {
      if (!u.slot_p) continue;
      ctx.strokeStyle = COLORS.slot;
      ctx.strokeRect(X(u.slot_p[0]) - 4, Y(u.slot_p[1]) - 4, 8, 8);
      if (u.p && u.err !== null && u.err > 0.5) {
        ctx.setLineDash([3, 3]); ctx.strokeStyle = "rgba(230,230,230,0.35)";
        ctx.beginPath(); ctx.moveTo(X(u.p[0]), Y(u.p[1]));
        ctx.lineTo(X(u.slot_p[0]), Y(u.slot_p[1])); ctx.stroke(); ctx.setLineDash([]);
      }
    }
    // target: estimate with its 95 % covariance ellipse, and the truth
    if (f.target) {
      const [tx, ty] = f.target.p;
      const [[a, b], [, c]] = f.target.cov_xy;
      const m = (a + c) / 2, d = Math.sqrt(Math.max(0, ((a - c) / 2) ** 2 + b * b));
      const r1 = Math.sqrt(Math.max(0, (m + d) * CHI2_95_2D)) * s;
      const r2 = Math.sqrt(Math.max(0, (m - d) * CHI2_95_2D)) * s;
      const ang = 0.5 * Math.atan2(2 * b, a - c);
      ctx.strokeStyle = COLORS.target; ctx.fillStyle = "rgba(255,209,102,0.15)";
      ctx.beginPath();
      ctx.ellipse(X(tx), Y(ty), Math.max(r1, 2), Math.max(r2, 2), -ang, 0, 2 * Math.PI);
      ctx.fill(); ctx.stroke();
      ctx.beginPath();
      ctx.moveTo(X(tx) - 7, Y(ty)); ctx.lineTo(X(tx) + 7, Y(ty));
      ctx.moveTo(X(tx), Y(ty) - 7); ctx.lineTo(X(tx), Y(ty) + 7); ctx.stroke();
    }
    if (f.truth) {
      ctx.fillStyle = COLORS.truth;
      ctx.beginPath(); ctx.arc(X(f.truth[0]), Y(f.truth[1]), 3, 0, 2 * Math.PI); ctx.fill();
    }
    // UAVs: a triangle along the heading
    ctx.font = "11px system-ui";
    for (const u of f.uavs) {
      if (!u.p) continue;
      const px = X(u.p[0]), py = Y(u.p[1]);
      const yaw = u.yaw || 0;
      ctx.fillStyle = !u.online ? COLORS.offline : COLORS[u.sensor] || COLORS.camera;
      ctx.beginPath();
      ctx.moveTo(px + 9 * Math.cos(yaw), py - 9 * Math.sin(yaw));
      ctx.lineTo(px + 6 * Math.cos(yaw + 2.5), py - 6 * Math.sin(yaw + 2.5));
      ctx.lineTo(px + 6 * Math.cos(yaw - 2.5), py - 6 * Math.sin(yaw - 2.5));
      ctx.closePath(); ctx.fill();
      ctx.fillStyle = "#d8dee6";
      ctx.fillText(String(u.id), px + 8, py + 12);
    }
    drawScale(ctx, w, h, s);
    drawNorth(ctx, w);
  }

  function drawScale(ctx, w, h, s) {
    const len = niceStep(100 / s);
    const px = len * s;
    ctx.strokeStyle = "#d8dee6"; ctx.fillStyle = "#d8dee6"; ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(w - 16 - px, h - 18); ctx.lineTo(w - 16, h - 18);
    ctx.moveTo(w - 16 - px, h - 22); ctx.lineTo(w - 16 - px, h - 14);
    ctx.moveTo(w - 16, h - 22); ctx.lineTo(w - 16, h - 14);
    ctx.stroke();
    ctx.font = "11px system-ui";
    ctx.fillText(len + " m", w - 16 - px / 2 - 10, h - 26);
  }

  function drawNorth(ctx, w) {
    ctx.fillStyle = "#d8dee6"; ctx.font = "bold 11px system-ui";
    ctx.beginPath(); ctx.moveTo(w - 22, 28); ctx.lineTo(w - 16, 12); ctx.lineTo(w - 10, 28);
    ctx.closePath(); ctx.fill();
    ctx.fillText("N", w - 20, 40);
  }

  function sinrColor(db, floor) {
    if (db === null) return "#555";
    if (db < floor) return COLORS.bad;
    const k = Math.max(0, Math.min(1, (db - floor) / 20)); // floor: orange, floor + 20: green
    const r = Math.round(245 + (62 - 245) * k), g = Math.round(165 + (207 - 165) * k);
    const b = Math.round(36 + (142 - 36) * k);
    return "rgb(" + r + "," + g + "," + b + ")";
  }

  function drawSide(f) {
    const { ctx, w, h } = fitCanvas($("side"));
    const v = st.view;
    if (!v) return;
    const s = w / v.span;
    let zmax = 10;
    for (const u of f.uavs) {
      if (u.p) zmax = Math.max(zmax, u.p[2]);
      if (u.slot_p) zmax = Math.max(zmax, u.slot_p[2]);
    }
    if (f.target) zmax = Math.max(zmax, f.target.p[2]);
    const sz = (h - 24) / (zmax * 1.15);
    const X = (x) => w / 2 + (x - v.cx) * s;
    const Z = (z) => h - 14 - z * sz;
    ctx.clearRect(0, 0, w, h);
    ctx.strokeStyle = COLORS.grid; ctx.fillStyle = COLORS.gridText; ctx.font = "10px system-ui";
    const step = niceStep(30 / sz);
    ctx.beginPath();
    for (let z = 0; z <= zmax * 1.15; z += step) { ctx.moveTo(0, Z(z)); ctx.lineTo(w, Z(z)); }
    ctx.stroke();
    for (let z = step; z <= zmax * 1.15; z += step) ctx.fillText(z + " m", 2, Z(z) - 2);
    ctx.strokeStyle = "#5b4a32"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(0, Z(0)); ctx.lineTo(w, Z(0)); ctx.stroke();
    ctx.lineWidth = 1;
    for (const u of f.uavs) {
      if (!u.slot_p) continue;
      ctx.strokeStyle = COLORS.slot;
      ctx.strokeRect(X(u.slot_p[0]) - 3, Z(u.slot_p[2]) - 3, 6, 6);
    }
    if (f.target) {
      ctx.strokeStyle = COLORS.target;
      const tz = f.target.p[2], sig = 2 * (f.target.sigma_z || 0) * sz;
      ctx.beginPath();
      ctx.moveTo(X(f.target.p[0]) - 6, Z(tz)); ctx.lineTo(X(f.target.p[0]) + 6, Z(tz));
      ctx.moveTo(X(f.target.p[0]), Z(tz) - 6 - sig); ctx.lineTo(X(f.target.p[0]), Z(tz) + 6 + sig);
      ctx.stroke();
    }
    if (f.truth) {
      ctx.fillStyle = COLORS.truth;
      ctx.beginPath(); ctx.arc(X(f.truth[0]), Z(f.truth[2]), 3, 0, 2 * Math.PI); ctx.fill();
    }
    for (const u of f.uavs) {
      if (!u.p) continue;
      ctx.fillStyle = !u.online ? COLORS.offline : COLORS[u.sensor] || COLORS.camera;
      ctx.beginPath(); ctx.arc(X(u.p[0]), Z(u.p[2]), 4, 0, 2 * Math.PI); ctx.fill();
    }
  }

  const COLS = ["id", "sensor", "slot", "lifecycle", "mode", "armed", "link_age", "loop", "err",
    "sinr", "failsafe"];
  const ACTION_LABELS = [["hold", "H", "hold"], ["resume", "R", "resume the formation"],
    ["land", "L", "land"], ["return", "RTL", "return to launch"], ["abort", "A", "abort"]];

  function drawTable(f) {
    const body = $("uavs").tBodies[0];
    const seen = new Set();
    for (const u of f.uavs) {
      seen.add(u.id);
      let row = st.rows.get(u.id);
      if (!row) row = addRow(body, u.id);
      const cells = row.cells;
      const vals = [String(u.id), u.sensor || "-", u.slot === null ? "-" : String(u.slot),
        !u.online ? "offline" : u.lifecycle || "-", u.mode || "-",
        u.armed === null ? "-" : u.armed ? "yes" : "no", fmt(u.link_age, 2), fmt(u.loop, 0),
        fmt(u.err, 2), fmt(u.sinr, 1), u.failsafe || "-"];
      for (let i = 0; i < vals.length; i++) text(cells[i], vals[i]);
      const off = !u.online;
      if (row.classList.contains("offline") !== off) row.classList.toggle("offline", off);
      const fsBad = u.failsafe && u.failsafe !== "none";
      if (cells[10].classList.contains("bad") !== !!fsBad) cells[10].classList.toggle("bad", !!fsBad);
      const sinrBad = u.sinr !== null && u.sinr < f.sinr_floor_db;
      if (cells[9].classList.contains("bad") !== sinrBad) cells[9].classList.toggle("bad", sinrBad);
      const slow = u.loop !== null && u.loop < f.loop_told_hz;
      if (cells[7].classList.contains("slow") !== slow) cells[7].classList.toggle("slow", slow);
      const lc = u.lifecycle || "";
      if (row.dataset.lifecycle !== lc) row.dataset.lifecycle = lc;
    }
    for (const [id, row] of st.rows) {
      if (!seen.has(id)) { row.remove(); st.rows.delete(id); }
    }
  }

  function addRow(body, id) {
    const row = document.createElement("tr");
    row.id = "uav-" + id;
    row.dataset.uav = String(id);
    for (let i = 0; i < COLS.length; i++) {
      const td = document.createElement("td");
      if (i >= 6 && i <= 9) td.className = "num";
      row.appendChild(td);
    }
    const acts = document.createElement("td");
    for (const [action, label, title] of ACTION_LABELS) {
      const b = document.createElement("button");
      b.textContent = label;
      b.title = title + " UAV " + id;
      b.dataset.action = action;
      b.dataset.uav = String(id);
      b.disabled = !controlsEnabled();
      acts.appendChild(b);
    }
    row.appendChild(acts);
    // keep rows in id order
    let before = null;
    for (const r of body.rows) if (Number(r.dataset.uav) > id) { before = r; break; }
    body.insertBefore(row, before);
    st.rows.set(id, row);
    return row;
  }

  function drawFigures(f) {
    const p = f.plan;
    const P = p ? p.planned : {}, A = p && p.achieved ? p.achieved : {};
    text($("f-plan-logdet"), fmt(P.logdet_f, 2)); text($("f-now-logdet"), fmt(A.logdet_f, 2));
    text($("f-plan-gamma"), fmt(P.gamma, 3)); text($("f-now-gamma"), fmt(A.gamma, 3));
    text($("f-plan-sinr"), fmt(P.sinr_min_db, 1)); text($("f-now-sinr"), fmt(A.sinr_min_db, 1));
    text($("f-plan-sinrm"), fmt(P.sinr_mean_db, 1));
    text($("f-now-sinrm"), fmt(A.sinr_mean_db, 1));
    text($("plan-id"), p ? "plan " + p.id + " (" + p.variant + "), SINR floor "
      + f.sinr_floor_db + " dB" : "no plan yet");
    const t = f.target;
    text($("target-line"), t ? "target (" + t.p.map((x) => x.toFixed(1)).join(", ")
      + ") m, σxy " + Math.sqrt(Math.max(t.cov_xy[0][0], t.cov_xy[1][1])).toFixed(3) + " m"
      + (f.truth ? ", truth off by " + Math.hypot(t.p[0] - f.truth[0], t.p[1] - f.truth[1],
        t.p[2] - f.truth[2]).toFixed(2) + " m" : "") : "no target estimate");
  }

  function drawCommands(f) {
    const key = JSON.stringify(f.commands || []);
    if (key === st.cmdKey) return;
    st.cmdKey = key;
    const ol = $("commands");
    ol.textContent = "";
    for (const c of (f.commands || []).slice().reverse()) {
      const li = document.createElement("li");
      li.dataset.seq = String(c.seq);
      li.dataset.action = c.action;
      li.dataset.done = String(c.done);
      const who = c.uav === null ? "all" : "UAV " + c.uav;
      const head = document.createElement("div");
      head.textContent = since(c.t, f.t0) + "  " + c.action + " " + who
        + (c.sender ? " (" + c.sender + ")" : "") + (c.done ? "" : " …");
      li.appendChild(head);
      const ids = new Set([...c.expected.map(String), ...Object.keys(c.results)]);
      for (const u of [...ids].sort((a, b) => a - b)) {
        const r = c.results[u];
        const chip = document.createElement("span");
        chip.className = "chip " + (r ? r.result.replace(" ", "-") : "pending");
        chip.dataset.uav = u;
        chip.dataset.result = r ? r.result : "pending";
        chip.textContent = "UAV " + u + ": " + (r ? r.result : "waiting")
          + (r && r.reason ? " (" + r.reason + ")" : "");
        li.appendChild(chip);
      }
      if (c.error) {
        const e = document.createElement("div");
        e.className = "error small"; e.textContent = c.error; li.appendChild(e);
      }
      ol.appendChild(li);
    }
  }

  function drawTimeline(f) {
    const key = f.events.length + "/" + f.notices.length + "/"
      + (f.notices.length ? f.notices[f.notices.length - 1][0] : "");
    if (key === st.tlKey) return;
    st.tlKey = key;
    const items = f.events.map((e) => [e[0], "phase-ev", e[1] + ": " + e[2]])
      .concat(f.notices.map((n) => [n[0], "notice", n[2]]))
      .sort((a, b) => b[0] - a[0]);
    const ol = $("timeline");
    ol.textContent = "";
    for (const [t, cls, msg] of items) {
      const li = document.createElement("li");
      li.className = cls;
      li.textContent = since(t, f.t0) + "  " + msg;
      ol.appendChild(li);
    }
  }

  // ---- controls -------------------------------------------------------------------------
  function controlsEnabled() { return !!(st.info && st.info.controls && st.token); }

  function refreshControls() {
    const info = st.info;
    const panel = $("controls-panel");
    if (info && info.view_needs_token && !st.token) {
      panel.hidden = false;
      $("token-form").hidden = false;
      text($("controls-note"), "this console needs the operator's token, even to view");
    } else if (!info || !info.controls) {
      panel.hidden = !!(info && info.mode === "replay");
      $("token-form").hidden = true;
      text($("controls-note"), info && info.mode === "replay" ? "" : "read-only console");
    } else {
      $("token-form").hidden = !!st.token;
      text($("controls-note"), st.token ? "" : "controls need the operator's token "
        + "(printed when the console started)");
    }
    for (const b of document.querySelectorAll("button[data-action]")) {
      b.disabled = !controlsEnabled();
    }
    document.body.classList.toggle("no-controls", !(info && info.controls));
  }

  let asked = null;
  function ask(action, uav) {
    asked = { action, uav };
    const who = uav === null ? "ALL UAVs" : "UAV " + uav;
    text($("confirm-text"), action.charAt(0).toUpperCase() + action.slice(1) + " " + who + "?");
    text($("confirm-warn"), action === "abort" ? "Abort brakes and lands now, wherever the "
      + "UAVs are." : action === "land" ? "Lands where they are." : "");
    $("confirm-yes").textContent = "confirm " + action;
    $("confirm").hidden = false;
    $("confirm-yes").focus();
  }

  async function send(action, uav) {
    text($("cmd-error"), "");
    try {
      const r = await fetch("/api/command", {
        method: "POST",
        headers: { "Content-Type": "application/json", Authorization: "Bearer " + st.token },
        body: JSON.stringify({ action, uav, confirm: true }),
      });
      if (r.status !== 202) {
        const body = await r.json().catch(() => ({ error: r.statusText }));
        text($("cmd-error"), action + " refused (" + r.status + "): " + body.error);
        if (r.status === 401 || r.status === 403) {
          sessionStorage.removeItem("infoswarm-token"); st.token = null; refreshControls();
        }
      }
    } catch (e) {
      text($("cmd-error"), action + " not sent: " + e);
    }
  }

  document.addEventListener("click", (ev) => {
    const b = ev.target.closest("button[data-action]");
    if (!b || b.disabled) return;
    ask(b.dataset.action, b.dataset.uav === "all" ? null : Number(b.dataset.uav));
  });
  $("confirm-no").addEventListener("click", () => { $("confirm").hidden = true; asked = null; });
  $("confirm-yes").addEventListener("click", () => {
    $("confirm").hidden = true;
    if (asked) send(asked.action, asked.uav);
    asked = null;
  });
  document.addEventListener("keydown", (ev) => {
    if (ev.key === "Escape" && !$("confirm").hidden) { $("confirm").hidden = true; asked = null; }
  });
  $("token-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const t = $("token-input").value.trim();
    if (t) { sessionStorage.setItem("infoswarm-token", t); st.token = t; }
    refreshControls();
  });

  // ---- replay -----------------------------------------------------------------------------
  function setupReplay(msg) {
    st.replay = msg;
    $("replay").hidden = false;
    const sl = $("slider");
    sl.min = String(msg.t_first); sl.max = String(msg.t_last); sl.value = String(msg.t_first);
    st.playT = msg.t_first;
  }

  function seek(t) {
    if (!st.ws || st.ws.readyState !== 1) return;
    st.seekBusy = true;
    st.ws.send(JSON.stringify({ seek: t }));
  }

  $("slider").addEventListener("input", (ev) => {
    st.playT = Number(ev.target.value);
    seek(st.playT);
  });
  $("play").addEventListener("click", () => {
    st.playing = !st.playing;
    $("play").textContent = st.playing ? "pause" : "play";
    st.lastPlay = performance.now();
    if (st.playing) requestAnimationFrame(playTick);
  });

  function playTick(now) {
    if (!st.playing || !st.replay) return;
    const dt = (now - st.lastPlay) / 1000;
    if (dt >= 0.1 && !st.seekBusy) {
      st.lastPlay = now;
      st.playT = Math.min(st.replay.t_last, st.playT + dt * Number($("speed").value));
      seek(st.playT);
      if (st.playT >= st.replay.t_last) {
        st.playing = false; $("play").textContent = "play";
      }
    }
    requestAnimationFrame(playTick);
  }

  // ---- start ------------------------------------------------------------------------------
  loadToken();
  fetch("/api/info").then((r) => r.json()).then((info) => {
    st.info = info;
    refreshControls();
    connect();
  }).catch(() => { setLink(false, "no /api/info"); setTimeout(() => location.reload(), 3000); });
})();
