"use strict";
// Drag figures of the web page on loopback, as tests/x11/measure.py takes
// splatview's (docs/measurements.md, "splatview on loopback"): a drag of
// <seconds> in the 512x512 image with a motion every 10 ms, in headless
// chromium. Not a pass/fail test.
//
//   node bench_page.js <url> <file> <var|-> [seconds] [repeats]
//
// Latency: from a motion event (its event.timeStamp) to the
// requestAnimationFrame after the canvas drew the frame of the first
// request sent after it; fps: frames drawn while dragging per second;
// KB/frame from the FRAME header lines.
const {launch, openPage, pick, settled, viewCentre, sleep} = require("./drive_page.js");

const median = (a) => { const s = [...a].sort((x, y) => x - y); return s.length ? s[Math.floor(s.length / 2)] : NaN; };
const pct = (a, p) => { const s = [...a].sort((x, y) => x - y); return s.length ? s[Math.min(s.length - 1, Math.floor(s.length * p))] : NaN; };

async function dragOnce(page, seconds) {
  const [cx, cy, box] = await viewCentre(page);
  const start = await page.evaluate(() => ({f: window.splatd.stats.frames.length,
                                            m: window.splatd.stats.motions.length}));
  await page.mouse.move(cx - box.width / 4, cy);
  await page.mouse.down();
  const n = Math.round(seconds * 100), t0 = Date.now();
  for (let i = 1; i <= n; i++) {
    // Back and forth over half the image: 0.5 degree per pixel.
    const ph = (i % 200) / 200, x = cx - box.width / 4 + box.width / 2 * (ph < 0.5 ? 2 * ph : 2 - 2 * ph);
    await page.mouse.move(x, cy + 20 * Math.sin(i / 30));
    const wait = t0 + i * 10 - Date.now();
    if (wait > 0) await sleep(wait);
  }
  await page.mouse.up();
  await settled(page);
  await sleep(100);           // the last rAF
  return page.evaluate((st) => {
    const s = window.splatd.stats;
    return {frames: s.frames.slice(st.f).map((f) => ({drag: f.drag, sent: f.sent, drawn: f.drawn,
                                                       painted: f.painted, nbytes: f.nbytes,
                                                       encoding: f.encoding, renderMs: +f.renderMs})),
            motions: s.motions.slice(st.m)};
  }, start);
}

function figures(run) {
  const drag = run.frames.filter((f) => f.drag);
  const lat = [];
  for (const mo of run.motions) {
    const f = drag.find((x) => x.sent >= mo.t);
    if (f && f.painted) lat.push(f.painted - mo.t);
  }
  const span = drag.length > 1 ? drag[drag.length - 1].drawn - drag[0].drawn : NaN;
  const release = run.frames.filter((f) => !f.drag);
  return {
    motions: run.motions.length, frames: drag.length,
    fps: (drag.length - 1) * 1000 / span,
    latency_median_ms: median(lat), latency_p90_ms: pct(lat, 0.9),
    render_ms_median: median(drag.map((f) => f.renderMs)),
    kb_per_frame_drag: median(drag.map((f) => f.nbytes)) / 1024,
    drag_encoding: drag.length ? drag[0].encoding : "-",
    kb_release: release.length ? release[release.length - 1].nbytes / 1024 : NaN,
    release_encoding: release.length ? release[release.length - 1].encoding : "-",
  };
}

async function main() {
  const [url, file, varName, secs, reps] = process.argv.slice(2);
  const seconds = +(secs || 4), repeats = +(reps || 3);
  const {browser, close} = await launch();
  const errors = [];
  try {
    const page = await openPage(browser, url, {width: 1280, height: 800, deviceScaleFactor: 1}, errors);
    await pick(page, file, varName === "-" ? null : varName);
    const runs = [];
    for (let r = 0; r < repeats; r++) runs.push(figures(await dragOnce(page, seconds)));
    console.log(JSON.stringify({file, var: varName, seconds, runs, errors}, null, 1));
  } finally {
    await close();
  }
}

main().catch((e) => { console.error(e && e.stack || e); process.exit(1); });
