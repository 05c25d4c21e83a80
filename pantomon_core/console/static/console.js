// pantomon console: the live page. Frames arrive on /api/stream (Server-Sent Events; protocol pantomon/console/1,
// see pantomon_core/console/protocol.py); actions go to /api/action. The plots are drawn on canvases by the small
// plotter below (no library, nothing fetched from elsewhere).
"use strict";

const PROTOCOL = "pantomon/console/1";
const VERDICT_STYLE = { HEALTHY: "ok", DEGRADED: "warn", FAULTY: "bad", UNKNOWN: "unknown" };
const LEVEL_STYLE = { OK: "ok", WARN: "warn", ERROR: "bad", STALE: "stale" };
const STATE_STYLE = { active: "ok", inactive: "warn", unconfigured: "unknown", finalized: "bad" };
const PARAMS = ["c_p", "k_p", "k_s", "m_s"];
const GREEK = { alpha: "α", beta: "β", gamma: "γ", delta: "δ", epsilon: "ε", zeta: "ζ", eta: "η", theta: "θ",
  iota: "ι", kappa: "κ", lambda: "λ", mu: "μ" };
const LABELLED = 8; // reference points named on a phase plot (the first pairs; the rest are dots)
const CLIP = 160; // a diagnostics message's characters shown (all of it in its tooltip)

const page = {
  seq: null, curves: {}, status: null, history: null, source: null,
  frames: 0, frameTimes: [], verdictShown: {}, pending: 0, lastFrameAt: 0,
};
window.pantomonConsole = page; // what a test (or a curious operator) may read

const $ = (id) => document.getElementById(id);
function text(id, value) { const el = $(id); if (el.textContent !== value) el.textContent = value; }
function cls(el, base, style) { const c = base + (style ? " " + style : ""); if (el.className !== c) el.className = c; }
function fmt(x, digits) { return x === null || x === undefined ? "-" : Number(x).toFixed(digits); }
function el(tag, className, content) {
  const e = document.createElement(tag);
  if (className) e.className = className;
  if (content !== undefined) e.textContent = content;
  return e;
}

// --- the stream -------------------------------------------------------------------------------------------
function connect() {
  if (page.source) page.source.close();
  page.seq = null;
  const source = new EventSource("/api/stream");
  page.source = source;
  source.onopen = () => setConn("live", "ok");
  source.onerror = () => setConn("disconnected: reconnecting", "bad");
  source.onmessage = (event) => {
    let frame;
    try { frame = JSON.parse(event.data); } catch (e) { return; }
    if (frame.protocol !== PROTOCOL) { setConn("unknown protocol " + frame.protocol, "bad"); return; }
    if (frame.base !== null && frame.base !== page.seq) { // a frame missed: start again from a full one
      setConn("resynchronising", "warn");
      setTimeout(connect, 50);
      source.close();
      return;
    }
    apply(frame);
  };
}

function setConn(words, style) { const c = $("conn"); c.textContent = words; cls(c, "badge", style); }

function apply(frame) {
  if (frame.base === null) page.curves = {};
  page.seq = frame.seq;
  for (const [name, d] of Object.entries(frame.curves || {})) applyCurve(name, d);
  if ("history" in frame) { page.history = frame.history; renderHistory(frame.history); }
  page.status = frame.status;
  renderStatus(frame.status);
  const now = performance.now();
  page.frames += 1;
  page.lastFrameAt = now;
  page.frameTimes.push(now);
  while (page.frameTimes.length && page.frameTimes[0] < now - 2000) page.frameTimes.shift();
  dirty = true;
  if (!drawScheduled) { drawScheduled = true; requestAnimationFrame(draw); }
}

function applyCurve(name, d) {
  let c = page.curves[name];
  if (!c || c.rev !== d.rev) {
    c = { rev: d.rev, offset: d.offset, cols: d.cols.map(() => []), meta: d.meta };
    page.curves[name] = c;
  }
  const drop = d.offset - c.offset;
  if (drop > 0) { c.cols.forEach((col) => col.splice(0, drop)); c.offset = d.offset; }
  const keep = d.from - c.offset;
  c.cols.forEach((col, i) => {
    if (col.length > keep) col.length = Math.max(0, keep);
    const add = d.cols[i];
    for (let k = 0; k < add.length; k++) col.push(add[k]);
  });
  c.meta = d.meta;
}

// --- the status ---------------------------------------------------------------------------------------------
function renderStatus(s) {
  const rig = s.rig;
  const st = $("exciter-state");
  st.textContent = rig.state || "not heard";
  cls(st, "badge", STATE_STYLE[rig.state] || "unknown");
  const armed = $("armed");
  armed.textContent = rig.armed ? "ARMED" : "not armed";
  cls(armed, "badge", rig.armed ? "bad" : "unknown");
  text("unit", rig.unit_id || "none");
  text("plan", rig.plan_text || "not read yet");
  const input = $("unit-input");
  if (document.activeElement !== input && !input.dataset.edited) input.value = rig.unit_id || "";

  renderVerdict(s.verdict, s.test);
  renderTest(s.test);
  renderMissing(s.missing);
  renderDiagnostics(s.diagnostics, s.inputs);
  renderLog(s.log);
  const c = s.console || {};
  const rate = page.frameTimes.length > 1 ?
    (page.frameTimes.length - 1) * 1000 / (page.frameTimes[page.frameTimes.length - 1] - page.frameTimes[0]) : 0;
  text("rate", `${rate.toFixed(1)} frames/s · ${c.clients ?? "?"} page(s) · ${c.frames_dropped ?? 0} frame(s) dropped`);
  text("footer", `${c.url || ""} · frame ${page.seq}`);
  for (const b of document.querySelectorAll("#controls button")) b.disabled = page.pending > 0;
}

function renderVerdict(v, test) {
  const stages = ["early", "firm", "final"];
  const at = stages.indexOf(v.stage);
  document.querySelectorAll("#stages li").forEach((li, i) => {
    cls(li, "", i === at ? "now" : i < at ? "done" : "");
  });
  const box = $("verdict");
  if (v.stage === "none") {
    box.textContent = "no test yet";
    cls(box, "verdict", "none");
    box.dataset.verdict = "";
    text("fault", ""); text("reason", ""); text("decided", "");
    return;
  }
  if (v.stage === "early") {
    box.textContent = "judging…";
    cls(box, "verdict", "none");
    box.dataset.verdict = "";
    text("fault", "");
    text("reason", v.reason);
    text("decided", `test ${v.test_id}`);
    return;
  }
  box.textContent = v.verdict;
  cls(box, "verdict", VERDICT_STYLE[v.verdict] || "unknown");
  box.dataset.verdict = v.verdict;
  box.dataset.stage = v.stage;
  const key = `${v.test_id}/${v.stage}`;
  if (!(key in page.verdictShown)) page.verdictShown[key] = { at: Date.now(), verdict: v.verdict };
  const fault = v.fault;
  let words = "";
  if (fault) {
    words = fault.type;
    if (v.severity_text) words += ` ${v.severity_text}`;
    if (fault.component) words += ` (${fault.component})`;
  } else if (v.verdict !== "UNKNOWN") {
    words = "no fault";
  }
  text("fault", words);
  text("reason", (v.verdict === "UNKNOWN" ? "why: " : "") + v.reason);
  const decided = v.decided_after_s !== null && v.decided_after_s !== undefined ?
    `decided after ${fmt(v.decided_after_s, 1)} s of response` : "not decided";
  const firm = v.stage === "final" && v.firm ? ` · firm during the test: ${v.firm.verdict} after ` +
    `${fmt(v.firm.decided_after_s, 1)} s` : v.stage === "firm" ? " · firm; the test goes on, the final verdict follows" : "";
  text("decided", `${v.stage} · ${decided}${firm} · test ${v.test_id}`);
}

function renderTest(t) {
  if (!t) { text("test-id", "none"); text("test-stage", "-"); text("test-elapsed", "-"); text("test-samples", "-");
    text("test-phase", "-"); return; }
  text("test-id", t.test_id + (t.unit_id ? ` (unit ${t.unit_id})` : ""));
  text("test-stage", t.stage + (t.aborted ? `: ${t.aborted}` : ""));
  text("test-elapsed", t.elapsed_s === null ? "-" : `${fmt(t.elapsed_s, 1)} s`);
  text("test-samples", `frame ${t.samples.frame}, head ${t.samples.head}`);
  const previews = Object.entries(t.preview || {}).map(([k, v]) => `${k} ${v}`).join("; ");
  const phase = t.phase === "final" ? "reconstructed (phase_space)" : t.phase === "failed" ?
    `reconstruction failed: ${t.phase_reason}` : previews || (t.model ? "" : "no model curve (not a release test)");
  text("test-phase", phase || "-");
}

function renderMissing(missing) {
  const box = $("missing");
  box.hidden = !missing.length;
  const list = $("missing-list");
  const key = missing.join("\n");
  if (list.dataset.key === key) return;
  list.dataset.key = key;
  list.replaceChildren(...missing.map((m) => el("li", "", m)));
}

function renderDiagnostics(nodes, inputs) {
  const body = $("diag").tBodies[0];
  const key = JSON.stringify(nodes.map((n) => [n.node, n.level, n.entries.map((e) => [e.level, e.message])]));
  if (body.dataset.key !== key) {
    body.dataset.key = key;
    body.replaceChildren(...nodes.map((n) => {
      const tr = el("tr");
      tr.dataset.node = n.node;
      tr.append(el("td", "", n.node));
      const lv = el("td");
      lv.append(el("span", "badge " + (LEVEL_STYLE[n.level] || "unknown"), n.level));
      tr.append(lv);
      const words = n.entries.map((e) => (e.name ? `${e.name}: ` : "") + e.message).join(" · ");
      const td = el("td", "", words.length > CLIP ? words.slice(0, CLIP) + "…" : words);
      td.title = words;
      tr.append(td);
      return tr;
    }));
  }
  text("inputs", Object.entries(inputs).map(([dof, i]) =>
    `${dof}: ${i.topic}, ${i.received} samples` + (i.silent_s === null ? " (none yet)" :
      i.silent_s > 1 ? ` (silent ${fmt(i.silent_s, 0)} s)` : "")).join(" · "));
}

function renderLog(log) {
  const list = $("log");
  const key = log.length ? log[log.length - 1].at + log.length : "";
  if (list.dataset.key === String(key)) return;
  list.dataset.key = String(key);
  list.replaceChildren(...log.slice().reverse().map((l) => {
    const t = new Date(l.at * 1000).toLocaleTimeString();
    return el("li", l.level, `${t} ${l.source}: ${l.text}`);
  }));
}

function renderHistory(h) {
  const head = $("history").tHead;
  const body = $("history").tBodies[0];
  if (!h) { text("history-summary", "no unit named: set a unit id to see its earlier tests"); head.replaceChildren();
    body.replaceChildren(); return; }
  if (h.error) { text("history-summary", `unit ${h.unit_id}: the fleet store cannot be read: ${h.error}`);
    head.replaceChildren(); body.replaceChildren(); return; }
  text("history-summary", `unit ${h.unit_id}: ${h.count} test(s) in ${h.store}, ${h.healthy} HEALTHY; ${h.drift}. ` +
    `Its next test is judged against: ${h.next_baseline}.`);
  const hr = el("tr");
  for (const c of ["time (UTC)", "test", "verdict", "fault", "severity", ...PARAMS.map((k) => `${k} (${h.units[k]})`)]) {
    hr.append(el("th", "", c));
  }
  head.replaceChildren(hr);
  const band = el("tr", "band");
  band.append(el("td", "", "healthy band"), el("td"), el("td"), el("td"), el("td", "", "mean ± 2σ"));
  for (const k of PARAMS) {
    const [lo, , hi] = h.band[k];
    band.append(el("td", "num", `${lo.toPrecision(4)} – ${hi.toPrecision(4)}`));
  }
  const rows = h.tests.slice().reverse().map((r) => {
    const tr = el("tr");
    tr.append(el("td", "", r.time.replace("T", " ").replace("Z", "")), el("td", "", r.test_id),
      el("td", "v-" + (VERDICT_STYLE[r.verdict] || "unknown"), r.verdict), el("td", "", r.fault || "-"),
      el("td", "", r.severity || "-"));
    for (const k of PARAMS) {
      const p = r.params[k];
      const td = el("td", "num " + (p ? (p.in_band ? "in" : "out") : ""), p ? p.value.toPrecision(5) : "-");
      if (p) td.title = p.in_band ? "inside the healthy band" : "outside the healthy band";
      tr.append(td);
    }
    if (r.verdict === "UNKNOWN") tr.title = r.reason;
    return tr;
  });
  body.replaceChildren(band, ...rows);
}

// --- actions ------------------------------------------------------------------------------------------------
async function act(body) {
  const urgent = body.action === "abort";
  if (!urgent) page.pending += 1;
  for (const b of document.querySelectorAll("#controls button")) b.disabled = page.pending > 0;
  const answer = $("answer");
  answer.textContent = `${body.action}…`;
  cls(answer, "answer", "");
  try {
    const r = await fetch("/api/action", { method: "POST", body: JSON.stringify(body),
      headers: { "Content-Type": "application/json", "X-Pantomon-Console": "1" } });
    const data = await r.json();
    answer.textContent = `${body.action}: ${data.message}`;
    cls(answer, "answer", data.ok ? "ok" : "refused");
    answer.dataset.ok = String(data.ok);
  } catch (e) {
    answer.textContent = `${body.action}: no answer from the console (${e})`;
    cls(answer, "answer", "refused");
    answer.dataset.ok = "false";
  } finally {
    if (!urgent) page.pending -= 1;
    for (const b of document.querySelectorAll("#controls button")) b.disabled = page.pending > 0;
  }
}

function wire() {
  for (const b of document.querySelectorAll("button[data-action]")) {
    b.addEventListener("click", () => act({ action: b.dataset.action }));
  }
  const input = $("unit-input");
  input.addEventListener("input", () => { input.dataset.edited = "1"; });
  $("unit-form").addEventListener("submit", (e) => {
    e.preventDefault();
    delete input.dataset.edited;
    act({ action: "set_unit_id", unit_id: input.value.trim() });
  });
}

// --- the plots ----------------------------------------------------------------------------------------------
let dirty = false;
let drawScheduled = false;

function niceStep(span, count) {
  const raw = span / Math.max(1, count);
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const n = raw / mag;
  return (n < 1.5 ? 1 : n < 3.5 ? 2 : n < 7.5 ? 5 : 10) * mag;
}

function bounds(series, minSpanX, minSpanY) {
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const s of series) {
    for (const x of s.x) if (x !== null) { if (x < x0) x0 = x; if (x > x1) x1 = x; }
    for (const ys of s.ys) for (const y of ys) if (y !== null) { if (y < y0) y0 = y; if (y > y1) y1 = y; }
  }
  if (!isFinite(x0)) return null;
  const pad = (a, b, min) => { const m = (a + b) / 2, h = Math.max((b - a) / 2 * 1.08, min / 2); return [m - h, m + h]; };
  [x0, x1] = pad(x0, x1, minSpanX);
  [y0, y1] = pad(y0, y1, minSpanY);
  return { x0, x1, y0, y1 };
}

function drawPlot(canvas, series, opts) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
  }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const left = 52, right = 8, top = 6, bottom = 24;
  const pw = w - left - right, ph = h - top - bottom;
  const b = bounds(series, opts.minSpanX, opts.minSpanY);
  let points = 0;
  g.font = "11px system-ui, sans-serif";
  g.fillStyle = "#5f6b73";
  if (!b) {
    g.fillText(opts.empty, left + 8, top + ph / 2);
    canvas.dataset.points = "0";
    return;
  }
  const sx = (x) => left + (x - b.x0) / (b.x1 - b.x0) * pw;
  const sy = (y) => top + (b.y1 - y) / (b.y1 - b.y0) * ph;
  g.strokeStyle = "#e3e7ea"; g.lineWidth = 1;
  g.textAlign = "center"; g.textBaseline = "top";
  const xs = niceStep(b.x1 - b.x0, w / 90);
  for (let x = Math.ceil(b.x0 / xs) * xs; x <= b.x1; x += xs) {
    const X = Math.round(sx(x)) + 0.5;
    g.beginPath(); g.moveTo(X, top); g.lineTo(X, top + ph); g.stroke();
    g.fillText(+x.toFixed(6) + "", X, top + ph + 4);
  }
  g.textAlign = "right"; g.textBaseline = "middle";
  const ys = niceStep(b.y1 - b.y0, h / 45);
  for (let y = Math.ceil(b.y0 / ys) * ys; y <= b.y1; y += ys) {
    const Y = Math.round(sy(y)) + 0.5;
    g.beginPath(); g.moveTo(left, Y); g.lineTo(left + pw, Y); g.stroke();
    g.fillText(+y.toFixed(6) + "", left - 4, Y);
  }
  g.strokeStyle = "#90a4ae"; g.strokeRect(left + 0.5, top + 0.5, pw, ph);
  g.save();
  g.beginPath(); g.rect(left, top, pw, ph); g.clip();
  for (const s of series) {
    const n = s.x.length;
    if (!n) continue;
    points += n;
    g.strokeStyle = s.color; g.fillStyle = s.color; g.lineWidth = s.width || 1.2;
    g.setLineDash(s.dash || []);
    if (s.kind === "band") { // min/max envelope: along the highs, back along the lows
      g.globalAlpha = 0.85;
      g.beginPath();
      for (let i = 0; i < n; i++) { const X = sx(s.x[i]); const Y = sy(s.ys[1][i]); i ? g.lineTo(X, Y) : g.moveTo(X, Y); }
      for (let i = n - 1; i >= 0; i--) g.lineTo(sx(s.x[i]) + 0.6, sy(s.ys[0][i]));
      g.closePath(); g.fill(); g.stroke();
      g.globalAlpha = 1;
    } else if (s.kind === "points") {
      g.font = "bold 11px system-ui, sans-serif"; g.textAlign = "left"; g.textBaseline = "bottom";
      for (let i = 0; i < n; i++) {
        const X = sx(s.x[i]), Y = sy(s.ys[0][i]);
        g.beginPath(); g.arc(X, Y, 3.2, 0, 2 * Math.PI); g.fill();
        if (s.labels && s.labels[i] && i < LABELLED) g.fillText(s.labels[i], X + 4, Y - 2);
      }
    } else {
      g.beginPath();
      let pen = false;
      for (let i = 0; i < n; i++) {
        const x = s.x[i], y = s.ys[0][i];
        if (x === null || y === null) { pen = false; continue; }
        const X = sx(x), Y = sy(y);
        if (pen) g.lineTo(X, Y); else { g.moveTo(X, Y); pen = true; }
      }
      g.stroke();
    }
  }
  g.restore();
  g.setLineDash([]);
  canvas.dataset.points = String(points);
  canvas.dataset.series = JSON.stringify(series.map((s) => [s.name, s.x.length]));
}

function curve(name) { return page.curves[name]; }

function traceSeries(dof) {
  const out = [];
  const t = curve(`trace_${dof}`);
  if (t && t.cols[0].length) {
    // a test's trace counts from its start; between tests (a rolling view) from the newest sample
    const shift = t.meta.mode === "test" ? 0 : -(t.cols[0][t.cols[0].length - 1]);
    const axis = t.meta.mode === "test" ? "s from the test's start" : "s before the newest sample";
    for (const a of document.querySelectorAll("figcaption .axis")) if (a.textContent !== axis) a.textContent = axis;
    out.push({ name: "measured", kind: "band", color: "#1e88e5", x: shift ? t.cols[0].map((x) => x + shift) : t.cols[0],
      ys: [t.cols[1], t.cols[2]] });
  }
  const m = curve(`model_trace_${dof}`);
  if (m && m.cols[0].length) {
    out.push({ name: "model", kind: "line", color: "#2e7d32", dash: [5, 3], width: 1.4, x: m.cols[0], ys: [m.cols[1]] });
  }
  return out;
}

function mm(col) { return col.map((v) => (v === null ? null : v * 1000)); }

function phaseSeries(dof) {
  const out = [];
  const model = curve(`model_phase_${dof}`);
  if (model && model.cols[0].length) {
    out.push({ name: "model", kind: "line", color: "#2e7d32", dash: [5, 3], width: 1.4, x: mm(model.cols[0]),
      ys: [mm(model.cols[1])] });
  }
  const final = curve(`final_phase_${dof}`);
  const live = curve(`phase_${dof}`);
  const hasFinal = final && final.cols[0].length;
  if (live && live.cols[0].length && !hasFinal) { // the preview, until the reconstruction replaces it
    out.push({ name: "live", kind: "line", color: "#1e88e5", width: 1.3, x: mm(live.cols[0]), ys: [mm(live.cols[1])] });
  }
  if (hasFinal) {
    out.push({ name: "final", kind: "line", color: "#0d47a1", width: 1.8, x: mm(final.cols[0]), ys: [mm(final.cols[1])] });
  }
  const refs = curve(`refs_${dof}`);
  if (refs && refs.cols[0].length) {
    out.push({ name: "refs", kind: "points", color: "#c62828", x: mm(refs.cols[0]), ys: [mm(refs.cols[1])],
      labels: (refs.meta.labels || []).map((l) => GREEK[l] || l) });
  }
  return out;
}

function draw() {
  drawScheduled = false;
  if (!dirty) return;
  dirty = false;
  for (const dof of ["frame", "head"]) {
    drawPlot($(`trace-${dof}`), traceSeries(dof), { minSpanX: 1, minSpanY: 0.05, empty: "no samples yet" });
    drawPlot($(`phase-${dof}`), phaseSeries(dof), { minSpanX: 1, minSpanY: 5, empty: "drawn from the release on" });
  }
}

window.addEventListener("resize", () => { dirty = true; if (!drawScheduled) { drawScheduled = true; requestAnimationFrame(draw); } });
document.addEventListener("DOMContentLoaded", () => { wire(); connect(); });
