"use strict";
// The splatd page: every action is a protocol command line sent to
// /api/cmd (docs/daemon.md, "The web front end").
const session = document.querySelector('meta[name="splatd-session"]').content;
async function cmd(lines) {
  const r = await fetch("api/cmd?s=" + session, {
    method: "POST", headers: {"X-Splatd": "1", "Content-Type": "text/plain"},
    body: lines.join("\n") + "\n", credentials: "same-origin"});
  return r.text();
}
window.splatd = {cmd, session};
