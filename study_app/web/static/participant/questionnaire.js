// Participant questionnaire: save each answer the moment it is chosen, queue answers in
// localStorage while offline and send them when the connection is back, submit once.
// The server decides which answer to an item is kept (the later one it receives); when that
// is not the value this page sent (another device, or this page's late retry), the page shows
// the kept value and says so.
(function () {
  "use strict";

  var config = JSON.parse(document.getElementById("q-config").textContent);
  var text = config.text;
  var form = document.getElementById("questionnaire");
  var statusEl = document.getElementById("status");
  var progressEl = document.getElementById("progress");
  var missingEl = document.getElementById("missing");
  var submitButton = document.getElementById("submit");
  var queueKey = "sq:queue:" + config.token;
  var startKey = "sq:start:" + config.token;
  var clientKey = "sq:client:" + config.token;
  var RETRY_MS = 4000;

  function storageGet(key) {
    try { return window.localStorage.getItem(key); } catch (e) { return null; }
  }
  function storageSet(key, value) {
    try { window.localStorage.setItem(key, value); } catch (e) { /* private mode: memory only */ }
  }

  // Device time since this questionnaire was first shown here; survives reloads.
  var startedAt = Number(storageGet(startKey));
  if (!startedAt) {
    startedAt = Date.now();
    storageSet(startKey, String(startedAt));
  }

  var answers = {};
  Object.keys(config.answers).forEach(function (id) { answers[id] = config.answers[id]; });

  var queue = [];
  try { queue = JSON.parse(storageGet(queueKey) || "[]"); } catch (e) { queue = []; }
  if (!Array.isArray(queue)) { queue = []; }

  // This device's name and its own count of answers sent, kept with the queue: the server
  // refuses to let a late retry of this page overwrite a newer answer of the same page.
  var client = null;
  try { client = JSON.parse(storageGet(clientKey) || "null"); } catch (e) { client = null; }
  if (!client || typeof client.id !== "string" || typeof client.seq !== "number") {
    var random = new Uint8Array(12);
    window.crypto.getRandomValues(random);
    client = { id: Array.prototype.map.call(random, function (b) {
      return (b < 16 ? "0" : "") + b.toString(16); }).join(""), seq: 0 };
  }
  var sequence = queue.reduce(function (max, entry) { return Math.max(max, entry.seq || 0); },
    client.seq);
  var knownSeq = typeof config.seq === "number" ? config.seq : 0;

  function saveQueue() {
    storageSet(queueKey, JSON.stringify(queue));
    storageSet(clientKey, JSON.stringify({ id: client.id, seq: sequence }));
  }

  function setStatus(kind, detail) {
    statusEl.className = "status status-" + kind;
    if (kind === "saved") { statusEl.textContent = "✓ " + text.saved; }
    else if (kind === "saving") { statusEl.textContent = text.saving; }
    else if (kind === "offline") { statusEl.textContent = text.offline; }
    else if (kind === "sending") { statusEl.textContent = text.sending; }
    else if (kind === "error") { statusEl.textContent = text.error.replace("{msg}", detail || ""); }
    else if (kind === "replaced") { statusEl.textContent = text.replaced; }
    else { statusEl.textContent = ""; }
  }

  function updateProgress() {
    var done = config.itemIds.filter(function (id) { return id in answers; }).length;
    progressEl.textContent = text.progress
      .replace("{done}", String(done)).replace("{total}", String(config.itemIds.length));
  }

  function radioFor(itemId, value) {
    return form.querySelector(
      'input[type="radio"][name="' + itemId + '"][value="' + String(value) + '"]');
  }

  // Answers chosen offline before a reload are not on the server yet: show them again.
  queue.forEach(function (entry) {
    answers[entry.item_id] = entry.value;
    var radio = radioFor(entry.item_id, entry.value);
    if (radio) { radio.checked = true; }
  });
  updateProgress();

  // Show the value the server kept for an item (and mark it) when it differs from this page's.
  function showKept(itemId, value) {
    if (answers[itemId] === value) { return false; }
    answers[itemId] = value;
    var radio = radioFor(itemId, value);
    if (radio) { radio.checked = true; }
    var fieldset = document.getElementById("item-" + itemId);
    if (fieldset) { fieldset.classList.add("is-replaced"); }
    return true;
  }

  // Take the server's answers (another device may have answered meanwhile); queued answers of
  // this page are still to be sent and stay as they are.
  function refreshFromServer() {
    return window.fetch(config.stateUrl, { headers: { "Accept": "application/json" },
      credentials: "same-origin", cache: "no-store" }).then(function (response) {
      if (!response.ok) { return undefined; }
      return response.json().then(function (state) {
        if (state.status !== "open") { window.location.reload(); return; }
        var pending = {};
        queue.forEach(function (entry) { pending[entry.item_id] = true; });
        var replaced = false;
        Object.keys(state.answers).forEach(function (id) {
          if (!pending[id] && showKept(id, state.answers[id])) { replaced = true; }
        });
        knownSeq = Math.max(knownSeq, state.seq || 0);
        updateProgress();
        if (replaced) { setStatus("replaced"); }
      });
    }, function () { return undefined; });
  }

  var flushing = false;
  var pendingSubmit = false;
  var retryTimer = null;

  function scheduleRetry() {
    if (retryTimer === null) {
      retryTimer = window.setTimeout(function () { retryTimer = null; flush(); }, RETRY_MS);
    }
  }

  function postJson(url, body) {
    return window.fetch(url, {
      method: "POST",
      headers: { "Content-Type": "application/json", "Accept": "application/json" },
      body: JSON.stringify(body),
      credentials: "same-origin",
      cache: "no-store"
    });
  }

  function detailOf(response) {
    return response.json().then(function (data) {
      return typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail);
    }, function () { return String(response.status); });
  }

  function flush() {
    if (flushing) { return Promise.resolve(); }
    if (queue.length === 0) {
      if (pendingSubmit) { return doSubmit(); }
      return Promise.resolve();
    }
    flushing = true;
    setStatus("saving");
    var entry = queue[0];
    return postJson(config.answerUrl, {
      item_id: entry.item_id, value: entry.value, elapsed_ms: entry.elapsed_ms, token: config.token,
      client_id: client.id, client_seq: entry.seq,
      // the language the item was read in when chosen (a queued answer keeps its own)
      language: entry.language || config.lang
    }).then(function (response) {
      if (response.status >= 500) { throw new Error("server " + response.status); }
      queue = queue.filter(function (e) { return e.seq !== entry.seq; });
      saveQueue();
      flushing = false;
      if (response.status === 409 || response.status === 404) {
        // Submitted elsewhere (another tab) or withdrawn: the server page says what to do.
        window.location.reload();
        return undefined;
      }
      if (!response.ok) {
        return detailOf(response).then(function (detail) { setStatus("error", detail); });
      }
      return response.json().then(function (saved) {
        var stillQueued = queue.some(function (e) { return e.item_id === saved.item_id; });
        var replaced = !saved.kept && !stillQueued && showKept(saved.item_id, saved.value);
        // Answers numbered between ours and the last we knew came from another device.
        var otherDevice = saved.seq > knownSeq + 1;
        knownSeq = Math.max(knownSeq, saved.seq);
        if (queue.length > 0) { return flush(); }
        if (replaced) { setStatus("replaced"); updateProgress(); }
        else { setStatus("saved"); }
        var refreshed = otherDevice ? refreshFromServer() : Promise.resolve();
        return refreshed.then(function () {
          if (pendingSubmit) { return doSubmit(); }
          return undefined;
        });
      }, function () { setStatus("saved"); return undefined; });
    }).catch(function () {
      flushing = false;
      setStatus("offline");
      scheduleRetry();
    });
  }

  function enqueue(itemId, value) {
    queue = queue.filter(function (e) { return e.item_id !== itemId; });
    sequence += 1;
    queue.push({ seq: sequence, item_id: itemId, value: value, elapsed_ms: Date.now() - startedAt,
                 language: config.lang });
    saveQueue();
  }

  form.addEventListener("change", function (event) {
    var input = event.target;
    if (!input || input.type !== "radio") { return; }
    var value = parseInt(input.value, 10);
    answers[input.name] = value;
    var fieldset = document.getElementById("item-" + input.name);
    if (fieldset) { fieldset.classList.remove("is-missing", "is-replaced"); }
    updateProgress();
    if (!missingEl.hidden) {
      var left = unanswered().length;
      if (left === 0) { missingEl.hidden = true; }
      else { missingEl.textContent = text.missing.replace("{n}", String(left)); }
    }
    enqueue(input.name, value);
    flush();
  });

  function unanswered() {
    return config.itemIds.filter(function (id) { return !(id in answers); });
  }

  function doSubmit() {
    pendingSubmit = true;
    if (queue.length > 0 || flushing) { return flush(); }
    submitButton.disabled = true;
    setStatus("sending");
    return postJson(config.submitUrl, { token: config.token }).then(function (response) {
      if (response.status >= 500) { throw new Error("server " + response.status); }
      pendingSubmit = false;
      if (response.ok || response.status === 409) {
        // 409 = already submitted (a double tap): the thank-you page follows either way.
        try {
          window.localStorage.removeItem(queueKey);
          window.localStorage.removeItem(startKey);
        } catch (e) { /* ignore */ }
        window.location.replace(window.location.pathname + window.location.search);
        return undefined;
      }
      submitButton.disabled = false;
      return detailOf(response).then(function (detail) { setStatus("error", detail); });
    }).catch(function () {
      submitButton.disabled = false;
      setStatus("offline");
      scheduleRetry();
    });
  }

  form.addEventListener("submit", function (event) {
    event.preventDefault();
    var missing = unanswered();
    form.querySelectorAll(".q-item.is-missing").forEach(function (el) {
      el.classList.remove("is-missing");
    });
    if (missing.length > 0) {
      missing.forEach(function (id) {
        var el = document.getElementById("item-" + id);
        if (el) { el.classList.add("is-missing"); }
      });
      missingEl.textContent = text.missing.replace("{n}", String(missing.length));
      missingEl.hidden = false;
      var first = form.querySelector('input[name="' + missing[0] + '"]');
      if (first) { first.focus(); }
      return;
    }
    missingEl.hidden = true;
    if (submitButton.disabled) { return; }
    doSubmit();
  });

  window.addEventListener("online", function () { flush(); });
  document.addEventListener("visibilitychange", function () {
    if (document.visibilityState === "visible" && queue.length === 0) { refreshFromServer(); }
  });
  // The page, not the GET that served it, says it was opened (a link preview sets nothing).
  postJson(config.openUrl, { language: config.lang }).catch(function () { return undefined; });
  if (queue.length > 0) { flush(); }
})();
