"use strict";
// Drives the splatd page (web/) in Debian's chromium, headless, over the
// DevTools protocol (puppeteer-core; no browser of its own is downloaded).
// tests/e2e/test_browser_page.py runs it and checks what it writes:
//
//   node drive_page.js <url> <out.json> <screenshot.png> <file> <var>
//   node drive_page.js --controls <url> <out.json> <file>
//   node drive_page.js --auth <url> <out.json> <token>
//
// At 1280x800 it picks the file and the variable, drags in the image,
// moves an alpha point, steps time, waits for the final lossless frame and
// dumps the canvas pixels with the session's STATE; then probes a pixel,
// saves (the browser's own download), and loads the page again at a
// phone's width (390x844) to list what overflows the viewport.  --controls
// works the other controls (extra index, play, wheel, renderer, light,
// quality); --auth answers the token form.
const fs = require("fs");
const os = require("os");
const path = require("path");
const puppeteer = require("puppeteer-core");

async function launch() {
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), "splatd-chromium-"));
  const browser = await puppeteer.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--force-color-profile=srgb", "--user-data-dir=" + profile]
      .concat((process.env.CHROMIUM_FLAGS || "").split(" ").filter((f) => f)),
    protocolTimeout: 120000,
  });
  const close = async () => {
    await browser.close();
    fs.rmSync(profile, {recursive: true, force: true});
  };
  return {browser, close};
}

// Fails on any script error on the page.
function watch(page, errors) {
  page.on("pageerror", (e) => errors.push("pageerror: " + e.message));
  page.on("console", (msg) => { if (msg.type() === "error") errors.push("console: " + msg.text()); });
}

async function settled(page) {
  await page.evaluate(() => window.splatd.idle());
}

async function openPage(browser, url, viewport, errors) {
  const page = await browser.newPage();
  watch(page, errors);
  await page.setViewport(viewport);
  await page.goto(url, {waitUntil: "load"});
  await page.waitForFunction(() => window.splatd && window.splatd.lastFrame, {timeout: 60000});
  await settled(page);
  return page;
}

async function pick(page, file, varName) {
  await page.select("#file", file);
  await page.waitForFunction((f) => window.splatd.model.file === f, {timeout: 60000}, file);
  await settled(page);
  if (varName) {
    await page.select("#var", varName);
    await page.waitForFunction((v) => window.splatd.model.var === v, {timeout: 60000}, varName);
    await settled(page);
  }
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// A mouse drag in n steps of dt ms.
async function drag(page, x0, y0, x1, y1, n, dt) {
  await page.mouse.move(x0, y0);
  await page.mouse.down();
  for (let i = 1; i <= n; i++) {
    await page.mouse.move(x0 + (x1 - x0) * i / n, y0 + (y1 - y0) * i / n);
    if (dt) await sleep(dt);
  }
  await page.mouse.up();
}

async function viewCentre(page) {
  const box = await (await page.$("#view")).boundingBox();
  return [box.x + box.width / 2, box.y + box.height / 2, box];
}

async function canvasPixels(page) {
  return page.evaluate(() => {
    const c = document.getElementById("view");
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let s = "";
    for (let i = 0; i < d.length; i += 0x8000) s += String.fromCharCode.apply(null, d.subarray(i, i + 0x8000));
    return {width: c.width, height: c.height, rgba: btoa(s)};
  });
}

// With a token: the page asks for it once, then works as without.
async function authMain(url, outPath, token) {
  const errors = [];
  const out = {errors};
  const {browser, close} = await launch();
  try {
    const page = await browser.newPage();
    watch(page, errors);
    await page.setViewport({width: 1280, height: 800, deviceScaleFactor: 1});
    await page.goto(url, {waitUntil: "load"});
    await page.waitForSelector("#auth:not(.hidden)", {timeout: 60000});
    out.asked_status = await page.evaluate(() => window.splatd.status);
    await page.type("#token", token);
    await page.click("#auth button");
    await page.waitForFunction(() => window.splatd.lastFrame, {timeout: 60000});
    await settled(page);
    out.form_hidden = await page.evaluate(() => document.getElementById("auth").classList.contains("hidden"));
    out.log = await page.evaluate(() => window.splatd.stats.log);
    out.state = await page.evaluate(() => window.splatd.cmd("STATE"));
  } finally {
    fs.writeFileSync(outPath, JSON.stringify(out));
    await close();
  }
}

// Sets an <input>'s value as a user would, with its input event.
async function setInput(page, sel, value) {
  await page.$eval(sel, (el, v) => {
    el.value = String(v);
    el.dispatchEvent(new Event("input", {bubbles: true}));
  }, value);
}

// The other controls: extra-dimension index, play and pause, wheel zoom,
// renderer, a light, quality; then the canvas and STATE as in main().
async function controlsMain(url, outPath, file) {
  const errors = [];
  const out = {errors};
  const {browser, close} = await launch();
  try {
    const page = await openPage(browser, url, {width: 1280, height: 800, deviceScaleFactor: 1}, errors);
    await pick(page, file, null);
    out.extra_visible = await page.evaluate(() => !document.getElementById("extrarow").classList.contains("hidden"));
    await setInput(page, "#extraidx", 2);
    await settled(page);
    out.extra_text = await page.evaluate(() => document.getElementById("extraval").textContent);

    // Play at 10 frames a second for a while, then pause.
    await setInput(page, "#fps", 10);
    await page.click("#play");
    await page.waitForFunction(() => window.splatd.stats.steps.filter((s) => s.playing).length >= 4,
                               {timeout: 60000});
    await page.click("#play");
    await settled(page);
    out.steps = await page.evaluate(() => window.splatd.stats.steps);
    out.play_label = await page.evaluate(() => document.getElementById("play").textContent);
    await page.click("#fit");
    await settled(page);
    const [cx, cy] = await viewCentre(page);
    await page.mouse.move(cx, cy);
    await page.mouse.wheel({deltaY: -100});
    await page.mouse.wheel({deltaY: -100});
    await sleep(400);                      // the wheel's burst ends
    await settled(page);
    await page.select("#renderer", "SLICE");
    await setInput(page, "#l0az", 40);
    await setInput(page, "#quality", 2);
    await settled(page);
    await page.waitForFunction(() => window.splatd.lastFrame.lossless && !window.splatd.lastFrame.drag,
                               {timeout: 60000});
    out.model = await page.evaluate(() => ({zoom: window.splatd.model.zoom, time: window.splatd.model.time}));
    out.canvas = await canvasPixels(page);
    out.state = await page.evaluate(() => window.splatd.cmd("STATE"));
    out.log = await page.evaluate(() => window.splatd.stats.log);
    out.max_inflight = await page.evaluate(() => window.splatd.stats.maxInflight);
  } finally {
    fs.writeFileSync(outPath, JSON.stringify(out));
    await close();
  }
}

async function main() {
  if (process.argv[2] === "--auth") return authMain(...process.argv.slice(3));
  if (process.argv[2] === "--controls") return controlsMain(...process.argv.slice(3));
  const [url, outPath, shotPath, file, varName] = process.argv.slice(2);
  const errors = [];
  const out = {errors};
  const {browser, close} = await launch();
  try {
    const downloads = fs.mkdtempSync(path.join(os.tmpdir(), "splatd-downloads-"));
    const cdp = await browser.target().createCDPSession();
    await cdp.send("Browser.setDownloadBehavior", {behavior: "allow", downloadPath: downloads});

    const page = await openPage(browser, url, {width: 1280, height: 800, deviceScaleFactor: 1}, errors);
    out.first_file = await page.evaluate(() => window.splatd.model.file);
    await pick(page, file, varName);
    out.var_reply = await page.evaluate(() => ({lo: window.splatd.model.lo, hi: window.splatd.model.hi,
                                                units: window.splatd.model.units,
                                                colorbar: window.splatd.colorbar}));
    await page.select("#cmap", "hot");
    await settled(page);
    const logStart = await page.evaluate(() => window.splatd.stats.log.length);
    // Drag to rotate: 24 motion events, 10 ms apart.
    const [cx, cy] = await viewCentre(page);
    await drag(page, cx, cy, cx + 96, cy + 40, 24, 10);
    await settled(page);
    out.after_drag = await page.evaluate(() => ({az: window.splatd.model.az, el: window.splatd.model.el}));
    // Move the last alpha point left and down.
    const [px, py] = await page.evaluate(() => window.splatd.tfPointXY(window.splatd.model.alpha.length - 1));
    const alphaBefore = await page.evaluate(() => window.splatd.model.alpha.map((p) => [p.v, p.a]));
    await drag(page, px, py, px - 60, py + 30, 10, 10);
    await settled(page);
    out.alpha_before = alphaBefore;
    out.alpha_after = await page.evaluate(() => window.splatd.model.alpha.map((p) => [p.v, p.a]));
    // Step time.
    await page.click("#tstep");
    await settled(page);
    await page.waitForFunction(() => window.splatd.lastFrame.lossless, {timeout: 60000});
    out.time = await page.evaluate(() => window.splatd.model.time);
    out.last_frame = await page.evaluate(() => {
      const f = window.splatd.lastFrame;
      return {id: f.id, width: f.width, height: f.height, encoding: f.encoding, lossless: f.lossless,
              drag: f.drag, nbytes: f.nbytes};
    });
    out.canvas = await canvasPixels(page);
    out.state = await page.evaluate(() => window.splatd.cmd("STATE"));
    out.log = await page.evaluate((n) => window.splatd.stats.log.slice(n), logStart);
    out.frames = await page.evaluate(() => window.splatd.stats.frames.map((f) => (
      {id: f.id, encoding: f.encoding, drag: f.drag, lossless: f.lossless, nbytes: f.nbytes})));
    out.max_inflight = await page.evaluate(() => window.splatd.stats.maxInflight);
    out.status = await page.evaluate(() => window.splatd.status);

    // PROBE on a click at the middle of the image.
    await page.mouse.click(cx, cy);
    await page.waitForFunction(() => window.splatd.lastProbe, {timeout: 60000});
    out.probe = await page.evaluate(() => ({probe: window.splatd.lastProbe,
                                            text: document.getElementById("probe").textContent}));
    await page.screenshot({path: shotPath});
    // Save: the browser downloads the frame's PNG.
    await page.click("#save");
    await page.waitForFunction(() => window.splatd.saved, {timeout: 60000});
    out.saved = await page.evaluate(() => window.splatd.saved);
    const want = path.join(downloads, out.saved.name);
    for (let i = 0; i < 200 && !fs.existsSync(want); i++) await sleep(50);
    if (fs.existsSync(want)) out.saved.path = want;

    // An ERR goes to the status line and changes nothing: a raw brick
    // opened with dimensions its size does not match.
    await page.select("#file", "neghip_64x64x64_uint8.raw");
    await page.waitForFunction(() => window.splatd.model.file === "neghip_64x64x64_uint8.raw",
                               {timeout: 60000});
    await settled(page);
    await page.$eval("#rawdims", (el) => {
      el.value = "10 10 10 uint8";
      el.dispatchEvent(new Event("change", {bubbles: true}));
    });
    await page.waitForFunction(() => /^OPEN: ERR /.test(window.splatd.status), {timeout: 60000});
    await settled(page);
    out.err = await page.evaluate(async () => ({
      status: window.splatd.status,
      error_class: document.getElementById("status").classList.contains("error"),
      file: document.getElementById("file").value,
      state: await window.splatd.cmd("STATE")}));

    // A phone's width: the controls stack under the image, nothing sticks out.
    const phone = await openPage(browser, url, {width: 390, height: 844, deviceScaleFactor: 1,
                                                isMobile: true, hasTouch: true}, errors);
    out.phone = await phone.evaluate(() => {
      const vw = document.documentElement.clientWidth;
      const over = [];
      for (const el of document.querySelectorAll("body *")) {
        const r = el.getBoundingClientRect();
        if (r.width === 0 && r.height === 0) continue;
        if (r.right > vw + 0.5 || r.left < -0.5)
          over.push(`${el.tagName.toLowerCase()}#${el.id} ${r.left.toFixed(1)}..${r.right.toFixed(1)}`);
      }
      const v = document.getElementById("view").getBoundingClientRect();
      const c = document.getElementById("controls").getBoundingClientRect();
      return {viewport: vw, scroll_width: document.documentElement.scrollWidth, overflow: over,
              view_bottom: v.bottom, controls_top: c.top, view_width: v.width};
    });
    await phone.screenshot({path: shotPath.replace(/\.png$/, "-phone.png"), fullPage: true});
  } catch (e) {
    // What the page last showed and sent, for the failure message.
    for (const p of await browser.pages()) {
      try {
        out.debug = await p.evaluate(() => window.splatd &&
          {status: window.splatd.status, log: window.splatd.stats.log.slice(-40)});
      } catch (e2) { /* a page without the app */ }
    }
    throw e;
  } finally {
    fs.writeFileSync(outPath, JSON.stringify(out));
    await close();
  }
}

module.exports = {launch, watch, openPage, pick, drag, settled, viewCentre, sleep, setInput, canvasPixels};

if (require.main === module) {
  main().catch((e) => { console.error(e && e.stack || e); process.exit(1); });
}
