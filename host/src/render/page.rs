//! The recording as one self-contained HTML page: the audio (embedded) plays while the
//! conductor's keypoint figure and the robot's stick model move side by side, with the beats
//! and the hand's height on a timeline below. No network, no files beside it.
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
    <figcaption>the robot as measured, seen from the audience (front) and from its right (side)</figcaption></figure>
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

const BONES = [[0,1],[0,2],[1,3],[2,4],[5,6],[5,7],[7,9],[6,8],[8,10],[5,11],[6,12],[11,12]];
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

function drawRobot(t) {
  const cv = document.getElementById("robot"), g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  const i = before(RT, t);
  if (i < 0) return;
  const p = k => [RP[(i * NP + k) * 3], RP[(i * NP + k) * 3 + 1], RP[(i * NP + k) * 3 + 2]];
  // Fit the figure's extent (over the whole run, so that it does not breathe) into each view.
  if (!drawRobot.box) {
    let b = {y0: Infinity, y1: -Infinity, x0: Infinity, x1: -Infinity, z0: Infinity, z1: -Infinity};
    for (let k = 0; k < RP.length; k += 3) {
      b.x0 = Math.min(b.x0, RP[k]); b.x1 = Math.max(b.x1, RP[k]);
      b.y0 = Math.min(b.y0, RP[k + 1]); b.y1 = Math.max(b.y1, RP[k + 1]);
      b.z0 = Math.min(b.z0, RP[k + 2]); b.z1 = Math.max(b.z1, RP[k + 2]);
    }
    drawRobot.box = b;
  }
  const b = drawRobot.box;
  const span = Math.max(b.y1 - b.y0, b.x1 - b.x0, b.z1 - b.z0, 0.1);
  const scale = 0.55 * cv.height / span, zmid = (b.z0 + b.z1) / 2;
  const views = [
    // Front, as the audience sees it: the robot's +y to the right.
    {cx: cv.width * 0.36, h: q => q[1] - (b.y0 + b.y1) / 2},
    // From the robot's right: its front (+x) to the left.
    {cx: cv.width * 0.82, h: q => -(q[0] - (b.x0 + b.x1) / 2)},
  ];
  for (const v of views) {
    g.lineWidth = 5; g.lineCap = "round"; g.strokeStyle = "#2d6a4f";
    for (let k = 0; k < NP; k++) {
      const parent = META.parents[k];
      if (parent === null || parent === 0) continue;
      const a = p(parent), c = p(k);
      g.beginPath();
      g.moveTo(v.cx + v.h(a) * scale, cv.height / 2 - (a[2] - zmid) * scale);
      g.lineTo(v.cx + v.h(c) * scale, cv.height / 2 - (c[2] - zmid) * scale);
      g.stroke();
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
    inked = {figure: inkOf("figure"), robot: inkOf("robot"), timeline: inkOf("timeline")};
    document.getElementById("selftest").textContent = JSON.stringify(
      {frames_drawn: framesDrawn, time_s: t, inked: inked, keypoint_frames: KP_T.length, robot_samples: RT.length});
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
