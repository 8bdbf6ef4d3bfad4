// The console's style sheet and script, served from the program itself (no build step, no
// inline script: the pages' Content-Security-Policy allows scripts from this origin only).
#include "assets.hpp"

namespace attractor::web {

const char* const kConsoleCss = R"CSS(
:root { --fg: #1d2430; --muted: #5b6577; --line: #d9dee7; --bg: #f7f8fa; --accent: #1f77b4;
        --ok: #2ca02c; --warn: #b8860b; --bad: #c0392b; }
* { box-sizing: border-box; }
body { margin: 0; font: 14px/1.45 "DejaVu Sans", system-ui, sans-serif; color: var(--fg);
       background: var(--bg); }
header { display: flex; gap: 1.5em; align-items: baseline; padding: .6em 1.2em;
         background: #fff; border-bottom: 1px solid var(--line); }
header .brand { font-weight: bold; font-size: 1.15em; color: var(--fg); text-decoration: none; }
header nav a { margin-right: 1em; }
header .who { margin-left: auto; color: var(--muted); }
main { padding: 1em 1.2em; max-width: 1400px; }
footer { padding: 1em 1.2em; color: var(--muted); }
a { color: var(--accent); }
h1 { font-size: 1.35em; margin: .2em 0 .6em; }
h2 { font-size: 1.1em; margin: 1.4em 0 .5em; }
table { border-collapse: collapse; background: #fff; border: 1px solid var(--line); }
th, td { padding: .3em .6em; border-bottom: 1px solid var(--line); text-align: left;
         vertical-align: top; }
th { background: #eef1f5; font-weight: 600; white-space: nowrap; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.active td { background: #eef7ee; }
tr.candidate td { background: #fff6e0; }
tr.excluded td, tr.rejected td { color: var(--muted); }
.mark { display: inline-block; padding: 0 .4em; border-radius: 3px; font-size: .85em;
        margin-right: .3em; border: 1px solid var(--line); background: #fff; }
.mark.active { border-color: var(--ok); color: var(--ok); }
.mark.pinned { border-color: var(--accent); color: var(--accent); }
.mark.candidate, .mark.warning { border-color: var(--warn); color: var(--warn); }
.mark.failed, .mark.quarantined { border-color: var(--bad); color: var(--bad); }
.flash { padding: .6em .9em; border-radius: 4px; margin: .5em 0 1em; background: #eef7ee;
         border: 1px solid var(--ok); }
.flash.error { background: #fdecea; border-color: var(--bad); }
.muted { color: var(--muted); }
pre { background: #fff; border: 1px solid var(--line); padding: .6em; overflow: auto;
      max-height: 28em; }
form.inline { display: inline; margin: 0; }
form.panel, div.panel { background: #fff; border: 1px solid var(--line); padding: .6em; margin: .4em 0;
             display: flex; gap: .5em; align-items: center; flex-wrap: wrap; }
button { cursor: pointer; }
.figure { background: #fff; border: 1px solid var(--line); display: inline-block; max-width: 100%; }
.figure object { max-width: 100%; height: auto; }
.grid { display: flex; gap: 2em; flex-wrap: wrap; align-items: flex-start; }
)CSS";

// Follows changes: asks /api/revision every data-poll seconds and, when the revision moved,
// fetches the page again and swaps its <main> in (unless the user is typing in a form there).
// Forms with data-confirm ask first.
const char* const kConsoleJs = R"JS(
(function () {
  "use strict";
  function confirmForms(root) {
    root.querySelectorAll("form[data-confirm]").forEach(function (form) {
      form.addEventListener("submit", function (event) {
        if (!window.confirm(form.getAttribute("data-confirm"))) event.preventDefault();
      });
    });
  }
  document.addEventListener("DOMContentLoaded", function () {
    confirmForms(document);
    var body = document.body;
    if (body.getAttribute("data-watch") !== "1") return;
    var seen = body.getAttribute("data-revision");
    var query = body.getAttribute("data-revision-query");
    var url = "/api/revision" + (query ? "?" + query : "");
    var interval = Math.max(200, 1000 * parseFloat(body.getAttribute("data-poll") || "2"));
    function later() { window.setTimeout(check, interval); }
    function swap(revision) {
      var typing = document.activeElement && document.activeElement.closest &&
                   document.activeElement.closest("main form");
      if (typing) { later(); return; }
      fetch(window.location.href, { cache: "no-store", credentials: "same-origin" })
        .then(function (r) { return r.ok ? r.text() : null; })
        .then(function (text) {
          if (text) {
            var page = new DOMParser().parseFromString(text, "text/html");
            var fresh = page.querySelector("main");
            if (fresh) {
              document.querySelector("main").innerHTML = fresh.innerHTML;
              var next = page.body.getAttribute("data-revision");
              seen = next !== null ? next : revision;
              body.setAttribute("data-revision", seen);
              confirmForms(document.querySelector("main"));
            }
          }
          later();
        })
        .catch(later);
    }
    function check() {
      fetch(url, { cache: "no-store", credentials: "same-origin" })
        .then(function (r) { return r.ok ? r.json() : null; })
        .then(function (j) {
          if (j && typeof j.revision === "string" && j.revision !== seen) swap(j.revision);
          else later();
        })
        .catch(later);
    }
    later();
  });
})();
)JS";

}  // namespace attractor::web
