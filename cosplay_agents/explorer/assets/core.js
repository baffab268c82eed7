/* cosplay explorer: shared helpers.
 *
 * Pages are built with DOM calls, never innerHTML: observations, prompts and model replies
 * are untrusted text and must show as text. Data files are scripts that call cosplayData()
 * (Chromium blocks fetch() on file:// pages but loads <script src>), so an episode or a bank
 * costs nothing until it is opened.
 */
"use strict";

const X = (window.CosplayExplorer = { views: {}, index: null, lastList: [] });

(function () {
  const cache = {};
  const waiting = {};

  window.cosplayData = function (kind, key, value) {
    if (kind === "index") {
      X.index = value;
      return;
    }
    const id = kind + ":" + key;
    cache[id] = value;
    (waiting[id] || []).forEach((w) => w.resolve(value));
    delete waiting[id];
  };

  /** Load data/<kind>/<key>.js once; resolves with the value it registers. */
  X.load = function (kind, key) {
    const id = kind + ":" + key;
    if (id in cache) return Promise.resolve(cache[id]);
    return new Promise((resolve, reject) => {
      if (waiting[id]) {
        waiting[id].push({ resolve, reject });
        return;
      }
      waiting[id] = [{ resolve, reject }];
      const script = document.createElement("script");
      script.src = "data/" + kind + "/" + key + ".js";
      script.onerror = () => {
        (waiting[id] || []).forEach((w) => w.reject(new Error("cannot load " + script.src)));
        delete waiting[id];
      };
      document.head.appendChild(script);
    });
  };
})();

/** Build an element: h("a", {href: "#/", class: "x", onclick: f}, "text", child, [more]). */
X.h = function (tag, attrs, ...children) {
  const el = document.createElement(tag);
  for (const [name, value] of Object.entries(attrs || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (name.startsWith("on")) el.addEventListener(name.slice(2), value);
    else if (name === "class") el.className = value;
    else el.setAttribute(name, value === true ? "" : String(value));
  }
  X.append(el, children);
  return el;
};

X.append = function (el, children) {
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.appendChild(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
};

/** A number as the tables print it; "-" for none. */
X.fmt = function (value, digits) {
  if (value === null || value === undefined || Number.isNaN(value)) return "-";
  if (typeof value !== "number") return String(value);
  const d = digits === undefined ? (Math.abs(value) >= 100 || Number.isInteger(value) ? 0 : 2) : digits;
  return value.toFixed(d);
};

X.signed = (value) => (value > 0 ? "+" : "") + X.fmt(value, 2);

/** The current route: #/a/b?x=1 -> {parts: ["a", "b"], query: {x: "1"}}. */
X.route = function () {
  const hash = decodeURIComponent(location.hash.replace(/^#\/?/, ""));
  const [path, search] = hash.split("?");
  const query = {};
  new URLSearchParams(search || "").forEach((v, k) => (query[k] = v));
  return { parts: path ? path.split("/") : [], query };
};

/** "#/episode/r0-3?t=2": the link of a route (parts are URI-encoded one by one). */
X.href = function (parts, query) {
  const path = parts.map((p) => encodeURIComponent(String(p))).join("/");
  const search = new URLSearchParams();
  for (const [k, v] of Object.entries(query || {})) {
    if (v !== null && v !== undefined && v !== "") search.set(k, v);
  }
  const q = search.toString();
  return "#/" + path + (q ? "?" + q : "");
};

/** Replace the hash without re-rendering (the episode view keeps its step in the URL). */
X.setHash = function (parts, query) {
  history.replaceState(null, "", X.href(parts, query));
};

X.episode = (key) => X.byKey[key];

/** Label of an episode for lists: its id, after its run's name when not the explored run. */
X.episodeLabel = function (row) {
  return (row.run ? "[" + X.index.runs[row.run].label + "] " : "") + row.id;
};

X.badge = (text, kind) => X.h("span", { class: "badge " + (kind || "") }, text);

X.section = (title, ...children) => X.h("section", {}, X.h("h2", {}, title), children);

/** A definition list from [[term, value], ...], skipping empty values. */
X.facts = function (pairs) {
  const dl = X.h("dl", { class: "facts" });
  for (const [term, value] of pairs) {
    if (value === null || value === undefined || value === "") continue;
    X.append(dl, [X.h("dt", {}, term), X.h("dd", {}, value)]);
  }
  return dl;
};

/** A plain table: headers and rows of cells (strings or nodes). */
X.table = function (headers, rows, attrs) {
  return X.h(
    "table",
    attrs || {},
    X.h("thead", {}, X.h("tr", {}, headers.map((name) => X.h("th", {}, name)))),
    X.h("tbody", {}, rows.map((cells) => X.h("tr", {}, cells.map((c) => X.h("td", {}, c)))))
  );
};

X.pre = (text, cls) => X.h("pre", { class: cls || "" }, text === undefined ? "" : text);

/** Keyboard: the current view sets X.onKey (true: handled); typing in a field never navigates. */
document.addEventListener("keydown", (event) => {
  const target = event.target;
  if (target && ["INPUT", "SELECT", "TEXTAREA"].includes(target.tagName)) return;
  if (event.ctrlKey || event.metaKey || event.altKey) return;
  if (X.onKey && X.onKey(event) === true) event.preventDefault();
});
