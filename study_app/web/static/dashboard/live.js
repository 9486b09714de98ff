// Top-down live view of the store: walls, shelves, aisles, the robot (pose, heading,
// footprint, planner phase), the tracked people and their recent paths. Live samples come over
// the page's WebSocket (status.js) at the robot's 10 Hz; a finished task can be replayed from
// its stored telemetry with the slider and the play button.
(function () {
  "use strict";
  var root = document.getElementById("live");
  var canvas = document.getElementById("store-canvas");
  if (!root || !canvas) return;
  var ctx = canvas.getContext("2d");
  var world = null;
  var view = null; // world -> canvas transform
  var PATH_SECONDS = 6;
  var mode = "live";
  var liveSample = null;
  var livePaths = {};
  var replay = { samples: [], index: 0, timer: null, taskId: null };

  var el = function (id) { return document.getElementById(id); };
  var slider = el("replay-slider");
  var playButton = el("replay-play");
  var liveButton = el("replay-live");

  function fit() {
    // Size the canvas to the screen: the whole store visible, crisp on high-DPI screens.
    var b = world.bounds; // [xmin, ymin, xmax, ymax]
    var margin = 14;
    var w = b[2] - b[0], h = b[3] - b[1];
    var maxHeight = Math.max(320, Math.min(window.innerHeight * 0.8, 820));
    var maxWidth = Math.max(200, root.clientWidth);
    var scale = Math.min((maxHeight - 2 * margin) / h, (maxWidth - 2 * margin) / w);
    var cssWidth = Math.round(w * scale + 2 * margin);
    var cssHeight = Math.round(h * scale + 2 * margin);
    var ratio = window.devicePixelRatio || 1;
    canvas.style.width = cssWidth + "px";
    canvas.style.height = cssHeight + "px";
    canvas.width = Math.round(cssWidth * ratio);
    canvas.height = Math.round(cssHeight * ratio);
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    view = { scale: scale, x0: b[0], y1: b[3], margin: margin, width: cssWidth, height: cssHeight };
  }

  function px(x, y) {
    return [view.margin + (x - view.x0) * view.scale, view.margin + (view.y1 - y) * view.scale];
  }

  function polygon(points, fill, stroke, width) {
    ctx.beginPath();
    points.forEach(function (p, i) {
      var q = px(p[0], p[1]);
      if (i === 0) ctx.moveTo(q[0], q[1]); else ctx.lineTo(q[0], q[1]);
    });
    ctx.closePath();
    if (fill) { ctx.fillStyle = fill; ctx.fill(); }
    if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = width || 1; ctx.stroke(); }
  }

  function drawStore() {
    ctx.fillStyle = "#d6dae1";
    ctx.fillRect(0, 0, view.width, view.height);
    polygon(world.boundary.points, "#ffffff", "#4a5264", 3);
    world.shelves.forEach(function (s) { polygon(s.points, "#c3c8d1", "#4a5264", 2); });
    ctx.setLineDash([6, 6]);
    ctx.strokeStyle = "#b8c4dc";
    ctx.lineWidth = 1;
    world.aisles.forEach(function (a) {
      var t = px(a.top[0], a.top[1]), b = px(a.bottom[0], a.bottom[1]);
      ctx.beginPath(); ctx.moveTo(t[0], t[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
    });
    ctx.setLineDash([]);
    ctx.font = "12px system-ui, sans-serif";
    ctx.fillStyle = "#5d6677";
    world.aisles.forEach(function (a) {
      var mid = px((a.top[0] + a.bottom[0]) / 2, (a.top[1] + a.bottom[1]) / 2);
      ctx.save();
      ctx.translate(mid[0], mid[1]);
      ctx.rotate(-Math.PI / 2);
      ctx.textAlign = "center";
      ctx.fillText(a.name + " aisle (" + Math.round(a.width_m * 100) + " cm)", 0, -4);
      ctx.restore();
    });
    world.places.forEach(function (p) {
      if (p.kind !== "robot") return;
      var q = px(p.x_m, p.y_m);
      ctx.strokeStyle = "#8fa6cf";
      ctx.lineWidth = 1;
      ctx.beginPath(); ctx.arc(q[0], q[1], 4, 0, 2 * Math.PI); ctx.stroke();
    });
  }

  function drawPath(points, colour) {
    if (points.length < 2) return;
    ctx.strokeStyle = colour;
    ctx.lineWidth = 2;
    ctx.globalAlpha = 0.55;
    ctx.beginPath();
    points.forEach(function (p, i) {
      var q = px(p[0], p[1]);
      if (i === 0) ctx.moveTo(q[0], q[1]); else ctx.lineTo(q[0], q[1]);
    });
    ctx.stroke();
    ctx.globalAlpha = 1;
  }

  function drawPersonBody(truth) {
    // The simulated person's body: an ellipse, shoulders turned by shoulder_turn_rad.
    var q = px(truth.x_m, truth.y_m);
    var facing = truth.heading_rad + (truth.shoulder_turn_rad || 0);
    ctx.save();
    ctx.translate(q[0], q[1]);
    ctx.rotate(-facing);
    ctx.beginPath();
    ctx.ellipse(0, 0, (truth.depth_m / 2) * view.scale, (truth.breadth_m / 2) * view.scale, 0, 0, 2 * Math.PI);
    ctx.fillStyle = "rgba(217, 72, 15, 0.18)";
    ctx.fill();
    ctx.strokeStyle = "rgba(217, 72, 15, 0.6)";
    ctx.lineWidth = 1;
    ctx.stroke();
    ctx.restore();
  }

  function drawRobot(sample) {
    var pose = sample.robot_pose;
    if (!pose) return;  // blind mode: no positions (drawBlind says the task runs)
    var q = px(pose.x_m, pose.y_m);
    var r = world.robot_radius_m * view.scale;
    ctx.beginPath();
    ctx.arc(q[0], q[1], r, 0, 2 * Math.PI);
    ctx.fillStyle = "rgba(31, 95, 191, 0.22)";
    ctx.fill();
    ctx.strokeStyle = "#1f5fbf";
    ctx.lineWidth = 2;
    ctx.stroke();
    // heading: a line from the centre to the rim and a bit beyond (blind mode sends none)
    if (typeof pose.theta_rad === "number") {
      var hx = Math.cos(pose.theta_rad), hy = Math.sin(pose.theta_rad);
      ctx.beginPath();
      ctx.moveTo(q[0], q[1]);
      ctx.lineTo(q[0] + hx * r * 1.5, q[1] - hy * r * 1.5);
      ctx.lineWidth = 3;
      ctx.stroke();
    }
    ctx.fillStyle = "#1f5fbf";
    ctx.beginPath(); ctx.arc(q[0], q[1], 3, 0, 2 * Math.PI); ctx.fill();
    if (sample.phase) {
      ctx.font = "bold 12px system-ui, sans-serif";
      ctx.textAlign = "left";
      ctx.lineWidth = 3;
      ctx.strokeStyle = "rgba(255, 255, 255, 0.9)";
      ctx.strokeText(sample.phase, q[0] + r + 4, q[1] - r);
      ctx.fillStyle = "#143f80";
      ctx.fillText(sample.phase, q[0] + r + 4, q[1] - r);
    }
  }

  function drawPeople(sample, paths) {
    if (sample.person_truth) drawPersonBody(sample.person_truth);
    Object.keys(paths).forEach(function (id) { drawPath(paths[id], "#d9480f"); });
    (sample.people || []).forEach(function (p) {
      var q = px(p.x_m, p.y_m);
      ctx.beginPath();
      ctx.arc(q[0], q[1], 0.12 * view.scale, 0, 2 * Math.PI);
      ctx.fillStyle = p.time_since_detection_s > 0.3 ? "#f2a27c" : "#d9480f";
      ctx.fill();
      var sp = Math.hypot(p.vx_mps, p.vy_mps);
      if (sp > 0.05) {
        // velocity: where the person will be in 0.4 s, with an arrowhead
        var ex = q[0] + p.vx_mps * view.scale * 0.4, ey = q[1] - p.vy_mps * view.scale * 0.4;
        var angle = Math.atan2(ey - q[1], ex - q[0]);
        ctx.strokeStyle = "#a8370a";
        ctx.lineWidth = 1.5;
        ctx.beginPath();
        ctx.moveTo(q[0], q[1]);
        ctx.lineTo(ex, ey);
        ctx.lineTo(ex - 7 * Math.cos(angle - 0.4), ey - 7 * Math.sin(angle - 0.4));
        ctx.moveTo(ex, ey);
        ctx.lineTo(ex - 7 * Math.cos(angle + 0.4), ey - 7 * Math.sin(angle + 0.4));
        ctx.stroke();
      }
    });
  }

  function readout(sample) {
    var set = function (id, text) { var n = el(id); if (n) n.textContent = text; };
    set("live-mode", mode === "live" ? "live" : "replay of task " + replay.taskId);
    if (!sample) return;
    set("live-phase", sample.phase || "-");
    var v = sample.robot_velocity;  // absent in blind mode
    set("live-speed", v ? Math.hypot(v.vx_mps, v.vy_mps).toFixed(2) + " m/s" : "-");
    var pose = sample.robot_pose || {x_m: 0, y_m: 0};
    var nearest = null;
    (sample.people || []).forEach(function (p) {
      var d = Math.hypot(p.x_m - pose.x_m, p.y_m - pose.y_m);
      if (nearest === null || d < nearest) nearest = d;
    });
    set("live-distance", nearest === null ? "nobody tracked" : nearest.toFixed(2) + " m");
    var t = sample.t_task_s !== undefined ? sample.t_task_s : sample.t_s;
    set("live-time", (t || 0).toFixed(1) + " s");
  }

  function draw(sample, paths) {
    if (!world) return;
    drawStore();
    if (sample && !sample.robot_pose) {
      // Blind mode: what the robot does would tell the condition; only that the task runs.
      ctx.fillStyle = "#5d6677";
      ctx.font = "14px system-ui, sans-serif";
      ctx.textAlign = "center";
      ctx.fillText("task running - positions hidden in blind mode" +
        (sample.tracking_lost ? " (tracking lost)" : ""), view.width / 2, view.height / 2);
    } else if (sample) {
      drawPeople(sample, paths || {});
      drawRobot(sample);
    } else {
      ctx.fillStyle = "#5d6677";
      ctx.font = "14px system-ui, sans-serif";
      ctx.textAlign = "center";
      ctx.fillText("waiting for the robot's first sample", view.width / 2, view.height / 2);
    }
    readout(sample);
  }

  function remember(paths, sample) {
    var now = sample.t_s;
    (sample.people || []).forEach(function (p) {
      var list = paths[p.track_id] || (paths[p.track_id] = []);
      list.push([p.x_m, p.y_m, now]);
    });
    Object.keys(paths).forEach(function (id) {
      paths[id] = paths[id].filter(function (q) { return now - q[2] <= PATH_SECONDS && q[2] <= now; });
      if (!paths[id].length) delete paths[id];
    });
  }

  // ---------------------------------------------------------------- live
  window.addEventListener("study-live", function (event) {
    var m = event.detail;
    if (m.type !== "sample") return;
    if (liveSample && m.sample.t_s < liveSample.t_s) livePaths = {}; // a new simulation clock
    liveSample = m.sample;
    remember(livePaths, liveSample);
    if (mode === "live") draw(liveSample, livePaths);
  });

  // ---------------------------------------------------------------- replay
  function pathsUpTo(index) {
    var paths = {};
    var start = Math.max(0, index - 200);
    for (var i = start; i <= index; i++) remember(paths, replay.samples[i]);
    return paths;
  }

  function showReplay(index) {
    replay.index = index;
    slider.value = String(index);
    var s = replay.samples[index];
    draw(s, pathsUpTo(index));
  }

  function stopPlaying() {
    if (replay.timer) { clearInterval(replay.timer); replay.timer = null; }
    playButton.textContent = "▶ play";
  }

  function startReplay(taskId) {
    stopPlaying();
    fetch("/api/tasks/" + taskId + "/telemetry", { credentials: "same-origin" })
      .then(function (r) { if (!r.ok) throw new Error("HTTP " + r.status); return r.json(); })
      .then(function (data) {
        replay.samples = data.samples;
        replay.taskId = taskId;
        if (!replay.samples.length) { el("replay-info").textContent = "Task " + taskId + " has no stored telemetry."; return; }
        mode = "replay";
        slider.max = String(replay.samples.length - 1);
        slider.disabled = false;
        playButton.disabled = false;
        el("replay-info").textContent = "Replaying task " + taskId + ": " + replay.samples.length + " samples at 10 Hz.";
        showReplay(0);
        play();
      })
      .catch(function (e) { el("replay-info").textContent = "Could not load the telemetry: " + e.message; });
  }

  function play() {
    if (replay.timer) { stopPlaying(); return; }
    if (replay.index >= replay.samples.length - 1) showReplay(0);
    playButton.textContent = "❚❚ pause";
    replay.timer = setInterval(function () {
      if (replay.index >= replay.samples.length - 1) { stopPlaying(); return; }
      showReplay(replay.index + 1);
    }, 100);
  }

  slider.addEventListener("input", function () { stopPlaying(); mode = "replay"; showReplay(Number(slider.value)); });
  playButton.addEventListener("click", play);
  liveButton.addEventListener("click", function () {
    stopPlaying();
    mode = "live";
    el("replay-info").textContent = "Live. Choose a finished task (“replay”) to step through its crossing.";
    draw(liveSample, livePaths);
  });
  document.addEventListener("click", function (event) {
    var button = event.target.closest && event.target.closest(".replay-task");
    if (button) startReplay(button.dataset.taskId);
  });

  fetch("/api/live/world", { credentials: "same-origin" })
    .then(function (r) { return r.json(); })
    .then(function (data) {
      world = data;
      fit();
      draw(liveSample, livePaths);
      window.addEventListener("resize", function () {
        fit();
        if (mode === "live") draw(liveSample, livePaths); else showReplay(replay.index);
      });
    })
    .catch(function () { el("replay-info").textContent = "Could not load the store's map."; });

  window.studyLiveView = { replay: startReplay, mode: function () { return mode; } };
})();
