// adaptive-hri operator console - the page. Plain JS, no build step, no external resources.
//
// Protocol (server -> page, JSON text messages over /ws):
//   {type:"hello", client, label, mode:"live"|"replay", actions:[...], tree, limits, timeline}
//   {type:"snapshot", dropped, resyncs, state:{...}, control:{...}, replay?:{t,index,events}}
//   {type:"frames", dropped, resyncs, frames:[{k, t, ev, ops:[[name, payload], ...]}, ...]}
//   {type:"ack"|"error", id, message}   {type:"notice", message}
// Page -> server: {id, cmd, ...} (see framework/runtime/console/commands.py). All text is
// rendered with textContent: transcripts carry speech recognition output and must never become
// markup.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const SVGNS = "http://www.w3.org/2000/svg";
  const EMOTIONS = ["happy", "neutral", "surprise", "sad", "angry", "fear", "disgust"];
  const GAZE = ["contact", "down", "up", "left", "right", "diagonal"];
  const STATE_LABELS = {volume: "volume", speech_rate: "rate", pitch: "pitch", gesture_style: "gestures",
    movements: "movements", gaze: "gaze", gaze_strategy: "gaze strategy"};
  const REACTIONS = ["good", "neutral", "bad"];
  const LINE_CATEGORY = {robot: "dialogue", user: "dialogue", decide: "decisions", operator: "decisions",
    round: "decisions", learn: "decisions", talk: "dialogue", info: "system", system: "system",
    warning: "system", error: "system", debug: "system"};
  const MAX_LINES = 500;

  function el(tag, props, ...children) {
    const e = document.createElement(tag);
    if (props) {
      for (const [k, v] of Object.entries(props)) {
        if (v === undefined || v === null || v === false) continue;
        if (k === "class") e.className = v;
        else if (k === "text") e.textContent = v;
        else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
        else if (k === "dataset") Object.assign(e.dataset, v);
        else e.setAttribute(k, v === true ? "" : String(v));
      }
    }
    for (const c of children) if (c !== null && c !== undefined) e.append(c);
    return e;
  }
  function sv(tag, attrs, text) {
    const e = document.createElementNS(SVGNS, tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, String(v));
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function fmtTime(t) {
    if (t === null || t === undefined || !isFinite(t)) return "–";
    const tenths = Math.round(t * 10), m = Math.floor(tenths / 600), s = (tenths - 600 * m) / 10;
    return `${m}:${s < 10 ? "0" : ""}${s.toFixed(1)}`;
  }
  const fmtPct = (v) => (v === null || v === undefined ? "–" : `${Math.round(100 * v)}%`);
  const fmtScore = (v) => (v === null || v === undefined ? "–" : `${v >= 0 ? "+" : ""}${v.toFixed(2)}`);
  const fmtValue = (v) => (v === true ? "on" : v === false ? "off" : String(v));

  function emptyState() {
    return {rev: 0, t: 0, events: 0, session: {text: "", talks: null}, activity: null, talks: [], round: null,
      step: null, visits: {}, recent_steps: [], robot: {state: {}, changed: [], speaking: false, text: ""},
      perceived: null, decisions: [], transcript: [], adaptations: [], policy: [],
      operator: {autonomy: "auto", paused: false, controller: "", commands: []}, counters: {}};
  }

  const app = {
    ws: null, client: null, label: "", mode: "live", actions: [], tree: null, timeline: null, limits: {},
    state: emptyState(), control: null, dropped: 0, resyncs: 0, selected: null,
    dirty: new Set(), raf: false, fullTranscript: true, newLines: [], drawnLast: null,
    pendingAt: 0, msgId: 0, silent: new Set(), retry: 500, ended: false, unauthorized: false,
    nodes: new Map(), marked: [], replay: null, playing: null, seekBusy: false, seekWanted: null,
    dragging: false, stick: true, selfScroll: false, stats: {messages: 0, frames: 0, snapshots: 0},
  };
  window.__console = app; // for debugging and the browser tests (read-only use)

  // ------------------------------------------------------------------ connection
  function wsUrl() {
    return `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`;
  }

  function connect() {
    setConn("connecting", "connecting…");
    let ws;
    try {
      ws = new WebSocket(wsUrl());
    } catch (e) {
      scheduleReconnect();
      return;
    }
    app.ws = ws;
    ws.onopen = () => { app.retry = 500; };
    ws.onmessage = (ev) => onMessage(ev.data);
    ws.onclose = (ev) => { if (app.ws === ws) app.ws = null; mark("controls"); onClosed(ev); };
  }

  async function onClosed(ev) {
    if (app.ended || ev.code === 1001) {
      app.ended = true;
      setConn("end", "run ended");
      showBanner(endedText(app.control && app.control.ended_reason), "banner-end");
      renderControls();
      return;
    }
    try {
      const r = await fetch("/api/auth", {cache: "no-store", credentials: "same-origin"});
      if (r.status === 401 || r.status === 403) { unauthorized(r.status); return; }
      if (r.status === 421) { unauthorized(421); return; }
    } catch (e) { /* the server is gone: keep trying */ }
    scheduleReconnect();
  }

  function endedText(reason) {
    const why = reason && reason !== "the run ended" ? `: ${reason}` : "";
    return `The run ended${why}. This page keeps its final state.`;
  }

  function scheduleReconnect() {
    setConn("wait", `reconnecting in ${(app.retry / 1000).toFixed(1)} s`);
    showBanner("Connection to the run lost; reconnecting. The page keeps the last state it had.", "");
    setTimeout(connect, app.retry);
    app.retry = Math.min(app.retry * 2, 5000);
  }

  function unauthorized(status) {
    app.unauthorized = true;
    const what = status === 401 ? "a token is required" : status === 403 ? "the token is wrong"
      : "this host name is not allowed";
    setConn("bad", status === 421 ? "wrong host" : "not authorized");
    showBanner(`Not authorized: ${what}. Open the address printed by hri run --console or hri console (it ends in ?token=…).`, "banner-bad",
      status === 421 ? null : "enter the token");
    document.body.dataset.auth = String(status);
  }

  function setConn(kind, text) {
    const c = $("conn");
    c.className = `pill pill-${kind}`;
    c.textContent = text;
    document.body.dataset.conn = kind;
  }

  function showBanner(text, cls, action) {
    const b = $("banner");
    b.className = `banner ${cls || ""}`;
    $("banner-text").textContent = text;
    const a = $("banner-action");
    a.hidden = !action;
    if (action) a.textContent = action;
    b.hidden = false;
  }
  const hideBanner = () => { $("banner").hidden = true; };

  function send(obj, silent) {
    if (!app.ws || app.ws.readyState !== WebSocket.OPEN) { toast("not connected", true); return false; }
    obj.id = ++app.msgId;
    const text = JSON.stringify(obj);
    if (app.limits.max_message_bytes && text.length > app.limits.max_message_bytes) {
      toast(`too large (${text.length} bytes, at most ${app.limits.max_message_bytes})`, true);
      return false;
    }
    if (silent) app.silent.add(obj.id);
    app.ws.send(text);
    return true;
  }

  // ------------------------------------------------------------------ messages
  function onMessage(data) {
    let msg;
    try { msg = JSON.parse(data); } catch (e) { return; }
    app.stats.messages++;
    switch (msg.type) {
      case "hello": onHello(msg); break;
      case "snapshot": onSnapshot(msg); break;
      case "frames":
        app.dropped = msg.dropped; app.resyncs = msg.resyncs;
        for (const f of msg.frames) {
          app.stats.frames++;
          if (f.t > app.state.t) app.state.t = f.t;
          app.state.events = f.ev;
          for (const [name, payload] of f.ops) applyOp(name, payload);
        }
        mark("status");
        break;
      case "ack":
        if (app.silent.delete(msg.id)) break;
        toast(msg.message, false);
        break;
      case "error":
        app.silent.delete(msg.id);
        toast(msg.message, true);
        if (app.mode === "replay") app.seekBusy = false;
        break;
      case "notice": toast(msg.message, false); break;
      default: break;
    }
  }

  function onHello(msg) {
    app.client = msg.client; app.label = msg.label; app.mode = msg.mode; app.actions = msg.actions || [];
    app.tree = msg.tree; app.timeline = msg.timeline; app.limits = msg.limits || {};
    document.body.dataset.mode = app.mode;
    $("mode-badge").textContent = app.mode;
    $("panel-controls").hidden = app.mode === "replay";
    $("replay-bar").hidden = app.mode !== "replay";
    if (!app.ended && !app.unauthorized) hideBanner();
    setConn("ok", app.mode === "replay" ? "replay" : "live");
    buildTree();
    buildActions();
    if (app.timeline) buildReplayMarks();
  }

  function onSnapshot(msg) {
    app.stats.snapshots++;
    app.dropped = msg.dropped; app.resyncs = msg.resyncs;
    // the transcript is append-only (a line's number names its text): draw only the new lines
    const last = app.fullTranscript ? null : app.drawnLast;
    const lines = msg.state.transcript || [];
    const at = last === null ? -1 : lines.findIndex((l) => l.i === last);
    app.state = Object.assign(emptyState(), msg.state);
    app.fullTranscript = at < 0;
    app.newLines = at < 0 ? [] : lines.slice(at + 1);
    setControl(msg.control);
    if (msg.replay) onReplayPosition(msg.replay);
    for (const k of ["header", "tree", "decision", "history", "transcript", "robot", "perceived", "reward",
      "adapt", "status", "controls"]) mark(k);
    document.body.dataset.ready = "1";
  }

  function upsert(list, item, key) {
    const i = list.findIndex((x) => x[key] === item[key]);
    if (i >= 0) list[i] = item; else list.push(item);
  }

  function applyOp(name, p) {
    const s = app.state;
    switch (name) {
      case "activity": s.activity = p; mark("header"); break;
      case "session": s.session = p; mark("header"); break;
      case "talk": upsert(s.talks, p, "talk"); s.talks.sort((a, b) => a.talk - b.talk); mark("reward", "header"); break;
      case "round": s.round = p; mark("header"); break;
      case "step":
        s.step = p;
        if (p.node) s.visits[p.node] = p.visits;
        mark("tree");
        break;
      case "robot": s.robot = p; mark("robot"); break;
      case "perceived": s.perceived = p; mark("perceived"); break;
      case "decision":
        upsert(s.decisions, p, "id");
        if (s.decisions.length > 200) s.decisions.splice(0, s.decisions.length - 200);
        mark("decision", "history", "reward");
        break;
      case "line":
        s.transcript.push(p);
        app.newLines.push(p);
        if (s.transcript.length > MAX_LINES) s.transcript.splice(0, s.transcript.length - MAX_LINES);
        mark("transcript");
        break;
      case "adaptation": s.adaptations.push(p); mark("adapt", "reward"); break;
      case "policy": upsert(s.policy, p, "talk"); s.policy.sort((a, b) => a.talk - b.talk); mark("adapt"); break;
      case "operator": s.operator = p; mark("header"); break;
      case "counters": s.counters = p; mark("status"); break;
      case "control": setControl(p); break;
      default: break;
    }
    mark("header");
  }

  function setControl(c) {
    const hadPending = app.control && app.control.pending ? app.control.pending.id : null;
    app.control = c;
    if (c && c.pending && c.pending.id !== hadPending) app.pendingAt = performance.now();
    if (c && c.pending) app.pendingAt = app.pendingAt || performance.now();
    if (c && c.ended && !app.ended) {
      app.ended = true;
      setConn("end", "run ended");
      showBanner(endedText(c.ended_reason), "banner-end");
    }
    mark("controls", "decision", "header", "status");
  }

  // ------------------------------------------------------------------ rendering
  function mark(...parts) {
    for (const p of parts) app.dirty.add(p);
    if (!app.raf) { app.raf = true; requestAnimationFrame(render); }
  }

  function render() {
    app.raf = false;
    if (document.body.dataset.ready === "1" && !app.readySent) {
      // once the first snapshot is on the screen (the frame after this one is painted), say so:
      // the run may wait for a page (--console-wait)
      app.readySent = true;
      requestAnimationFrame(() => setTimeout(() => send({cmd: "ready"}, true), 0));
    }
    const d = app.dirty;
    app.dirty = new Set();
    if (d.has("header")) renderHeader();
    if (d.has("status")) renderStatus();
    if (d.has("tree")) renderStep();
    if (d.has("decision")) renderDecision();
    if (d.has("history")) renderHistory();
    if (d.has("transcript")) renderTranscript();
    if (d.has("robot")) renderRobot();
    if (d.has("perceived")) renderPerceived();
    if (d.has("reward")) renderReward();
    if (d.has("adapt")) renderAdaptation();
    if (d.has("controls")) renderControls();
  }

  function renderHeader() {
    const s = app.state;
    const a = s.activity;
    $("activity-name").textContent = a ? a.name : "waiting for the run…";
    const talks = s.session && s.session.talks;
    const ti = $("talk-info");
    ti.hidden = !a;
    if (a) ti.textContent = `talk ${a.talk + 1}${talks ? ` / ${talks}` : ""}${a.status !== "running" ? ` · ${a.status}` : ""}`;
    const ri = $("round-info");
    ri.hidden = !s.round;
    if (s.round) ri.textContent = `round ${s.round.round} · ${s.round.state === "running" ? "answering" : "ended"}`;
    $("clock").textContent = fmtTime(s.t);
    const live = app.mode === "live" && app.control;
    const paused = live ? app.control.paused : s.operator && s.operator.paused;
    const pb = $("paused-badge");
    pb.hidden = !paused;
    if (live && paused) pb.textContent = app.control.at_boundary ? "paused" : "pausing…";
    else pb.textContent = "paused";
    const level = live ? app.control.autonomy : (s.operator && s.operator.autonomy) || "auto";
    const ab = $("autonomy-badge");
    ab.textContent = level;
    ab.className = `badge${level !== "auto" ? " badge-op" : ""}`;
    const waiting = live && app.control.pending ? "● decision waiting · " : "";
    document.title = `${waiting}${a ? a.name + " · " : ""}adaptive-hri console`;
  }

  function renderStatus() {
    const dr = $("dropped");
    dr.textContent = `${app.dropped} dropped`;
    dr.classList.toggle("has-drops", app.dropped > 0);
    dr.title = `frames this page did not get one by one: ${app.dropped} (resynchronised ${app.resyncs}×)` +
      (app.state.counters && app.state.counters.bus_dropped ? `; bus overflow: ${app.state.counters.bus_dropped}` : "");
    const n = app.control ? app.control.clients : 1;
    $("viewers").textContent = `${n} viewer${n === 1 ? "" : "s"}`;
  }

  // ------------------------------------------------------------------ script tree
  function buildTree() {
    const root = $("tree");
    root.replaceChildren();
    app.nodes = new Map();
    app.marked = [];
    if (!app.tree) {
      root.append(el("div", {class: "empty", text: "The host gave no script tree; the current step is shown above."}));
      return;
    }
    for (const section of app.tree.sections || []) {
      root.append(el("div", {class: "section-title", text: section.title}));
      root.append(buildNodes(section.children || []));
    }
  }

  function buildNodes(nodes) {
    const ul = el("ul");
    for (const n of nodes) {
      const row = el("div", {class: `node kind-${n.kind}${n.kind === "group" ? " group" : ""}`,
        title: n.text || n.label, dataset: {id: n.id}},
      el("span", {class: "kind", text: n.kind === "group" ? "" : n.kind}),
      el("span", {class: "label", text: n.kind === "group" ? n.label + ":" : (n.text || n.label)}),
      el("span", {class: "visits"}),
      el("span", {class: "line", text: n.kind === "group" ? "" : `L${n.line}`}));
      app.nodes.set(n.id, row);
      const li = el("li", null, row);
      if (n.children && n.children.length) li.append(buildNodes(n.children));
      ul.append(li);
    }
    return ul;
  }

  function renderStep() {
    const s = app.state;
    const st = s.step;
    for (const e of app.marked) e.classList.remove("current", "on-path");
    app.marked = [];
    for (const [id, count] of Object.entries(s.visits || {})) {
      const e = app.nodes.get(id);
      if (e) { e.classList.add("visited"); e.querySelector(".visits").textContent = count > 1 ? `×${count}` : ""; }
    }
    const cs = $("current-step");
    if (!st) { cs.textContent = "no step yet"; return; }
    cs.textContent = `${st.kind} · line ${st.line} — ${st.detail}${st.node || !app.tree ? "" : "  (not in the tree)"}`;
    for (const id of st.path || []) {
      const e = app.nodes.get(id);
      if (e) { e.classList.add("on-path"); app.marked.push(e); }
    }
    const cur = st.node && app.nodes.get(st.node);
    if (cur) {
      cur.classList.add("current");
      app.marked.push(cur);
      if ($("tree-follow").checked) cur.scrollIntoView({block: "nearest"});
    }
  }

  // ------------------------------------------------------------------ decisions
  function iControl() {
    return !!(app.control && app.control.controller === app.client && app.control.interactive && !app.control.ended);
  }

  function selectedEntry() {
    const ds = app.state.decisions;
    if (app.selected) {
      const e = ds.find((x) => x.id === app.selected);
      if (e) return e;
      app.selected = null;
    }
    return ds.length ? ds[ds.length - 1] : null;
  }

  function candidateRows(pending, entry) {
    if (pending) {
      const rows = pending.candidates.map((name) => ({name, score: pending.scores[name] ?? null,
        predicted: pending.predicted[name] || {}}));
      rows.sort((a, b) => (b.score ?? -Infinity) - (a.score ?? -Infinity) || a.name.localeCompare(b.name));
      return rows;
    }
    return entry ? entry.candidates : [];
  }

  function scoreCell(score, scale) {
    const track = el("div", {class: "score-track"});
    if (score !== null && score !== undefined) {
      const w = Math.min(50, (50 * Math.abs(score)) / scale);
      const fill = el("div", {class: `score-fill ${score >= 0 ? "pos" : "neg"}`});
      fill.style.width = `${w}%`;
      fill.style.left = score >= 0 ? "50%" : `${50 - w}%`;
      track.append(fill);
    }
    return el("div", {class: "score"}, track, el("span", {class: "score-val", text: fmtScore(score)}));
  }

  function reactionCell(pred) {
    const bar = el("div", {class: "reaction"});
    const keys = Object.keys(pred || {});
    const order = REACTIONS.filter((k) => keys.includes(k)).concat(keys.filter((k) => !REACTIONS.includes(k)));
    const parts = [];
    for (const k of order) {
      const v = pred[k];
      if (v === null || v === undefined) continue;
      const seg = el("span", {class: REACTIONS.includes(k) ? `r-${k}` : "r-other"});
      seg.style.width = `${Math.max(0, Math.min(1, v)) * 100}%`;
      bar.append(seg);
      parts.push(`${k} ${fmtPct(v)}`);
    }
    bar.title = parts.join(" · ") || "no prediction";
    const good = pred && pred.good !== undefined ? `good ${fmtPct(pred.good)}` : (parts[0] || "–");
    return el("div", {class: "reaction-cell"}, bar, el("span", {class: "reaction-val", text: good}));
  }

  // what the score column is: the module's own scale (e.g. P(good) - P(bad), a plan value)
  function renderScoreHead(entry) {
    const m = (entry && entry.score_meaning) || {label: "score", title: "the decision module's score of each candidate"};
    const th = $("score-head");
    th.textContent = m.label;
    th.title = m.title;
  }

  function renderDecision() {
    const pending = app.control && app.control.pending && !app.selected ? app.control.pending : null;
    const entry = pending ? null : selectedEntry();
    $("decision-latest").hidden = !app.selected;
    $("decision-empty").hidden = !!(pending || entry);
    $("candidates").hidden = !(pending || entry);
    renderPending(pending);
    const body = $("candidates-body");
    body.replaceChildren();
    const foot = $("decision-foot");
    foot.replaceChildren();
    if (!pending && !entry) { $("decision-meta").textContent = ""; return; }
    const src = pending || entry;
    const proposed = pending ? pending.chosen : entry.proposed;
    const final = pending ? null : entry.action;
    const replaced = !pending && entry.action !== entry.proposed;
    $("decision-meta").textContent = `talk ${src.talk + 1} · round ${src.round} · ${src.module || "module"}` +
      (entry ? ` · ${fmtTime(entry.t)}` : " · waiting");
    const rows = candidateRows(pending, entry);
    renderScoreHead(entry || app.state.decisions.find((d) => d.talk === src.talk && d.round === src.round));
    const scale = Math.max(1, ...rows.map((r) => Math.abs(r.score ?? 0)));
    const canAct = pending && iControl() && (pending.level === "confirm" || pending.level === "manual");
    rows.forEach((r, i) => {
      const tags = [];
      if (r.name === proposed) tags.push(el("span", {class: "tag tag-proposed", text: pending ? "proposed" : "module"}));
      if (final && r.name === final && (replaced || (entry.operator && entry.operator.verdict !== "auto"))) {
        tags.push(el("span", {class: "tag tag-op", text: entry.operator ? entry.operator.verdict : "operator"}));
      }
      let button = null;
      if (canAct) {
        const approve = pending.level === "confirm" && r.name === proposed;
        const label = pending.level === "manual" ? "Choose" : approve ? "Approve" : "Use instead";
        button = el("button", {type: "button", class: `button use${approve ? " button-primary" : ""}`, text: label,
          dataset: {action: r.name}, onclick: () => decide(pending.id, r.name)});
      }
      const cls = [r.name === proposed ? "proposed" : "", final && r.name === final ? "final" : "",
        replaced && r.name === proposed ? "replaced" : ""].filter(Boolean).join(" ");
      body.append(el("tr", {class: cls, dataset: {action: r.name}},
        el("td", {class: "num", text: String(i + 1)}),
        el("td", null, el("span", {class: "act", text: r.name}), ...tags),
        el("td", null, scoreCell(r.score, scale)),
        el("td", null, reactionCell(r.predicted)),
        el("td", null, button)));
    });
    if (pending) {
      foot.append(el("span", null, "module proposes ", el("b", {text: proposed})),
        pending.reason ? el("span", {text: pending.reason}) : null);
      return;
    }
    foot.append(el("span", null, "chosen ", el("span", {class: "big", text: entry.action})));
    if (entry.operator && entry.operator.verdict !== "auto") {
      const o = entry.operator;
      const who = o.operator || "operator";
      const text = {approved: `approved by ${who}`, replaced: `${who} replaced ${entry.proposed}`,
        chosen: `chosen by ${who} (module: ${entry.proposed})`, timeout: "no answer in time: the proposal stood"}[o.verdict]
        || o.verdict;
      foot.append(el("span", {class: "tag tag-op", text: `${text}${o.waited_s ? ` · ${o.waited_s.toFixed(1)} s` : ""}`}));
    }
    if (entry.feedback) {
      const f = entry.feedback;
      foot.append(el("span", {class: "decision-outcome"}, "one round later: reward ",
        el("span", {class: f.reward >= 0 ? "reward-pos" : "reward-neg", text: fmtScore(f.reward)}),
        f.label ? " · label " : "", f.label ? el("span", {class: `label-${f.label}`, text: f.label}) : ""));
    } else {
      foot.append(el("span", {class: "decision-outcome", text: "reward and label after the next round…"}));
    }
    if (entry.reason) foot.append(el("span", {class: "hint", text: entry.reason}));
  }

  function renderPending(pending) {
    const box = $("pending");
    box.hidden = !pending;
    if (!pending) return;
    const mine = iControl();
    const who = app.control.controller_label || "nobody";
    const title = pending.level === "confirm"
      ? (mine ? "Approve the proposal or use another candidate" : `Waiting for ${who} to confirm`)
      : (mine ? "Choose the action" : `Waiting for ${who} to choose`);
    $("pending-title").textContent = title;
    $("pending-approve").hidden = !(mine && pending.level === "confirm");
    $("pending-approve").textContent = `Approve ${pending.chosen}`;
    $("pending-hint").textContent = pending.level === "confirm" ? "without an answer the proposal stands" : "";
    updateCountdown();
  }

  function updateCountdown() {
    const pending = app.control && app.control.pending;
    if (!pending || $("pending").hidden) return;
    const elapsed = (performance.now() - app.pendingAt) / 1000;
    if (pending.deadline_in_s === null || pending.deadline_in_s === undefined) {
      $("pending-left").textContent = `waiting ${(pending.waited_s + elapsed).toFixed(0)} s`;
      $("pending-bar").style.width = "100%";
      return;
    }
    const left = Math.max(0, pending.deadline_in_s - elapsed);
    const total = Math.max(left, pending.deadline_in_s + pending.waited_s);
    $("pending-left").textContent = `${left.toFixed(1)} s left`;
    $("pending-bar").style.width = `${total > 0 ? (100 * left) / total : 0}%`;
  }

  function decide(proposal, action) { send({cmd: "decide", proposal, action}); }

  function renderHistory() {
    const ol = $("history");
    ol.replaceChildren();
    const ds = app.state.decisions;
    $("history-meta").textContent = ds.length ? `${ds.length} shown` : "";
    for (let i = ds.length - 1; i >= 0; i--) {
      const d = ds[i];
      const op = d.operator && d.operator.verdict !== "auto";
      const what = d.action !== d.proposed ? `${d.proposed} → ${d.action}` : d.action;
      const out = d.feedback ? `${fmtScore(d.feedback.reward)}${d.feedback.label ? " " + d.feedback.label : ""}` : "…";
      ol.append(el("li", {class: app.selected === d.id ? "selected" : "", dataset: {id: d.id},
        title: d.reason || "", onclick: () => { app.selected = app.selected === d.id ? null : d.id;
          mark("decision", "history"); }},
      el("span", {class: "h-where", text: `t${d.talk + 1} r${d.round}`}),
      el("span", null, el("span", {class: "act", text: what}), op ? el("span", {class: "tag tag-op", text: d.operator.verdict}) : null),
      el("span", {class: `h-out ${d.feedback && d.feedback.label ? "label-" + d.feedback.label : ""}`, text: out})));
    }
  }

  // ------------------------------------------------------------------ transcript
  function lineEl(l) {
    const cat = LINE_CATEGORY[l.actor] || "system";
    return el("li", {class: `cat-${cat}${l.tone ? " tone-" + l.tone : ""}`, dataset: {i: l.i}},
      el("span", {class: "t", text: fmtTime(l.t)}),
      el("span", {class: `actor actor-${l.actor}`, text: l.actor === "decide" ? "decision" : l.actor}),
      el("span", {class: "text", text: l.text}));
  }

  function renderTranscript() {
    const ol = $("transcript");
    if (app.fullTranscript) {
      ol.replaceChildren(...app.state.transcript.map(lineEl));
      app.fullTranscript = false;
    } else {
      for (const l of app.newLines) ol.append(lineEl(l));
      while (ol.childElementCount > MAX_LINES) ol.firstElementChild.remove();
    }
    app.newLines = [];
    const tail = app.state.transcript;
    app.drawnLast = tail.length ? tail[tail.length - 1].i : null;
    if (app.stick) {
      if (Math.abs(ol.scrollHeight - ol.clientHeight - ol.scrollTop) > 1) app.selfScroll = true;
      ol.scrollTop = ol.scrollHeight;
      $("transcript-jump").hidden = true;
    }
    else $("transcript-jump").hidden = false;
  }

  // ------------------------------------------------------------------ perceived & robot
  function bars(container, order, shares) {
    container.replaceChildren();
    const keys = order.concat(Object.keys(shares || {}).filter((k) => !order.includes(k)));
    const top = Math.max(0, ...keys.map((k) => (shares && shares[k]) || 0));
    for (const k of keys) {
      const v = (shares && shares[k]) || 0;
      const fill = el("div", {class: "bar-fill"});
      fill.style.width = `${Math.round(100 * v)}%`;
      container.append(el("div", {class: `bar${v > 0 && v === top ? " top" : ""}`, dataset: {key: k}},
        el("span", {class: "bar-name", text: k}), el("div", {class: "bar-track"}, fill),
        el("span", {class: "bar-val", text: v ? fmtPct(v) : ""})));
    }
  }

  function renderPerceived() {
    const p = app.state.perceived;
    if (!p) { bars($("emotion-bars"), EMOTIONS, {}); bars($("gaze-bars"), GAZE, {}); return; }
    const phase = p.phase === "round" ? `round ${p.round} · live · ${p.samples.gaze} gaze, ${p.samples.emotion} emotion samples`
      : p.phase === "ended" ? `round ${p.round} · summary` : "between rounds";
    $("perceived-phase").textContent = phase;
    const face = $("ind-face");
    face.className = `indicator${p.face_present === true ? " on" : p.face_present === false ? " off-bad" : ""}`;
    face.textContent = p.face_present === false ? "no face" : "face";
    const sp = $("ind-speaking");
    sp.className = `indicator${p.user_speaking ? " on" : ""}`;
    sp.textContent = p.user_speaking ? "speaking" : "silent";
    $("last-emotion").textContent = p.last_emotion || "–";
    $("last-gaze").textContent = p.last_gaze || "–";
    bars($("emotion-bars"), EMOTIONS, p.emotions);
    bars($("gaze-bars"), GAZE, p.gaze);
    $("perceived-extra").textContent = p.phase === "idle" ? "" :
      `user questions ${p.questions} · user speech ${p.speech_s.toFixed(1)} s`;
  }

  function renderRobot() {
    const r = app.state.robot;
    const grid = $("robot-state");
    grid.replaceChildren();
    const st = r.state || {};
    const keys = Object.keys(STATE_LABELS).filter((k) => k in st).concat(Object.keys(st).filter((k) => !(k in STATE_LABELS)));
    for (const k of keys) {
      grid.append(el("div", {class: `rs${(r.changed || []).includes(k) ? " changed" : ""}`, dataset: {key: k}},
        el("span", {class: "k", text: STATE_LABELS[k] || k}), el("span", {class: "v", text: fmtValue(st[k])})));
    }
    if (r.head) grid.append(el("div", {class: "rs"}, el("span", {class: "k", text: "head"}),
      el("span", {class: "v", text: `${fmtScore(r.head.yaw)} / ${fmtScore(r.head.pitch)}`})));
    if (r.gesture) grid.append(el("div", {class: "rs"}, el("span", {class: "k", text: "last gesture"}),
      el("span", {class: "v", text: r.gesture})));
    $("robot-cause").textContent = r.cause && r.cause !== "setup" ? `last change: ${r.cause} at ${fmtTime(r.t)}` : "";
    const speech = $("robot-speech");
    speech.className = `robot-speech${r.speaking ? " speaking" : ""}`;
    speech.textContent = r.text ? `${r.speaking ? (r.question ? "asks" : "says") : "last said"}: “${r.text}”` : "";
  }

  // ------------------------------------------------------------------ reward curve
  function renderReward() {
    const svg = $("reward-chart");
    svg.replaceChildren();
    const W = 420, H = 190, L = 34, R = 8, T = 16, B = 20;
    const talks = app.state.talks.filter((t) => t.rewards.length || t.status === "running");
    const pts = [];
    const bands = [];
    for (const t of talks) {
      const start = pts.length;
      for (const r of t.rewards) pts.push({talk: t.talk, round: r[0], reward: r[1], label: r[2], action: r[3], op: r[4]});
      bands.push({talk: t.talk, start, end: pts.length, mean: t.rewards.length ? t.reward_sum / t.rewards.length : null});
    }
    const rewards = pts.map((p) => p.reward);
    const lo = Math.min(-1, ...rewards), hi = Math.max(1, ...rewards);
    const n = Math.max(pts.length, 12);
    const x = (i) => L + ((W - L - R) * (i + 0.5)) / n;
    const y = (v) => T + ((H - T - B) * (hi - v)) / (hi - lo);
    svg.append(sv("line", {class: "axis", x1: L, y1: T, x2: L, y2: H - B}));
    for (const v of [hi, 0, lo]) {
      svg.append(sv("text", {class: "tick", x: L - 4, y: y(v) + 3, "text-anchor": "end"}, fmtScore(v).replace(".00", "")));
    }
    bands.forEach((b, i) => {
      const x0 = L + ((W - L - R) * b.start) / n, x1 = L + ((W - L - R) * Math.max(b.end, b.start)) / n;
      if (i % 2 === 0) svg.append(sv("rect", {class: "band", x: x0, y: T, width: Math.max(0, x1 - x0), height: H - T - B}));
      const lx = Math.min(x0 + 3, W - R - 40);
      svg.append(sv("text", {class: "band-label", x: lx, y: T - 4}, `talk ${b.talk + 1}`));
      if (b.mean !== null) svg.append(sv("line", {class: "mean", x1: x0, x2: x1, y1: y(b.mean), y2: y(b.mean)},));
    });
    svg.append(sv("line", {class: "zero", x1: L, x2: W - R, y1: y(0), y2: y(0)}));
    for (const b of bands) {
      const seg = pts.slice(b.start, b.end);
      if (seg.length > 1) {
        svg.append(sv("polyline", {class: "curve", points: seg.map((p, j) => `${x(b.start + j)},${y(p.reward)}`).join(" ")}));
      }
    }
    pts.forEach((p, i) => {
      const c = sv("circle", {class: `pt-${p.label || "none"}${p.op ? " pt-op" : ""}`, cx: x(i), cy: y(p.reward), r: p.op ? 4 : 3});
      c.append(sv("title", {}, `talk ${p.talk + 1} round ${p.round}: ${p.action} ${fmtScore(p.reward)}` +
        `${p.label ? " " + p.label : ""}${p.op ? " (operator)" : ""}`));
      svg.append(c);
    });
    for (const a of app.state.adaptations) {
      const b = bands.find((bb) => bb.talk === a.talk);
      if (!b) continue;
      const xa = L + ((W - L - R) * b.end) / n;
      svg.append(sv("line", {class: "adapt", x1: xa, x2: xa, y1: T, y2: H - B}));
      svg.append(sv("text", {class: "adapt-label", x: xa + 2, y: H - B - 4}, "↻ adapted"));
    }
    const legend = $("reward-legend");
    legend.replaceChildren();
    let total = 0;
    for (const b of bands) {
      if (b.mean === null) continue;
      total += b.end - b.start;
      legend.append(el("span", null, `talk ${b.talk + 1}: mean `, el("b", {text: fmtScore(b.mean)}),
        ` over ${b.end - b.start}`));
    }
    $("reward-meta").textContent = total ? `${total} scored decision${total === 1 ? "" : "s"}` : "no feedback yet";
  }

  // ------------------------------------------------------------------ adaptation
  function renderAdaptation() {
    const box = $("adaptations");
    box.replaceChildren();
    for (const a of app.state.adaptations.slice(-5)) {
      const took = a.compute_s ? ` · ${a.compute_s.toFixed(1)} s` : "";
      const base = a.base_samples ? `, + ${a.base_samples} base samples` : "";
      box.append(el("div", {class: "adaptation"},
        el("div", null, el("b", {text: `after talk ${a.talk + 1}`}),
          ` · ${a.module ? a.module + " · " : ""}${a.strategy || "adapted"}${took}`),
        el("div", {class: "hint", text: `${a.samples} samples of this person (${a.added} new)${base}`})));
    }
    const pol = $("policy");
    pol.replaceChildren();
    const policy = app.state.policy;
    if (!policy.length) {
      if (!app.state.adaptations.length) box.append(el("div", {class: "empty", text: "No adaptation yet (it happens between talks with --adapt)."}));
      return;
    }
    const note = app.state.adaptations.length ? "What it changed: the module's mean score per action, talk by talk:"
      : policy.length > 1 ? "No adaptation in this run; the module's mean score per action, talk by talk:"
        : "The module's mean score per action in this talk (a second talk shows how it moved):";
    pol.append(el("div", {class: "hint", text: note}));
    const actions = new Set();
    for (const p of policy) for (const k of Object.keys(p.means)) actions.add(k);
    const last = policy[policy.length - 1].means;
    const rows = [...actions].sort((a, b) => (last[b] ?? -9) - (last[a] ?? -9));
    const head = el("tr", null, el("th", {text: "action"}), ...policy.map((p) => el("th", {text: `talk ${p.talk + 1}`})));
    const table = el("table", null, el("thead", null, head));
    const tb = el("tbody");
    for (const a of rows) {
      const cells = policy.map((p, i) => {
        const v = p.means[a];
        const prev = i > 0 ? policy[i - 1].means[a] : undefined;
        const d = v !== undefined && prev !== undefined ? v - prev : null;
        const arrow = d === null || Math.abs(d) < 0.05 ? "" : d > 0 ? " ▲" : " ▼";
        return el("td", {class: `cell${d !== null && Math.abs(d) >= 0.05 ? (d > 0 ? " delta-up" : " delta-down") : ""}`,
          title: d !== null ? `change ${fmtScore(d)}` : ""}, `${fmtScore(v ?? null)}${arrow}`);
      });
      tb.append(el("tr", null, el("td", {text: a}), ...cells));
    }
    table.append(tb);
    pol.append(table);
  }

  // ------------------------------------------------------------------ controls
  function buildActions() {
    const sel = $("action-name");
    sel.replaceChildren();
    const adaptive = app.actions.filter((a) => a.adaptive), other = app.actions.filter((a) => !a.adaptive);
    for (const [title, list] of [["robot actions", other], ["adaptive actions", adaptive]]) {
      if (!list.length) continue;
      const g = el("optgroup", {label: title});
      for (const a of list) g.append(el("option", {value: a.name, text: a.name}));
      sel.append(g);
    }
    sel.onchange = buildParams;
    buildParams();
  }

  function currentAction() {
    return app.actions.find((a) => a.name === $("action-name").value);
  }

  function buildParams() {
    const box = $("action-params");
    box.replaceChildren();
    const a = currentAction();
    $("action-desc").textContent = a ? a.description : "";
    if (!a) return;
    const schema = a.parameters || {};
    const props = schema.properties || {};
    const required = new Set(schema.required || []);
    for (const [name, p] of Object.entries(props)) {
      const id = `param-${name}`;
      let input;
      if (Array.isArray(p.enum)) {
        input = el("select", {id, dataset: {param: name, kind: "enum"}});
        if (!required.has(name)) input.append(el("option", {value: "", text: "(default)"}));
        p.enum.forEach((v, i) => input.append(el("option", {value: String(i), text: String(v)})));
      } else if (p.type === "boolean") {
        input = el("input", {id, type: "checkbox", dataset: {param: name, kind: "boolean"}});
      } else if (p.type === "number" || p.type === "integer") {
        input = el("input", {id, type: "number", step: p.type === "integer" ? "1" : "any", min: p.minimum,
          max: p.maximum, dataset: {param: name, kind: p.type}});
      } else if (p.type === "string" || p.type === undefined) {
        input = el("input", {id, type: "text", maxlength: p.maxLength || 500, dataset: {param: name, kind: "string"},
          autocomplete: "off"});
      } else {
        input = el("input", {id, type: "text", placeholder: "JSON", dataset: {param: name, kind: "json"}});
      }
      input.title = p.description || "";
      box.append(el("label", {for: id, text: `${name}${required.has(name) ? " *" : ""}`}), input);
    }
  }

  function collectParams() {
    const a = currentAction();
    const params = {};
    for (const input of $("action-params").querySelectorAll("[data-param]")) {
      const name = input.dataset.param, kind = input.dataset.kind;
      const prop = (a.parameters.properties || {})[name] || {};
      if (kind === "boolean") { params[name] = input.checked; continue; }
      if (input.value === "") continue;
      if (kind === "enum") params[name] = prop.enum[Number(input.value)];
      else if (kind === "number" || kind === "integer") params[name] = isFinite(Number(input.value)) ? Number(input.value) : input.value;
      else if (kind === "json") {
        try { params[name] = JSON.parse(input.value); } catch (e) { throw new Error(`parameter ${name}: not JSON`); }
      } else params[name] = input.value;
    }
    return params;
  }

  function renderControls() {
    const c = app.control;
    if (!c || app.mode === "replay") return;
    const mine = iControl();
    const st = $("control-status");
    st.className = mine ? "mine" : "";
    st.textContent = !c.interactive ? (c.virtual_clock ? "watch-only: the run uses the virtual clock" : "watch-only run")
      : c.ended ? "the run has ended"
      : mine ? "You have control" : c.controller ? `${c.controller_label} has control` : "Read-only: nobody has control";
    const take = $("take-control");
    take.disabled = !c.interactive || c.ended || !app.ws || app.unauthorized;
    take.textContent = mine ? "Release" : c.controller && !c.ended ? "Take over" : "Take control";
    $("controls").disabled = !mine;
    for (const b of [$("say-form").querySelector("button"), $("action-form").querySelector("button"), $("stop")]) {
      b.disabled = !c.talk_running;
      b.title = c.talk_running ? "" : "no talk is running: say, actions and stop wait for a talk";
    }
    const pause = $("pause");
    pause.textContent = c.paused ? (c.at_boundary ? "Resume" : "Resume (pausing…)") : "Pause";
    for (const b of $("autonomy").querySelectorAll("button")) b.classList.toggle("on", b.dataset.level === c.autonomy);
    const dl = $("deadline");
    if (document.activeElement !== dl) dl.value = String(Math.round(c.deadline_s));
    updateCountdown();
  }

  let toastTimer = 0;
  function toast(text, isError) {
    const t = $("toast");
    t.textContent = text;
    t.className = `toast ${isError ? "err" : "ok"}`;
    clearTimeout(toastTimer);
    if (!isError) toastTimer = setTimeout(() => { t.textContent = ""; }, 6000);
  }

  function wireControls() {
    const name = $("operator-name");
    name.value = localStorage.getItem("hri-console-name") || "";
    name.onchange = () => localStorage.setItem("hri-console-name", name.value.trim());
    $("take-control").onclick = () => {
      const c = app.control;
      if (iControl()) send({cmd: "release_control"});
      else send({cmd: "take_control", force: !!(c && c.controller), name: name.value.trim()});
    };
    $("pause").onclick = () => send({cmd: app.control && app.control.paused ? "resume" : "pause"});
    for (const b of $("autonomy").querySelectorAll("button")) {
      b.onclick = () => {
        const msg = {cmd: "autonomy", level: b.dataset.level};
        const dl = Number($("deadline").value);
        if (b.dataset.level === "confirm" && isFinite(dl) && dl > 0) msg.deadline_s = dl;
        send(msg);
      };
    }
    $("deadline").onchange = () => {
      const dl = Number($("deadline").value);
      if (app.control && app.control.autonomy === "confirm" && isFinite(dl)) send({cmd: "autonomy", level: "confirm", deadline_s: dl});
    };
    $("say-form").onsubmit = (ev) => {
      ev.preventDefault();
      const text = $("say-text").value;
      if (send({cmd: "say", text})) $("say-text").value = "";
    };
    $("action-form").onsubmit = (ev) => {
      ev.preventDefault();
      const a = currentAction();
      if (!a) { toast("no action to run", true); return; }
      let params;
      try { params = collectParams(); } catch (e) { toast(e.message, true); return; }
      send({cmd: "action", name: a.name, params});
    };
    let armed = 0;
    const stop = $("stop");
    stop.onclick = () => {
      if (!armed) {
        stop.classList.add("armed");
        stop.textContent = "Click again to stop the talk";
        armed = setTimeout(() => { armed = 0; stop.classList.remove("armed"); stop.textContent = "Stop the talk"; }, 4000);
        return;
      }
      clearTimeout(armed); armed = 0;
      stop.classList.remove("armed"); stop.textContent = "Stop the talk";
      send({cmd: "stop", confirm: true});
    };
    $("pending-approve").onclick = () => {
      const p = app.control && app.control.pending;
      if (p) decide(p.id, p.chosen);
    };
    $("decision-latest").onclick = () => { app.selected = null; mark("decision", "history"); };
    $("transcript-filter").onchange = (ev) => { $("transcript").dataset.filter = ev.target.value; };
    $("transcript-jump").onclick = () => {
      const ol = $("transcript");
      app.stick = true;
      app.selfScroll = Math.abs(ol.scrollHeight - ol.clientHeight - ol.scrollTop) > 1;
      ol.scrollTop = ol.scrollHeight;
      $("transcript-jump").hidden = true;
    };
    // follow the newest line unless the reader scrolled up (scrolls the page makes itself are ignored)
    $("transcript").onscroll = () => {
      if (app.selfScroll) { app.selfScroll = false; return; }
      const ol = $("transcript");
      app.stick = ol.scrollTop + ol.clientHeight >= ol.scrollHeight - 40;
      $("transcript-jump").hidden = app.stick;
    };
    const theme = localStorage.getItem("hri-console-theme") ||
      (window.matchMedia && window.matchMedia("(prefers-color-scheme: dark)").matches ? "dark" : "light");
    document.documentElement.dataset.theme = theme;
    $("theme-toggle").onclick = () => {
      const next = document.documentElement.dataset.theme === "dark" ? "light" : "dark";
      document.documentElement.dataset.theme = next;
      localStorage.setItem("hri-console-theme", next);
    };
    setInterval(updateCountdown, 200);
  }

  // ------------------------------------------------------------------ replay
  function tOf(v) {
    const tl = app.timeline;
    return tl.start + ((tl.end - tl.start) * Number(v)) / 1000;
  }
  function vOf(t) {
    const tl = app.timeline;
    return tl.end > tl.start ? Math.round((1000 * (t - tl.start)) / (tl.end - tl.start)) : 1000;
  }

  function buildReplayMarks() {
    const svg = $("replay-marks");
    svg.replaceChildren();
    const tl = app.timeline;
    const span = Math.max(1e-9, tl.end - tl.start);
    for (const m of tl.marks) {
      const x = (1000 * (m.t - tl.start)) / span;
      const r = sv("rect", {class: `mark-${m.kind}`, x: x - (m.kind === "talk" ? 1.5 : 1), y: m.kind === "talk" ? 0 : 4,
        width: m.kind === "talk" ? 3 : 2, height: m.kind === "talk" ? 14 : 10});
      r.append(sv("title", {}, `${fmtTime(m.t)} ${m.label}`));
      svg.append(r);
    }
    const slider = $("replay-slider");
    slider.oninput = () => { app.dragging = true; stopPlay(); seek(tOf(slider.value)); };
    slider.onchange = () => { app.dragging = false; };
    $("replay-play").onclick = () => (app.playing ? stopPlay() : startPlay());
    $("replay-prev").onclick = () => jumpDecision(-1);
    $("replay-next").onclick = () => jumpDecision(1);
  }

  function seek(t) {
    if (app.seekBusy) { app.seekWanted = t; return; }
    app.seekBusy = true;
    app.seekWanted = null;
    $("replay-time").textContent = fmtTime(t);
    if (!send({cmd: "seek", t}, true)) app.seekBusy = false;
  }

  function onReplayPosition(pos) {
    app.replay = pos;
    app.seekBusy = false;
    if (!app.dragging) $("replay-slider").value = String(vOf(pos.t));
    $("replay-time").textContent = fmtTime(pos.t);
    document.body.dataset.replayT = String(pos.t);
    if (app.seekWanted !== null) seek(app.seekWanted);
  }

  function jumpDecision(dir) {
    stopPlay();
    const t = app.replay ? app.replay.t : app.timeline.end;
    const ds = app.timeline.marks.filter((m) => m.kind === "decision").map((m) => m.t);
    const target = dir > 0 ? ds.find((x) => x > t + 1e-6) : [...ds].reverse().find((x) => x < t - 1e-6);
    if (target !== undefined) seek(target);
  }

  function startPlay() {
    const tl = app.timeline;
    if (app.replay && app.replay.t >= tl.end) seek(tl.start);
    $("replay-play").textContent = "❚❚ pause";
    let last = performance.now();
    app.playing = setInterval(() => {
      const now = performance.now();
      const speed = Number($("replay-speed").value) || 1;
      const base = app.seekWanted ?? (app.replay ? app.replay.t : tl.start);
      const t = Math.min(tl.end, base + ((now - last) / 1000) * speed);
      last = now;
      seek(t);
      $("replay-slider").value = String(vOf(t));
      if (t >= tl.end) stopPlay();
    }, 200);
  }

  function stopPlay() {
    if (app.playing) clearInterval(app.playing);
    app.playing = null;
    $("replay-play").textContent = "▶ play";
  }

  // ------------------------------------------------------------------ start
  wireControls();
  render();
  connect();
})();
