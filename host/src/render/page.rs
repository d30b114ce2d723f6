//! The recording as one self-contained HTML page: the audio (embedded) plays while the
//! conductor's keypoint figure and the robot in 3D (its shapes, a camera the user orbits) move
//! side by side, with the beats and the hand's height on a timeline below. No network, no files
//! beside it, no library: the 3D view is a small painter's-algorithm renderer on a 2D canvas.
//!
//! Opened as `view.html#selftest`, the page plays itself silently for three seconds and writes
//! what it drew into `<pre id="selftest">` (frames drawn, inked pixels of each view): the test
//! reads it from headless Chromium.

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD;

use super::recording::RecordingData;

/// Little-endian float32 bytes, base64 (JavaScript reads them as a `Float32Array`).
fn floats(values: impl IntoIterator<Item = f32>) -> String {
    let bytes: Vec<u8> = values.into_iter().flat_map(f32::to_le_bytes).collect();
    STANDARD.encode(bytes)
}

/// Robot samples kept per second on the page (the recording has the control rate).
const ROBOT_FPS: f64 = 50.0;

/// The page's HTML.
pub fn page(data: &RecordingData) -> String {
    // Decimate the robot's cycles to about ROBOT_FPS.
    let cycles = data.time_s.len();
    let span = match (data.time_s.first(), data.time_s.last()) {
        (Some(a), Some(b)) if cycles > 1 => f64::from(b - a).max(1e-3),
        _ => 1.0,
    };
    let step = ((cycles as f64 / span / ROBOT_FPS).round() as usize).max(1);
    let kept: Vec<usize> = (0..cycles).step_by(step).collect();
    let stride = data.points_per_cycle * 3;
    let robot_time = floats(kept.iter().map(|&i| data.time_s[i]));
    let robot_points = floats(kept.iter().flat_map(|&i| {
        data.robot_points[i * stride..(i + 1) * stride]
            .iter()
            .copied()
    }));
    let bodies = data.robot_rotations.len() / (4 * cycles.max(1));
    let robot_rotations = floats(kept.iter().flat_map(|&i| {
        data.robot_rotations[i * bodies * 4..(i + 1) * bodies * 4]
            .iter()
            .copied()
    }));
    let hand: Vec<(f64, f64)> = data.robot_hand();
    let meta = serde_json::json!({
        "title": data.report["input"].as_str().unwrap_or("conductor run"),
        "robot": data.report["robot"],
        "stop": data.report["outcome"]["stop"],
        "beats_report": data.report["beats"],
        "latency": data.report["latency"],
        "counters": data.report["outcome"]["counters"],
        "parents": data.point_parents,
        "points": data.points_per_cycle,
        "bones": crate::record::scene::FIGURE_BONES
            .iter()
            .map(|(a, b)| [a.index(), b.index()])
            .collect::<Vec<_>>(),
        "bodies": bodies,
        "geoms": data.robot_geoms.clone(),
        "beats": data.beats.clone().unwrap_or_default(),
        "keypoint_frames": data.keypoint_time_s.len(),
        "hand": hand.iter().step_by(step).map(|(t, y)| [(*t * 1e3).round() / 1e3, (*y * 1e4).round() / 1e4]).collect::<Vec<_>>(),
    });
    let audio = data.audio_wav.as_ref().map_or_else(String::new, |wav| {
        format!(
            r#"<audio id="audio" controls preload="auto" src="data:audio/wav;base64,{}"></audio>"#,
            STANDARD.encode(wav)
        )
    });
    TEMPLATE
        .replace(
            "__TITLE__",
            &html_escape(meta["title"].as_str().unwrap_or("")),
        )
        .replace("__AUDIO__", &audio)
        .replace("__META__", &meta.to_string().replace("</", "<\\/"))
        .replace("__KEYPOINTS__", &floats(data.keypoints.iter().copied()))
        .replace(
            "__KEYPOINT_TIME__",
            &floats(data.keypoint_time_s.iter().copied()),
        )
        .replace(
            "__KEYPOINT_REJECTED__",
            &floats(data.keypoint_rejected.iter().copied()),
        )
        .replace("__ROBOT_TIME__", &robot_time)
        .replace("__ROBOT_POINTS__", &robot_points)
        .replace("__ROBOT_ROTATIONS__", &robot_rotations)
}

fn html_escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

const TEMPLATE: &str = r##"<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>conductor — __TITLE__</title>
<style>
  body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; background: #fafafa; color: #222; }
  h1 { font-size: 1.3em; margin: 0 0 .3em; }
  .views { display: flex; gap: 1em; flex-wrap: wrap; }
  figure { margin: 0; }
  figcaption { color: #555; }
  canvas { background: #fff; border: 1px solid #ccc; }
  #summary { color: #444; margin: .5em 0 1em; white-space: pre-wrap; }
  .controls { margin: .8em 0; display: flex; gap: 1em; align-items: center; }
</style>
</head>
<body>
<h1>conductor — __TITLE__</h1>
<div id="summary"></div>
<div class="views">
  <figure><canvas id="figure" width="420" height="420"></canvas>
    <figcaption>the network's keypoints (grey: a frame the safety gate rejected)</figcaption></figure>
  <figure><canvas id="robot" width="560" height="420"></canvas>
    <figcaption>the robot as measured, in 3D (drag to turn it, scroll to zoom)</figcaption></figure>
</div>
<canvas id="timeline" width="860" height="110"></canvas>
<div class="controls">__AUDIO__<button id="play">play</button><span id="clock">0.00 s</span></div>
<pre id="selftest"></pre>
<script>
"use strict";
const META = __META__;
function f32(b64) {
  const bin = atob(b64), bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Float32Array(bytes.buffer);
}
const KP = f32("__KEYPOINTS__"), KP_T = f32("__KEYPOINT_TIME__"), KP_REJ = f32("__KEYPOINT_REJECTED__");
const RT = f32("__ROBOT_TIME__"), RP = f32("__ROBOT_POINTS__");
const NP = META.points;
const audio = document.getElementById("audio");
const selftest = location.hash === "#selftest";

// Summary line.
(function () {
  const s = [], b = META.beats_report, l = META.latency, c = META.counters || {};
  s.push("robot " + META.robot + "; stopped: " + JSON.stringify(META.stop));
  if (b && b.measured) s.push("beat F-measure: keypoints " + b.keypoints.f_measure.toFixed(2) +
    ", robot " + b.measured.f_measure.toFixed(2) + "; robot's median ictus-to-beat offset " +
    (b.measured.median_offset_s === null ? "—" : (b.measured.median_offset_s * 1e3).toFixed(0) + " ms"));
  if (l) s.push("latency from sound to motion " + (l.total_s * 1e3).toFixed(0) + " ms, " +
    (l.compensated_s * 1e3).toFixed(0) + " ms compensated");
  s.push((c.cycles || 0) + " control cycles, " + (c.frames || 0) + " keypoint frames (" +
    ((c.rejected_not_finite || 0) + (c.rejected_out_of_image || 0) + (c.rejected_jump || 0)) + " rejected)");
  document.getElementById("summary").textContent = s.join("\n");
})();

// The index of the last sample at or before t in a sorted Float32Array.
function before(times, t) {
  let lo = 0, hi = times.length - 1;
  if (hi < 0 || t < times[0]) return -1;
  while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (times[mid] <= t) lo = mid; else hi = mid - 1; }
  return lo;
}

const BONES = META.bones;
let inked = {figure: 0, robot: 0};

function drawFigure(t) {
  const cv = document.getElementById("figure"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  const i = before(KP_T, t);
  if (i < 0) return;
  const rejected = KP_REJ[i] > 0;
  const x = k => (KP[i * 26 + 2 * k] - 0.5) * cv.width * 1.2 + cv.width / 2;
  const y = k => (KP[i * 26 + 2 * k + 1] - 0.5) * cv.height * 1.2 + cv.height / 2;
  g.lineWidth = 4; g.lineCap = "round"; g.strokeStyle = rejected ? "#bbb" : "#1f4e9c";
  for (const [a, b] of BONES) { g.beginPath(); g.moveTo(x(a), y(a)); g.lineTo(x(b), y(b)); g.stroke(); }
  g.fillStyle = rejected ? "#bbb" : "#c0392b";
  for (const k of [9, 10]) { g.beginPath(); g.arc(x(k), y(k), 6, 0, 2 * Math.PI); g.fill(); }
}

// The robot in 3D: its shapes, meshed once in their bodies' frames, posed by each sample's body
// poses, seen by a camera that orbits it (drag to turn, wheel to zoom), drawn back to front
// with flat shading on a 2D canvas. Without shapes (a robot of meshes) the sticks remain.
const NB = META.bodies, RQ = f32("__ROBOT_ROTATIONS__");
function rotate(q, v) {
  const [x, y, z, w] = q;
  const tx = 2 * (y * v[2] - z * v[1]), ty = 2 * (z * v[0] - x * v[2]), tz = 2 * (x * v[1] - y * v[0]);
  return [v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx)];
}
function shapeMesh(shape, size) {
  const v = [], f = [], ring = 12, bands = 8;
  const ball = (r, at) => {
    const base = v.length;
    for (let i = 0; i <= bands; i++) {
      const th = Math.PI * i / bands;
      for (let j = 0; j < ring; j++) {
        const ph = 2 * Math.PI * j / ring;
        v.push([r[0] * Math.sin(th) * Math.cos(ph), r[1] * Math.sin(th) * Math.sin(ph), at + r[2] * Math.cos(th)]);
      }
    }
    for (let i = 0; i < bands; i++) for (let j = 0; j < ring; j++) {
      const a = base + i * ring + j, b = base + i * ring + (j + 1) % ring;
      f.push([a, b, b + ring], [a, b + ring, a + ring]);
    }
  };
  const tube = (r, h) => {
    const base = v.length;
    for (let j = 0; j < ring; j++) {
      const ph = 2 * Math.PI * j / ring, x = r * Math.cos(ph), y = r * Math.sin(ph);
      v.push([x, y, -h], [x, y, h]);
    }
    v.push([0, 0, -h], [0, 0, h]);
    const c = base + 2 * ring;
    for (let j = 0; j < ring; j++) {
      const a = base + 2 * j, b = base + 2 * ((j + 1) % ring);
      f.push([a, b, b + 1], [a, b + 1, a + 1], [c, b, a], [c + 1, a + 1, b + 1]);
    }
  };
  if (shape === "sphere") ball([size[0], size[0], size[0]], 0);
  else if (shape === "ellipsoid") ball(size, 0);
  else if (shape === "cylinder") tube(size[0], size[1]);
  else if (shape === "capsule") {
    tube(size[0], size[1]);
    ball([size[0], size[0], size[0]], -size[1]); ball([size[0], size[0], size[0]], size[1]);
  } else if (shape === "box") {
    const [a, b, c] = size;
    for (const x of [-a, a]) for (const y of [-b, b]) for (const z of [-c, c]) v.push([x, y, z]);
    f.push([0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
           [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]);
  }
  return {v, f};
}
// Each body's triangles in its own frame.
const BODY_TRIANGLES = Array.from({length: NB}, () => []);
if (RQ.length && Array.isArray(META.geoms)) for (const g of META.geoms) {
  if (g.body >= NB || !(g.rgba[3] > 0)) continue;
  const m = shapeMesh(g.shape, g.size), rgb = g.rgba.slice(0, 3).map(c => 255 * c);
  const placed = m.v.map(p => { const r = rotate(g.rotation, p); return [r[0] + g.position[0], r[1] + g.position[1], r[2] + g.position[2]]; });
  for (const [a, b, c] of m.f) BODY_TRIANGLES[g.body].push({v: [placed[a], placed[b], placed[c]], rgb});
}
const camera = {azimuth: 0.35, elevation: 0.3, zoom: 1};
(function () {
  const cv = document.getElementById("robot");
  let drag = null;
  cv.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", () => { drag = null; });
  window.addEventListener("mousemove", e => {
    if (!drag) return;
    camera.azimuth -= (e.clientX - drag[0]) * 0.01;
    camera.elevation = Math.max(-1.4, Math.min(1.4, camera.elevation + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    if (!playing) drawRobot(now());
  });
  cv.addEventListener("wheel", e => {
    e.preventDefault();
    camera.zoom = Math.max(0.3, Math.min(4, camera.zoom * Math.exp(-e.deltaY * 0.001)));
    if (!playing) drawRobot(now());
  }, {passive: false});
})();
let robotTriangles = 0, robotShapePixels = 0;
// With countShapes, counts the pixels the shapes changed (the self-test's proof of 3D).
function drawRobot(t, countShapes) {
  const cv = document.getElementById("robot"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  const i = before(RT, t);
  if (i < 0) return;
  const p = k => [RP[(i * NP + k) * 3], RP[(i * NP + k) * 3 + 1], RP[(i * NP + k) * 3 + 2]];
  // The camera looks at the middle of everything the robot reaches in the run (so that the
  // view does not breathe), from the audience's side (+x), turned by the user.
  if (!drawRobot.box) {
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    for (let k = 0; k < RP.length; k += 3) for (let a = 0; a < 3; a++) {
      lo[a] = Math.min(lo[a], RP[k + a]); hi[a] = Math.max(hi[a], RP[k + a]);
    }
    drawRobot.box = {lo, hi, mid: lo.map((l, a) => (l + hi[a]) / 2),
      span: Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 0.1)};
  }
  const box = drawRobot.box, ce = Math.cos(camera.elevation);
  const back = [ce * Math.cos(camera.azimuth), ce * Math.sin(camera.azimuth), Math.sin(camera.elevation)];
  const distance = 2.2 * box.span / camera.zoom;
  const eye = box.mid.map((m, a) => m + distance * back[a]);
  const fwd = back.map(x => -x);
  const rl = Math.hypot(fwd[1], fwd[0]) || 1;
  const right = [fwd[1] / rl, -fwd[0] / rl, 0];
  const up = [right[1] * fwd[2] - right[2] * fwd[1], right[2] * fwd[0] - right[0] * fwd[2], right[0] * fwd[1] - right[1] * fwd[0]];
  const focal = 1.1 * cv.height;
  const view = q => {
    const d = [q[0] - eye[0], q[1] - eye[1], q[2] - eye[2]];
    const z = d[0] * fwd[0] + d[1] * fwd[1] + d[2] * fwd[2];
    return [cv.width / 2 + focal * (d[0] * right[0] + d[1] * right[1] + d[2] * right[2]) / z,
            cv.height / 2 - focal * (d[0] * up[0] + d[1] * up[1] + d[2] * up[2]) / z, z];
  };
  // The floor under the robot, a grid of 10 cm squares.
  g.strokeStyle = "#ddd"; g.lineWidth = 1;
  const z0 = box.lo[2], n = Math.ceil(box.span * 5);
  for (let k = -n; k <= n; k++) for (const [a, b] of [[[k / 10, -n / 10], [k / 10, n / 10]], [[-n / 10, k / 10], [n / 10, k / 10]]]) {
    const s = view([box.mid[0] + a[0], box.mid[1] + a[1], z0]), e = view([box.mid[0] + b[0], box.mid[1] + b[1], z0]);
    if (s[2] > 0 && e[2] > 0) { g.beginPath(); g.moveTo(s[0], s[1]); g.lineTo(e[0], e[1]); g.stroke(); }
  }
  // The sticks from each body to its parent, under the shapes.
  g.lineWidth = 3; g.lineCap = "round"; g.strokeStyle = "#2d6a4f";
  for (let k = 0; k < NP; k++) {
    const parent = META.parents[k];
    if (parent === null || parent === 0) continue;
    const a = view(p(parent)), c = view(p(k));
    if (a[2] > 0 && c[2] > 0) { g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(c[0], c[1]); g.stroke(); }
  }
  const light = [0.45, 0.3, 0.84], triangles = [];
  for (let b = 0; b < NB && RQ.length; b++) {
    const q = [RQ[(i * NB + b) * 4], RQ[(i * NB + b) * 4 + 1], RQ[(i * NB + b) * 4 + 2], RQ[(i * NB + b) * 4 + 3]];
    const o = p(b);
    for (const tri of BODY_TRIANGLES[b]) {
      const w = tri.v.map(v => { const r = rotate(q, v); return [r[0] + o[0], r[1] + o[1], r[2] + o[2]]; });
      const u = [w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]];
      const v = [w[2][0] - w[0][0], w[2][1] - w[0][1], w[2][2] - w[0][2]];
      const nx = u[1] * v[2] - u[2] * v[1], ny = u[2] * v[0] - u[0] * v[2], nz = u[0] * v[1] - u[1] * v[0];
      const nl = Math.hypot(nx, ny, nz) || 1;
      const s = w.map(view);
      if (s.some(x => x[2] <= 0)) continue;
      triangles.push({s, rgb: tri.rgb, depth: (s[0][2] + s[1][2] + s[2][2]) / 3,
        shade: 0.35 + 0.65 * Math.abs(nx * light[0] + ny * light[1] + nz * light[2]) / nl});
    }
  }
  triangles.sort((a, b) => b.depth - a.depth);
  const unshaded = countShapes ? g.getImageData(0, 0, cv.width, cv.height).data : null;
  for (const tr of triangles) {
    const c = k => Math.round(tr.rgb[k] * tr.shade);
    g.fillStyle = g.strokeStyle = "rgb(" + c(0) + "," + c(1) + "," + c(2) + ")";
    g.lineWidth = 0.5;
    g.beginPath(); g.moveTo(tr.s[0][0], tr.s[0][1]); g.lineTo(tr.s[1][0], tr.s[1][1]); g.lineTo(tr.s[2][0], tr.s[2][1]);
    g.closePath(); g.fill(); g.stroke();
  }
  robotTriangles = triangles.length;
  if (unshaded) {
    const shaded = g.getImageData(0, 0, cv.width, cv.height).data;
    robotShapePixels = 0;
    for (let k = 0; k < shaded.length; k += 4) {
      if (shaded[k] !== unshaded[k] || shaded[k + 1] !== unshaded[k + 1] || shaded[k + 2] !== unshaded[k + 2] || shaded[k + 3] !== unshaded[k + 3]) robotShapePixels++;
    }
  }
}

function drawTimeline(t) {
  const cv = document.getElementById("timeline"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  const span = 8, x0 = t - span / 2, px = s => (s - x0) / span * cv.width;
  g.strokeStyle = "#999"; g.lineWidth = 1;
  for (const b of META.beats) if (b > x0 && b < x0 + span) {
    g.beginPath(); g.moveTo(px(b), 0); g.lineTo(px(b), cv.height); g.stroke();
  }
  const hand = META.hand;
  if (hand.length > 1) {
    let lo = Infinity, hi = -Infinity;
    for (const [, y] of hand) { lo = Math.min(lo, y); hi = Math.max(hi, y); }
    const py = y => 8 + (y - lo) / Math.max(hi - lo, 1e-6) * (cv.height - 16);
    g.strokeStyle = "#2d6a4f"; g.lineWidth = 2; g.beginPath();
    let started = false;
    for (const [s, y] of hand) {
      if (s < x0 || s > x0 + span) continue;
      if (!started) { g.moveTo(px(s), py(y)); started = true; } else g.lineTo(px(s), py(y));
    }
    g.stroke();
  }
  g.strokeStyle = "#c0392b"; g.lineWidth = 2;
  g.beginPath(); g.moveTo(cv.width / 2, 0); g.lineTo(cv.width / 2, cv.height); g.stroke();
}

function inkOf(id) {
  const cv = document.getElementById(id), d = cv.getContext("2d").getImageData(0, 0, cv.width, cv.height).data;
  let n = 0;
  for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++;
  return n;
}

let framesDrawn = 0, clockStart = null, playing = false;
const lastTime = Math.max(RT.length ? RT[RT.length - 1] : 0, KP_T.length ? KP_T[KP_T.length - 1] : 0);
function now() {
  if (audio && !selftest) return audio.currentTime;
  return playing ? (performance.now() - clockStart) / 1000 : 0;
}
function frame() {
  const t = now();
  drawFigure(t); drawRobot(t); drawTimeline(t);
  framesDrawn++;
  document.getElementById("clock").textContent = t.toFixed(2) + " s";
  if (selftest && t >= 3) {
    drawRobot(t, true);
    inked = {figure: inkOf("figure"), robot: inkOf("robot"), timeline: inkOf("timeline")};
    document.getElementById("selftest").textContent = JSON.stringify(
      {frames_drawn: framesDrawn, time_s: t, inked: inked, keypoint_frames: KP_T.length, robot_samples: RT.length,
       robot_triangles: robotTriangles, robot_shape_pixels: robotShapePixels});
    return;
  }
  if (playing && t > lastTime + 0.5) playing = false;
  // Headless browsers throttle animation frames under virtual time; the self-test uses timers.
  if (selftest) setTimeout(frame, 40); else requestAnimationFrame(frame);
}
document.getElementById("play").addEventListener("click", () => {
  if (audio) { audio.currentTime = 0; audio.play(); }
  clockStart = performance.now(); playing = true;
});
if (selftest) { clockStart = performance.now(); playing = true; }
requestAnimationFrame(frame);
</script>
</body>
</html>
"##;
