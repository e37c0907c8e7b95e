"use strict";
// The tablet: ask the visitor of the encounter that just ended for a 1-7 rating,
// thank them, then wait for the next visitor.
(function () {
  let encounter = null;
  let thanking = false;

  function screen(name) {
    for (const id of ["ask", "thanks", "wait"]) { Console.show(id, id === name); }
  }

  async function poll() {
    if (thanking) { return; }
    try {
      const state = await Console.get("/api/encounter");
      document.getElementById("error").textContent = "";
      if (state.open) { encounter = state.encounter; screen("ask"); }
      else { encounter = null; screen("wait"); }
    } catch (e) {
      document.getElementById("error").textContent = "connection lost / 接続できません";
    }
  }

  document.getElementById("scale").addEventListener("click", async function (event) {
    const button = event.target.closest("button");
    if (!button || encounter === null) { return; }
    const result = await Console.post("/api/rate",
      { decision: encounter, rating: button.dataset.rating });
    encounter = null;
    if (result.status === 200) {
      thanking = true;
      screen("thanks");
      setTimeout(function () { thanking = false; screen("wait"); poll(); }, 4000);
    } else {
      document.getElementById("error").textContent = result.data.error || ("HTTP " + result.status);
      poll();
    }
  });

  poll();
  setInterval(poll, 1500);
})();
