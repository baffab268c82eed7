/* cosplay explorer: small SVG plots (no plotting library: the site works offline).
 *
 * bars(): panels of bars with 95% intervals, each bar a link to the episodes behind it;
 * lines(): curves over an x axis (bank growth, training metrics); stacked(): category mix.
 */
"use strict";

(function () {
  const NS = "http://www.w3.org/2000/svg";
  const COLORS = ["#4269d0", "#efb118", "#ff725c", "#6cc5b0", "#3ca951", "#ff8ab7", "#a463f2", "#97bbf5", "#9c6b4e", "#9498a0"];

  function s(tag, attrs, ...children) {
    const el = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) if (v !== null && v !== undefined) el.setAttribute(k, String(v));
    for (const c of children.flat()) if (c !== null && c !== undefined) el.appendChild(c instanceof Node ? c : document.createTextNode(String(c)));
    return el;
  }

  function extent(values) {
    const finite = values.filter((v) => typeof v === "number" && Number.isFinite(v));
    let lo = Math.min(0, ...finite), hi = Math.max(0, ...finite);
    if (lo === hi) hi = lo + 1;
    const pad = (hi - lo) * 0.08;
    return [lo < 0 ? lo - pad : lo, hi + pad];
  }

  /** The y range of a panel: its means and intervals, but an interval (two episodes give
   * wide ones) may not squash the means: it is clipped at 1.5 spans of the means. */
  function axis(bars) {
    const means = bars.map((b) => b.mean).filter((v) => typeof v === "number");
    const [mlo, mhi] = extent(means);
    const span = mhi - mlo;
    const [lo, hi] = extent(bars.flatMap((b) => [b.mean, b.low, b.high]));
    return [Math.max(lo, mlo - 1.5 * span), Math.min(hi, mhi + 1.5 * span)];
  }

  function ticks(lo, hi, n) {
    const step = Math.pow(10, Math.floor(Math.log10((hi - lo) / n)));
    const err = (n * step) / (hi - lo);
    const mult = err <= 0.15 ? 10 : err <= 0.35 ? 5 : err <= 0.75 ? 2 : 1;
    const unit = step * mult;
    const out = [];
    for (let v = Math.ceil(lo / unit) * unit; v <= hi + 1e-9; v += unit) out.push(Math.round(v / unit) * unit);
    return out;
  }

  const label = (v) => (Math.abs(v) >= 1000 ? v.toExponential(0) : String(+v.toFixed(2)));

  /** Panels of bars: {title, panels: [{title, bars: [{label, mean, low, high, href}]}]}. */
  function bars(spec) {
    const names = [...new Set(spec.panels.flatMap((p) => p.bars.map((b) => b.label)))];
    const color = (name) => COLORS[names.indexOf(name) % COLORS.length];
    const bw = 26, pw = 36 + Math.max(3, names.length) * (bw + 4) + 14, ph = 190, top = 24, bottom = 22;
    const svg = s("svg", { class: "plot", width: 10 + pw * spec.panels.length, height: ph + 40, role: "img" });
    svg.appendChild(s("title", {}, spec.title || "plot"));
    spec.panels.forEach((panel, i) => {
      const x0 = 10 + i * pw, ax = x0 + 36, inner = ph - top - bottom;
      const [lo, hi] = axis(panel.bars);
      const y = (v) => top + inner - ((Math.max(lo, Math.min(hi, v)) - lo) / (hi - lo)) * inner;
      const g = s("g", { class: "panel" });
      g.appendChild(s("text", { x: ax + (pw - 50) / 2, y: 14, "text-anchor": "middle", class: "ptitle" }, panel.title));
      for (const t of ticks(lo, hi, 4)) {
        g.appendChild(s("line", { x1: ax, x2: x0 + pw - 8, y1: y(t), y2: y(t), class: "grid" }));
        g.appendChild(s("text", { x: ax - 3, y: y(t) + 3, "text-anchor": "end", class: "tick" }, label(t)));
      }
      panel.bars.forEach((b) => {
        if (typeof b.mean !== "number") return;
        const bx = ax + 6 + names.indexOf(b.label) * (bw + 4);
        const rect = s("rect", { x: bx, y: Math.min(y(b.mean), y(0)), width: bw, height: Math.max(1, Math.abs(y(b.mean) - y(0))), fill: color(b.label), class: "bar" });
        rect.appendChild(s("title", {}, b.label + ": " + b.text));
        const parts = [rect];
        if (typeof b.low === "number" && typeof b.high === "number") {
          const cx = bx + bw / 2;
          parts.push(s("line", { x1: cx, x2: cx, y1: y(b.low), y2: y(b.high), class: "ci" }));
          // A cap marks an interval's end; an end clipped at the panel's edge gets none.
          if (b.low >= lo) parts.push(s("line", { x1: cx - 4, x2: cx + 4, y1: y(b.low), y2: y(b.low), class: "ci" }));
          if (b.high <= hi) parts.push(s("line", { x1: cx - 4, x2: cx + 4, y1: y(b.high), y2: y(b.high), class: "ci" }));
        }
        g.appendChild(b.href ? s("a", { href: b.href, class: "barlink" }, parts) : s("g", {}, parts));
      });
      svg.appendChild(g);
    });
    const width = 10 + pw * spec.panels.length, per = Math.max(1, Math.floor((width - 20) / 190));
    names.forEach((name, k) => {
      const lx = 16 + (k % per) * 190, ly = ph + 8 + Math.floor(k / per) * 14;
      svg.appendChild(s("rect", { x: lx, y: ly, width: 10, height: 10, fill: color(name) }));
      svg.appendChild(s("text", { x: lx + 14, y: ly + 9, class: "legend" }, name));
    });
    svg.setAttribute("height", ph + 16 + Math.ceil(names.length / per) * 14);
    return svg;
  }

  /** Curves: {title, xlabel, series: [{label, points: [[x, y], ...]}]}. */
  function lines(spec) {
    const w = 520, h = 230, left = 46, right = 130, top = 22, bottom = 34;
    const pts = spec.series.flatMap((sr) => sr.points);
    if (!pts.length) return null;
    const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
    let [x0, x1] = [Math.min(...xs), Math.max(...xs)];
    if (x0 === x1) x1 = x0 + 1;
    const [y0, y1] = extent(ys);
    const X_ = (v) => left + ((v - x0) / (x1 - x0)) * (w - left - right);
    const Y_ = (v) => top + (h - top - bottom) * (1 - (v - y0) / (y1 - y0));
    const svg = s("svg", { class: "plot", width: w, height: h, role: "img" });
    svg.appendChild(s("title", {}, spec.title || "plot"));
    svg.appendChild(s("text", { x: left, y: 14, class: "ptitle" }, spec.title || ""));
    for (const t of ticks(y0, y1, 4)) {
      svg.appendChild(s("line", { x1: left, x2: w - right, y1: Y_(t), y2: Y_(t), class: "grid" }));
      svg.appendChild(s("text", { x: left - 4, y: Y_(t) + 3, "text-anchor": "end", class: "tick" }, label(t)));
    }
    for (const t of ticks(x0, x1, 6).filter((t) => Number.isInteger(t))) {
      svg.appendChild(s("text", { x: X_(t), y: h - bottom + 14, "text-anchor": "middle", class: "tick" }, label(t)));
    }
    svg.appendChild(s("text", { x: (left + w - right) / 2, y: h - 4, "text-anchor": "middle", class: "tick" }, spec.xlabel || ""));
    spec.series.forEach((sr, k) => {
      const color = COLORS[k % COLORS.length];
      const d = sr.points.map((p, i) => (i ? "L" : "M") + X_(p[0]).toFixed(1) + "," + Y_(p[1]).toFixed(1)).join("");
      svg.appendChild(s("path", { d, stroke: color, fill: "none", "stroke-width": 2, class: "series" }));
      for (const p of sr.points) {
        const dot = s("circle", { cx: X_(p[0]), cy: Y_(p[1]), r: 3, fill: color });
        dot.appendChild(s("title", {}, sr.label + " at " + p[0] + ": " + label(p[1])));
        svg.appendChild(dot);
      }
      svg.appendChild(s("rect", { x: w - right + 10, y: top + k * 16, width: 10, height: 10, fill: color }));
      svg.appendChild(s("text", { x: w - right + 24, y: top + k * 16 + 9, class: "legend" }, sr.label));
    });
    return svg;
  }

  /** Stacked bars: {title, bars: [{label, parts: {category: count}}]}. */
  function stacked(spec) {
    const cats = [...new Set(spec.bars.flatMap((b) => Object.keys(b.parts)))].sort();
    const totals = spec.bars.map((b) => Object.values(b.parts).reduce((a, v) => a + v, 0));
    const max = Math.max(1, ...totals);
    const bw = 34, gap = 12, left = 40, top = 22, inner = 150, right = 150;
    const w = left + spec.bars.length * (bw + gap) + right, h = top + inner + 40;
    const svg = s("svg", { class: "plot", width: w, height: Math.max(h, top + cats.length * 16 + 10), role: "img" });
    svg.appendChild(s("title", {}, spec.title || "plot"));
    svg.appendChild(s("text", { x: left, y: 14, class: "ptitle" }, spec.title || ""));
    for (const t of ticks(0, max, 4)) {
      const yy = top + inner - (t / max) * inner;
      svg.appendChild(s("line", { x1: left, x2: w - right, y1: yy, y2: yy, class: "grid" }));
      svg.appendChild(s("text", { x: left - 4, y: yy + 3, "text-anchor": "end", class: "tick" }, label(t)));
    }
    spec.bars.forEach((b, i) => {
      let acc = 0;
      const bx = left + 6 + i * (bw + gap);
      cats.forEach((c, k) => {
        const v = b.parts[c] || 0;
        if (!v) return;
        const y1 = top + inner - ((acc + v) / max) * inner;
        const rect = s("rect", { x: bx, y: y1, width: bw, height: (v / max) * inner, fill: COLORS[k % COLORS.length] });
        rect.appendChild(s("title", {}, b.label + ": " + c + " " + v));
        svg.appendChild(rect);
        acc += v;
      });
      svg.appendChild(s("text", { x: bx + bw / 2, y: top + inner + 14, "text-anchor": "middle", class: "tick" }, b.label));
    });
    cats.forEach((c, k) => {
      svg.appendChild(s("rect", { x: w - right + 10, y: top + k * 16, width: 10, height: 10, fill: COLORS[k % COLORS.length] }));
      svg.appendChild(s("text", { x: w - right + 24, y: top + k * 16 + 9, class: "legend" }, c));
    });
    return svg;
  }

  X.plots = { bars, lines, stacked, COLORS };
})();
