/* cosplay explorer: the skill-bank view.
 *
 * A bank's skills with their protocol and contract, each instance linked to the episode
 * segment it was learned from, pass rates, and the version history next to the bank log
 * entries (with their evidence) that made each change. In a co-evolution run there is one
 * bank per checkpointed iteration; the selector keeps the chosen skill across iterations.
 */
"use strict";

(function () {
  const { h } = X;

  function iterationPicker(bank, skillId) {
    const banks = X.index.banks;
    if (banks.length < 2) return null;
    return h(
      "div",
      { class: "seats" },
      "bank: ",
      banks.map((b) => h("a", { class: "button" + (b.key === bank.key ? " on" : ""), href: X.href(["bank", b.key].concat(skillId ? [skillId] : [])), "data-bank": b.key }, b.label))
    );
  }

  function plots(bank) {
    const out = [];
    const growth = bank.growth;
    if (growth.length) {
      const keys = ["discovered", "active", "merged", "split", "retired"];
      out.push(X.plots.lines({ title: "Growth over bank updates", xlabel: "update", series: keys.map((k) => ({ label: k, points: growth.map((g) => [g.update, g[k]]) })) }));
    }
    const banks = X.index.banks;
    const bars = banks.length > 1 ? banks.map((b) => ({ label: b.iteration !== null ? "it " + b.iteration : b.label, parts: b.categories })) : [{ label: bank.label, parts: bank.categories }];
    if (bars.some((b) => Object.keys(b.parts).length)) out.push(X.plots.stacked({ title: "Active skills per category", bars }));
    return out.length ? h("div", { class: "plotrow" }, out) : null;
  }

  function skillRows(bank, selected) {
    return bank.skill_list.map((s) => {
      const passed = s.instances.filter((i) => i.passes).length;
      return h(
        "tr",
        { class: s.id === selected ? "current" : "", "data-skill": s.id },
        h("td", {}, h("a", { href: X.href(["bank", bank.key, s.id]) }, s.id)),
        h("td", {}, s.name),
        h("td", {}, s.category),
        h("td", {}, s.status === "active" ? "active" : X.badge(s.status, "")),
        h("td", {}, "v" + s.version),
        h("td", {}, String(s.instances.length)),
        h("td", {}, X.fmt(s.contract.pass_rate, 2) + " (" + passed + "/" + s.instances.length + " now)"),
        h("td", {}, String(s.episodes))
      );
    });
  }

  function list(items) {
    return items && items.length ? h("ul", {}, items.map((x) => h("li", {}, x))) : h("span", { class: "muted" }, "(none)");
  }

  function protocol(p) {
    return h(
      "div",
      { class: "protocol" },
      h("h3", {}, "Protocol", h("span", { class: "muted" }, " (" + p.source + ", about " + p.expected_duration + " steps)")),
      h("p", {}, p.summary || "(no summary)"),
      X.facts([
        ["preconditions", list(p.preconditions)],
        ["plan", p.plan.length ? h("ol", {}, p.plan.map((x) => h("li", {}, x))) : list([])],
        ["success", list(p.success_criteria)],
        ["abort", list(p.abort_criteria)],
      ])
    );
  }

  function history(skill) {
    const entries = [];
    for (const v of skill.versions) {
      entries.push({ update: v.update, what: "version " + v.version, reason: v.reason, detail: "contract +" + v.add.join(" +") + (v.delete.length ? " -" + v.delete.join(" -") : "") + (v.summary ? "; " + v.summary : "") });
    }
    for (const m of skill.log) {
      entries.push({ update: m.update, what: m.op, reason: m.reason, evidence: m.evidence, skills: m.skills });
    }
    entries.sort((a, b) => a.update - b.update);
    if (!entries.length) return h("p", { class: "muted" }, "No recorded changes.");
    return h(
      "ol",
      { class: "history" },
      entries.map((e) =>
        h("li", { "data-op": e.what }, h("strong", {}, "update " + e.update + ": " + e.what), e.skills && e.skills.length > 1 ? " (" + e.skills.join(", ") + ")" : "", " — " + e.reason, e.detail ? h("div", { class: "muted" }, e.detail) : null, e.evidence && Object.keys(e.evidence).length ? evidence(e.evidence) : null)
      )
    );
  }

  function evidence(ev) {
    const rows = Object.entries(ev).map(([k, v]) => [k, typeof v === "number" ? (Number.isInteger(v) ? String(v) : X.fmt(v, 3)) : Array.isArray(v) && v.every((x) => typeof x === "string") ? v.join(", ") : JSON.stringify(v)]);
    return X.table(["evidence", "value"], rows, { class: "evidence" });
  }

  function instances(skill) {
    const rows = skill.instances.map((inst) => {
      const seat = inst.seat || null;
      const where = inst.site_key ? h("a", { href: X.href(["episode", inst.site_key], { seg: (seat || (X.episode(inst.site_key) || {}).seat || "player") + ":" + inst.start + ":" + inst.end, seat }), class: "seglink" }, inst.episode_id) : h("span", { title: "episode not in this run folder" }, inst.episode_id);
      return [where, inst.start + "–" + (inst.end - 1), X.fmt(inst.ret, 2), inst.passes ? "✓" : X.badge("fails", "bad"), ["+", inst.add.join(" +"), inst.delete.length ? " -" + inst.delete.join(" -") : ""].join(""), Object.entries(inst.actions).map(([a, n]) => a + " ×" + n).join(", "), inst.intention, String(inst.update)];
    });
    return X.table(["segment (episode)", "steps", "return", "contract", "effects", "actions", "intention", "update"], rows, { class: "list instances" });
  }

  function versionsAcross(skillId) {
    const seen = X.index.skill_versions ? X.index.skill_versions[skillId] : null;
    if (!seen || X.index.banks.length < 2) return null;
    const rows = X.index.banks.map((b) => [b.label, b.key in seen ? "v" + seen[b.key] : "-"]);
    return h("details", {}, h("summary", {}, "Version at every checkpoint"), X.table(["bank", "version"], rows, { class: "list" }));
  }

  function skillDetail(bank, skill) {
    const c = skill.contract;
    return h(
      "section",
      { class: "skill", "data-skill": skill.id },
      h("h2", {}, skill.name, h("span", { class: "muted" }, " " + skill.id + " v" + skill.version + " · " + skill.category + " · " + skill.status)),
      X.facts([
        ["created", "update " + skill.created],
        ["last used", "update " + skill.last_used],
        ["parent", skill.parent || null],
      ]),
      protocol(skill.protocol),
      h("h3", {}, "Effect contract"),
      X.facts([
        ["adds", c.add.length ? c.add.join(", ") : "(nothing)"],
        ["deletes", c.delete.length ? c.delete.join(", ") : "(nothing)"],
        ["pass rate", X.fmt(c.pass_rate, 3) + " over " + c.support + " instances"],
      ]),
      versionsAcross(skill.id),
      h("h3", {}, "Version history and evidence"),
      history(skill),
      h("h3", {}, "Instances (" + skill.instances.length + ")"),
      instances(skill)
    );
  }

  X.views.bank = function (app, route) {
    const key = route.parts[1] || (X.index.banks[0] || {}).key;
    if (!key) {
      app.appendChild(h("p", {}, "This run has no skill bank."));
      return;
    }
    app.appendChild(h("p", { class: "muted" }, "Loading bank..."));
    return X.load("bank", key).then((bank) => {
      app.textContent = "";
      const selected = route.parts[2] || (bank.skill_list[0] || {}).id;
      const skill = bank.skill_list.find((s) => s.id === selected);
      const r = bank.reusability;
      X.append(app, [
        h("p", { class: "crumbs" }, h("a", { href: "#/" }, "Overview"), " / skill bank"),
        h("h1", {}, "Skill bank: " + bank.label + (bank.game ? " (" + bank.game + ")" : "")),
        iterationPicker(bank, selected),
        X.facts([
          ["updates", String(bank.updates)],
          ["skills", bank.active + " active of " + bank.skills + (bank.buffer ? "; " + bank.buffer + " segments waiting" : "")],
          ["reuse", "instances max " + r.max_instances + ", mean " + X.fmt(r.mean_instances, 1) + ", Gini " + X.fmt(r.gini, 3) + "; mean versions " + X.fmt(r.mean_versions, 1) + ", episodes per skill " + X.fmt(r.mean_episodes, 1)],
        ]),
        plots(bank),
        h("div", { class: "scroll" }, h("table", { class: "list skills" }, h("thead", {}, h("tr", {}, ["id", "name", "category", "status", "version", "instances", "pass rate", "episodes"].map((x) => h("th", {}, x)))), h("tbody", {}, skillRows(bank, selected)))),
        skill ? skillDetail(bank, skill) : h("p", { class: "muted" }, "No skills yet."),
        h("details", {}, h("summary", {}, "Bank log (" + bank.history.length + " entries)"), h("ol", {}, bank.history.map((m) => h("li", {}, "update " + m.update + ": " + m.op + " " + m.skills.join(", ") + " — " + m.reason)))),
      ]);
    });
  };
})();
