/* cosplay explorer: one run against another, as `cosplay compare` prints it, with every
 * paired episode linked on both sides. */
"use strict";

(function () {
  const { h } = X;

  function epLink(key, text) {
    return key && X.episode(key) && X.episode(key).has_trajectory ? h("a", { href: X.href(["episode", key]) }, text) : text;
  }

  function pairs(group) {
    const rows = group.pairs.map((p) => [p.seat, String(p.seed), epLink(p.a, X.fmt(p.value_a, 2)), epLink(p.b, X.fmt(p.value_b, 2)), X.signed(p.value_b - p.value_a)]);
    return h("details", { class: "pairs", "data-group": group.game + "/" + group.agent }, h("summary", {}, group.n + " paired episode(s) of " + group.game + " / " + group.agent), X.table(["seat", "seed", "A", "B", "B - A"], rows, { class: "list" }));
  }

  X.views.compare = function (app, route) {
    const comp = X.index.comparisons.find((c) => String(c.run) === route.parts[1]);
    if (!comp) {
      app.appendChild(h("p", {}, "No such comparison."));
      return;
    }
    const head = ["game", "agent", "metric", "pairs", "A", "B", "B - A", "95% CI", "fallbacks A", "fallbacks B"];
    const rows = comp.groups.map((g) => [g.game, g.agent, g.metric, String(g.n), X.fmt(g.mean_a, 2), X.fmt(g.mean_b, 2), g.diff, g.interval, g.fallbacks_a, g.fallbacks_b]);
    const settings = [];
    for (const [k, a, b] of comp.run_settings) settings.push(h("li", {}, h("code", {}, k), ": A " + a + " | B " + b));
    for (const g of comp.groups) for (const [k, a, b] of g.settings) settings.push(h("li", {}, h("code", {}, k), ": A " + a + " | B " + b + " (" + g.game + " / " + g.agent + ")"));
    const unpaired = comp.groups.filter((g) => g.only_a || g.only_b).map((g) => g.game + " / " + g.agent + ": " + g.only_a + " only in A, " + g.only_b + " only in B");
    if (comp.unmatched_a.length) unpaired.push("only in A: " + comp.unmatched_a.map(([g, a]) => g + " / " + a).join(", "));
    if (comp.unmatched_b.length) unpaired.push("only in B: " + comp.unmatched_b.map(([g, a]) => g + " / " + a).join(", "));
    X.append(app, [
      h("p", { class: "crumbs" }, h("a", { href: "#/" }, "Overview"), " / comparison"),
      h("h1", {}, comp.b + " (B) against " + comp.a + " (A)"),
      h("p", {}, "Episodes paired on game, seat and seed; B - A with its 95% CI. A = " + X.index.runs[0].path + ", B = " + X.index.runs[comp.run].path + "."),
      X.table(head, rows, { class: "list compare" }),
      comp.groups.map(pairs),
      unpaired.length ? X.section("Unpaired episodes", h("ul", {}, unpaired.map((u) => h("li", {}, u)))) : null,
      X.section("Settings that differ", settings.length ? h("ul", { class: "settings" }, settings) : h("p", {}, "The same in both runs.")),
      h("details", {}, h("summary", {}, "As cosplay compare prints it"), X.pre(comp.text, "compare-text")),
    ]);
  };
})();
