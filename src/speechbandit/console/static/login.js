"use strict";
// A device's link is /login#token=...: the fragment never reaches the server's logs.
(function () {
  function useFragment() {
    const match = window.location.hash.match(/token=([A-Za-z0-9_-]+)/);
    if (match) {
      history.replaceState(null, "", "/login");
      document.getElementById("token").value = match[1];
      document.getElementById("login").submit();
    }
  }
  window.addEventListener("hashchange", useFragment);
  useFragment();
})();
