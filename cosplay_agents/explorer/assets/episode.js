/* cosplay explorer: the episode view, one step at a time.
 *
 * Each step shows what its seat saw (observation text, the frame where the game draws one),
 * what it did, and, for the decision agent, its decision record: intention, active skill and
 * protocol step, switch reason, fallbacks, and the prompt and reply of every model call.
 * The transcript lists every seat's actions (in Avalon and Diplomacy: their messages too).
 */
"use strict";

(function () {
  const { h } = X;
  const KEYS = "←/→ or k/j: step · Home/End: first/last · f/F: next/previous fallback · s: next switch · [/]: previous/next episode";

  function stepFacts(ep, step) {
    const d = step.d;
    const facts = [
      ["action", step.action],
      ["reward", X.fmt(step.reward, 2)],
      ["return so far", X.fmt(step.ret, 2)],
      ["score", step.score === null ? null : X.fmt(step.score)],
      ["ended", step.term ? "terminated" : step.trunc ? "truncated" : null],
    ];
    return X.facts(facts);
  }

  function decisionBlock(d) {
    const fb = (what) => (d.fallbacks.includes(what) ? X.badge("fallback", "bad") : null);
    const facts = X.facts([
      ["intention", [d.intention || "(none)", " ", X.h("span", { class: "muted" }, "from " + (d.intention_source || "?")), " ", fb("intention")]],
      ["active skill", d.skill ? [d.skill_name + " (" + d.skill + ")", " ", h("span", { class: "muted" }, "step " + d.skill_step)] : "(none)"],
      ["protocol step", d.plan_step || null],
      ["contract", d.contract.length ? d.contract.join(", ") : null],
      ["switch", d.switch_reason ? [d.switch_reason, " ", d.switched ? X.badge("switched", "warn") : X.badge("kept", "")] : null],
      ["skill choice", d.skill_parse ? [d.skill_parse, " ", fb("skill"), d.confidence ? " (confidence " + X.fmt(d.confidence, 2) + ")" : ""] : null],
      ["action parse", [d.parse || "?", " ", fb("action")]],
      ["adapter", d.adapter || "base model"],
    ]);
    const parts = [h("h3", {}, "Decision"), facts];
    if (d.candidates && d.candidates.length) {
      const keys = Object.keys(d.candidates[0]);
      const rows = d.candidates.map((c) => keys.map((k) => (typeof c[k] === "number" ? X.fmt(c[k], 3) : String(c[k]))));
      parts.push(h("details", { class: "candidates" }, h("summary", {}, d.candidates.length + " candidate skill(s), the chosen first"), X.table(keys, rows, { class: "list" })));
    }
    if (d.truncation && Object.keys(d.truncation).length) {
      parts.push(h("details", {}, h("summary", {}, "prompt budget" + (d.truncation.truncated ? " (truncated)" : "")), X.pre(JSON.stringify(d.truncation, null, 1))));
    }
    d.calls.forEach((c, i) => {
      const head = [c.purpose, c.adapter || "base", c.model, c.constraint, c.prompt_tokens + " → " + c.completion_tokens + " tokens"].filter(Boolean).join(" · ");
      parts.push(
        h(
          "details",
          { class: "call", open: c.purpose === "action" || null, "data-call": i },
          h("summary", {}, "LLM call " + (i + 1) + ": " + head),
          c.messages.map((m) => [h("div", { class: "role" }, m.role), X.pre(m.content, "prompt")]),
          h("div", { class: "role" }, "reply"),
          X.pre(c.completion, "reply")
        )
      );
    });
    return h("div", { class: "decision" }, parts);
  }

  function stepPanel(ep, step, position, count) {
    const seatAgent = ep.agents[step.seat] || "";
    const d = step.d;
    const badges = [];
    if (d && d.fallbacks.length) badges.push(X.badge("fallback: " + d.fallbacks.join(", "), "bad"));
    if (d && d.switched) badges.push(X.badge("skill switch", "warn"));
    const parts = [
      h("h2", { "data-step": step.t }, "Step " + step.t, h("span", { class: "muted" }, " (" + (position + 1) + " of " + count + ") · " + step.seat + (seatAgent ? " · " + seatAgent : "")), " ", badges),
      stepFacts(ep, step),
    ];
    if (step.frame) parts.push(h("img", { class: "frame", src: step.frame, alt: "frame of step " + step.t }));
    parts.push(h("h3", {}, "Observation"), X.pre(step.text, "observation"));
    if (d) parts.push(decisionBlock(d));
    if (step.x) {
      parts.push(h("h3", {}, "Agent fields"), step.x_error ? h("p", { class: "bad" }, step.x_error) : null, X.pre(JSON.stringify(step.x, null, 1)));
    }
    return parts;
  }

  function header(ep) {
    const r = ep.record || {};
    const opponents = r.opponents && Object.keys(r.opponents).length ? [...new Set(Object.values(r.opponents))].join(", ") : null;
    const returns = Object.entries(ep.returns).map(([s, v]) => s + " " + X.fmt(v, 2)).join(", ");
    return X.facts([
      ["game", ep.title],
      ["seed", String(ep.seed)],
      ["agent under test", r.agent ? r.agent + " at " + r.seat : null],
      ["players", Object.entries(ep.agents).map(([s, a]) => s + ": " + a).join(", ")],
      ["opponents", opponents],
      ["status", r.status ? [r.status, r.error ? " " + r.error : ""] : "training rollout"],
      ["return / score / length", r.status === "ok" ? X.fmt(r.return, 2) + " / " + X.fmt(r.score) + " / " + r.length : null],
      ["returns", returns],
      ["ended", r.terminated ? "terminated" : r.truncated ? "truncated (step cap)" : null],
    ]);
  }

  X.views.episode = function (app, route) {
    const key = route.parts[1];
    const row = X.episode(key);
    app.appendChild(h("p", { class: "muted" }, "Loading episode..."));
    return X.load("ep", key).then((ep) => {
      app.textContent = "";
      render(app, ep, row, route.query);
    });
  };

  function render(app, ep, row, query) {
    const state = { seat: query.seat || "", t: query.t === undefined ? null : Number(query.t), seg: null };
    if (query.seg) {
      const [seat, from, to] = query.seg.split(":");
      state.seg = { seat, from: Number(from), to: Number(to) };
    }
    const inSegment = (s) => state.seg && s.seat === state.seg.seat && s.i >= state.seg.from && s.i < state.seg.to;
    const visible = () => ep.steps.filter((s) => !state.seat || s.seat === state.seat);
    if (state.t === null) {
      const first = ep.steps.find(inSegment);
      state.t = first ? first.t : ep.steps.length ? ep.steps[0].t : 0;
    }
    const listPos = X.lastList.indexOf(ep.key);
    const nav = h(
      "p",
      { class: "crumbs" },
      h("a", { href: "#/" }, "Overview"),
      " / ",
      h("a", { href: X.href(["episodes"]) }, "Episodes"),
      listPos > 0 ? [" · ", h("a", { href: X.href(["episode", X.lastList[listPos - 1]]) }, "[ previous episode")] : null,
      listPos >= 0 && listPos < X.lastList.length - 1 ? [" · ", h("a", { href: X.href(["episode", X.lastList[listPos + 1]]) }, "next episode ]")] : null
    );
    const seats = h(
      "div",
      { class: "seats" },
      "seats: ",
      [""].concat(ep.seats).map((s) =>
        h("button", { class: state.seat === s ? "on" : "", "data-seat": s, onclick: () => { state.seat = s; const v = visible(); if (v.length && !v.some((x) => x.t === state.t)) state.t = v[0].t; draw(); } }, s ? s + (ep.agents[s] ? " (" + ep.agents[s] + ")" : "") : "all")
      )
    );
    const timeline = h("div", { class: "timeline", "aria-label": "steps" });
    const panel = h("div", { class: "step" });
    const transcript = h("ol", { class: "transcript" });
    const noSteps = ep.steps.length ? null : h("p", {}, "This trajectory has no steps.");
    X.append(app, [nav, h("h1", {}, ep.id), header(ep), seats, h("p", { class: "muted keys" }, KEYS), timeline, noSteps, h("div", { class: "episode-grid" }, panel, h("div", { class: "side" }, h("h3", {}, "Transcript (every seat)"), transcript))]);

    ep.steps.forEach((s) => {
      const cls = ["tick", "seat-" + ep.seats.indexOf(s.seat) % 8, s.d && s.d.fallbacks.length ? "fb" : "", s.d && s.d.switched ? "sw" : "", inSegment(s) ? "seg" : ""].join(" ");
      timeline.appendChild(h("button", { class: cls, "data-t": s.t, title: "step " + s.t + " " + s.seat + ": " + s.action, onclick: () => go(s.t) }));
      transcript.appendChild(
        h("li", { "data-t": s.t, class: inSegment(s) ? "seg" : "", onclick: () => go(s.t) }, h("span", { class: "muted" }, s.t + " "), h("strong", {}, s.seat), ": " + s.action, s.reward ? h("span", { class: "muted" }, " (" + X.signed(s.reward) + ")") : null, s.d && s.d.fallbacks.length ? [" ", X.badge("fallback", "bad")] : null)
      );
    });

    function go(t) {
      state.t = t;
      draw();
    }

    function draw() {
      const steps = visible();
      const position = Math.max(0, steps.findIndex((s) => s.t === state.t));
      const step = steps[position];
      panel.textContent = "";
      if (step) X.append(panel, stepPanel(ep, step, position, steps.length));
      for (const b of seats.querySelectorAll("button")) b.classList.toggle("on", b.dataset.seat === state.seat);
      for (const el of timeline.children) {
        const t = Number(el.dataset.t);
        el.classList.toggle("current", step && t === step.t);
        el.classList.toggle("hidden", !steps.some((s) => s.t === t));
      }
      for (const li of transcript.children) li.classList.toggle("current", step && Number(li.dataset.t) === step.t);
      const current = transcript.querySelector("li.current");
      if (current && current.scrollIntoView) current.scrollIntoView({ block: "nearest" });
      const seg = state.seg ? state.seg.seat + ":" + state.seg.from + ":" + state.seg.to : null;
      X.setHash(["episode", ep.key], { t: step ? step.t : null, seat: state.seat, seg });
    }

    function move(delta, test) {
      const steps = visible();
      let i = steps.findIndex((s) => s.t === state.t);
      for (i += delta; i >= 0 && i < steps.length; i += delta) {
        if (!test || test(steps[i])) return go(steps[i].t);
      }
    }

    X.onKey = (event) => {
      const steps = visible();
      const k = event.key;
      if (k === "ArrowRight" || k === "j") move(1);
      else if (k === "ArrowLeft" || k === "k") move(-1);
      else if (k === "Home" && steps.length) go(steps[0].t);
      else if (k === "End" && steps.length) go(steps[steps.length - 1].t);
      else if (k === "f") move(1, (s) => s.d && s.d.fallbacks.length);
      else if (k === "F") move(-1, (s) => s.d && s.d.fallbacks.length);
      else if (k === "s") move(1, (s) => s.d && s.d.switched);
      else if ((k === "]" || k === "[") && listPos >= 0) {
        const next = X.lastList[listPos + (k === "]" ? 1 : -1)];
        if (next) location.hash = X.href(["episode", next]);
      } else return false;
      return true;
    };
    draw();
  }
})();
