// imubench leaderboard site: sortable tables and family/source/name filters. No dependencies, no network.
"use strict";
(function () {
  // The value a cell sorts by (its data-v, else its text): a number (null for "—", always sorted last) or
  // lower-cased text. Numbers sort by the value shown ("22.16 ± 14.71" by 22.16).
  function cellValue(tr, i, type) {
    const td = tr.children[i];
    const v = !td ? "" : td.hasAttribute("data-v") ? td.getAttribute("data-v") : td.textContent.trim();
    if (type === "num") {
      const x = v === null || v === "" ? NaN : parseFloat(v);
      return Number.isNaN(x) ? null : x;
    }
    return (v || "").toLowerCase();
  }

  function sortTable(table, th) {
    const ths = Array.from(th.parentNode.children);
    const i = ths.indexOf(th);
    const type = th.dataset.type || "text";
    const asc = th.getAttribute("aria-sort") !== "ascending";
    ths.forEach(function (h) { h.removeAttribute("aria-sort"); });
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
    const tbody = table.tBodies[0];
    const rows = Array.from(tbody.rows).map(function (tr, k) { return [cellValue(tr, i, type), k, tr]; });
    rows.sort(function (a, b) {
      if (a[0] === null || b[0] === null) {
        if (a[0] !== b[0]) return a[0] === null ? 1 : -1;
      } else if (a[0] !== b[0]) {
        const c = a[0] < b[0] ? -1 : 1;
        return asc ? c : -c;
      }
      return a[1] - b[1]; // stable: equal values keep their order
    });
    const frag = document.createDocumentFragment();
    rows.forEach(function (r) { frag.appendChild(r[2]); });
    tbody.appendChild(frag);
  }

  function checked(form, name) {
    return new Set(Array.from(form.querySelectorAll("input[name=" + name + "]:checked")).map(function (i) { return i.value; }));
  }

  function applyFilter(form) {
    const table = document.getElementById(form.dataset.table);
    if (!table) return;
    const fam = checked(form, "family");
    const src = checked(form, "source");
    const box = form.querySelector("input[name=q]");
    const q = box ? box.value.trim().toLowerCase() : "";
    const rows = table.tBodies[0].rows;
    let shown = 0;
    for (const tr of rows) {
      const ok = fam.has(tr.dataset.family) && src.has(tr.dataset.source) && (!q || tr.dataset.name.indexOf(q) >= 0);
      tr.hidden = !ok;
      if (ok) shown += 1;
    }
    const section = form.closest("section");
    if (section) {
      section.querySelectorAll("svg.scatter a[data-row]").forEach(function (a) {
        const tr = document.getElementById(a.dataset.row);
        a.style.display = tr && !tr.hidden ? "" : "none";
      });
    }
    const out = form.querySelector("output.count");
    if (out) out.textContent = shown + " of " + rows.length + " rows";
  }

  document.addEventListener("DOMContentLoaded", function () {
    document.querySelectorAll("table.sortable thead th button").forEach(function (b) {
      b.addEventListener("click", function () { sortTable(b.closest("table"), b.closest("th")); });
    });
    document.querySelectorAll("form.filters").forEach(function (f) {
      f.addEventListener("input", function () { applyFilter(f); });
      f.addEventListener("change", function () { applyFilter(f); });
      f.addEventListener("submit", function (e) { e.preventDefault(); });
    });
  });
})();
