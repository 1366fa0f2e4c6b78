/* stewart-gym results site: the board page's table, charts and drill-down, drawn from
 * window.BOARD (the board's leaderboard.json, verbatim) with Plotly. No server, no network. */
(function () {
  "use strict";
  const B = window.BOARD;
  if (!B) return; // the index and tune pages have no board

  const $ = (sel) => document.querySelector(sel);
  const fmt = (v, d) => (v === null || v === undefined || !isFinite(v) ? "-" : Number(v).toFixed(d));
  const esc = (s) => String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
  const entries = B.entries.slice();
  const missions = B.missions.map((m) => m.name);
  const groups = [...new Set(entries.flatMap((e) => Object.keys(e.groups || {})))];
  const hasSag = entries.some((e) => e.static_sag !== undefined && e.static_sag !== null);
  const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
                   "#393b79", "#ad494a", "#8ca252", "#bd9e39", "#7b4173", "#3182bd", "#e6550d", "#31a354", "#756bb1", "#636363"];
  const colour = {};
  entries.map((e) => e.entry).sort().forEach((n, i) => (colour[n] = PALETTE[i % PALETTE.length]));

  // ------------------------------------------------------------------ the board table
  const constrained = !!(B.protocol && B.protocol.constraint);
  const cols = [
    { key: "rank", label: "rank", get: (e) => e.rank, d: 0 },
    { key: "entry", label: "entry", get: (e) => e.entry, text: true },
    { key: "kind", label: "kind", get: (e) => e.kind, text: true },
    { key: "returns", label: "returns", get: (e) => e.returns, text: true },
    { key: "budget", label: "budget", get: (e) => e.budget, d: 0 },
    { key: "episodes", label: "episodes", get: (e) => e.episodes_used, d: 0 },
    { key: "heldout", label: constrained ? "held-out IQM, constrained [95 % CI]" : "held-out IQM [95 % CI]", get: (e) => e.heldout_normalised.iqm.value,
      ci: (e) => e.heldout_normalised.iqm, d: 3 },
  ];
  if (constrained) {  // the margin requirements: each entry's feasible share and its score with every run as it is
    cols.push({ key: "feasible", label: "feasible (%)", get: (e) => (e.feasible_share === undefined || e.feasible_share === null ? null : 100 * e.feasible_share), d: 0 });
    cols.push({ key: "unconstrained", label: "held-out IQM, unconstrained [95 % CI]", get: (e) => e.heldout_normalised_unconstrained.iqm.value,
                ci: (e) => e.heldout_normalised_unconstrained.iqm, d: 3 });
    cols.push({ key: "disk", label: "disk margin (median)", get: (e) => (e.certified ? e.certified.disk_margin : null), d: 3 });
  }
  cols.push(
    { key: "training", label: "training-task cost [95 % CI]", get: (e) => e.training_cost.iqm.value, ci: (e) => e.training_cost.iqm, d: 4 },
  );
  groups.forEach((g) => cols.push({ key: "group:" + g, label: g, get: (e) => (e.groups && e.groups[g] ? e.groups[g].value : null),
                                     ci: (e) => (e.groups ? e.groups[g] : null), d: 3 }));
  if (hasSag) cols.push({ key: "sag", label: "static sag", get: (e) => e.static_sag, d: 4 });
  cols.push({ key: "failures", label: "failures", get: (e) => e.failures, d: 0 });
  cols.push({ key: "wall", label: "wall (s)", get: (e) => e.wall_time_s, d: 1 });

  // one shared log scale per CI column, so the bars of a column compare
  const span = {};
  cols.filter((c) => c.ci).forEach((c) => {
    const v = entries.map(c.ci).filter((x) => x).flatMap((x) => [x.ci_low, x.ci_high]).filter((x) => x > 0);
    span[c.key] = [Math.log(Math.min(...v)), Math.log(Math.max(...v))];
  });
  function ciBar(c, ci) {
    if (!ci || !(ci.ci_low > 0)) return "";
    const [a, b] = span[c.key];
    const w = 90, x = (v) => 4 + (w - 8) * (b > a ? (Math.log(v) - a) / (b - a) : 0.5);
    return `<svg class="ci" width="${w}" height="12" role="img" aria-label="95 % CI"><line x1="${x(ci.ci_low)}" x2="${x(ci.ci_high)}" y1="6" y2="6"/>` +
           `<circle cx="${x(ci.value)}" cy="6" r="3"/></svg>`;
  }
  const table = $("#board");
  const thead = table.querySelector("thead"), tbody = table.querySelector("tbody");
  thead.innerHTML = "<tr>" + cols.map((c) => `<th data-key="${esc(c.key)}" class="${c.text ? "" : "num"}" tabindex="0">${esc(c.label)}</th>`).join("") + "</tr>";
  function row(e) {
    return `<tr data-entry="${esc(e.entry)}">` + cols.map((c) => {
      const v = c.get(e);
      if (c.text) return `<td data-key="${esc(c.key)}">${c.key === "entry" ? `<span class="swatch" style="background:${colour[e.entry]}"></span>` : ""}${esc(v)}</td>`;
      const ci = c.ci ? c.ci(e) : null;
      const txt = ci ? `${fmt(ci.value, c.d)} [${fmt(ci.ci_low, c.d)}, ${fmt(ci.ci_high, c.d)}]` : fmt(v, c.d);
      const data = v === null || v === undefined ? "" : ` data-value="${v}"` + (ci ? ` data-ci-low="${ci.ci_low}" data-ci-high="${ci.ci_high}"` : "");
      return `<td class="num" data-key="${esc(c.key)}"${data}>${ci ? ciBar(c, ci) : ""}<span>${txt}</span></td>`;
    }).join("") + "</tr>";
  }
  let sortKey = "rank", sortDir = 1;
  function render() {
    const c = cols.find((x) => x.key === sortKey);
    const rows = entries.slice().sort((p, q) => {
      const a = c.get(p), b = c.get(q);
      if (a === b) return p.rank - q.rank;
      if (a === null || a === undefined) return 1;
      if (b === null || b === undefined) return -1;
      return (c.text ? String(a).localeCompare(String(b)) : a - b) * sortDir;
    });
    tbody.innerHTML = rows.map(row).join("");
    thead.querySelectorAll("th").forEach((th) => th.setAttribute("aria-sort", th.dataset.key === sortKey ? (sortDir > 0 ? "ascending" : "descending") : "none"));
    tbody.querySelectorAll("tr").forEach((tr) => tr.addEventListener("click", () => drill(tr.dataset.entry)));
  }
  thead.addEventListener("click", (ev) => {
    const th = ev.target.closest("th");
    if (!th) return;
    sortDir = th.dataset.key === sortKey ? -sortDir : 1;
    sortKey = th.dataset.key;
    render();
  });
  render();

  // ------------------------------------------------------------------ the entries the charts show
  const learners = entries.filter((e) => e.kind === "learner");
  const picked = new Set(learners.slice(0, 6).map((e) => e.entry));
  const box = $("#entries");
  box.innerHTML = entries.map((e) => `<label><input type="checkbox" value="${esc(e.entry)}"${picked.has(e.entry) ? " checked" : ""}>` +
    `<span class="swatch" style="background:${colour[e.entry]}"></span>${esc(e.entry)}</label>`).join("");
  box.addEventListener("change", (ev) => {
    if (ev.target.checked) picked.add(ev.target.value); else picked.delete(ev.target.value);
    charts();
  });

  const layout = (title, x, y, extra) => Object.assign({ title: { text: title, font: { size: 14 } }, margin: { l: 60, r: 10, t: 36, b: 48 },
    xaxis: Object.assign({ title: { text: x } }, extra && extra.xaxis), yaxis: Object.assign({ title: { text: y } }, extra && extra.yaxis),
    legend: { font: { size: 10 } }, hovermode: "closest" }, extra && extra.rest);
  const cfg = { displaylogo: false, responsive: true, displayModeBar: false };
  const sel = (f) => entries.filter((e) => picked.has(e.entry) && f(e));

  function charts() {
    // sample efficiency: the IQM of the best training cost so far, with its 95 % band
    const curve = [];
    sel((e) => e.curve).forEach((e) => {
      const c = e.curve, col = colour[e.entry];
      curve.push({ x: c.episodes, y: c.ci_high, mode: "lines", line: { width: 0 }, hoverinfo: "skip", showlegend: false, legendgroup: e.entry });
      curve.push({ x: c.episodes, y: c.ci_low, mode: "lines", line: { width: 0 }, fill: "tonexty", fillcolor: col + "33", hoverinfo: "skip",
                   showlegend: false, legendgroup: e.entry });
      curve.push({ x: c.episodes, y: c.iqm, mode: "lines+markers", name: e.entry, line: { color: col }, marker: { size: 4 }, legendgroup: e.entry,
                   hovertemplate: `${esc(e.entry)}: %{y:.4f} after %{x} episodes<extra></extra>` });
    });
    Plotly.react("chart-curves", curve, layout("Sample efficiency (training task)", "episodes", "best training cost, IQM over runs", { yaxis: { type: "log" } }), cfg);
    // anytime held-out scores
    const any = sel((e) => e.anytime && Object.keys(e.anytime).length).map((e) => {
      const k = Object.keys(e.anytime).map(Number).sort((a, b) => a - b), v = k.map((m) => e.anytime[String(m)]);
      return { x: k, y: v.map((a) => a.value), name: e.entry, mode: "lines+markers", line: { color: colour[e.entry] },
               error_y: { type: "data", symmetric: false, array: v.map((a) => a.ci_high - a.value), arrayminus: v.map((a) => a.value - a.ci_low) },
               hovertemplate: `${esc(e.entry)}: held-out IQM %{y:.3f} at %{x} episodes<extra></extra>` };
    });
    Plotly.react("chart-anytime", any, layout("Anytime: held-out IQM at each budget", "episodes", "held-out IQM (normalised)", { xaxis: { type: "log" } }), cfg);
    // fixed target: ERT per target and the runtime ECDF
    const ft = B.fixed_target || { entries: {}, targets: [], ecdf_episodes: [] };
    const ert = sel((e) => ft.entries[e.entry]).map((e) => ({
      x: ft.targets, y: ft.entries[e.entry].ert.map((v) => (v === null ? NaN : v)), name: e.entry, mode: "lines+markers", line: { color: colour[e.entry] },
      hovertemplate: `${esc(e.entry)}: ERT %{y:.0f} episodes to cost <= %{x:.4f}<extra></extra>` }));
    Plotly.react("chart-ert", ert, layout("Fixed target: expected running time", "target training cost (easy to hard)", "ERT (episodes)",
      { xaxis: { type: "log", autorange: "reversed" }, yaxis: { type: "log" } }), cfg);
    const ecdf = sel((e) => ft.entries[e.entry]).map((e) => ({
      x: ft.ecdf_episodes, y: ft.entries[e.entry].ecdf, name: e.entry, mode: "lines", line: { color: colour[e.entry], shape: "hv" },
      hovertemplate: `${esc(e.entry)}: %{y:.2f} of (run, target) pairs within %{x} episodes<extra></extra>` }));
    Plotly.react("chart-ecdf", ecdf, layout("Runtime ECDF over all (run, target) pairs", "episodes", "fraction reached", { xaxis: { type: "log" }, yaxis: { range: [0, 1.02] } }), cfg);
  }
  charts();

  // ------------------------------------------------------------------ per-mission heat map
  const order = entries.slice().sort((a, b) => a.rank - b.rank);
  const z = order.map((e) => missions.map((n) => Math.log10(e.per_mission[n].normalised_cost)));
  const text = order.map((e) => missions.map((n) => `${e.entry}<br>${n}<br>normalised ${fmt(e.per_mission[n].normalised_cost, 3)}, cost ${fmt(e.per_mission[n].cost, 4)}`));
  Plotly.newPlot("chart-heatmap", [{ type: "heatmap", z: z, x: missions, y: order.map((e) => e.entry), text: text, hoverinfo: "text",
    colorscale: "RdBu", zmid: 0, colorbar: { title: { text: "log10 normalised" } } }],
    layout("Median normalised cost per mission (1 = the reference entry)", "", "", { rest: { margin: { l: 110, r: 10, t: 36, b: 170 } },
      yaxis: { autorange: "reversed" }, xaxis: { tickangle: 40, tickfont: { size: 9 } } }), cfg);

  // ------------------------------------------------------------------ runs: one point per run, hover and click for the run
  function trimMean(v) { // scipy.stats.trim_mean(v, 0.25)
    const s = v.slice().sort((a, b) => a - b), k = Math.floor(0.25 * s.length), m = s.slice(k, s.length - k);
    return m.reduce((a, b) => a + b, 0) / m.length;
  }
  const training = missions[0];
  const runs = {};
  B.runs.forEach((r) => {
    const key = r.entry + "\u0000" + r.seed;
    (runs[key] = runs[key] || { entry: r.entry, seed: r.seed, rows: [] }).rows.push(r);
  });
  const perRun = Object.values(runs).map((u) => Object.assign(u, { heldout: trimMean(u.rows.filter((r) => r.mission !== training).map((r) => r.normalised_cost)) }));
  const strip = order.map((e) => {
    const rs = perRun.filter((u) => u.entry === e.entry);
    return { type: "scatter", mode: "markers", name: e.entry, x: rs.map(() => e.entry), y: rs.map((u) => u.heldout), customdata: rs.map((u) => [u.entry, u.seed]),
             marker: { color: colour[e.entry], size: 7, opacity: 0.8 }, showlegend: false,
             text: rs.map((u) => `${u.entry} seed ${u.seed}<br>held-out IQM ${fmt(u.heldout, 3)}<br>${u.rows[0].episodes_used} episodes, ${fmt(u.rows[0].wall_time_s, 1)} s` +
                   (u.rows[0].kp ? `<br>Kp ${fmt(Math.min(...u.rows[0].kp), 0)}-${fmt(Math.max(...u.rows[0].kp), 0)} N/m` : "")), hoverinfo: "text" };
  });
  Plotly.newPlot("chart-runs", strip, layout("Every run's held-out IQM (hover for the run, click for its gains)", "", "held-out IQM (normalised)",
    { yaxis: { type: "log" }, xaxis: { tickangle: 30 } }), cfg);
  document.getElementById("chart-runs").on("plotly_click", (ev) => { const p = ev.points[0]; drill(p.customdata[0], p.customdata[1]); });

  // ------------------------------------------------------------------ cost against robustness (a board with a Pareto view)
  const PV = B.pareto;
  if (PV && document.getElementById("chart-pareto")) {
    const traces = order.map((e) => {
      const ps = PV.runs.filter((p) => p.entry === e.entry);
      const fixed = e.kind === "fixed";
      return { type: "scatter", mode: "markers", name: e.entry, x: ps.map((p) => p.disk_margin), y: ps.map((p) => p.heldout),
               customdata: ps.map((p) => [p.entry, p.seed]),
               marker: { color: ps.map((p) => (p.passes ? colour[e.entry] : "rgba(0,0,0,0)")), line: { color: colour[e.entry], width: 1.5 },
                         size: fixed ? 13 : 8, symbol: fixed ? "star" : "circle" },
               text: ps.map((p) => `${esc(p.entry)} seed ${p.seed}<br>disk margin ${fmt(p.disk_margin, 3)}<br>held-out ${fmt(p.heldout, 3)}<br>` +
                                   (p.passes ? "meets the requirements" : "fails the requirements (hollow)")), hoverinfo: "text" };
    });
    [["nsga2", `NSGA-II front (${PV.search.budget} episodes)`, "#333", "diamond"],
     ["epsilon", `CMA-ES s.t. disk margin >= eps (${PV.search.epsilon_episodes} episodes)`, "#7b4173", "square"]].forEach(([m, name, c, sym]) => {
      const fr = PV.front.filter((p) => (p.method || "nsga2") === m).sort((a, b) => a.disk_margin - b.disk_margin);
      if (!fr.length) return;
      traces.push({ type: "scatter", mode: "lines+markers", name: name, x: fr.map((p) => p.disk_margin), y: fr.map((p) => p.heldout),
                    line: { color: c, width: 2 }, marker: { symbol: sym, size: 7, color: c },
                    text: fr.map((p) => `${m === "epsilon" ? "CMA-ES, eps " + p.level : "NSGA-II"}: disk margin ${fmt(p.disk_margin, 3)}<br>held-out ${fmt(p.heldout, 3)}` +
                                        `<br>training cost ${fmt(p.training_cost, 4)}` + (p.passes ? "" : "<br>fails the requirements")), hoverinfo: "text" });
    });
    const lim = constrained ? B.protocol.constraint.requirements.disk_margin_min : undefined;
    const extra = { yaxis: { type: "log" } };
    if (lim !== undefined) extra.shapes = [{ type: "line", x0: lim, x1: lim, yref: "paper", y0: 0, y1: 1, line: { color: "#d62728", dash: "dash", width: 1 } }];
    const slope = PV["cost_per_0.1_disk_margin"];
    Plotly.newPlot("chart-pareto", traces, layout("Held-out score against the certified disk margin" + (slope === null || slope === undefined ? "" :
      ` (front: ${slope >= 0 ? "+" : ""}${fmt(slope, 3)} per 0.1 of margin)`), "certified disk margin (alpha)", "held-out score (every run as it scored)", extra), cfg);
    document.getElementById("chart-pareto").on("plotly_click", (ev) => { const p = ev.points[0]; if (p.customdata) drill(p.customdata[0], p.customdata[1]); });
  }

  // ------------------------------------------------------------------ drill-down
  const sEntry = $("#drill-entry"), sSeed = $("#drill-seed");
  sEntry.innerHTML = order.map((e) => `<option>${esc(e.entry)}</option>`).join("");
  function seeds(entry) {
    return [...new Set(perRun.filter((u) => u.entry === entry).map((u) => u.seed))].sort((a, b) => a - b);
  }
  function drill(entry, seed) {
    sEntry.value = entry;
    const ss = seeds(entry);
    sSeed.innerHTML = ss.map((s) => `<option>${s}</option>`).join("");
    if (seed !== undefined) sSeed.value = String(seed);
    showRun();
  }
  function showRun() {
    const entry = sEntry.value, seed = Number(sSeed.value);
    const u = perRun.find((x) => x.entry === entry && x.seed === seed);
    const e = entries.find((x) => x.entry === entry);
    if (!u) return;
    const r0 = u.rows[0];
    let h = `<p><b>${esc(entry)}</b> seed ${seed}: ${esc(e.kind)} returning ${e.returns === "policy" ? "a <b>policy</b> (a gain schedule, scored by running it; the gains below are those of its best training episode)" : "<b>12 gains</b>"}; ` +
            `${r0.episodes_used} episodes, ${fmt(r0.wall_time_s, 1)} s; held-out IQM ${fmt(u.heldout, 3)}.</p>`;
    if (r0.kp) {
      h += `<table class="small"><thead><tr><th>leg</th><th class="num">Kp (N/m)</th><th class="num">Kd (N s/m)</th></tr></thead><tbody>` +
           r0.kp.map((kp, i) => `<tr><td>${i + 1}</td><td class="num">${Number(kp.toPrecision(6))}</td><td class="num">${Number(r0.kd[i].toPrecision(6))}</td></tr>`).join("") + "</tbody></table>";
    }
    h += `<table class="small"><thead><tr><th>mission</th><th class="num">cost</th><th class="num">normalised</th><th>failure</th></tr></thead><tbody>` +
         u.rows.map((r) => `<tr><td>${esc(r.mission)}</td><td class="num">${fmt(r.cost, 4)}</td><td class="num">${fmt(r.normalised_cost, 3)}</td><td>${r.failure ? esc(r.failure) : ""}</td></tr>`).join("") +
         "</tbody></table>";
    $("#drill-body").innerHTML = h;
  }
  sEntry.addEventListener("change", () => drill(sEntry.value));
  sSeed.addEventListener("change", showRun);
  drill(order[0].entry);
})();
