"use strict";
// A device's link is /login#device=NAME&token=...: the fragment never reaches the
// server's logs. The name lets the console limit failed logins per device.
(function () {
  function useFragment() {
    const match = window.location.hash.match(/token=([A-Za-z0-9_-]+)/);
    const named = window.location.hash.match(/device=([A-Za-z0-9_-]+)/);
    if (match) {
      history.replaceState(null, "", "/login");
      document.getElementById("device").value = named ? named[1] : "";
      document.getElementById("token").value = match[1];
      document.getElementById("login").submit();
    }
  }
  window.addEventListener("hashchange", useFragment);
  useFragment();
})();
