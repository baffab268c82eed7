/* cosplay explorer: start-up and routing (#/, #/episodes, #/cell/..., #/episode/KEY,
 * #/bank/KEY[/SKILL], #/compare/N). When a view has drawn, <body data-ready> names the
 * route, which the browser tests and the index benchmark wait for. */
"use strict";

(function () {
  const { h } = X;

  function nav() {
    const index = X.index;
    const top = document.getElementById("top");
    top.textContent = "";
    X.append(top, [
      h("a", { href: "#/", class: "brand" }, "cosplay explorer"),
      h("a", { href: "#/" }, "Overview"),
      h("a", { href: X.href(["episodes"]) }, "Episodes (" + index.episodes.length + ")"),
      index.banks.length ? h("a", { href: X.href(["bank", index.banks[index.banks.length - 1].key]) }, "Skill bank") : null,
      index.comparisons.map((c) => h("a", { href: X.href(["compare", c.run]) }, "vs " + c.b)),
      h("span", { class: "muted run" }, index.runs[0].path),
    ]);
  }

  function show() {
    const app = document.getElementById("app");
    const route = X.route();
    const name = route.parts[0] || "overview";
    const view = X.views[name] || X.views.overview;
    X.onKey = null;
    document.body.dataset.ready = "";
    app.textContent = "";
    const done = () => (document.body.dataset.ready = name);
    try {
      const result = view(app, route);
      if (result && result.then) {
        result.then(done, (err) => {
          app.textContent = "";
          app.appendChild(h("p", { class: "bad" }, String(err)));
          done();
        });
      } else done();
    } catch (err) {
      app.appendChild(h("p", { class: "bad" }, "This view failed: " + err));
      done();
      throw err;
    }
    window.scrollTo(0, 0);
  }

  function start() {
    if (!X.index) {
      document.getElementById("app").textContent = "data/index.js did not load: rebuild the site with cosplay explore.";
      return;
    }
    X.byKey = Object.fromEntries(X.index.episodes.map((e) => [e.key, e]));
    X.lastList = X.index.episodes.filter((e) => e.has_trajectory).map((e) => e.key);
    document.title = X.index.title;
    nav();
    window.addEventListener("hashchange", show);
    show();
  }

  start();
})();
