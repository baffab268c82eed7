/* cosplay explorer: the run overview (tables, plots, banks, training curves) and episode lists. */
"use strict";

(function () {
  const { h } = X;
  const PAGE = 200;

  function cellHref(table, rowIndex, column) {
    return X.href(["cell", table.name, rowIndex, column.key]);
  }

  /** A result table; a cell with episodes links to their list. */
  function resultTable(table) {
    const groups = [];
    for (const c of table.columns) {
      if (groups.length && groups[groups.length - 1].name === c.group) groups[groups.length - 1].n += 1;
      else groups.push({ name: c.group, n: 1 });
    }
    const head = [];
    if (groups.some((g) => g.name)) {
      head.push(h("tr", {}, h("th", {}), groups.map((g) => h("th", { colspan: g.n, class: "group" }, g.name))));
    }
    head.push(h("tr", {}, h("th", {}, table.row_header), table.columns.map((c) => h("th", {}, c.title, c.metric ? h("br") : null, c.metric))));
    const body = table.rows.map((row, i) =>
      h(
        "tr",
        {},
        h("th", { class: "rowlabel" }, row.label),
        table.columns.map((c) => {
          const cell = row.cells[c.key] || { text: "-", episodes: [] };
          const text = cell.best ? h("strong", {}, cell.text) : cell.text;
          const content = cell.episodes && cell.episodes.length ? h("a", { href: cellHref(table, i, c), title: cell.episodes.length + " episode(s)" }, text) : text;
          return h("td", { "data-col": c.key }, content);
        })
      )
    );
    return h(
      "figure",
      { class: "result", "data-table": table.name },
      h("figcaption", {}, h("strong", {}, table.caption), table.note ? h("div", { class: "note" }, table.note) : null),
      h("div", { class: "scroll" }, h("table", { class: "results" }, h("thead", {}, head), h("tbody", {}, body)))
    );
  }

  /** The table as a plot: one panel per column, a bar per row with its interval. */
  function tablePlot(table) {
    if (table.name === "summary") return null;
    const panels = table.columns
      .map((c) => ({
        title: c.title + (c.metric ? " " + c.metric : ""),
        bars: table.rows
          .map((row, i) => ({ row, i, cell: row.cells[c.key] }))
          .filter((b) => b.cell && typeof b.cell.mean === "number")
          .map((b) => ({ label: b.row.label, mean: b.cell.mean, low: b.cell.low, high: b.cell.high, text: b.cell.text, href: b.cell.episodes.length ? cellHref(table, b.i, c) : null })),
      }))
      .filter((p) => p.bars.length);
    if (!panels.length) return null;
    return h("div", { class: "scroll plotbox", "data-plot": table.name }, X.plots.bars({ title: table.caption, panels }));
  }

  function trainingCurves(metrics) {
    const keys = ["validation_return", "train_env_return", "fallback_rate", "bank_skills"];
    const series = keys
      .map((k) => ({ label: k, points: metrics.filter((m) => typeof m[k] === "number").map((m) => [m.iteration, m[k]]) }))
      .filter((sr) => sr.points.length);
    if (!series.length) return null;
    return h("div", { class: "plotbox" }, X.plots.lines({ title: "Co-evolution by iteration", xlabel: "iteration", series }));
  }

  function bankList(banks) {
    const rows = banks.map((b) => [
      h("a", { href: X.href(["bank", b.key]) }, b.label),
      b.game,
      String(b.updates),
      String(b.active) + " / " + b.skills,
      Object.entries(b.categories).map(([c, n]) => c + " " + n).join(", "),
      b.path,
    ]);
    const out = [X.table(["bank", "game", "updates", "active / all skills", "categories", "file"], rows, { class: "list" })];
    if (banks.length > 1) {
      out.push(h("div", { class: "plotbox" }, X.plots.lines({ title: "Active skills per bank", xlabel: banks[0].iteration !== null ? "iteration" : "bank", series: [{ label: "active", points: banks.map((b, i) => [b.iteration !== null ? b.iteration : i, b.active]) }] })));
    }
    return out;
  }

  X.views.overview = function (app) {
    const index = X.index, run = index.runs[0];
    const info = X.facts([
      ["folder", run.path],
      ["kind", run.kind === "coevolve" ? "co-evolution run" : "benchmark run"],
      ["records", String(run.records)],
      ["episodes", String(run.episodes) + " (" + index.episodes.filter((e) => e.run === 0 && e.has_trajectory).length + " with trajectories)"],
      ["game", run.config.game],
      ["model", run.config.model],
    ]);
    const parts = [h("h1", {}, index.title), info];
    const skipped = Object.entries(run.skipped || {});
    if (skipped.length) parts.push(h("ul", { class: "notes" }, skipped.map(([g, why]) => h("li", {}, "SKIPPED " + g + ": " + why))));
    if (index.comparisons.length) {
      parts.push(X.section("Comparisons", h("ul", {}, index.comparisons.map((c) => h("li", {}, h("a", { href: X.href(["compare", c.run]) }, c.b + " against " + c.a))))));
    }
    if (index.tables.length) {
      parts.push(X.section("Results", index.tables.map((t) => [resultTable(t), tablePlot(t)])));
    }
    const curves = trainingCurves(index.metrics || []);
    if (curves) parts.push(X.section("Training", curves));
    if (index.banks.length) parts.push(X.section("Skill banks", bankList(index.banks)));
    if (index.notes.length) {
      parts.push(X.section("Notes", h("ul", { class: "notes" }, index.notes.map((n) => h("li", {}, n)))));
    }
    X.append(app, parts);
  };

  function episodeRows(rows, shown) {
    return rows.slice(0, shown).map((e) => [
      e.has_trajectory ? h("a", { href: X.href(["episode", e.key]), class: "eplink" }, X.episodeLabel(e)) : X.episodeLabel(e),
      e.group + (e.iteration !== null && e.iteration !== undefined ? " " + e.iteration : ""),
      e.agent || "",
      e.game || "",
      e.seat || "",
      e.seed === null || e.seed === undefined ? "" : String(e.seed),
      e.status === "ok" ? "ok" : h("span", { title: e.error || "" }, X.badge(e.status, e.status === "failed" ? "bad" : "")),
      X.fmt(e.return === null || e.return === undefined ? null : e.return),
      X.fmt(e.score),
      String(e.steps === undefined ? "-" : e.steps),
      e.decisions ? e.fallbacks + " / " + e.decisions : "-",
      e.decisions ? String(e.switches) : "-",
    ]);
  }

  const HEADERS = ["episode", "group", "agent", "game", "seat", "seed", "status", "return", "score", "steps", "fallbacks / decisions", "switches"];

  /** A list of episode rows with a "show more" pager (a run may hold thousands). */
  function episodeList(rows) {
    X.lastList = rows.filter((e) => e.has_trajectory).map((e) => e.key);
    let shown = PAGE;
    const holder = h("div", { class: "eplist" });
    const draw = () => {
      holder.textContent = "";
      holder.appendChild(X.table(HEADERS, episodeRows(rows, shown), { class: "list" }));
      if (rows.length > shown) {
        holder.appendChild(h("button", { onclick: () => { shown += PAGE; draw(); } }, "show more (" + (rows.length - shown) + " left)"));
      }
    };
    draw();
    return holder;
  }

  X.views.episodes = function (app, route) {
    const q = route.query;
    const all = X.index.episodes;
    const choices = (field) => [...new Set(all.map((e) => e[field]).filter((v) => v !== null && v !== undefined))].sort();
    const select = (field) =>
      h("label", {}, field + " ", h("select", { "data-filter": field, onchange: (ev) => go(field, ev.target.value) }, h("option", { value: "" }, "all"), choices(field).map((v) => h("option", { value: v, selected: String(q[field] || "") === String(v) }, String(v)))));
    const go = (field, value) => (location.hash = X.href(["episodes"], { ...q, [field]: value }));
    const text = (q.q || "").toLowerCase();
    const rows = all.filter(
      (e) =>
        ["run", "group", "agent", "game", "status"].every((f) => !q[f] || String(e[f]) === q[f]) &&
        (!text || e.id.toLowerCase().includes(text))
    );
    const search = h("input", { type: "search", placeholder: "episode id contains...", value: q.q || "", onchange: (ev) => go("q", ev.target.value) });
    X.append(app, [
      h("h1", {}, "Episodes"),
      h("div", { class: "filters" }, select("group"), select("agent"), select("game"), select("status"), search),
      h("p", { class: "muted", "data-count": rows.length }, rows.length + " of " + all.length + " episodes"),
      episodeList(rows),
    ]);
  };

  X.views.cell = function (app, route) {
    const [, name, rowIndex, column] = route.parts;
    const table = X.index.tables.find((t) => t.name === name);
    const row = table && table.rows[Number(rowIndex)];
    const cell = row && row.cells[column];
    if (!cell) {
      app.appendChild(h("p", {}, "No such table cell."));
      return;
    }
    const col = table.columns.find((c) => c.key === column);
    const rows = cell.episodes.map((k) => X.episode(k)).filter(Boolean);
    X.append(app, [
      h("p", {}, h("a", { href: "#/" }, "Overview"), " / " + table.name),
      h("h1", {}, row.label + ": " + col.title + (col.metric ? " " + col.metric : "")),
      h("p", { "data-count": rows.length }, "Cell " + cell.text + " over " + rows.length + " episode(s)."),
      episodeList(rows),
    ]);
  };
})();
