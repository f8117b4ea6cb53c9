// posecom bench report: every chart of #posecom-data's "charts" is one plotly plot.
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("posecom-data").textContent);
  const done = D.charts.map((c) => Plotly.newPlot(c.id, c.traces, c.layout,
    { displaylogo: false }));
  Promise.all(done).then(() => {
    document.body.dataset.ready = "1";
    console.log("posecom-bench ready " + performance.now().toFixed(0) + " ms");
  });
})();
