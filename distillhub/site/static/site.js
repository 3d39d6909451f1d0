// distillhub catalogue: filters and sorting for the index table, copy buttons for commands.
// Small and dependency-free; every page is complete without it.
(function () {
  "use strict";

  function ready(fn) {
    if (document.readyState !== "loading") fn(); else document.addEventListener("DOMContentLoaded", fn);
  }

  // ------------------------------------------------------------------ copy buttons
  function fallbackCopy(text) {
    var area = document.createElement("textarea");
    area.value = text;
    area.setAttribute("readonly", "");
    area.style.position = "absolute";
    area.style.left = "-10000px";
    document.body.appendChild(area);
    area.select();
    var ok = false;
    try { ok = document.execCommand("copy"); } catch (e) { ok = false; }
    document.body.removeChild(area);
    return ok;
  }

  function copied(button, text, how) {
    // the page state records what was copied, so a reader (or a test) can see it whatever the clipboard allowed
    button.setAttribute("data-copied", text);
    button.setAttribute("data-copy-method", how);
    button.setAttribute("data-state", "copied");
    document.body.setAttribute("data-copied", text);
    button.textContent = how === "none" ? "Select and copy" : "Copied";
    var status = document.getElementById("copy-status");
    if (status) status.textContent = how === "none" ? "Copying is not allowed here; select the text instead." : "Copied to the clipboard.";
    window.setTimeout(function () { button.textContent = "Copy"; button.removeAttribute("data-state"); }, 2000);
  }

  function setUpCopy() {
    var buttons = document.querySelectorAll("button.copy[data-copy-target]");
    Array.prototype.forEach.call(buttons, function (button) {
      button.hidden = false;
      button.addEventListener("click", function () {
        var target = document.getElementById(button.getAttribute("data-copy-target"));
        var text = target ? target.textContent : "";
        if (navigator.clipboard && window.isSecureContext) {
          navigator.clipboard.writeText(text).then(function () { copied(button, text, "clipboard"); },
            function () { copied(button, text, fallbackCopy(text) ? "execCommand" : "none"); });
        } else {
          copied(button, text, fallbackCopy(text) ? "execCommand" : "none");
        }
      });
    });
  }

  // ------------------------------------------------------------------ sorting
  function cellValue(row, index, type) {
    var cell = row.children[index];
    if (!cell) return null;
    var raw = cell.hasAttribute("data-sort") ? cell.getAttribute("data-sort") : cell.textContent.trim();
    if (type === "number") {
      if (raw === "" || raw === "—") return null;
      var n = parseFloat(raw);
      return isNaN(n) ? null : n;
    }
    return raw.toLowerCase();
  }

  function setUpSorting(table) {
    var headers = table.querySelectorAll("thead th");
    var body = table.tBodies[0];
    Array.prototype.forEach.call(headers, function (th, index) {
      var type = th.getAttribute("data-type") || "text";
      var button = document.createElement("button");
      button.type = "button";
      button.className = "sort";
      button.textContent = th.textContent;
      th.textContent = "";
      th.appendChild(button);
      button.addEventListener("click", function () {
        var ascending = th.getAttribute("aria-sort") !== "ascending";
        Array.prototype.forEach.call(headers, function (h) { h.removeAttribute("aria-sort"); });
        th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var x = cellValue(a, index, type), y = cellValue(b, index, type);
          if (x === null && y === null) return 0;
          if (x === null) return 1;  // empty values last, either way
          if (y === null) return -1;
          var c = x < y ? -1 : x > y ? 1 : 0;
          return ascending ? c : -c;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  }

  // ------------------------------------------------------------------ filters
  function setUpFilters(form, table) {
    var rows = Array.prototype.slice.call(table.tBodies[0].rows);
    var search = form.querySelector("input[type=search]");
    var selects = Array.prototype.slice.call(form.querySelectorAll("select[data-filter]"));
    var count = document.getElementById("filter-count");

    function apply(updateUrl) {
      var needle = search.value.trim().toLowerCase();
      var shown = 0;
      rows.forEach(function (row) {
        var ok = !needle || (row.getAttribute("data-text") || "").indexOf(needle) >= 0;
        selects.forEach(function (s) {
          if (!ok || !s.value) return;
          var key = s.getAttribute("data-filter");
          var have = row.getAttribute("data-" + key) || "";
          ok = key === "tags" ? (" " + have + " ").indexOf(" " + s.value + " ") >= 0 : have === s.value;
        });
        row.hidden = !ok;
        if (ok) shown += 1;
      });
      if (count) count.textContent = "showing " + shown + " of " + rows.length;
      table.setAttribute("data-shown", String(shown));
      if (updateUrl && window.history && window.history.replaceState) {
        var params = new URLSearchParams();
        if (needle) params.set("q", search.value.trim());
        selects.forEach(function (s) { if (s.value) params.set(s.name, s.value); });
        var query = params.toString();
        window.history.replaceState(null, "", window.location.pathname + (query ? "?" + query : ""));
      }
    }

    var params = new URLSearchParams(window.location.search);
    if (params.get("q")) search.value = params.get("q");
    selects.forEach(function (s) {
      var wanted = params.get(s.name);
      if (wanted && Array.prototype.some.call(s.options, function (o) { return o.value === wanted; })) s.value = wanted;
    });
    form.addEventListener("input", function () { apply(true); });
    form.addEventListener("change", function () { apply(true); });
    form.addEventListener("submit", function (e) { e.preventDefault(); apply(true); });
    form.addEventListener("reset", function () { window.setTimeout(function () { apply(true); }, 0); });
    form.hidden = false;
    apply(false);
  }

  ready(function () {
    setUpCopy();
    var table = document.getElementById("catalogue");
    var form = document.getElementById("filters");
    if (table) setUpSorting(table);
    if (table && form) setUpFilters(form, table);
  });
})();
