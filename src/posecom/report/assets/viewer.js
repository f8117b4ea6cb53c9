// posecom run report: the estimate after each wrap, its plane, the arm, the u chart.
// The page's data is the JSON in #posecom-data (lengths in units of D.unit metres, std in
// units of D.std_unit). The URL hash selects the view: #iteration=3 (1-based),
// &frame=0 (an arm configuration of that wrap), &hide=estimate,truth (layers off at load).
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("posecom-data").textContent);
  const N = D.iterations.length;
  const slider = document.getElementById("iteration");
  const label = document.getElementById("iteration-label");
  const playButton = document.getElementById("play");
  const scale = (a) => a.map((v) => v * D.unit);
  let state = { k: N - 1, frame: -1, hide: [] };
  let timer = null;

  function parseHash() {
    const params = new URLSearchParams(location.hash.replace(/^#/, ""));
    const k = parseInt(params.get("iteration") || String(N), 10);
    const frame = params.has("frame") ? parseInt(params.get("frame"), 10) : -1;
    const hide = (params.get("hide") || "").split(",").filter((s) => s);
    return { k: Math.min(Math.max(isNaN(k) ? N : k, 1), N) - 1, frame: frame, hide: hide };
  }

  function visible(name, initial) {
    if (state.hide.includes(name)) return "legendonly";
    return initial === undefined ? true : initial;
  }

  function meshTrace(m, name, extra) {
    const v = scale(m.v);
    return Object.assign({
      type: "mesh3d", name: name, uid: name, showlegend: true,
      x: v.filter((_, i) => i % 3 === 0), y: v.filter((_, i) => i % 3 === 1),
      z: v.filter((_, i) => i % 3 === 2),
      i: m.f.filter((_, i) => i % 3 === 0), j: m.f.filter((_, i) => i % 3 === 1),
      k: m.f.filter((_, i) => i % 3 === 2), visible: visible(name),
    }, extra);
  }

  function estimateTrace(it) {
    const m = it.mesh || { v: [], f: [], s: [] };
    return meshTrace(m, "estimate", {
      intensity: m.s.map((s) => s * D.std_unit), colorscale: D.colorscale, cmin: 0,
      cmax: D.vmax, flatshading: false, hovertemplate: "std %{intensity:.3f}<extra></extra>",
      colorbar: { title: { text: "posterior std" }, len: 0.6, x: 0.98 },
      lighting: { ambient: 0.55, diffuse: 0.8, specular: 0.1 },
    });
  }

  function pointsTrace(kind, number) {
    const p = D.points[kind];
    const style = D.point_styles[kind];
    const keep = p.wrap.map((w) => w < number);
    const pick = (a) => scale(a.filter((_, i) => keep[i]));
    return {
      type: "scatter3d", mode: "markers", name: style.label, uid: kind,
      x: pick(p.x), y: pick(p.y), z: pick(p.z), visible: visible(kind, style.visible),
      marker: { size: style.size, color: style.color, symbol: style.symbol, opacity: 1 },
      hoverinfo: "skip",
    };
  }

  function armTrace(it, frame) {
    const frames = it.arm;
    const f = frames.length ? frames[frame < 0 ? frames.length - 1 : frame % frames.length]
      : [[], [], []];
    return {
      type: "scatter3d", mode: "lines", name: "arm", uid: "arm", visible: visible("arm"),
      x: scale(f[0]), y: scale(f[1]), z: scale(f[2]),
      line: { width: 7, color: "#6a3d9a" }, hoverinfo: "skip",
    };
  }

  function sceneTraces(k, frame) {
    const it = D.iterations[k];
    const traces = [estimateTrace(it)];
    if (D.truth) {
      traces.push(meshTrace(D.truth, "truth", {
        color: "#999999", opacity: 0.22, hoverinfo: "skip", name: "true object",
      }));
    }
    for (const kind of Object.keys(D.points)) traces.push(pointsTrace(kind, it.number));
    if (it.plane) {
      traces.push(meshTrace(it.plane, "plane", {
        color: "#f0a030", opacity: 0.25, hoverinfo: "skip", name: "wrap plane",
      }));
    }
    traces.push(armTrace(it, frame));
    return traces;
  }

  function sceneLayout() {
    const b = D.bounds;
    const ext = b.map((r) => r[1] - r[0]);
    const top = Math.max(...ext);
    const axis = (i, t) => ({ title: { text: t }, range: b[i], autorange: false });
    return {
      uirevision: "posecom", margin: { l: 0, r: 0, t: 0, b: 0 },
      legend: { x: 0.01, y: 0.98, bgcolor: "rgba(255,255,255,0.7)" },
      scene: {
        xaxis: axis(0, "x (m)"), yaxis: axis(1, "y (m)"), zaxis: axis(2, "z (m)"),
        aspectmode: "manual",
        aspectratio: { x: ext[0] / top, y: ext[1] / top, z: ext[2] / top },
        camera: { eye: { x: -1.2, y: -1.5, z: 0.9 } },
      },
    };
  }

  function uChart(k) {
    const it = D.iterations[k];
    const keys = D.plane_keys;
    const u = keys.map((key) => (it.u[key] === undefined ? null : it.u[key]));
    const color = keys.map((key) => (key === it.chosen ? "#d62728" : "#1f77b4"));
    const uncut = keys.filter((key) => it.u[key] === null);
    const traces = [{
      type: "bar", x: keys, y: u, marker: { color: color }, name: "u",
      hovertemplate: "%{x}: u = %{y:.4f}<extra></extra>",
    }, {
      type: "scatter", mode: "markers", x: uncut, y: uncut.map(() => 0), name: "not cut",
      marker: { symbol: "x", color: "#888", size: 6 }, hovertemplate: "%{x}: not cut<extra></extra>",
    }];
    const shapes = [];
    if (it.stop_level !== null) {
      shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, y0: it.stop_level,
        y1: it.stop_level, line: { dash: "dash", color: "#555", width: 1 } });
    }
    const annotations = it.chosen ? [{ x: it.chosen, y: it.u[it.chosen] || 0, text: "next",
      showarrow: true, arrowhead: 2, ay: -24 }] : [];
    const layout = {
      margin: { l: 50, r: 10, t: 28, b: 60 }, showlegend: false, shapes: shapes,
      annotations: annotations, xaxis: { type: "category", categoryarray: keys, tickangle: -60,
        tickfont: { size: 9 } }, yaxis: { title: { text: "u" }, rangemode: "tozero" },
      title: { text: it.chart_title, font: { size: 12 } },
    };
    return [traces, layout];
  }

  function show(k, frame) {
    state.k = k;
    state.frame = frame;
    slider.value = String(k + 1);
    label.textContent = D.iterations[k].label;
    document.getElementById("iteration-info").textContent = D.iterations[k].info;
    const [ut, ul] = uChart(k);
    return Promise.all([
      Plotly.react("scene", sceneTraces(k, frame), sceneLayout(), { responsive: false }),
      Plotly.react("uchart", ut, ul, { displayModeBar: false }),
    ]);
  }

  function armIndex() {
    const gd = document.getElementById("scene");
    return gd.data.findIndex((t) => t.uid === "arm");
  }

  function tick() {
    const frames = D.iterations[state.k].arm.length;
    if (state.frame >= 0 && state.frame + 1 < frames) {
      state.frame += 1;
      const t = armTrace(D.iterations[state.k], state.frame);
      Plotly.restyle("scene", { x: [t.x], y: [t.y], z: [t.z] }, [armIndex()]);
    } else if (state.k + 1 < N) {
      show(state.k + 1, frames ? 0 : -1);
    } else {
      stop();
      show(state.k, -1);
    }
  }

  function stop() {
    if (timer) clearInterval(timer);
    timer = null;
    playButton.textContent = "play";
  }

  function play() {
    if (timer) return stop();
    if (state.k === N - 1) show(0, 0);
    else if (state.frame < 0) state.frame = 0;
    playButton.textContent = "pause";
    timer = setInterval(tick, D.frame_ms);
  }

  slider.max = String(N);
  slider.addEventListener("input", () => { stop(); show(parseInt(slider.value, 10) - 1, -1); });
  playButton.addEventListener("click", play);
  window.addEventListener("hashchange", () => {
    state = Object.assign(state, parseHash());
    show(state.k, state.frame);
  });
  state = parseHash();
  show(state.k, state.frame).then(() => {
    document.body.dataset.ready = "1";
    console.log("posecom-report ready " + performance.now().toFixed(0) + " ms");
  });
})();
