// graphkit HTML report: selection of cells and edges, previews of the data on an edge.
(function () {
  "use strict";
  const data = JSON.parse(document.getElementById("data").textContent);
  const panel = document.getElementById("panel");
  const esc = (s) => String(s).replace(/[&<>"]/g, (c) =>
    ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));
  const fmt = (x, d) => (x === null || x === undefined) ? "–" : Number(x).toFixed(d);

  function runInfo() {
    const el = document.getElementById("runinfo");
    if (!data.stats) { el.textContent = "Not run: timings and data previews appear with --run."; return; }
    el.textContent = `${data.frames} frame(s) run; median frame ${fmt(data.stats.frame_median_ms, 1)} ms` +
      (data.stats.failures.length ? `; ${data.stats.failures.length} failure(s)` : "");
    const rows = data.stats.cells.slice().sort((a, b) => b.total_ms - a.total_ms).map((c) =>
      `<tr><td>${esc(c.cell)}</td><td>${esc(c.type)}</td><td class="num">${c.calls}</td>` +
      `<td class="num">${fmt(c.mean_ms, 3)}</td><td class="num">${fmt(c.median_ms, 3)}</td>` +
      `<td class="num">${fmt(c.p95_ms, 3)}</td><td class="num">${fmt(100 * c.share, 1)}%</td></tr>`);
    document.getElementById("timing").innerHTML = "<h3>Timing</h3><table id='timing-table'><tr>" +
      "<th>cell</th><th>type</th><th>calls</th><th>mean ms</th><th>median ms</th><th>p95 ms</th>" +
      "<th>share</th></tr>" + rows.join("") + "</table>";
  }

  function clearSelection() {
    document.querySelectorAll(".selected").forEach((n) => n.classList.remove("selected"));
  }

  function showCell(id) {
    clearSelection();
    const g = document.querySelector(`.cell[data-cell="${CSS.escape(id)}"]`);
    if (g) g.classList.add("selected");
    const c = data.cells[id];
    if (!c) return;
    const ports = (list) => list.map((p) =>
      `<tr><td>${esc(p.name)}</td><td>${esc(p.type)}</td><td>${esc(p.doc)}</td></tr>`).join("");
    const t = c.timing;
    panel.innerHTML = `<h2>${esc(id)} <small>(${esc(c.type)})</small></h2><p>${esc(c.summary)}</p>` +
      `<h3>Params</h3><pre>${esc(JSON.stringify(c.params, null, 1))}</pre>` +
      (c.inputs.length ? `<h3>Inputs</h3><table>${ports(c.inputs)}</table>` : "") +
      (c.outputs.length ? `<h3>Outputs</h3><table>${ports(c.outputs)}</table>` : "") +
      (t ? `<h3>Timing</h3><table><tr><th>calls</th><th>mean ms</th><th>median ms</th>` +
        `<th>p95 ms</th></tr><tr><td class="num">${t.calls}</td><td class="num">${fmt(t.mean_ms, 3)}</td>` +
        `<td class="num">${fmt(t.median_ms, 3)}</td><td class="num">${fmt(t.p95_ms, 3)}</td></tr></table>` : "");
  }

  function showEdge(key, frame) {
    clearSelection();
    document.querySelectorAll(`.edge[data-value="${CSS.escape(key)}"]`)
      .forEach((n) => n.classList.add("selected"));
    const frames = data.values[key] || [];
    let options = "";
    for (let i = 0; i < frames.length; i++)
      options += `<option value="${i}"${i === frame ? " selected" : ""}>frame ${i}</option>`;
    panel.innerHTML = `<h2>${esc(key)}</h2><p>type ${esc(data.types[key] || "?")}</p>` +
      (frames.length ? `<label>frame <select id="frame">${options}</select></label>` :
        `<p class="hint">No data: run the report with --run to see what flows here.</p>`) +
      `<div id="preview"></div>`;
    const select = document.getElementById("frame");
    if (select) select.onchange = () => showEdge(key, Number(select.value));
    if (frames.length) render(document.getElementById("preview"), frames[frame] || null);
  }

  function render(el, p) {
    if (p === null) { el.innerHTML = "<p class='hint'>absent in this frame</p>"; return; }
    if (p.kind === "group") {
      el.innerHTML = "";
      p.items.forEach((item) => {
        const h = document.createElement("h3"); h.textContent = item.title; el.appendChild(h);
        const d = document.createElement("div"); el.appendChild(d); render(d, item);
      });
    } else if (p.kind === "image") {
      el.innerHTML = `<p>${esc(p.what)} ${p.shape[0]}×${p.shape[1]}</p>` +
        `<img class="preview" alt="${esc(p.what)}" src="data:image/png;base64,${p.png}">`;
    } else if (p.kind === "points") {
      el.innerHTML = `<p>${p.x.length} of ${p.n} points (metres, camera frame)</p><div id="plot"></div>`;
      const trace = {type: "scatter3d", mode: "markers", x: p.x, y: p.y, z: p.z,
                     marker: {size: 1.6, color: p.color, colorscale: "Turbo"}};
      const layout = {margin: {l: 0, r: 0, t: 0, b: 0}, scene: {aspectmode: "data",
        camera: {up: {x: 0, y: -1, z: 0}, eye: {x: 0.2, y: -0.4, z: -1.6}}}};
      Plotly.newPlot("plot", [trace], layout, {displaylogo: false, responsive: true});
    } else {
      el.innerHTML = `<pre>${esc(p.text)}</pre>`;
    }
  }

  document.querySelectorAll(".cell").forEach((g) =>
    g.addEventListener("click", () => showCell(g.dataset.cell)));
  document.querySelectorAll(".edge").forEach((g) =>
    g.addEventListener("click", () => showEdge(g.dataset.value, 0)));
  runInfo();
  const hash = new URLSearchParams(location.hash.slice(1));
  if (hash.get("edge")) showEdge(hash.get("edge"), Number(hash.get("frame") || 0));
  else if (hash.get("cell")) showCell(hash.get("cell"));
  document.body.dataset.ready = "1";
})();
