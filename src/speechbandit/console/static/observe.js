"use strict";
// An observer: Success or Failure for the current encounter (its arm is not shown).
(function () {
  let encounter = null;

  function ask(state) {
    if (!state.question) { return; }
    document.getElementById("signal").textContent =
      "voting on / 投票の対象: " + state.question.reward;
    document.getElementById("question-ja").textContent = state.question.ja;
    document.getElementById("question-en").textContent = state.question.en;
  }

  function render(state) {
    ask(state);
    encounter = state.open ? state.encounter : null;
    Console.show("vote", state.open);
    // The reward may come from elsewhere (R_c from the transcript): say so, plainly.
    const noVote = state.encounter !== null && state.needed === false;
    Console.show("no-vote", noVote);
    document.getElementById("no-vote").textContent = noVote ?
      "No vote needed: " + state.why + " / この対話の投票は不要です" : "";
    const label = document.getElementById("encounter");
    if (state.encounter === null) {
      label.textContent = "待機中 / waiting for an encounter";
    } else {
      label.textContent = "encounter / 対話 " + new Date(state.time).toLocaleTimeString() +
        (state.voted ? " — 投票済み / you voted" : "");
    }
    document.getElementById("count").textContent = state.encounter === null || noVote ? "" :
      "votes / 票: " + state.votes + " of " + state.voters +
      (state.decided ? " — decided / 決定" : "");
  }

  async function poll() {
    try {
      render(await Console.get("/api/encounter"));
      document.getElementById("error").textContent = "";
    } catch (e) {
      document.getElementById("error").textContent = "connection lost / 接続できません";
    }
  }

  document.getElementById("vote").addEventListener("click", async function (event) {
    const button = event.target.closest("button");
    if (!button || encounter === null) { return; }
    const result = await Console.post("/api/vote",
      { decision: encounter, vote: button.dataset.vote });
    if (result.status !== 200) {
      document.getElementById("error").textContent = result.data.error || ("HTTP " + result.status);
    }
    poll();
  });

  poll();
  setInterval(poll, 1500);
})();
