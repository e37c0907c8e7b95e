"use strict";
// The operator's view: posteriors, pending decisions, recent rewards (refreshed every 2 s).
(function () {
  function row(cells) {
    const tr = document.createElement("tr");
    for (const cell of cells) {
      const td = document.createElement("td");
      if (cell instanceof Node) { td.appendChild(cell); } else { td.textContent = cell; }
      tr.appendChild(td);
    }
    return tr;
  }

  function fill(id, rows) {
    const body = document.getElementById(id);
    body.replaceChildren(...rows.map(row));
  }

  async function poll() {
    try {
      const s = await Console.get("/api/status");
      document.getElementById("summary").textContent =
        Console.plural(s.decisions, "decision") + ", " + s.pending_count + " pending; learns from " +
        s.learn_from;
      fill("posteriors", s.posteriors.map(function (p) {
        const bar = document.createElement("span");
        bar.className = "bar";
        bar.style.width = Math.round(p.mean * 120) + "px";
        return [p.arm, p.alpha.toFixed(0), p.beta.toFixed(0), p.mean.toFixed(3),
          "[" + p.interval[0].toFixed(2) + ", " + p.interval[1].toFixed(2) + "]", bar];
      }));
      fill("pending", s.pending.map(function (d) {
        return [d.decision, d.arm, d.time, d.age + " s"];
      }));
      fill("recent", s.recent.map(function (r) {
        return [r.decision, r.arm, r.signal, String(r.value), r.source || "", r.time];
      }));
      document.getElementById("error").textContent = "";
    } catch (e) {
      document.getElementById("error").textContent = "connection lost";
    }
  }

  poll();
  setInterval(poll, 2000);
})();
