/* spin-bench leaderboard: sortable tables, no dependencies, no network (MIT, part of spin-bench).
 *
 * Every <th data-sort="number|text"> sorts the rows of its table's <tbody> when clicked (or
 * activated with Enter/Space): ascending first, then descending. Cells are compared by their
 * data-value attribute (the raw number, or the text); empty values always go last. Equal
 * keys keep their current order, so sorting by one column and then another nests them.
 *
 * Every <button class="more"> shows or hides the class="extra" columns of its table (its
 * enclosing <div class="table"> gets or loses class "expanded").
 */
(function () {
  "use strict";

  function cellKey(row, index, numeric) {
    var cell = row.cells[index];
    var raw = cell ? cell.getAttribute("data-value") : null;
    if (raw === null) {
      raw = cell ? cell.textContent.trim() : "";
    }
    if (raw === "") {
      return null;
    }
    if (numeric) {
      var value = parseFloat(raw);
      return isNaN(value) ? null : value;
    }
    return raw.toLowerCase();
  }

  function sortBy(header) {
    var table = header.closest("table");
    var body = table.tBodies[0];
    var index = Array.prototype.indexOf.call(header.parentNode.children, header);
    var numeric = header.getAttribute("data-sort") === "number";
    var ascending = header.getAttribute("aria-sort") !== "ascending";
    var rows = Array.prototype.slice.call(body.rows).map(function (row, position) {
      return { row: row, key: cellKey(row, index, numeric), position: position };
    });
    rows.sort(function (a, b) {
      if (a.key === null || b.key === null) {
        return a.key === b.key ? a.position - b.position : a.key === null ? 1 : -1;
      }
      if (a.key < b.key) {
        return ascending ? -1 : 1;
      }
      if (a.key > b.key) {
        return ascending ? 1 : -1;
      }
      return a.position - b.position;
    });
    rows.forEach(function (item) {
      body.appendChild(item.row);
    });
    Array.prototype.forEach.call(table.querySelectorAll("th[data-sort]"), function (other) {
      other.removeAttribute("aria-sort");
    });
    header.setAttribute("aria-sort", ascending ? "ascending" : "descending");
  }

  function toggle(button) {
    var expanded = button.closest(".table").classList.toggle("expanded");
    button.setAttribute("aria-expanded", expanded ? "true" : "false");
    button.textContent = expanded ? "fewer columns" : "more columns (" + button.getAttribute("data-count") + ")";
  }

  function init() {
    Array.prototype.forEach.call(document.querySelectorAll("button.more"), function (button) {
      button.addEventListener("click", function () {
        toggle(button);
      });
    });
    Array.prototype.forEach.call(document.querySelectorAll("th[data-sort]"), function (header) {
      header.tabIndex = 0;
      header.title = header.title || "sort by this column";
      header.addEventListener("click", function () {
        sortBy(header);
      });
      header.addEventListener("keydown", function (event) {
        if (event.key === "Enter" || event.key === " ") {
          event.preventDefault();
          sortBy(header);
        }
      });
    });
  }

  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", init);
  } else {
    init();
  }
})();
