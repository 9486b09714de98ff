// The answers are on the server now: forget this link's offline queue on this device.
// (A static file rather than an inline script: the pages' CSP runs no inline scripts.)
(function () {
  "use strict";
  var token = document.getElementById("thanks").getAttribute("data-token");
  try {
    window.localStorage.removeItem("sq:queue:" + token);
    window.localStorage.removeItem("sq:start:" + token);
    window.localStorage.removeItem("sq:client:" + token);
  } catch (e) { /* private mode: nothing stored */ }
})();
