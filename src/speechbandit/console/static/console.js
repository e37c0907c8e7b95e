"use strict";
// Shared by the console's pages: the CSRF token, a form POST, a JSON GET.
const Console = {
  csrf() {
    const meta = document.querySelector('meta[name="csrf"]');
    return meta ? meta.content : "";
  },
  async post(url, fields) {
    const body = new URLSearchParams(fields);
    body.set("csrf", Console.csrf());
    const response = await fetch(url, {
      method: "POST", body: body, credentials: "same-origin",
      headers: { "Content-Type": "application/x-www-form-urlencoded" },
    });
    let data = {};
    try { data = await response.json(); } catch (e) { data = {}; }
    return { status: response.status, data: data };
  },
  async get(url) {
    const response = await fetch(url, { credentials: "same-origin", cache: "no-store" });
    if (response.status === 401) { window.location.href = "/login"; }
    if (!response.ok) { throw new Error("HTTP " + response.status); }
    return response.json();
  },
  plural(count, noun) { return count + " " + noun + (count === 1 ? "" : "s"); },
  // A number for people: at most three decimals, no trailing zeros (0.667, 1, 0.5).
  rounded(value) { return typeof value === "number" ? String(Number(value.toFixed(3))) : String(value); },
  show(id, visible) { document.getElementById(id).classList.toggle("hidden", !visible); },
};
