// hawkeye live view: draws the newest frame with what the pipeline made of it, and the
// running figures. Everything comes from the view server's /api routes.
"use strict";

// What the page last drew, for people poking in the console and for the browser test.
const view = { seq: null, framesDrawn: 0, last: null, stats: null };
window.hawkeyeView = view;

// Detector boxes are drawn in this colour only, so they can be told from the image.
const PLATE = "#00ff00";
const TRUTH = "#ffffff";
const RUNE = "#00e5ff";
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const $ = (id) => document.getElementById(id);

function polygon(ctx, pts, s) {
  ctx.beginPath();
  pts.forEach(([x, y], i) => (i ? ctx.lineTo(x * s, y * s) : ctx.moveTo(x * s, y * s)));
  ctx.closePath();
  ctx.stroke();
}

function line(ctx, a, b, s) {
  ctx.beginPath();
  ctx.moveTo(a[0] * s, a[1] * s);
  ctx.lineTo(b[0] * s, b[1] * s);
  ctx.stroke();
}

function label(ctx, text, x, y) {
  ctx.font = "bold 13px system-ui, sans-serif";
  ctx.lineWidth = 3;
  ctx.strokeStyle = "#000";
  ctx.strokeText(text, x, y);
  ctx.fillStyle = "#fff";
  ctx.fillText(text, x, y);
}

function draw(v, img) {
  const c = $("picture");
  if (c.width !== v.image_width || c.height !== v.image_height) {
    c.width = v.image_width;
    c.height = v.image_height;
  }
  const ctx = c.getContext("2d");
  const s = v.image_width / v.width;
  ctx.drawImage(img, 0, 0, c.width, c.height);
  if ($("show-truth").checked) {
    ctx.setLineDash([4, 3]);
    ctx.lineWidth = 1;
    ctx.strokeStyle = TRUTH;
    v.truth.filter((t) => t.visible).forEach((t) => polygon(ctx, t.corners, s));
    ctx.setLineDash([]);
  }
  for (const p of v.plates) {
    ctx.lineWidth = 2;
    ctx.strokeStyle = PLATE;
    polygon(ctx, p.corners, s);
    // The light bars, in the plate's colour.
    ctx.lineWidth = 3;
    ctx.strokeStyle = p.color === "blue" ? "#3d8bff" : "#ff3b3b";
    line(ctx, p.corners[0], p.corners[1], s);
    line(ctx, p.corners[3], p.corners[2], s);
  }
  if ($("show-labels").checked) {
    for (const p of v.plates) {
      const top = Math.min(...p.corners.map((q) => q[1])) * s;
      const left = Math.min(...p.corners.map((q) => q[0])) * s;
      const d = p.distance_m > 0 ? ` ${p.distance_m.toFixed(1)} m` : "";
      label(ctx, `${p.name} ${(p.confidence * 100).toFixed(0)}%${d}`, left, top - 18);
    }
  }
  if (v.rune) {
    ctx.lineWidth = 2;
    ctx.strokeStyle = RUNE;
    polygon(ctx, v.rune.ring, s);
    ctx.beginPath();
    ctx.arc(v.rune.center[0] * s, v.rune.center[1] * s, 6, 0, 2 * Math.PI);
    ctx.stroke();
  }
  if (v.aim && v.aim.point) {
    const [x, y] = [v.aim.point[0] * s, v.aim.point[1] * s];
    ctx.lineWidth = 2;
    ctx.strokeStyle = v.aim.fire ? "#ff2d55" : "#ffd60a";
    line(ctx, [x - 12, y], [x - 4, y], 1);
    line(ctx, [x + 4, y], [x + 12, y], 1);
    line(ctx, [x, y - 12], [x, y - 4], 1);
    line(ctx, [x, y + 4], [x, y + 12], 1);
  }
  const fire = $("fire");
  const firing = !!(v.aim && v.aim.fire);
  fire.textContent = firing ? "FIRE" : "HOLD";
  fire.className = firing ? "on" : "off";
  $("track").textContent = v.aim
    ? `${v.aim.track}${v.aim.target ? " " + v.aim.target : ""}` +
      (v.aim.distance_m > 0 ? ` at ${v.aim.distance_m.toFixed(2)} m` : "")
    : "–";
  $("frame-info").textContent =
    `frame ${v.seq}, ${v.plates.length} plate(s)` + (v.detected ? "" : " (no armor list yet)");
}

async function picture(url) {
  const r = await fetch(url, { cache: "no-store" });
  if (!r.ok) throw new Error(`${url}: ${r.status}`);
  return createImageBitmap(await r.blob());
}

async function frames() {
  for (;;) {
    try {
      const q = view.seq === null ? "" : `?after=${view.seq}`;
      const r = await fetch("/api/frame" + q, { cache: "no-store" });
      $("link").textContent = "live";
      $("link").className = "";
      if (r.status === 200) {
        const v = await r.json();
        let img;
        try {
          img = await picture(v.image);
        } catch (e) {
          view.seq = v.seq; // gone already: take the next one
          continue;
        }
        draw(v, img);
        view.seq = v.seq;
        view.last = v;
        view.framesDrawn += 1;
      }
    } catch (e) {
      $("link").textContent = "offline: " + e.message;
      $("link").className = "offline";
      await sleep(1000);
    }
  }
}

function histogram(counts) {
  const c = document.createElement("canvas");
  c.width = 130;
  c.height = 22;
  const ctx = c.getContext("2d");
  const top = Math.max(1, ...counts);
  const w = c.width / counts.length;
  ctx.fillStyle = "#4ea1ff";
  counts.forEach((n, i) => {
    const h = n ? Math.max(1, (c.height * n) / top) : 0;
    ctx.fillRect(i * w + 1, c.height - h, w - 2, h);
  });
  return c;
}

function row(table, cells, extra) {
  const tr = document.createElement("tr");
  cells.forEach((x, i) => {
    const td = document.createElement("td");
    td.textContent = x;
    if (i > 0 && typeof x === "number") td.className = "num";
    tr.appendChild(td);
  });
  if (extra) {
    const td = document.createElement("td");
    td.appendChild(extra);
    tr.appendChild(td);
  }
  table.appendChild(tr);
}

function clear(table) {
  while (table.rows.length > 1) table.deleteRow(1);
}

function series(points) {
  const c = $("series");
  const ctx = c.getContext("2d");
  ctx.clearRect(0, 0, c.width, c.height);
  if (points.length < 2) return;
  const t0 = points[0].t_s;
  const span = Math.max(1, points[points.length - 1].t_s - t0);
  const x = (p) => ((p.t_s - t0) / span) * (c.width - 8) + 4;
  const plot = (key, colour, top) => {
    ctx.strokeStyle = colour;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    points.forEach((p, i) => {
      const y = c.height - 4 - (Math.min(p[key], top) / top) * (c.height - 8);
      i ? ctx.lineTo(x(p), y) : ctx.moveTo(x(p), y);
    });
    ctx.stroke();
  };
  const fpsTop = Math.max(10, ...points.map((p) => p.fps)) * 1.1;
  const msTop = Math.max(5, ...points.map((p) => p.max_ms)) * 1.1;
  plot("fps", "#4cd964", fpsTop);
  plot("p50_ms", "#ff9f0a", msTop);
  plot("max_ms", "#ff453a", msTop);
  ctx.fillStyle = "#9aa3ad";
  ctx.font = "11px system-ui, sans-serif";
  ctx.fillText(`${fpsTop.toFixed(0)} fps / ${msTop.toFixed(1)} ms`, 6, 12);
}

async function figures() {
  for (;;) {
    try {
      const r = await fetch("/api/stats", { cache: "no-store" });
      const j = await r.json();
      view.stats = j;
      const s = j.stats;
      if (s) {
        $("fps").textContent = s.fps.toFixed(1);
        const total = s.hops[s.hops.length - 1];
        $("p99").textContent = total.samples ? `${(total.p99_us / 1000).toFixed(2)} ms` : "–";
        $("hits").textContent =
          s.hit_rate === null ? "–" : `${(s.hit_rate * 100).toFixed(0)}% of ${s.shots}`;
        const hops = $("hops");
        clear(hops);
        s.hops.forEach((h) => row(hops, [h.name, h.p50_us, h.p99_us, h.max_us], histogram(h.counts)));
        series(s.series);
      }
      const stages = $("stages");
      clear(stages);
      if (j.stages) {
        j.stages.forEach((st) => row(stages, [st.name, st.state, st.pid ?? "–", st.restarts ?? 0]));
      } else {
        row(stages, ["no supervisor answered", "", "", ""]);
      }
    } catch (e) {
      // The frame loop reports the link; try again.
    }
    await sleep(1000);
  }
}

frames();
figures();
