// Small SVG plots for the dashboard: lines (log y optional), box plots and scatter with a front.
// No plotting library: what the pages draw needs about this much code, and nothing is fetched.
"use strict";

const Plots = (() => {
  const NS = "http://www.w3.org/2000/svg";
  const COLOURS = ["#2456a6", "#c2541b", "#1b7a3a", "#8a3ea8", "#b3261e", "#0f7c8c", "#6b6b00", "#555"];
  // user units near the pixels of a card a third of the page wide: 15-unit text reads at 11-13 px
  const W = 460, H = 300, M = { left: 70, right: 14, top: 16, bottom: 44 };
  const TITLE = 26, LEGEND_ROW = 19;

  function el(name, attrs = {}, text) {
    const node = document.createElementNS(NS, name);
    for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
    if (text !== undefined) node.textContent = text;
    return node;
  }

  function scale(lo, hi, a, b, log) {
    const f = log ? Math.log10 : (v) => v;
    const l = f(lo), h = f(hi) === l ? f(hi) + 1 : f(hi);
    return (v) => a + ((f(v) - l) / (h - l)) * (b - a);
  }

  function ticks(lo, hi, log) {
    if (log) {
      // decades; within less than a few of them also 2 and 5 of each; within less than one, even steps
      const inside = (list) => list.filter((t) => t >= lo / 1.0001 && t <= hi * 1.0001);
      const decades = [];
      for (let e = Math.floor(Math.log10(lo)); e <= Math.ceil(Math.log10(hi)); e++) decades.push(10 ** e);
      let out = inside(decades);
      if (out.length < 3) out = inside(decades.flatMap((d) => [d, 2 * d, 5 * d]));
      if (out.length < 2) return ticks(lo, hi, false).filter((t) => t > 0);
      return out.length > 8 ? out.filter((_, i) => i % Math.ceil(out.length / 8) === 0) : out;
    }
    const step = niceStep((hi - lo) / 5 || 1);
    const out = [];
    for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) out.push(t);
    return out;
  }

  function niceStep(raw) {
    const p = 10 ** Math.floor(Math.log10(raw));
    return [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw);
  }

  function fmt(v, step) {
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(0);
    const decimals = step ? Math.max(0, -Math.floor(Math.log10(step) + 1e-9)) : 2;
    return String(+v.toFixed(Math.min(decimals, 6)));
  }

  function stepOf(list) { return list.length > 1 ? list[1] - list[0] : 0; }

  // The plot's frame: its title drawn on top, the legend's names in rows under it (outside the
  // data), then the axes; returns the svg and the x and y maps.
  function frame(title, xlabel, ylabel, xr, yr, logx, logy, xticks = true, names = [], below = 0) {
    const rows = legendRows(names);
    const top = M.top + (title ? TITLE : 0) + rows.length * LEGEND_ROW;
    const svg = el("svg", { viewBox: `0 0 ${W} ${H + top - M.top + below}`, class: "plot", role: "img",
                            "aria-label": title });
    svg.appendChild(el("title", {}, title));
    if (title) svg.appendChild(el("text", { x: W / 2, y: M.top + 4, "text-anchor": "middle", class: "plot-title" }, title));
    rows.forEach((row, r) => row.forEach(({ name, left, colour }) => {
      const y = M.top + (title ? TITLE : 0) + r * LEGEND_ROW;
      svg.appendChild(el("rect", { x: left, y: y - 9, width: 10, height: 10, fill: colour }));
      svg.appendChild(el("text", { x: left + 14, y, class: "legend" }, name));
    }));
    const bottom = H + top - M.top - M.bottom;
    const x = scale(xr[0], xr[1], M.left, W - M.right, logx), y = scale(yr[0], yr[1], bottom, top, logy);
    const axes = el("g");
    axes.appendChild(el("rect", { x: M.left, y: top, width: W - M.left - M.right, height: bottom - top,
                                  fill: "none", stroke: "#d8dce4" }));
    const xs = xticks ? ticks(xr[0], xr[1], logx) : [], ys = ticks(yr[0], yr[1], logy);
    for (const t of xs) {
      axes.appendChild(el("line", { x1: x(t), x2: x(t), y1: bottom, y2: bottom + 4, stroke: "#888" }));
      axes.appendChild(el("text", { x: x(t), y: bottom + 18, "text-anchor": "middle" },
                          fmt(t, logx ? t : stepOf(xs))));
    }
    for (const t of ys) {
      axes.appendChild(el("line", { x1: M.left - 4, x2: W - M.right, y1: y(t), y2: y(t), stroke: "#eef0f4" }));
      axes.appendChild(el("text", { x: M.left - 6, y: y(t) + 4, "text-anchor": "end" }, fmt(t, logy ? t : stepOf(ys))));
    }
    axes.appendChild(el("text", { x: (M.left + W - M.right) / 2, y: bottom + 38, "text-anchor": "middle" }, xlabel));
    axes.appendChild(el("text", { x: 14, y: (top + bottom) / 2, "text-anchor": "middle",
                                  transform: `rotate(-90 14 ${(top + bottom) / 2})` }, ylabel));
    svg.appendChild(axes);
    return { svg, x, y, bottom };
  }

  // The legend's entries placed in rows across the width (about 8.5 units a character).
  function legendRows(names) {
    const rows = [];
    let row = [], left = M.left;
    names.forEach((name, i) => {
      const width = 26 + 8.5 * String(name).length;
      if (row.length && left + width > W - M.right) { rows.push(row); row = []; left = M.left; }
      row.push({ name, left, colour: COLOURS[i % COLOURS.length] });
      left += width;
    });
    if (row.length) rows.push(row);
    return rows;
  }

  function range(values, log) {
    const v = values.filter((a) => Number.isFinite(a) && (!log || a > 0));
    if (!v.length) return log ? [1, 10] : [0, 1];
    let lo = Math.min(...v), hi = Math.max(...v);
    if (lo === hi) { lo = log ? lo / 2 : lo - 1; hi = log ? hi * 2 : hi + 1; }
    if (log) return [lo / (hi / lo) ** 0.05, hi * (hi / lo) ** 0.05];  // 5 % room at both ends
    return [lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo)];
  }

  // series: [{name, points: [[x, y], ...], group}] drawn as polylines; colour by group.
  // step: a best-so-far history, constant until its next improvement (drawn as a staircase).
  function lines(series, { title, xlabel, ylabel, logx = false, logy = false, step = false } = {}) {
    const all = series.flatMap((s) => s.points);
    const groups = [...new Set(series.map((s) => s.group ?? s.name))];
    const f = frame(title, xlabel, ylabel, range(all.map((p) => p[0]), logx), range(all.map((p) => p[1]), logy),
                    logx, logy, true, groups);
    for (const s of series) {
      let pts = s.points.filter((p) => Number.isFinite(p[1]) && (!logy || p[1] > 0));
      if (!pts.length) continue;
      if (step) pts = pts.flatMap((p, i) => (i ? [[p[0], pts[i - 1][1]], p] : [p]));
      const colour = COLOURS[groups.indexOf(s.group ?? s.name) % COLOURS.length];
      const line = el("polyline", { points: pts.map((p) => `${f.x(p[0])},${f.y(p[1])}`).join(" "),
                                    fill: "none", stroke: colour, "stroke-width": 1.5, "data-series": s.name });
      line.appendChild(el("title", {}, `${s.name}: last ${fmt(pts[pts.length - 1][1])} at ${fmt(pts[pts.length - 1][0])}`));
      f.svg.appendChild(line);
    }
    return f.svg;
  }

  function quantile(sorted, q) {
    const i = (sorted.length - 1) * q, lo = Math.floor(i), hi = Math.ceil(i);
    return sorted[lo] + (sorted[hi] - sorted[lo]) * (i - lo);
  }

  // boxes: [{name, values: [...], note}] — median, quartiles, whiskers to min/max; note under the box.
  function boxes(items, { title, ylabel, logy = false } = {}) {
    const values = items.flatMap((b) => b.values);
    const f = frame(title, "", ylabel, [0, items.length], range(values, logy), false, logy, false, [], 14);
    const width = (W - M.left - M.right) / Math.max(items.length, 1);
    items.forEach((b, i) => {
      const cx = M.left + width * (i + 0.5), half = Math.min(width * 0.3, 40);
      const colour = COLOURS[i % COLOURS.length];
      f.svg.appendChild(el("text", { x: cx, y: f.bottom + 18, "text-anchor": "middle" }, b.name));
      // the note's parts (", "-separated) one under another: a narrow box has room for one
      (b.note || "").split(", ").forEach((part, k) => f.svg.appendChild(el("text", { x: cx, y: f.bottom + 34 + 14 * k,
        "text-anchor": "middle", class: "note" }, part)));
      const v = b.values.filter((a) => Number.isFinite(a) && (!logy || a > 0)).sort((p, q) => p - q);
      if (!v.length) return;
      const [q1, med, q3] = [0.25, 0.5, 0.75].map((q) => quantile(v, q));
      const g = el("g", { "data-box": b.name });
      g.appendChild(el("title", {}, `${b.name}: median ${fmt(med)}, quartiles ${fmt(q1)}–${fmt(q3)}, `
        + `range ${fmt(v[0])}–${fmt(v[v.length - 1])} (${v.length} runs)`));
      g.appendChild(el("line", { x1: cx, x2: cx, y1: f.y(v[0]), y2: f.y(v[v.length - 1]), stroke: colour }));
      g.appendChild(el("rect", { x: cx - half, width: 2 * half, y: f.y(q3), height: Math.max(f.y(q1) - f.y(q3), 1),
                                 fill: "#fff", stroke: colour, "stroke-width": 1.5 }));
      g.appendChild(el("line", { x1: cx - half, x2: cx + half, y1: f.y(med), y2: f.y(med), stroke: colour,
                                 "stroke-width": 2.5 }));
      for (const a of v) g.appendChild(el("circle", { cx: cx + half + 6, cy: f.y(a), r: 2, fill: colour }));
      f.svg.appendChild(g);
    });
    return f.svg;
  }

  // points: [{x, y, group}], front: indices of the non-dominated points (drawn as a line).
  function scatter(points, { title, xlabel, ylabel, logy = false, front = [] } = {}) {
    const groups = [...new Set(points.map((p) => p.group))];
    const f = frame(title, xlabel, ylabel, range(points.map((p) => p.x), false), range(points.map((p) => p.y), logy),
                    false, logy, true, groups);
    if (front.length > 1) {
      const line = front.map((i) => points[i]).sort((a, b) => a.x - b.x);
      f.svg.appendChild(el("polyline", { points: line.map((p) => `${f.x(p.x)},${f.y(p.y)}`).join(" "),
                                         fill: "none", stroke: "#1d2330", "stroke-width": 1, "data-front": "1" }));
    }
    for (const p of points) {  // each point's values on hover
      const dot = el("circle", { cx: f.x(p.x), cy: f.y(p.y), r: 4, "fill-opacity": 0.8,
                                 fill: COLOURS[groups.indexOf(p.group) % COLOURS.length] });
      dot.appendChild(el("title", {}, `${p.group}: ${xlabel.split(" ")[0]} ${fmt(p.x)}, ${ylabel.split(" ")[0]} ${fmt(p.y)}`));
      f.svg.appendChild(dot);
    }
    return f.svg;
  }

  // Indices of the points not dominated in (x, y), both minimised.
  function nonDominated(points) {
    return points.map((p, i) => i).filter((i) => !points.some((q, j) => j !== i && q.x <= points[i].x &&
      q.y <= points[i].y && (q.x < points[i].x || q.y < points[i].y)));
  }

  return { lines, boxes, scatter, nonDominated, COLOURS };
})();
