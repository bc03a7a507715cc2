// hawkeye review: accept, correct or reject the draft plates of a data set. Every change is
// posted at once; the server saves drafts.json and writes the exports.
"use strict";

const state = { frames: [], index: 0, selected: 0, saves: 0, error: null, adding: null, drag: null, img: null };
window.hawkeyeReview = state;
const $ = (id) => document.getElementById(id);
const COLOURS = { draft: "#ffd60a", accepted: "#4cd964", corrected: "#40c8ff", rejected: "#ff453a" };
const NUMBERS = ["sentry", "1", "2", "3", "4", "5", "outpost", "base"];
let scale = 1;

function frame() { return state.frames[state.index]; }

function draw() {
  const f = frame();
  const c = $("picture");
  if (!f || !state.img) return;
  // Fit beside the side panel; at least 480 px wide.
  scale = Math.min(1, Math.max(480, window.innerWidth - 380) / f.width);
  c.width = Math.round(f.width * scale);
  c.height = Math.round(f.height * scale);
  const ctx = c.getContext("2d");
  ctx.drawImage(state.img, 0, 0, c.width, c.height);
  f.plates.forEach((p, i) => {
    ctx.strokeStyle = COLOURS[p.status];
    ctx.lineWidth = i === state.selected ? 3 : 1.5;
    ctx.setLineDash(p.status === "rejected" ? [4, 3] : []);
    ctx.beginPath();
    p.corners.forEach(([x, y], k) => (k ? ctx.lineTo(x * scale, y * scale) : ctx.moveTo(x * scale, y * scale)));
    ctx.closePath();
    ctx.stroke();
    ctx.setLineDash([]);
    if (i === state.selected) {
      p.corners.forEach(([x, y]) => {
        ctx.strokeRect(x * scale - 4, y * scale - 4, 8, 8);
      });
    }
    ctx.font = "bold 13px system-ui, sans-serif";
    ctx.fillStyle = COLOURS[p.status];
    const [x, y] = p.corners[0];
    ctx.fillText(`${i} ${p.color[0]}${p.label || "?"}`, x * scale, y * scale - 6);
  });
  if (state.adding) {
    ctx.fillStyle = "#fff";
    state.adding.forEach(([x, y]) => ctx.fillRect(x * scale - 2, y * scale - 2, 5, 5));
  }
  const table = $("plates");
  while (table.rows.length > 1) table.deleteRow(1);
  f.plates.forEach((p, i) => {
    const tr = table.insertRow();
    if (i === state.selected) tr.className = "selected";
    [i, p.status, p.label || "?", p.color, p.confidence.toFixed(2)].forEach((v, k) => {
      const td = tr.insertCell();
      td.textContent = v;
      if (k === 1) td.className = p.status;
    });
  });
  $("where").textContent = `frame ${state.index + 1} of ${state.frames.length}: ${f.file}`;
  $("frame-info").textContent = f.complete ? "complete: every plate in this frame is labelled" : "not marked complete";
  let counts = { draft: 0, accepted: 0, corrected: 0, rejected: 0 };
  state.frames.forEach((g) => g.plates.forEach((p) => (counts[p.status] += 1)));
  $("counts").textContent = Object.entries(counts).map(([k, v]) => `${v} ${k}`).join(", ");
}

async function show(i) {
  state.index = Math.max(0, Math.min(state.frames.length - 1, i));
  state.selected = 0;
  state.adding = null;
  const f = frame();
  const r = await fetch("/" + f.file, { cache: "no-store" });
  state.img = await createImageBitmap(await r.blob());
  draw();
}

async function save() {
  const i = state.index;
  try {
    const r = await fetch(`/api/frame?i=${i}`, { method: "POST", body: JSON.stringify(state.frames[i]) });
    const text = await r.text();
    if (!r.ok) throw new Error(text);
    const s = JSON.parse(text);
    state.saves += 1;
    state.error = null;
    $("saved").textContent = `saved: ${s.reviewed} reviewed, ${s.rejected} rejected, ${s.lrm_lines} LabelRoboMaster lines`;
    $("saved").className = "";
  } catch (e) {
    state.error = String(e.message || e);
    $("saved").textContent = "NOT SAVED: " + state.error;
    $("saved").className = "error";
  }
}

function change(fn) {
  const f = frame();
  const p = f && f.plates[state.selected];
  if (!p) return;
  fn(p);
  draw();
  save();
}

// Left bar first (top, bottom), then the right bar (bottom, top), as the detector orders them.
function order(points) {
  const byX = [...points].sort((a, b) => a[0] - b[0]);
  const left = byX.slice(0, 2).sort((a, b) => a[1] - b[1]);
  const right = byX.slice(2).sort((a, b) => a[1] - b[1]);
  return [left[0], left[1], right[1], right[0]];
}

function at(ev) {
  const r = $("picture").getBoundingClientRect();
  const k = $("picture").width / r.width;
  return [((ev.clientX - r.left) * k) / scale, ((ev.clientY - r.top) * k) / scale];
}

$("picture").addEventListener("mousedown", (ev) => {
  const [x, y] = at(ev);
  if (state.adding) {
    state.adding.push([x, y]);
    if (state.adding.length === 4) {
      const f = frame();
      f.plates.push({ corners: order(state.adding), color: f.plates[0] ? f.plates[0].color : "red", label: "",
        size: "small", confidence: 1, status: "corrected" });
      state.selected = f.plates.length - 1;
      state.adding = null;
      save();
    }
    draw();
    return;
  }
  const f = frame();
  let best = null;
  f.plates.forEach((p, i) => p.corners.forEach((c, k) => {
    const d = Math.hypot(c[0] - x, c[1] - y) * scale;
    if (d < 10 && (!best || d < best.d)) best = { i, k, d };
  }));
  if (best) {
    state.selected = best.i;
    state.drag = best;
  }
  draw();
});
window.addEventListener("mousemove", (ev) => {
  if (!state.drag) return;
  const p = frame().plates[state.drag.i];
  p.corners[state.drag.k] = at(ev);
  draw();
});
window.addEventListener("mouseup", () => {
  if (!state.drag) return;
  state.drag = null;
  change((p) => (p.status = "corrected"));
});

window.addEventListener("keydown", (ev) => {
  const f = frame();
  if (!f) return;
  const k = ev.key;
  if (k === "ArrowRight" || k === "e") show(state.index + 1);
  else if (k === "ArrowLeft" || k === "q") show(state.index - 1);
  else if (k === "Tab") {
    ev.preventDefault();
    if (f.plates.length) state.selected = (state.selected + 1) % f.plates.length;
    draw();
  } else if (k === "a") change((p) => { if (p.status !== "corrected") p.status = "accepted"; });
  else if (k === "A") {
    f.plates.forEach((p) => { if (p.status === "draft") p.status = "accepted"; });
    draw();
    save();
  } else if (k === "x" || k === "Delete") change((p) => (p.status = "rejected"));
  else if (k >= "0" && k <= "7") change((p) => { p.label = NUMBERS[+k]; p.status = "corrected"; });
  else if (k === "r" || k === "b") change((p) => { p.color = k === "r" ? "red" : "blue"; p.status = "corrected"; });
  else if (k === "c") { f.complete = !f.complete; draw(); save(); }
  else if (k === "n") { state.adding = []; draw(); }
  else if (k === "Escape") { state.adding = null; draw(); }
});

(async () => {
  const r = await fetch("/api/set", { cache: "no-store" });
  const set = await r.json();
  state.frames = set.frames;
  if (state.frames.length) await show(0);
  else $("where").textContent = "the set has no frames";
})();
