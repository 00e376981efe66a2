// The viapoint dashboard: jobs, a job, batches, a batch, a new batch. Plain JavaScript, no build.
// It uses the same HTTP API as any client; the API key (if the service has one) is kept in
// sessionStorage and sent as X-API-Key, and event streams are read with fetch so they carry it.
"use strict";

const STATES = ["queued", "running", "succeeded", "failed", "cancelled"];
const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
const PAGE = 25;
const view = document.getElementById("view");
let cleanup = [];

// ---- talking to the service -------------------------------------------------------------
const api = {
  key: sessionStorage.getItem("viapoint-key") || "",
  headers(extra = {}) { return this.key ? { "X-API-Key": this.key, ...extra } : extra; },
  async request(method, path, body) {
    const init = { method, headers: this.headers(body ? { "Content-Type": "application/json" } : {}) };
    if (body) init.body = JSON.stringify(body);
    const response = await fetch(path, init);
    if (response.status === 401) { askForKey("This service needs its API key."); throw new ApiError(401, null); }
    const data = response.headers.get("content-type")?.includes("json") ? await response.json() : null;
    if (!response.ok) throw new ApiError(response.status, data);
    return data;
  },
  get(path) { return this.request("GET", path); },
  post(path, body) { return this.request("POST", path, body); },
  del(path) { return this.request("DELETE", path); },
  async text(path) {
    const response = await fetch(path, { headers: this.headers() });
    if (!response.ok) throw new ApiError(response.status, null);
    return response.text();
  },
  async blob(path) {
    const response = await fetch(path, { headers: this.headers() });
    if (!response.ok) throw new ApiError(response.status, null);
    return URL.createObjectURL(await response.blob());
  },
  // Server-sent events through fetch (EventSource cannot send a header); returns a stop function.
  stream(path, onEvent) {
    const control = new AbortController();
    (async () => {
      try {
        const response = await fetch(path, { headers: this.headers(), signal: control.signal });
        if (!response.ok || !response.body) return;
        const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
        let buffer = "";
        for (;;) {
          const { value, done } = await reader.read();
          if (done) return;
          buffer += value;
          let cut;
          while ((cut = buffer.indexOf("\n\n")) >= 0) {
            const block = buffer.slice(0, cut);
            buffer = buffer.slice(cut + 2);
            const name = /^event: (.*)$/m.exec(block)?.[1], data = /^data: (.*)$/m.exec(block)?.[1];
            if (name && data) onEvent(name, JSON.parse(data));
          }
        }
      } catch (error) {
        if (error.name !== "AbortError") console.warn("event stream ended:", error.message);
      }
    })();
    return () => control.abort();
  },
};

class ApiError extends Error {
  constructor(status, data) {
    super(`HTTP ${status}`);
    this.status = status;
    this.detail = data?.detail;
  }
}

function askForKey(message) {
  const form = document.getElementById("key-form");
  form.hidden = false;
  notice(message);
  document.getElementById("api-key").focus();
}

document.getElementById("key-form").addEventListener("submit", (event) => {
  event.preventDefault();
  api.key = document.getElementById("api-key").value.trim();
  sessionStorage.setItem("viapoint-key", api.key);
  notice("");
  route();
});

function notice(text) { document.getElementById("notice").textContent = text; }

// ---- small DOM helpers ----------------------------------------------------------------
function h(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else if (v !== undefined && v !== null && v !== false) node.setAttribute(k, v === true ? "" : v);
  }
  for (const child of children.flat()) if (child !== null && child !== undefined) node.append(child);
  return node;
}
const num = (v, digits = 4) => (v === null || v === undefined ? "–" : Number(v).toPrecision(digits));
const state = (s) => h("span", { class: `state state-${s}`, "data-state": s }, s);
const yesNo = (v) => (v === null || v === undefined ? "–" : v ? "yes" : "no");
function median(values) {
  const v = values.filter(Number.isFinite).sort((a, b) => a - b);
  return v.length ? (v[(v.length - 1) >> 1] + v[v.length >> 1]) / 2 : null;
}

// ---- routing --------------------------------------------------------------------------
const ROUTES = [
  [/^#\/jobs\/([0-9a-f]+)$/, (id) => jobView(id), "jobs"],
  [/^#\/batches\/([0-9a-f]+)$/, (id) => batchView(id), "batches"],
  [/^#\/batches$/, () => batchesView(), "batches"],
  [/^#\/new$/, () => newBatchView(), "new"],
  [/^#\/jobs(\?.*)?$/, (query) => jobsView(new URLSearchParams((query || "").slice(1))), "jobs"],
];

async function route() {
  cleanup.forEach((stop) => stop());
  cleanup = [];
  const hash = location.hash || "#/jobs";
  for (const [pattern, render, tab] of ROUTES) {
    const match = pattern.exec(hash);
    if (!match) continue;
    document.querySelectorAll("nav a").forEach((a) => a.toggleAttribute("aria-current", a.dataset.view === tab));
    document.querySelectorAll("nav a[aria-current]").forEach((a) => a.setAttribute("aria-current", "page"));
    try {
      await render(match[1]);
    } catch (error) {
      if (error.status !== 401) view.replaceChildren(h("p", {}, `Could not load this view: ${error.message}`));
    }
    return;
  }
  location.hash = "#/jobs";
}
window.addEventListener("hashchange", route);

// ---- Jobs -----------------------------------------------------------------------------
async function jobsView(params) {
  const offset = Number(params.get("offset") || 0);
  const filters = Object.fromEntries(["status", "scenario", "optimizer"].map((k) => [k, params.get(k) || ""]));
  const query = new URLSearchParams({ limit: PAGE, offset, order: "newest" });
  for (const [k, v] of Object.entries(filters)) if (v) query.set(k, v);
  const [page, scenarios, optimizers] = await Promise.all([
    api.get(`/jobs?${query}`), api.get("/scenarios"), api.get("/optimizers")]);
  const choose = (name, label, options) => h("div", {},
    h("label", { for: `filter-${name}` }, label),
    h("select", { id: `filter-${name}`, name, onchange: (e) => {
      const next = new URLSearchParams(params);
      next.set(name, e.target.value);
      next.delete("offset");
      location.hash = `#/jobs?${next}`;
    } }, h("option", { value: "" }, "all"), options.map((o) => h("option", { value: o, selected: o === filters[name] }, o))));
  const body = h("tbody");
  const rows = new Map();
  for (const job of page.items) {
    const row = jobRow(job);
    rows.set(job.id, row);
    body.append(row.tr);
  }
  const pager = h("div", { class: "pager" },
    h("button", { disabled: offset === 0, onclick: () => pageTo(Math.max(0, offset - PAGE)) }, "Previous"),
    h("span", {}, `${page.total ? offset + 1 : 0}–${Math.min(offset + PAGE, page.total)} of ${page.total}`),
    h("button", { disabled: offset + PAGE >= page.total, onclick: () => pageTo(offset + PAGE) }, "Next"));
  function pageTo(o) { const next = new URLSearchParams(params); next.set("offset", o); location.hash = `#/jobs?${next}`; }
  view.replaceChildren(h("h1", {}, "Jobs"),
    h("div", { class: "filters" }, choose("status", "State", STATES), choose("scenario", "Scenario",
      scenarios.map((s) => s.name)), choose("optimizer", "Optimiser", optimizers.map((o) => o.name))),
    h("div", { class: "scroll" }, h("table", { id: "jobs-table" },
      h("thead", {}, h("tr", {}, ["scenario", "variant", "optimiser", "seed", "state", "progress", "objective",
        "feasible", "wall time (s)", ""].map((c) => h("th", { scope: "col" }, c)))), body)), pager);
  // A job that ends is re-read in place, not by listing again: under a state filter it would leave the
  // page the moment it is cancelled, with its Delete button.
  follow([...rows.keys()], (event) => {
    const row = rows.get(event.id);
    if (!row) return;
    row.update(event);
    if (TERMINAL.has(event.status) && row.status !== event.status) reread(event.id);
    row.status = event.status;
  });
  async function reread(id) {
    let job;
    try { job = await api.get(`/jobs/${id}`); } catch { return; }  // deleted meanwhile: the row says so already
    const old = rows.get(id);
    if (!old || !old.tr.isConnected) return;
    const fresh = jobRow(asListed(job));
    old.tr.replaceWith(fresh.tr);
    rows.set(id, fresh);
  }
}

// GET /jobs/{id}'s job as a row of GET /jobs lists it
function asListed(job) {
  const result = job.result ?? {};
  return { ...job, variant: job.request?.label ?? job.request?.variant ?? null, seed: job.request?.seed ?? null,
           objective: result.objective ?? null, feasible: result.feasible ?? null,
           wall_time_s: result.wall_time_s ?? null, evaluations: result.evaluations ?? null };
}

function jobRow(job) {
  const stateCell = h("td", {}, jobState(job.status, job.feasible));
  const progressCell = h("td", { class: "num" }, progressText(job.progress, job.evaluations));
  const actions = h("td", {});
  const tr = h("tr", { "data-job": job.id },
    h("td", {}, h("a", { href: `#/jobs/${job.id}` }, job.scenario)), h("td", {}, job.variant ?? "–"),
    h("td", {}, job.optimizer), h("td", { class: "num" }, job.seed ?? "–"), stateCell, progressCell,
    h("td", { class: "num" }, num(job.objective)), h("td", {}, yesNo(job.feasible)),
    h("td", { class: "num" }, job.wall_time_s == null ? "–" : job.wall_time_s.toFixed(2)), actions);
  function setActions(status) {
    actions.replaceChildren(TERMINAL.has(status)
      ? h("button", { onclick: () => { if (confirm(`Delete this ${job.scenario} job and its result? This cannot be undone.`)) act("del", `/jobs/${job.id}`); },
                      "aria-label": `delete job ${job.id}`, "data-delete": job.id }, "Delete")
      : h("button", { onclick: () => act("post", `/jobs/${job.id}/cancel`), "aria-label": `cancel job ${job.id}`,
                      "data-cancel": job.id }, "Cancel"));
  }
  setActions(job.status);
  return {
    tr, status: job.status,
    update(event) {  // the verdict and the count are the listing's until the state moves on (then refreshed)
      const same = event.status === job.status;
      stateCell.replaceChildren(jobState(event.status, same ? job.feasible : null));
      progressCell.textContent = progressText(event.progress, same ? job.evaluations : null);
      setActions(event.status);
    },
  };
}

// a finished job's count is its result's; a running one's its last progress report, with its stage
function progressText(progress, evaluations) {
  const count = evaluations ?? progress?.evaluations;
  if (!count) return "–";
  return evaluations == null && progress?.stage ? `${count} evals · ${progress.stage}` : `${count} evals`;
}

// "warm start (obstacle-free), 40 % of the budget: 812 evaluations, its best 3.12"
function stageText(progress) {
  const share = `${Math.round(100 * progress.stage_share)} % of the budget`;
  const best = progress.stage_best == null ? "" : `, its best ${num(progress.stage_best)}`;
  return `stage: ${progress.stage}, ${share}: ${progress.evaluations} evaluations${best}`;
}

// "succeeded" says the run finished; a plan that breaks a limit or collides is marked so beside it
function jobState(status, feasible) {
  if (status !== "succeeded" || feasible !== false) return state(status);
  return h("span", { class: "state state-infeasible", "data-state": status, title: "the run finished; its plan is infeasible" },
    "succeeded · infeasible");
}

async function act(method, path) {
  try {
    await api[method](path);
  } catch (error) {
    notice(`${path}: ${error.detail ?? error.message}`);
  }
  if (method === "del") route();
}

function follow(ids, onJob) {
  for (let i = 0; i < ids.length; i += 200) {
    const chunk = ids.slice(i, i + 200);
    cleanup.push(api.stream(`/events?jobs=${chunk.join(",")}`, (name, data) => name === "job" && onJob(data)));
  }
}

// ---- Job ------------------------------------------------------------------------------
const METRICS = [
  ["duration (s)", "duration_s"], ["energy (J)", "energy_J"], ["f3 = ∫Σ(u·q̇)² (W²s)", "power_sq_integral"],
  ["f3 / bound ΔPE²/(nT)", "f3_over_bound"], ["T / T_toppra", "duration_over_time_optimal"],
  ["clearance (m)", "clearance_m"], ["end-effector error (m)", "ee_error_m"], ["cost (dense grid)", "dense_objective"],
];

async function jobView(id) {
  const job = await api.get(`/jobs/${id}`);
  const result = job.result;
  const live = [];
  const curve = h("div", { class: "panel", id: "convergence" });
  const draw = () => {
    const points = result?.history?.length ? result.history : live;
    curve.replaceChildren(h("h2", {}, "Convergence"), points.length ? Plots.lines([{ name: job.optimizer,
      points }], { title: "best cost against evaluations", xlabel: "evaluations", ylabel: "best cost", logy: true,
      step: true })
      : h("p", {}, "No progress yet."));
  };
  draw();
  const header = h("p", {}, `${job.scenario} · ${result?.variant ?? job.request?.variant ?? "–"} · ${job.optimizer}`
    + ` · seed ${job.request?.seed ?? 0} · `, state(job.status),
    TERMINAL.has(job.status) ? null : h("button", { id: "cancel-job", onclick: () => act("post", `/jobs/${id}/cancel`) },
      "Cancel"));
  const stage = h("p", { id: "stage" }, job.progress?.stage ? stageText(job.progress) : "");
  const parts = [h("h1", {}, `Job ${id.slice(0, 8)}`), header];
  if (!TERMINAL.has(job.status)) parts.push(stage);
  if (job.error) parts.push(h("p", {}, `Error: ${job.error}`));
  const grid = h("div", { class: "grid" }, curve);
  parts.push(grid);
  if (result) {
    const verdict = h("div", { class: "panel" }, h("h2", {}, "Verdict"),
      h("p", { class: result.feasible ? "verdict-ok" : "verdict-bad", id: "verdict" }, result.verdict.summary),
      result.verdict.reasons.length ? h("ul", {}, result.verdict.reasons.map((r) => h("li", {}, r))) : null,
      h("p", { id: "ended" }, `${job.optimizer} ended: ${result.message}`),
      (result.warnings || []).map((w) => h("p", { class: "warning" }, `Warning: ${w}`)),
      h("p", {}, downloads(id)));
    const table = h("table", {}, h("thead", {}, h("tr", {}, h("th", {}, "metric"), h("th", { class: "num" }, "initial"),
      h("th", { class: "num" }, "optimised"))), h("tbody", {}, METRICS.map(([label, key]) => h("tr", {},
      h("td", {}, label), h("td", { class: "num" }, num(result.initial_metrics[key])),
      h("td", { class: "num" }, num(result.metrics[key]))))));
    grid.append(verdict, h("div", { class: "panel" }, h("h2", {}, "Metrics"), table), jointsPanel(result));
    const figure = h("img", { alt: "workspace and joint trajectories of the plan", id: "figure" });
    const full = h("a", { target: "_blank", rel: "noopener", title: "the figure at full size" }, figure);
    grid.append(h("div", { class: "panel wide" }, h("h2", {}, "Trajectory"), full));
    const motion = h("div", { class: "panel" }, h("h2", {}, "Motion"));
    const show = h("button", { onclick: async () => {
      show.disabled = true;
      show.textContent = "Rendering…";
      const gif = h("img", { alt: "the planned motion, played in real time" });
      gif.src = await api.blob(`/jobs/${id}/animation.gif`);
      show.replaceWith(gif);
    } }, "Show the motion");
    motion.append(show);
    grid.append(motion, view3d(id));
    api.blob(`/jobs/${id}/figure.png`).then((url) => { figure.src = url; full.href = url; })
      .catch(() => { figure.alt = "no figure"; });
  }
  view.replaceChildren(...parts);
  if (!TERMINAL.has(job.status)) {
    cleanup.push(api.stream(`/jobs/${id}/events`, (name, data) => {
      if (name === "progress" && data.stage) stage.textContent = stageText(data);
      if (name === "progress" && data.best_objective != null) { live.push([data.evaluations, data.best_objective]); draw(); }
      if (name === "state" && TERMINAL.has(data.status)) route();
    }));
  }
}

// meshcat's viewer in a sandboxed frame: its scripts run, but never as this page's origin
function view3d(id) {
  const panel = h("div", { class: "panel wide", id: "view3d" }, h("h2", {}, "3-D view"));
  const open = h("button", { id: "open-3d", onclick: async () => {
    open.disabled = true;
    open.textContent = "Building…";
    try {
      const page = await api.text(`/jobs/${id}/view.html`);
      open.replaceWith(h("iframe", { sandbox: "allow-scripts", srcdoc: page, class: "view3d",
        title: "the plan in 3-D: drag to turn, scroll to zoom; Open Controls › Animations to scrub the motion" }),
      h("p", { class: "hint" }, "Drag to turn, scroll to zoom. Open Controls › Animations: play, pause, and a time "
        + "slider. Shown: the robot's collision shapes, the obstacles, the goal frame and the tool path."));
    } catch (error) {
      open.textContent = `No 3-D view: ${error.detail ?? error.message}`;
    }
  } }, "Open the 3-D view");
  panel.append(open);
  return panel;
}

function jointsPanel(result) {
  const { t, q } = result.samples;
  const series = q[0].map((_, j) => ({ name: `joint ${j + 1}`, points: t.map((time, k) => [time, q[k][j]]) }));
  return h("div", { class: "panel", id: "joints" }, h("h2", {}, "Joint trajectories"),
    Plots.lines(series, { title: "joint angles", xlabel: "t (s)", ylabel: "q (rad)" }));
}

// a download through the API (so that it carries the key), as a click handler
const saver = (path, name) => async () => {
  const url = await api.blob(path);
  h("a", { href: url, download: name }).click();
};

function downloads(id) {
  const save = saver;
  return [h("button", { onclick: save(`/jobs/${id}`, `job-${id}.json`) }, "Result JSON"), " ",
    h("button", { onclick: save(`/jobs/${id}/trajectory.csv`, `trajectory-${id}.csv`) }, "Trajectory CSV"), " ",
    h("button", { id: "export-csv", onclick: save(`/jobs/${id}/export?rate=1000&format=csv`, `trajectory-${id}-1000hz.csv`) },
      "Export 1 kHz CSV"), " ",
    h("button", { id: "export-ros", onclick: save(`/jobs/${id}/export?rate=1000&format=json`, `trajectory-${id}-1000hz.json`) },
      "Export 1 kHz ROS JSON"), " ",
    h("button", { id: "export-urdf", onclick: save(`/jobs/${id}/robot.urdf`, `robot-${id}.urdf`) }, "Robot URDF")];
}

// ---- Batches --------------------------------------------------------------------------
async function batchesView(page) {
  page = page || await api.get("/batches?limit=100");
  const rows = page.items.map((b) => {
    const total = Object.values(b.counts).reduce((a, c) => a + c, 0);
    const done = b.counts.succeeded + b.counts.failed + b.counts.cancelled;
    return h("tr", { "data-batch": b.id }, h("td", {}, h("a", { href: `#/batches/${b.id}` }, b.name || b.id.slice(0, 8))),
      h("td", {}, new Date(b.created * 1000).toLocaleString()),
      h("td", {}, h("div", { class: "bar", role: "progressbar", "aria-valuemin": 0, "aria-valuemax": total,
        "aria-valuenow": done }, h("span", { style: `width:${total ? (100 * done) / total : 0}%` }))),
      h("td", { class: "num" }, `${done} / ${total}`),
      h("td", {}, STATES.filter((s) => b.counts[s]).map((s) => `${s} ${b.counts[s]}`).join(", ")));
  });
  view.replaceChildren(h("h1", {}, "Batches"), page.items.length ? h("div", { class: "scroll" }, h("table", {},
    h("thead", {}, h("tr", {}, ["batch", "created", "progress", "done", "states"].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, rows))) : h("p", {}, "No batches yet: ", h("a", { href: "#/new" }, "submit one"), "."));
  pollBatches(page);
}

// While a batch runs, look again every 3 s and redraw only on a change (a redraw every
// time would take the keyboard focus away).
function pollBatches(page) {
  if (!page.items.some((b) => b.counts.queued + b.counts.running > 0)) return;
  const timer = setTimeout(async () => {
    if (location.hash !== "#/batches") return;
    const next = await api.get("/batches?limit=100");
    if (JSON.stringify(next) === JSON.stringify(page)) pollBatches(page);
    else batchesView(next);
  }, 3000);
  cleanup.push(() => clearTimeout(timer));
}

// COCO's ECDF, as `viapoint benchmark` draws it: targets f_best (1 + eps) per problem (scenario and
// variant), f_best the batch's best feasible cost; a job reaches a target at the first improvement
// at or below it, and only when its plan is feasible.  A batch row's history is thinned, so a hit
// may be drawn a few improvements late; the shares at the end are exact.
const EPSILONS = [1e-1, 1e-2, 1e-3, 1e-4];
function ecdfSeries(jobs) {
  const problem = (r) => `${r.scenario}/${r.variant}`;
  const best = new Map();
  for (const r of jobs.filter((j) => j.feasible)) best.set(problem(r), Math.min(best.get(problem(r)) ?? Infinity, r.objective));
  const budget = Math.max(1, ...jobs.map((r) => r.evaluations || 1));
  return [...new Set(jobs.map((r) => r.optimizer))].map((o) => {
    const mine = jobs.filter((r) => r.optimizer === o);
    const hits = mine.flatMap((r) => EPSILONS.map((eps) => {
      if (!r.feasible || !r.history?.length) return Infinity;
      const hit = r.history.find(([, c]) => c <= best.get(problem(r)) * (1 + eps));
      return hit ? hit[0] : Infinity;
    }));
    const steps = [...new Set(hits.filter(Number.isFinite))].sort((a, b) => a - b);
    const share = (x) => hits.filter((e) => e <= x).length / Math.max(hits.length, 1);
    const points = [[1, share(1)], ...steps.flatMap((x) => [[x, share(x - 1e-9)], [x, share(x)]]), [budget, share(budget)]];
    return { name: o, group: o, points };
  });
}

async function batchView(id) {
  const batch = await api.get(`/batches/${id}`);
  const rows = batch.jobs;
  const optimisers = [...new Set(rows.map((r) => r.optimizer))];
  // a problem is a (scenario, variant): costs of different problems are never pooled
  const problemOf = (r) => `${r.scenario} ${r.variant ?? "–"}`;
  const finished = rows.filter((r) => r.status === "succeeded");
  const best = {};
  for (const r of finished) best[problemOf(r)] = Math.min(best[problemOf(r)] ?? Infinity, r.objective);
  const excess = (r) => (r.objective - best[problemOf(r)]) / Math.max(Math.abs(best[problemOf(r)]), 1e-12);
  const comparison = h("table", { id: "comparison" }, h("thead", {}, h("tr", {}, ["problem",
    "optimiser", "jobs", "feasible", "median cost", "median excess over the problem's best",
    "median evaluations to 1 % of final", "≈ time to 1 % (s)", "median wall time (s)", "infeasible"].map((c) =>
    h("th", { scope: "col" }, c)))),
    h("tbody", {}, batch.comparison.map((row) => {
      const problem = `${row.scenario} ${row.variant}`;
      const mine = finished.filter((r) => r.optimizer === row.optimizer && problemOf(r) === problem);
      const toOnePercent = mine.filter((r) => r.history?.length).map((r) => {
        const final = r.history[r.history.length - 1][1];
        const hit = r.history.find(([, c]) => c <= final + 0.01 * Math.abs(final)) || r.history[r.history.length - 1];
        return (r.wall_time_s * hit[0]) / Math.max(r.evaluations, 1);
      });
      return h("tr", { "data-optimizer": row.optimizer, "data-problem": problem }, h("td", {}, problem),
        h("td", {}, row.optimizer), h("td", { class: "num" }, row.jobs),
        h("td", { class: "num" }, `${Math.round(100 * row.success_rate)} %`),
        h("td", { class: "num" }, num(row.median_objective)),
        h("td", { class: "num" }, `${(100 * row.median_excess).toFixed(2)} %`),
        h("td", { class: "num" }, row.median_evaluations_to_1pct.toFixed(0)),
        h("td", { class: "num" }, num(median(toOnePercent), 3)),
        h("td", { class: "num" }, row.median_wall_time_s.toFixed(2)),
        h("td", { class: "num" }, mine.filter((r) => r.feasible === false).length));
    })));
  const ranking = h("table", { id: "ranking" }, h("thead", {}, h("tr", {}, ["optimiser", "problems", "jobs",
    "feasible", "median excess over each problem's best", "mean rank (1 = best median cost)",
    "failed or cancelled"].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, batch.ranking.map((row) => h("tr", { "data-optimizer": row.optimizer },
      h("td", {}, row.optimizer), h("td", { class: "num" }, row.problems), h("td", { class: "num" }, row.jobs),
      h("td", { class: "num" }, `${Math.round(100 * row.success_rate)} %`),
      h("td", { class: "num" }, `${(100 * row.median_excess).toFixed(2)} %`),
      h("td", { class: "num" }, row.mean_rank.toFixed(2)),
      h("td", { class: "num" }, rows.filter((r) => r.optimizer === row.optimizer
        && (r.status === "failed" || r.status === "cancelled")).length)))));
  // one chart per problem: costs of different problems never share an axis
  const traced = finished.filter((r) => r.history?.length);
  const curves = [...new Set(traced.map(problemOf))].map((problem) => h("div", { class: "convergence",
    "data-problem": problem }, Plots.lines(traced.filter((r) => problemOf(r) === problem).map((r) => ({ name: r.id,
    group: r.optimizer, points: r.history })), { title: `${problem}: convergence`, xlabel: "evaluations",
    ylabel: "best cost", logy: true, step: true })));
  const spread = Plots.boxes(optimisers.map((o) => {
    const mine = rows.filter((r) => r.optimizer === o);
    const lost = mine.filter((r) => r.status !== "succeeded").length, bad = mine.filter((r) => r.feasible === false).length;
    return { name: o, values: mine.filter((r) => r.status === "succeeded").map((r) => 100 * excess(r)),
             note: `${bad} infeasible, ${lost} unfinished` };
  }), { title: "final cost over its problem's best", ylabel: "excess over the problem's best (%)" });
  const targets = Plots.lines(ecdfSeries(finished), { title: "ECDF: (job, target) pairs reached",
    xlabel: "evaluations", ylabel: "share reached", logx: true, step: true });
  const feasible = finished.filter((r) => r.feasible && r.duration_s != null);
  const fronts = [...new Set(feasible.map(problemOf))].map((problem) => {
    const points = feasible.filter((r) => problemOf(r) === problem).map((r) => ({ x: r.duration_s,
      y: r.power_sq_integral, group: r.optimizer }));
    return h("div", { class: "front", "data-problem": problem }, Plots.scatter(points, {
      title: `${problem}: T against f3`, xlabel: "duration T (s) of the feasible plans", ylabel: "f3 (W²s)",
      logy: true, front: Plots.nonDominated(points) }));
  });
  const jobs = h("tbody", {}, rows.map((r) => h("tr", { "data-job": r.id }, h("td", {}, h("a", { href: `#/jobs/${r.id}` },
    r.scenario)), h("td", {}, r.variant ?? "–"), h("td", {}, r.optimizer), h("td", { class: "num" }, r.seed ?? "–"),
    h("td", {}, state(r.status)), h("td", { class: "num" }, num(r.objective)), h("td", {}, yesNo(r.feasible)))));
  view.replaceChildren(h("h1", {}, `Batch ${batch.config.name}`),
    h("p", { id: "batch-status" }, `${batch.status} · ` + STATES.filter((s) => batch.counts[s]).map((s) =>
      `${s} ${batch.counts[s]}`).join(", ")),
    h("p", {}, h("button", { id: "batch-csv", onclick: saver(`/batches/${id}/jobs.csv`, `batch-${id}.csv`) },
      "Jobs as CSV")),
    h("h2", {}, "Optimisers compared, per problem"), h("div", { class: "scroll" }, comparison),
    h("h2", {}, "Over every problem"), h("p", {}, "Scale-free only: each run's excess over its problem's best, "
      + "and each optimiser's rank by median cost within each problem."), h("div", { class: "scroll" }, ranking),
    h("div", { class: "grid" }, h("div", { class: "panel", id: "batch-convergence" },
      ...(curves.length ? curves : [h("p", {}, "No finished job yet.")])),
      h("div", { class: "panel", id: "batch-boxes" }, spread), h("div", { class: "panel", id: "batch-ecdf" }, targets),
      h("div", { class: "panel", id: "batch-front" }, ...fronts)),
    h("h2", {}, "Jobs"), h("div", { class: "scroll" }, h("table", { id: "batch-jobs" }, h("thead", {}, h("tr", {},
      ["scenario", "variant", "optimiser", "seed", "state", "objective", "feasible"].map((c) => h("th", { scope: "col" }, c)))),
      jobs)));
  view.querySelectorAll("#comparison, #ranking, #batch-jobs").forEach(sortable);
  if (batch.status !== "finished") {
    let timer = null;
    follow(rows.map((r) => r.id), (event) => {
      const cell = view.querySelector(`#batch-jobs tr[data-job="${event.id}"] td:nth-child(5)`);
      if (cell) cell.replaceChildren(state(event.status));
      if (TERMINAL.has(event.status)) { clearTimeout(timer); timer = setTimeout(route, 1000); }
    });
    cleanup.push(() => clearTimeout(timer));
  }
}

// A table sorted by the column whose header is clicked (or given Enter): numbers by value, the rest
// as text; again for the other way round.  The header says which way (aria-sort).
function sortable(table) {
  const headers = [...table.querySelectorAll("thead th")];
  const value = (row, k) => {
    const text = row.children[k]?.textContent.trim() ?? "";
    const number = parseFloat(text.replace(/[ ,]/g, ""));
    return Number.isFinite(number) && /^[-+0-9.]/.test(text) ? number : text;
  };
  headers.forEach((th, k) => {
    th.tabIndex = 0;
    th.classList.add("sorts");
    const sort = () => {
      const up = th.getAttribute("aria-sort") !== "ascending";
      headers.forEach((other) => other.removeAttribute("aria-sort"));
      th.setAttribute("aria-sort", up ? "ascending" : "descending");
      const body = table.querySelector("tbody");
      const rows = [...body.children].sort((a, b) => {
        const [x, y] = [value(a, k), value(b, k)];
        const order = typeof x === "number" && typeof y === "number" ? x - y : String(x).localeCompare(String(y));
        return up ? order : -order;
      });
      body.replaceChildren(...rows);
    };
    th.addEventListener("click", sort);
    th.addEventListener("keydown", (event) => { if (event.key === "Enter") sort(); });
  });
}

// ---- New batch ------------------------------------------------------------------------
async function newBatchView() {
  const [scenarios, optimizers] = await Promise.all([api.get("/scenarios"), api.get("/optimizers")]);
  const variantNames = [...new Set(scenarios.flatMap((s) => Object.keys(s.variants)))];
  const counts = {};
  for (const o of optimizers) for (const k of Object.keys(o.options?.properties || {})) counts[k] = (counts[k] || 0) + 1;
  const shared = new Set(Object.keys(counts).filter((k) => counts[k] > optimizers.length / 2));
  // each variant named with the scenarios that have it
  const owners = Object.fromEntries(variantNames.map((v) => [v, scenarios.filter((s) => v in s.variants)
    .map((s) => s.name)]));
  const checks = (name, values, checked = [], notes = {}) => h("div", { class: "checks" }, values.map((v) =>
    h("label", {}, h("input", { type: "checkbox", name, value: v, checked: checked.includes(v) }), ` ${v}`,
      notes[v] ? h("span", { class: "muted" }, ` (${notes[v]})`) : "")));
  const error = (field) => h("div", { class: "error", id: `error-${field}`, "aria-live": "polite" });
  const form = h("form", { id: "new-batch", novalidate: true },
    h("div", { class: "field" }, h("label", { for: "batch-name" }, "Name"),
      h("input", { id: "batch-name", name: "name", value: "study", required: true }), error("name")),
    h("p", {}, "Filled in with the study's batch: both study scenarios × test1–test3 × BFGS and CMA-ES, three seeds, "
      + "the default budgets."),
    h("fieldset", {}, h("legend", {}, "Scenarios"), checks("scenarios", scenarios.map((s) => s.name),
      ["paper-two-link", "paper-elbow"]), error("scenarios")),
    h("fieldset", {}, h("legend", {}, "Variants"), h("p", { class: "muted" }, "Each runs on the ticked "
      + "scenarios that have it (in brackets); weights of your own run on every ticked scenario."),
      checks("variants", variantNames, ["test1", "test2", "test3"],
        Object.fromEntries(variantNames.map((v) => [v, owners[v].join(", ")]))),
      h("div", { class: "field" }, h("label", { for: "custom-weights" },
        "Or weights of your own (a list sweeps it: power=0.1|1|10)"),
        h("input", { id: "custom-weights", name: "weights", size: 50, placeholder: "obstacle=1, time=1, power=1, position=1" }),
        h("label", { for: "custom-via" }, "via points of these weights (a variant above has its own)"),
        h("input", { id: "custom-via", name: "via_points", type: "number", min: 0, max: 20, value: 1 })),
      error("variants")),
    h("fieldset", {}, h("legend", {}, "Optimisers"), optimizers.map((o) => h("div", { class: "field" },
      h("label", {}, h("input", { type: "checkbox", name: "optimizers", value: o.name, checked: o.default || ["bfgs", "cmaes"].includes(o.name) }),
        ` ${o.name}`), h("input", { name: `options-${o.name}`, "aria-label": `${o.name} options (JSON)`,
        placeholder: optionsHint(o.options, shared), size: 40 }))),
      h("div", { class: "field" }, h("label", {}, h("input", { type: "checkbox", id: "ng-pick" }), " ng:"),
        h("input", { id: "ng-name", "aria-label": "Nevergrad optimiser name", placeholder: "TwoPointsDE", size: 16 }),
        h("input", { name: "options-ng", "aria-label": "Nevergrad options (JSON)", size: 24,
          placeholder: 'options as JSON, e.g. {"batch": 16, "sigma": 0.2}' }),
        h("span", { class: "muted" }, " any optimiser of Nevergrad's registry, by name (needs viapoint[nevergrad])")),
      error("optimizers")),
    h("div", { class: "filters" },
      h("div", { class: "field" }, h("label", { for: "batch-seeds" }, "Seeds"),
        h("input", { id: "batch-seeds", name: "seeds", type: "number", min: 1, max: 100, value: 3 }), error("seeds")),
      h("div", { class: "field" }, h("label", { for: "batch-budget" }, "Budget (evaluations per job; empty: each "
        + "optimiser's default)"),
        h("input", { id: "batch-budget", name: "budget", type: "number", min: 1, placeholder: "default" }),
        error("budget"))),
    error("form"),
    h("button", { type: "submit", class: "primary" }, "Submit batch"));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    form.querySelectorAll(".error").forEach((e) => { e.textContent = ""; });
    let config;
    try { config = formConfig(form, optimizers, owners); } catch (problem) { showError(problem.field, problem.message); return; }
    try {
      const batch = await api.post("/batches", config);
      location.hash = `#/batches/${batch.id}`;
    } catch (failure) {
      const detail = Array.isArray(failure.detail) ? failure.detail[0] : { loc: [], msg: failure.detail ?? failure.message };
      const loc = (detail.loc || []).filter((p) => p !== "body");
      const said = String(detail.msg || "");
      const named = /field '([a-z_]+)/.exec(said)?.[1];
      showError(loc[0] || named || "form", said);
    }
  });
  function showError(field, message) {
    const target = form.querySelector(`#error-${field}`) || form.querySelector("#error-form");
    target.textContent = message;
    const input = form.querySelector(`[name="${field}"]`);
    if (input) { input.setAttribute("aria-invalid", "true"); input.focus(); }
  }
  view.replaceChildren(h("h1", {}, "New batch"), h("p", {}, "Every scenario × its variants × optimiser × seed is one job; "
    + "the server checks the batch with the same rules as a sweep config."), form);
}

class FormProblem extends Error { constructor(field, message) { super(message); this.field = field; } }

// An optimiser's options placeholder from its own schema: two of its own options (not those most
// optimisers share) at their defaults.
function optionsHint(schema, shared = new Set()) {
  const shown = Object.entries(schema?.properties || {}).filter(([k, p]) => !shared.has(k)
    && ["number", "boolean", "string"].includes(typeof p.default)).slice(0, 2);
  if (!shown.length) return "no options";
  return `options as JSON, e.g. ${JSON.stringify(Object.fromEntries(shown.map(([k, p]) => [k, p.default])))}`;
}

function formConfig(form, optimizers, owners = {}) {
  const picked = (name) => [...form.querySelectorAll(`input[name="${name}"]:checked`)].map((i) => i.value);
  const scenariosPicked = picked("scenarios");
  // a variant runs on the ticked scenarios that have it (a batch may mix scenarios whose variants differ)
  const variants = [];
  for (const name of picked("variants")) {
    const on = scenariosPicked.filter((s) => !owners[name] || owners[name].includes(s));
    if (scenariosPicked.length && !on.length) {
      throw new FormProblem("variants", `variant ${name}: none of the ticked scenarios has it (${owners[name].join(", ")} `
        + "do)");
    }
    variants.push(on.length === scenariosPicked.length ? { name } : { name, scenarios: on });
  }
  const text = form.querySelector("#custom-weights").value.trim();
  if (text) {
    const weights = {};
    for (const part of text.split(",").map((p) => p.trim()).filter(Boolean)) {
      const [key, value] = part.split("=").map((p) => p.trim());
      const values = (value ?? "").split("|").map(Number);
      if (!key || values.some((v) => !Number.isFinite(v))) throw new FormProblem("variants", `weights: cannot read ${JSON.stringify(part)}`);
      weights[key] = values.length > 1 ? values : values[0];
    }
    variants.push({ name: "custom", weights, via_points: Number(form.querySelector("#custom-via").value) });
  }
  const idle = scenariosPicked.filter((s) => !variants.some((v) => !v.scenarios || v.scenarios.includes(s)));
  if (idle.length) {
    throw new FormProblem("variants", `${idle.join(", ")}: none of the ticked variants is one of its own; tick one it `
      + "has, or give weights of your own");
  }
  const nevergrad = form.querySelector("#ng-name").value.trim();
  if (form.querySelector("#ng-pick").checked && !nevergrad) {
    throw new FormProblem("optimizers", "ng: name a Nevergrad optimiser, e.g. TwoPointsDE");
  }
  const names = [...picked("optimizers"), ...(form.querySelector("#ng-pick").checked ? [`ng:${nevergrad}`] : [])];
  const chosen = names.map((name) => {
    const raw = form.querySelector(`[name="options-${name.startsWith("ng:") ? "ng" : name}"]`).value.trim();
    let options = {};
    if (raw) {
      try { options = JSON.parse(raw); } catch { throw new FormProblem("optimizers", `${name} options: not JSON`); }
    }
    return { name, options };
  });
  const budget = form.querySelector("#batch-budget").value.trim();
  return { name: form.querySelector("#batch-name").value.trim(), scenarios: picked("scenarios"), variants,
           optimizers: chosen, seeds: Number(form.querySelector("#batch-seeds").value),
           ...(budget === "" ? {} : { budget: Number(budget) }) };
}

// ---- start ----------------------------------------------------------------------------
(async () => {
  try {
    const health = await (await fetch("/health")).json();
    if (health.api_key_required) document.getElementById("key-form").hidden = false;
    if (health.api_key_required && !api.key) { askForKey("This service needs its API key."); return; }
  } catch { notice("The service does not answer /health."); }
  route();
})();
