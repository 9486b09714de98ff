// One WebSocket per dashboard page: robot connection badge, and live messages for the page.
// Messages are re-dispatched as window "study-live" events ({detail: message}).
(function () {
  "use strict";
  var badge = document.getElementById("robot-badge");
  var banner = document.getElementById("conn-banner");
  var lastMessageAt = 0;
  var robotState = "unknown";
  var socket = null;
  var retryMs = 500;

  function show(state, text) {
    robotState = state;
    if (badge) {
      badge.className = "badge " + (state === "connected" ? "badge-ok" : state === "unknown" ? "badge-unknown" : "badge-bad");
      badge.textContent = text;
      badge.dataset.state = state;
    }
    if (banner) {
      var lost = state !== "connected" && state !== "unknown";
      banner.classList.toggle("shown", lost);
      banner.textContent = lost ? "Robot connection lost: " + text : "";
    }
    window.dispatchEvent(new CustomEvent("study-robot", { detail: { state: state, text: text } }));
  }

  function fill(message) {
    var set = function (id, text) { var n = document.getElementById(id); if (n) n.textContent = text; };
    set("robot-connection", message.state + (message.error ? " (" + message.error + ")" : ""));
    set("robot-controller", message.controller || "-");
    set("robot-activity", message.activity || "-");
    set("robot-place", message.place || "-");
    // The robot's identity (a restart or a swapped robot changes it) and its last protocol
    // problem (a refused message, lost events): docs/robot-protocol.md, "What the app checks".
    var changed = message.instance_changed;
    set("robot-instance", (message.instance_id || "-") +
      (changed ? " (changed from " + changed.from + " at " + changed.at + ")" : ""));
    var problems = message.problems || [];
    set("robot-problem", problems.length ? problems[problems.length - 1].reason : "no problem");
  }

  function onStatus(message) {
    fill(message);
    if (message.state === "connected") {
      show("connected", "robot connected");
    } else if (message.state === "stale") {
      show("stale", "robot not answering");
    } else {
      show("disconnected", "robot disconnected" + (message.error ? " (" + message.error + ")" : ""));
    }
  }

  function connect() {
    var scheme = location.protocol === "https:" ? "wss://" : "ws://";
    socket = new WebSocket(scheme + location.host + "/api/live/ws");
    socket.onopen = function () { retryMs = 500; };
    socket.onmessage = function (event) {
      lastMessageAt = Date.now();
      var message;
      try { message = JSON.parse(event.data); } catch (e) { return; }
      if (message.type === "status") { onStatus(message); }
      window.dispatchEvent(new CustomEvent("study-live", { detail: message }));
    };
    socket.onclose = function () {
      show("dashboard-offline", "no link to the study app");
      setTimeout(connect, retryMs);
      retryMs = Math.min(retryMs * 2, 5000);
    };
  }

  // Status arrives twice a second: 2 s of silence means the app or the robot link is gone.
  setInterval(function () {
    if (lastMessageAt && Date.now() - lastMessageAt > 2000 && robotState === "connected") {
      show("stale", "no news from the robot for 2 s");
    }
  }, 250);

  window.studyLive = { state: function () { return robotState; } };
  connect();
})();
