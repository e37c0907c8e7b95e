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
      showPredictions(s.predictions, s.next_visitor);
      fill("pending", s.pending.map(function (d) {
        return [d.decision, d.arm, d.time, d.age + " s"];
      }));
      fill("recent", s.recent.map(function (r) {
        return [r.decision, r.arm, r.signal, Console.rounded(r.value), r.source || "", r.time];
      }));
      showFleet(s.fleet);
      document.getElementById("error").textContent = "";
    } catch (e) {
      document.getElementById("error").textContent = "connection lost";
    }
  }

  // A contextual policy keeps no posterior per arm: its predicted success for the visitor mix
  // so far and, when the operator set one, for the next visitor's context.
  function showPredictions(mix, next) {
    const box = document.getElementById("predictions");
    document.getElementById("posterior-table").hidden = Boolean(mix);
    if (!mix) { box.hidden = true; return; }
    box.hidden = false;
    const byArm = {};
    if (next) { for (const p of next.arms) { byArm[p.arm] = p; } }
    const context = next ? Object.entries(next.context).map(function (e) {
      return e[0] + "=" + e[1];
    }).join(", ") : "";
    document.getElementById("predictions-next").textContent =
      next ? "next visitor (" + context + ")" : "next visitor (nothing set)";
    document.getElementById("predictions-method").textContent = mix.method;
    fill("predictions-body", mix.arms.map(function (p) {
      const bar = document.createElement("span");
      bar.className = "bar";
      bar.style.width = Math.round(p.probability * 120) + "px";
      const n = byArm[p.arm];
      return [p.arm, p.probability.toFixed(2), interval(p.interval),
        n ? n.probability.toFixed(2) + " " + interval(n.interval) : "", bar];
    }));
  }

  function interval(pair) {
    return "[" + pair[0].toFixed(2) + ", " + pair[1].toFixed(2) + "]";
  }

  // The fleet this robot learns with (only when one is configured).
  function showFleet(f) {
    const box = document.getElementById("fleet");
    if (!f) { box.hidden = true; return; }
    box.hidden = false;
    document.getElementById("fleet-name").textContent = f.fleet;
    if (f.error) {
      document.getElementById("fleet-summary").textContent = "cannot reach the fleet: " + f.error;
      return;
    }
    document.getElementById("fleet-summary").textContent =
      Console.plural(f.entries, "event") + " on " + f.server +
      (f.skipped ? ", " + f.skipped + " skipped" : "");
    fill("fleet-robots", f.robots.map(function (r) {
      return [r.robot, Math.round(r.seconds_ago) + " s ago", String(r.lag), String(r.unpublished)];
    }));
    fill("fleet-posteriors", Object.entries(f.posteriors).map(function (e) {
      return [e[0], e[1].alpha.toFixed(0), e[1].beta.toFixed(0), e[1].mean.toFixed(3)];
    }));
  }

  // The next visitor's context: one row of buttons per variable, "unknown" clears it.
  async function setContext(name, level) {
    const fields = {};
    fields[name] = level;
    const result = await Console.post("/api/context", fields);
    if (result.status === 200) { showContext(result.data); }
    else { document.getElementById("error").textContent = result.data.error || ("HTTP " + result.status); }
  }

  function showContext(state) {
    const box = document.getElementById("context");
    const rows = [];
    for (const [name, levels] of Object.entries(state.variables)) {
      const row = document.createElement("p");
      row.appendChild(document.createTextNode(name + ": "));
      for (const level of levels.concat([""])) {
        const button = document.createElement("button");
        button.type = "button";
        button.textContent = level === "" ? "unknown" : level;
        button.dataset.variable = name;
        button.dataset.level = level;
        if ((state.context[name] || "") === level) { button.className = "chosen"; }
        button.addEventListener("click", function () { setContext(name, level); });
        row.appendChild(button);
      }
      rows.push(row);
    }
    box.replaceChildren(...rows);
    const known = Object.entries(state.context).map(function (e) { return e[0] + "=" + e[1]; });
    document.getElementById("context-now").textContent =
      "next visitor: " + (known.length ? known.join(", ") : "nothing known");
  }

  async function pollContext() {
    try { showContext(await Console.get("/api/context")); } catch (e) { /* shown by poll */ }
  }

  poll();
  pollContext();
  setInterval(poll, 2000);
})();
