"use strict";
// The splatd page: every action is a protocol command line sent to
// /api/cmd, and the image is the session's last frame from /api/frame
// (docs/daemon.md, "The web front end"; the commands are docs/protocol.md's).
//
// It behaves as splatview does (docs/client.md, "Requests, replies,
// channels"): the state is split into channels, one command line each; a
// change only marks the model, and one request at a time carries the lines
// that differ from what was last sent, then one RENDER. So any number of
// motion events between two frames costs one VIEW line and one frame, and
// the latest state wins. While the camera moves, frames are JPEG at half
// the quality with RENDER LATEST; on release one lossless frame at full
// quality follows (progressive refinement, TRex).
(function () {
  const $ = (id) => document.getElementById(id);
  const meta = document.querySelector('meta[name="splatd-session"]');
  const session = meta ? meta.content : "";

  // Frame formats (docs/protocol.md, FORMAT): lossless with delta frames
  // when still, JPEG while the camera moves.
  const STILL_FORMAT = "FORMAT rgb8 zlib 1 delta";
  const DRAG_FORMAT = "FORMAT rgb8 jpeg 75";
  const DEG_PER_PIXEL = 0.5;            // as splatview (client/config.h)
  const HIST_BINS = 64;
  // The server's colour presets (server/render/colormap.c): position 0..1
  // over the range, r, g, b; drawn here only for the colour bar.
  const PRESETS = {
    gray: [[0, 0, 0, 0], [1, 1, 1, 1]],
    hot: [[0, 0.0416, 0, 0], [0.375, 1, 0, 0], [0.75, 1, 1, 0], [1, 1, 1, 1]],
    cool: [[0, 0, 1, 1], [1, 1, 0, 1]],
    rainbow: [[0, 0, 0, 1], [0.25, 0, 1, 1], [0.5, 0, 1, 0], [0.75, 1, 1, 0], [1, 1, 0, 0]],
    bone: [[0, 0, 0, 0], [0.375, 0.319, 0.319, 0.444], [0.75, 0.652, 0.777, 0.777], [1, 1, 1, 1]],
  };
  // The server's default lights (render_params_default in
  // server/render/render.c): key (-0.5, 0.5, 1), fill (0.5, -0.5, 1).
  const DEFAULT_LIGHTS = [{az: -26.57, el: 24.09, i: 0.8}, {az: 26.57, el: -24.09, i: 0.4}];

  // ---- the model: what the user asked for -------------------------------
  const m = {
    files: [], file: null, vars: [], var: null, units: "-", nt: 1, time: 0,
    extras: [], index: {}, extraDim: null,
    lo: 0, hi: 1, stepLo: 0, stepHi: 1,
    az: 0, el: 0, zoom: 1, width: 512, height: 512,
    cmap: {name: "gray"}, cmapLo: 0, cmapHi: 1,
    alpha: [], hist: [],
    shade: true, lights: DEFAULT_LIGHTS.map((l) => Object.assign({touched: false}, l)),
    renderer: "SPLAT", kernel: "GAUSS", quality: 1,
    camDrag: false, tfDrag: false, wheel: false, playing: false,
  };
  // What the server holds: the line last sent on each channel.
  const sent = {};
  function resetSent() {
    for (const k of Object.keys(sent)) delete sent[k];
    Object.assign(sent, {
      SIZE: "SIZE 512 512", VIEW: "VIEW 0 0", ZOOM: "ZOOM 1", SHADE: "SHADE ON",
      QUALITY: "QUALITY 1", KERNEL: "KERNEL GAUSS", RENDERER: "RENDERER SPLAT",
      FORMAT: "FORMAT rgb8 zlib 1",
    });
  }
  resetSent();

  const num = (x, digits) => String(Number(Number(x).toPrecision(digits || 7)));
  const rad = (d) => d * Math.PI / 180;

  function lightLine(k) {
    const l = m.lights[k];
    if (!l.touched) return null;            // the server's default stays
    const dx = Math.cos(rad(l.el)) * Math.sin(rad(l.az));
    const dy = Math.sin(rad(l.el));
    const dz = Math.cos(rad(l.el)) * Math.cos(rad(l.az));
    return `LIGHT ${k} ${num(dx, 6)} ${num(dy, 6)} ${num(dz, 6)} ${num(l.i, 4)}`;
  }
  function alphaLine() {
    if (!m.alpha.length) return null;
    return "OPACITY " + m.alpha.map((p) => num(p.v, 9) + " " + num(p.a, 4)).join(" ");
  }
  function cmapLine() {
    if (m.cmap.name) return "COLORMAP " + m.cmap.name;
    return "COLORMAP " + m.cmap.points.map((p) => p.map((x) => num(x, 9)).join(" ")).join(" ");
  }
  const moving = () => m.camDrag || m.wheel;
  // The channels in STATE's order (docs/protocol.md, STATE).
  function channels() {
    const out = [];
    for (const e of m.extras) out.push(["INDEX " + e.dim, `INDEX ${e.dim} ${m.index[e.dim]}`]);
    out.push(["TIME", "TIME " + m.time]);
    out.push(["SIZE", `SIZE ${m.width} ${m.height}`]);
    out.push(["VIEW", `VIEW ${num(m.az, 6)} ${num(m.el, 6)}`]);
    out.push(["ZOOM", "ZOOM " + num(m.zoom, 6)]);
    out.push(["COLORMAP", cmapLine()]);
    out.push(["OPACITY", alphaLine()]);
    out.push(["SHADE", m.shade ? "SHADE ON" : "SHADE OFF"]);
    out.push(["LIGHT 0", lightLine(0)]);
    out.push(["LIGHT 1", lightLine(1)]);
    const q = (m.camDrag || m.tfDrag || m.wheel) ? Math.max(0.25, m.quality / 2) : m.quality;
    out.push(["QUALITY", "QUALITY " + num(q, 6)]);
    out.push(["KERNEL", "KERNEL " + m.kernel]);
    out.push(["RENDERER", "RENDERER " + m.renderer]);
    out.push(["FORMAT", moving() ? DRAG_FORMAT : STILL_FORMAT]);
    return out.filter(([, line]) => line !== null);
  }
  const changed = () => m.var ? channels().filter(([ch, line]) => sent[ch] !== line) : [];

  // ---- the wire: one request in flight --------------------------------
  const stats = {inflight: 0, maxInflight: 0, requests: 0, log: [], frames: [], motions: [], steps: []};
  let chain = Promise.resolve();
  let dead = false;
  function serial(fn) {
    const p = chain.then(fn, fn);
    chain = p.catch(() => {});
    return p;
  }
  async function http(url, init) {
    stats.inflight++;
    stats.requests++;
    stats.maxInflight = Math.max(stats.maxInflight, stats.inflight);
    try {
      return await fetch(url, Object.assign({credentials: "same-origin", cache: "no-store"}, init));
    } finally {
      stats.inflight--;
    }
  }
  // POST lines, without queueing: only from inside serial().
  async function postNow(lines) {
    for (const l of lines) stats.log.push(/^auth /i.test(l) ? "AUTH ********" : l);
    const r = await http("api/cmd?s=" + session, {
      method: "POST", headers: {"X-Splatd": "1", "Content-Type": "text/plain"},
      body: lines.join("\n") + "\n"});
    const text = await r.text();
    if (r.status !== 200) {
      if (r.status === 401) {
        dead = true;
        setStatus("the session has ended (idle too long, or closed): reload the page", true);
      } else {
        setStatus(`HTTP ${r.status}: ${text.trim()}`, true);
      }
      throw new Error("HTTP " + r.status);
    }
    return text;
  }
  // Replies in request order: data lines, then one status line each.
  function split(text) {
    const out = [];
    let data = [];
    for (const line of text.split("\n")) {
      if (line === "") continue;
      if (line.startsWith("OK") || line.startsWith("ERR ")) {
        out.push({data, status: line, ok: line.startsWith("OK")});
        data = [];
      } else {
        data.push(line);
      }
    }
    return out;
  }
  // A HISTOGRAM of a step with no valid value is 409 (docs/protocol.md,
  // HISTOGRAM): information about the step, as splatview shows it, not an
  // error of the page.
  const quietErr = (line, rep) => /^HISTOGRAM/.test(line) && rep.status.startsWith("ERR 409");
  async function send(lines) {
    const text = await postNow(lines);
    const replies = split(text);
    let needAuth = false;
    replies.forEach((rep, i) => {
      if (!rep.ok && quietErr(lines[i] || "", rep)) {
        m.hist = [];
        rep.info = rep.status.replace(/^ERR 409 HISTOGRAM: /, "");
      } else if (!rep.ok) {
        const what = (lines[i] || "").split(" ")[0];
        if (rep.status.startsWith("ERR 401") && what.toUpperCase() !== "AUTH") needAuth = true;
        setStatus(`${what}: ${rep.status}`, true);
      }
    });
    if (needAuth) askToken();
    return replies;
  }
  // The public form: any lines, queued behind what is in flight.
  function cmd(lines) {
    if (typeof lines === "string") lines = lines.split("\n").filter((l) => l.trim() !== "");
    return serial(() => postNow(lines));
  }

  // ---- status line ----------------------------------------------------
  let lastStatus = "";
  function setStatus(text, error) {
    const el = $("status");
    el.textContent = text;
    el.classList.toggle("error", !!error);
    lastStatus = text;
  }
  function frameStatus(f) {
    const recent = stats.frames.slice(-10);
    let fps = 0;
    if (recent.length > 1) {
      const dt = recent[recent.length - 1].drawn - recent[0].drawn;
      if (dt > 0) fps = (recent.length - 1) * 1000 / dt;
    }
    setStatus(`frame ${f.id} ${f.width}x${f.height} ${f.encoding} ${(f.nbytes / 1024).toFixed(1)} KB` +
              ` | render ${f.renderMs} ms` + (fps ? ` | ${fps.toFixed(1)} fps` : "") +
              (f.drag ? " | drag quality" : ""));
  }

  // ---- frames ---------------------------------------------------------
  const view = $("view");
  const vctx = view.getContext("2d", {alpha: false});
  let lastFrame = null, lastPng = null;
  async function showFrame(info) {
    const r = await http("api/frame?s=" + session);
    if (r.status !== 200) throw new Error("frame: HTTP " + r.status);
    const blob = await r.blob();
    // No colour management and no smoothing: the canvas holds the frame's
    // bytes 1:1 (the browser test compares them with the TCP frame).
    const bmp = await createImageBitmap(blob, {colorSpaceConversion: "none",
                                               premultiplyAlpha: "none"});
    if (view.width !== bmp.width || view.height !== bmp.height) {
      view.width = bmp.width;
      view.height = bmp.height;
    }
    vctx.imageSmoothingEnabled = false;
    vctx.drawImage(bmp, 0, 0);
    bmp.close();
    if (blob.type === "image/png") lastPng = blob;
    info.drawn = performance.now();
    info.lossless = blob.type === "image/png";
    lastFrame = info;
    stats.frames.push(info);
    if (stats.frames.length > 2000) stats.frames.shift();
    // The next animation frame is when the new canvas reaches the screen
    // (the callback's own time: its timestamp argument is the frame's
    // start, which may precede the draw).
    requestAnimationFrame(() => { info.painted = performance.now(); });
    frameStatus(info);
  }

  // ---- the render pump ------------------------------------------------
  let pumping = false, loading = 0, wantFrame = false, wantHist = false;
  let lastMotion = null;      // the newest motion event not yet in a frame
  function schedule() {
    if (pumping || dead || loading || !m.var) return;
    pumping = true;
    serial(pump).catch((e) => { if (!dead) setStatus(String(e), true); })
      .finally(() => { pumping = false; if (!dead && (changed().length || wantFrame)) schedule(); else settle(); });
  }
  async function pump() {
    while (!dead && !loading && m.var && (changed().length || wantFrame)) {
      const ch = changed();
      const lines = ch.map(([, l]) => l);
      for (const [c, l] of ch) sent[c] = l;
      const drag = m.camDrag || m.tfDrag || m.wheel;
      lines.push(moving() ? "RENDER LATEST" : "RENDER");
      const timeMoved = ch.some(([c]) => c === "TIME" || c.startsWith("INDEX "));
      if (timeMoved || wantHist) { lines.push("RANGE", "HISTOGRAM " + HIST_BINS); wantHist = false; }
      wantFrame = false;
      const motion = lastMotion;
      lastMotion = null;
      const t0 = performance.now();
      const replies = await send(lines);
      let frame = null;
      replies.forEach((rep, i) => {
        const line = lines[i];
        if (line.startsWith("TIME ") && rep.ok) timeReply(rep);
        else if (line === "RANGE" && rep.ok) rangeReply(rep);
        else if (line.startsWith("HISTOGRAM") && rep.ok) histReply(rep);
        else if (line.startsWith("RENDER") && rep.ok) {
          const fl = rep.data.find((d) => d.startsWith("FRAME "));
          if (!fl) return;                 // OK skipped
          const p = fl.split(" "), s = rep.status.split(" ");
          frame = {id: +p[1], width: +p[2], height: +p[3], pixfmt: p[4], encoding: p[5],
                   nbytes: +p[6], renderMs: s[2], encodeMs: s[3], drag, sent: t0,
                   motion: motion ? motion.t : null, motionSeq: motion ? motion.seq : null};
        }
      });
      if (frame) await showFrame(frame);
      // An error stays on the status line beside the frame's figures.
      const errs = replies.map((rep, i) => rep.ok ? null : rep.info || `${lines[i].split(" ")[0]}: ${rep.status}`)
        .filter((e) => e);
      if (errs.length) setStatus((frame ? lastStatus + " | " : "") + errs.join(" | "),
                                 replies.some((rep) => !rep.ok && !rep.info));
      if (m.playing) playNext();
    }
  }
  // Resolves once nothing is waiting: no change unsent, no request in flight.
  let settleWaiters = [];
  function settle() {
    if (pumping || changed().length || wantFrame || loading) return;
    const w = settleWaiters;
    settleWaiters = [];
    w.forEach((f) => f());
  }
  function idle() {
    return new Promise((res) => { settleWaiters.push(res); chain.then(() => settle()); });
  }

  // ---- replies --------------------------------------------------------
  function timeReply(rep) {
    const s = rep.status.split(" ");
    const date = rep.data.find((d) => d.startsWith("DATE "));
    const label = rep.data.find((d) => d.startsWith("LABEL "));
    let text = `step ${s[1]} of ${m.nt}`;
    if (date) text += ": " + date.slice(5);
    else if (label) text += ": " + label.slice(6);
    if (s[2] && s[2] !== "-") text += ` (t = ${s[2]} ${s.slice(3).join(" ")})`;
    $("timelabel").textContent = text;
  }
  function rangeReply(rep) {
    const s = rep.status.split(" ");
    if (s[1] === "-") return;
    m.stepLo = +s[1];
    m.stepHi = +s[2];
    drawTf();
  }
  function histReply(rep) {
    m.hist = rep.data.filter((d) => d.startsWith("BIN ")).map((d) => {
      const p = d.split(" ");
      return {lo: +p[1], hi: +p[2], n: +p[3]};
    });
    drawTf();
  }
  // The bands as the server holds them (STATE's SET lines).
  function adoptState(rep) {
    for (const d of rep.data) {
      if (d.startsWith("SET OPACITY ")) {
        const w = d.split(" ").slice(2).map(Number);
        m.alpha = [];
        for (let i = 0; i + 1 < w.length; i += 2) m.alpha.push({v: w[i], a: w[i + 1]});
        sent.OPACITY = alphaLine();
      } else if (d.startsWith("SET COLORMAP ")) {
        const w = d.split(" ").slice(2);
        if (w.length === 1) {
          m.cmap = {name: w[0]};
        } else {
          const pts = [];
          for (let i = 0; i + 3 < w.length; i += 4) pts.push(w.slice(i, i + 4).map(Number));
          m.cmap = {points: pts};
        }
        m.cmapLo = m.lo;
        m.cmapHi = m.hi;
        sent.COLORMAP = cmapLine();
      }
    }
    $("cmap").value = m.cmap.name || "custom";
  }
  function parseVarSummary(words) {
    // <var> <nx> <ny> <nz> <nt> <min> <max>
    m.var = words[0];
    m.nt = Math.max(1, +words[4]);
    if (words[5] !== "-") { m.lo = +words[5]; m.hi = +words[6]; }
    m.stepLo = m.lo;
    m.stepHi = m.hi;
    if (m.time >= m.nt) m.time = m.nt - 1;
    const tl = $("time");
    tl.max = String(m.nt - 1);
    tl.value = String(m.time);
    $("summary").textContent = `${words[0]}: ${words[1]} x ${words[2]} x ${words[3]}, ` +
      `${m.nt} step${m.nt > 1 ? "s" : ""}, ${words[5]} .. ${words[6]}`;
  }
  function infoReply(rep) {
    m.extras = [];
    for (const d of rep.data) {
      const p = d.split(" ");
      if (p[0] === "EXTRA") {
        m.extras.push({dim: p[1], size: +p[3]});
        m.index[p[1]] = +p[2];
        sent["INDEX " + p[1]] = `INDEX ${p[1]} ${p[2]}`;
      }
    }
    const sel = $("extradim");
    sel.textContent = "";
    for (const e of m.extras) sel.append(new Option(e.dim, e.dim));
    $("extrarow").classList.toggle("hidden", m.extras.length === 0);
    if (m.extras.length) {
      if (!m.extras.some((e) => e.dim === m.extraDim)) m.extraDim = m.extras[0].dim;
      sel.value = m.extraDim;
      showExtra();
    }
  }
  function showExtra() {
    const e = m.extras.find((x) => x.dim === m.extraDim);
    if (!e) return;
    $("extraidx").max = String(e.size - 1);
    $("extraidx").value = String(m.index[e.dim]);
    $("extraval").textContent = `${m.index[e.dim]} of ${e.size}`;
  }
  function varsReply(rep) {
    m.vars = [];
    for (const d of rep.data) {
      const p = d.split(" ");
      // VAR <name> <type> <dims> <units> <RENDERABLE|-> <long name>
      if (p[0] === "VAR" && p[5] === "RENDERABLE") m.vars.push({name: p[1], units: p[4]});
    }
    const sel = $("var");
    sel.textContent = "";
    for (const v of m.vars) sel.append(new Option(v.name, v.name));
  }
  function unitsOf(name) {
    const v = m.vars.find((x) => x.name === name);
    return v && v.units !== "-" ? v.units.replace(/_/g, " ") : "";
  }

  // ---- dataset, variable ----------------------------------------------
  // A raw brick's dimensions from its name, as splatview reads them:
  // name_NXxNYxNZ_type.raw (uint16le is uint16: bricks are little-endian).
  function rawArgs(name) {
    const mm = /_(\d+)x(\d+)x(\d+)_(uint8|uint16|int16|float32)(le)?\.raw$/i.exec(name);
    return mm ? `${mm[1]} ${mm[2]} ${mm[3]} ${mm[4].toLowerCase()}` : null;
  }
  function quote(name) {
    return /[\s"]/.test(name) || name === "" ?
      '"' + name.replace(/\\/g, "\\\\").replace(/"/g, '\\"') + '"' : name;
  }
  function unquote(word) {
    if (!word.startsWith('"')) return word;
    return word.slice(1, -1).replace(/\\(["\\])/g, "$1");
  }
  async function loadList() {
    const [rep] = await serial(() => send(["LIST"]));
    if (!rep.ok) return;
    m.files = rep.data.filter((d) => d.startsWith("FILE ")).map((d) => {
      const rest = d.slice(5);
      return unquote(rest.slice(0, rest.lastIndexOf(" ")));
    });
    const sel = $("file");
    sel.textContent = "";
    for (const f of m.files) sel.append(new Option(f, f));
    // Like splatview without -e: the first file that can be opened.
    const first = m.files.find((f) => !/\.raw$/i.test(f) || rawArgs(f));
    if (first) await openFile(first);
  }
  async function openFile(name, dims) {
    $("file").value = name;
    const raw = /\.raw$/i.test(name);
    $("rawrow").classList.toggle("hidden", !raw);
    let line = "OPEN " + quote(name);
    if (raw) {
      dims = dims || $("rawdims").value.trim() || rawArgs(name);
      if (!dims) { setStatus("OPEN: a raw brick needs its dimensions: nx ny nz type", true); return; }
      $("rawdims").value = dims;
      line += " " + dims;
    }
    stopPlay();
    loading++;
    let failed = false;
    try {
      await serial(async () => {
        const [rep] = await send([line]);
        if (!rep.ok) {          // the previous dataset stays open (docs/protocol.md, OPEN)
          if (m.file !== null) $("file").value = m.file;
          failed = true;
          return;
        }
        const w = rep.status.split(" ");
        m.file = name;
        m.time = 0;
        m.index = {};
        m.extras = [];
        resetSentAfterOpen();
        if (w[2] === "-") {
          m.var = null;
          setStatus(`OPEN: ${name} has no renderable variable`, true);
          return;
        }
        parseVarSummary(w.slice(2));
        const reps = await send(["INFO", "VARS", "STATE"]);
        varsReply(reps[1]);
        infoReply(reps[0]);
        adoptState(reps[2]);
        m.units = unitsOf(m.var);
        $("var").value = m.var;
      });
    } finally {
      loading--;
    }
    if (failed) schedule();     // what waited behind it; the error stays on the line
    else afterLoad();
  }
  // OPEN selects time 0 and every extra index 0, and resets the bands
  // (docs/protocol.md, OPEN and INDEX).
  function resetSentAfterOpen() {
    for (const k of Object.keys(sent)) if (k.startsWith("INDEX ")) delete sent[k];
    sent.TIME = "TIME 0";
  }
  async function selectVar(name) {
    if (!name) return;
    stopPlay();
    loading++;
    let failed = false;
    try {
      await serial(async () => {
        const [rep] = await send(["VAR " + name]);
        if (!rep.ok) { $("var").value = m.var; failed = true; return; }
        parseVarSummary(rep.status.split(" ").slice(1));
        // VAR keeps the time index when the variable has it; the reply
        // does not say which, so TIME is sent again.
        delete sent.TIME;
        const reps = await send(["INFO", "STATE"]);
        infoReply(reps[0]);
        adoptState(reps[1]);
        m.units = unitsOf(m.var);
      });
    } finally {
      loading--;
    }
    if (failed) schedule();
    else afterLoad();
  }
  function afterLoad() {
    wantFrame = true;
    wantHist = true;
    drawCbar();
    drawTf();
    schedule();
  }

  // ---- time and play --------------------------------------------------
  let playTimer = null, lastStepAt = 0;
  function setTime(t) {
    m.time = ((t % m.nt) + m.nt) % m.nt;
    stats.steps.push({t: performance.now(), time: m.time, playing: m.playing});
    $("time").value = String(m.time);
    schedule();
  }
  // TIME steps paced by the page: ANIMATE streams frames, which one POST
  // cannot carry.
  function playNext() {
    if (!m.playing || playTimer) return;
    const fps = Math.min(30, Math.max(0.5, +$("fps").value || 5));
    const wait = Math.max(0, lastStepAt + 1000 / fps - performance.now());
    playTimer = setTimeout(() => {
      playTimer = null;
      if (!m.playing) return;
      lastStepAt = performance.now();
      setTime(m.time + 1);
    }, wait);
  }
  function stopPlay() {
    m.playing = false;
    if (playTimer) { clearTimeout(playTimer); playTimer = null; }
    $("play").textContent = "play";
    $("play").classList.remove("on");
  }
  $("time").addEventListener("input", () => { stopPlay(); setTime(+$("time").value); });
  $("tstep").addEventListener("click", () => { stopPlay(); setTime(m.time + 1); });
  $("play").addEventListener("click", () => {
    if (m.playing) { stopPlay(); return; }
    if (m.nt < 2) return;
    m.playing = true;
    $("play").textContent = "pause";
    $("play").classList.add("on");
    lastStepAt = 0;
    playNext();
  });
  $("extradim").addEventListener("change", () => { m.extraDim = $("extradim").value; showExtra(); });
  $("extraidx").addEventListener("input", () => {
    m.index[m.extraDim] = +$("extraidx").value;
    showExtra();
    wantHist = true;
    schedule();
  });
  $("file").addEventListener("change", () => {
    const f = $("file").value;
    if (/\.raw$/i.test(f)) $("rawdims").value = rawArgs(f) || "";
    openFile(f);
  });
  $("rawdims").addEventListener("change", () => openFile($("file").value, $("rawdims").value.trim()));
  $("var").addEventListener("change", () => selectVar($("var").value));

  // ---- the view: drag, wheel, probe -----------------------------------
  let down = null, motionSeq = 0;
  function canvasXY(ev) {
    const r = view.getBoundingClientRect();
    return [Math.floor((ev.clientX - r.left) * view.width / r.width),
            Math.floor((ev.clientY - r.top) * view.height / r.height)];
  }
  const wrap180 = (a) => ((a + 180) % 360 + 360) % 360 - 180;
  view.addEventListener("pointerdown", (ev) => {
    if (ev.button !== 0) return;
    view.setPointerCapture(ev.pointerId);
    down = {x: ev.clientX, y: ev.clientY, az: m.az, el: m.el, moved: false};
  });
  view.addEventListener("pointermove", (ev) => {
    if (!down) return;
    const dx = ev.clientX - down.x, dy = ev.clientY - down.y;
    if (!down.moved && Math.abs(dx) + Math.abs(dy) < 4) return;
    if (!down.moved) { down.moved = true; stopPlay(); }
    // Dragging right turns the front right (splatview, client/events.c).
    m.az = wrap180(down.az - dx * DEG_PER_PIXEL);
    m.el = Math.min(90, Math.max(-90, down.el + dy * DEG_PER_PIXEL));
    m.camDrag = true;
    view.classList.add("dragging");
    lastMotion = {t: ev.timeStamp, seq: ++motionSeq};
    stats.motions.push(lastMotion);
    if (stats.motions.length > 5000) stats.motions.shift();
    schedule();
  });
  function release(ev) {
    if (!down) return;
    const d = down;
    down = null;
    view.classList.remove("dragging");
    if (d.moved) {
      m.camDrag = false;             // FORMAT and QUALITY go back: one lossless frame
      schedule();
    } else if (ev.type === "pointerup") {
      probe(...canvasXY(ev));
    }
  }
  view.addEventListener("pointerup", release);
  view.addEventListener("pointercancel", release);
  let wheelTimer = null;
  view.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    m.zoom = Math.min(100, Math.max(0.01, m.zoom * Math.pow(1.1, -ev.deltaY / 100)));
    m.wheel = true;
    clearTimeout(wheelTimer);
    wheelTimer = setTimeout(() => { m.wheel = false; schedule(); }, 250);
    schedule();
  }, {passive: false});
  async function probe(px, py) {
    if (!m.var) return;
    const [rep] = await serial(() => send([`PROBE ${px} ${py}`]));
    const out = $("probe");
    if (!rep.ok) {
      out.textContent = rep.status.startsWith("ERR 404") ? `(${px}, ${py}): the ray meets nothing` : rep.status;
      return;
    }
    const s = rep.status.split(" ");
    const coords = rep.data.filter((d) => d.startsWith("COORD ")).map((d) => d.slice(6));
    const u = m.units ? " " + m.units : "";
    out.textContent = `(${px}, ${py}): ${m.var} = ${s[4]}${u} at grid ${s[1]} ${s[2]} ${s[3]}` +
      (coords.length ? "; " + coords.join("; ") : "");
    api.lastProbe = {px, py, status: rep.status, coords};
  }

  // ---- classification: colour presets, the alpha band ----------------
  $("cmap").addEventListener("change", () => {
    m.cmap = {name: $("cmap").value};
    // A preset is stretched over the range the server holds now: the
    // step's (docs/protocol.md, COLORMAP).
    m.cmapLo = m.stepLo;
    m.cmapHi = m.stepHi;
    drawCbar();
    schedule();
  });
  // Both bands over the range of the step on screen (after TIME or INDEX
  // moved to values outside them): alpha points move in proportion, as
  // splatview moves them for RANGE ALL (docs/client.md); a preset is sent
  // again, which the server stretches over the step's range.
  $("fit").addEventListener("click", () => {
    if (!m.alpha.length || !(m.stepHi > m.stepLo)) return;
    const lo = m.alpha[0].v, hi = m.alpha[m.alpha.length - 1].v;
    m.alpha = m.alpha.map((p) => ({v: hi > lo ? m.stepLo + (p.v - lo) / (hi - lo) * (m.stepHi - m.stepLo) :
                                     m.stepLo, a: p.a}));
    m.alpha[m.alpha.length - 1].v = m.stepHi;
    if (m.cmap.name) {
      delete sent.COLORMAP;
    } else {
      const pts = m.cmap.points, c0 = pts[0][0], c1 = pts[pts.length - 1][0];
      m.cmap = {points: pts.map(([v, r, g, b]) => [c1 > c0 ? m.stepLo + (v - c0) / (c1 - c0) *
                                                   (m.stepHi - m.stepLo) : m.stepLo, r, g, b])};
    }
    m.cmapLo = m.stepLo;
    m.cmapHi = m.stepHi;
    drawTf();
    drawCbar();
    schedule();
  });
  const tf = $("tf");
  const tctx = tf.getContext("2d");
  const TF_PAD = 6;
  function tfDomain() {
    let lo = Math.min(m.lo, m.stepLo), hi = Math.max(m.hi, m.stepHi);
    for (const p of m.alpha) { lo = Math.min(lo, p.v); hi = Math.max(hi, p.v); }
    if (!(hi > lo)) hi = lo + 1;
    return [lo, hi];
  }
  const tfAmax = () => Math.max(1, ...m.alpha.map((p) => p.a));
  function tfToXY(p, dom, amax) {
    const w = tf.width - 2 * TF_PAD, h = tf.height - 2 * TF_PAD;
    return [TF_PAD + (p.v - dom[0]) / (dom[1] - dom[0]) * w, TF_PAD + h - p.a / amax * h];
  }
  function tfFromXY(x, y, dom, amax) {
    const w = tf.width - 2 * TF_PAD, h = tf.height - 2 * TF_PAD;
    return {v: dom[0] + (x - TF_PAD) / w * (dom[1] - dom[0]),
            a: Math.min(amax, Math.max(0, (TF_PAD + h - y) / h * amax))};
  }
  let tfFrozen = null;   // domain and scale held while a point is dragged
  function drawTf() {
    const W = tf.width, H = tf.height;
    tctx.clearRect(0, 0, W, H);
    const dom = tfFrozen ? tfFrozen.dom : tfDomain();
    const amax = tfFrozen ? tfFrozen.amax : tfAmax();
    // The histogram as log(1 + count) bars, as splatview draws it.
    const top = Math.max(1, ...m.hist.map((b) => Math.log1p(b.n)));
    tctx.fillStyle = "#555";
    for (const b of m.hist) {
      const x0 = tfToXY({v: b.lo, a: 0}, dom, amax)[0], x1 = tfToXY({v: b.hi, a: 0}, dom, amax)[0];
      const bh = Math.log1p(b.n) / top * (H - 2 * TF_PAD);
      tctx.fillRect(x0, H - TF_PAD - bh, Math.max(1, x1 - x0 - 0.5), bh);
    }
    tctx.strokeStyle = "#ffd54f";
    tctx.lineWidth = 1.5;
    tctx.beginPath();
    m.alpha.forEach((p, i) => {
      const [x, y] = tfToXY(p, dom, amax);
      if (i) tctx.lineTo(x, y); else tctx.moveTo(x, y);
    });
    tctx.stroke();
    tctx.fillStyle = "#fff";
    for (const p of m.alpha) {
      const [x, y] = tfToXY(p, dom, amax);
      tctx.fillRect(x - 3, y - 3, 6, 6);
    }
  }
  function tfEventXY(ev) {
    const r = tf.getBoundingClientRect();
    return [(ev.clientX - r.left) * tf.width / r.width, (ev.clientY - r.top) * tf.height / r.height];
  }
  function tfHit(x, y, dom, amax) {
    let best = -1, bd = 8;
    m.alpha.forEach((p, i) => {
      const [px, py] = tfToXY(p, dom, amax);
      const d = Math.hypot(px - x, py - y);
      if (d < bd) { bd = d; best = i; }
    });
    return best;
  }
  let tfDragIdx = -1;
  tf.addEventListener("pointerdown", (ev) => {
    if (ev.button !== 0 || !m.alpha.length) return;
    const [x, y] = tfEventXY(ev);
    tfFrozen = {dom: tfDomain(), amax: tfAmax()};
    let i = tfHit(x, y, tfFrozen.dom, tfFrozen.amax);
    if (i < 0) {
      const p = tfFromXY(x, y, tfFrozen.dom, tfFrozen.amax);
      i = m.alpha.findIndex((q) => q.v > p.v);
      if (i < 0) i = m.alpha.length;
      m.alpha.splice(i, 0, p);
      schedule();
    }
    tfDragIdx = i;
    tf.setPointerCapture(ev.pointerId);
    drawTf();
  });
  tf.addEventListener("pointermove", (ev) => {
    if (tfDragIdx < 0) return;
    const [x, y] = tfEventXY(ev);
    const p = tfFromXY(x, y, tfFrozen.dom, tfFrozen.amax);
    // A point moves between its neighbours: values stay non-decreasing.
    const prev = m.alpha[tfDragIdx - 1], next = m.alpha[tfDragIdx + 1];
    if (prev) p.v = Math.max(p.v, prev.v);
    if (next) p.v = Math.min(p.v, next.v);
    m.alpha[tfDragIdx] = p;
    m.tfDrag = true;
    drawTf();
    schedule();
  });
  function tfRelease() {
    if (tfDragIdx < 0) return;
    tfDragIdx = -1;
    tfFrozen = null;
    m.tfDrag = false;
    drawTf();
    schedule();
  }
  tf.addEventListener("pointerup", tfRelease);
  tf.addEventListener("pointercancel", tfRelease);
  tf.addEventListener("dblclick", (ev) => {
    const [x, y] = tfEventXY(ev);
    const i = tfHit(x, y, tfDomain(), tfAmax());
    if (i >= 0 && m.alpha.length > 2) { m.alpha.splice(i, 1); drawTf(); schedule(); }
  });
  // Where point i is on the page (for the browser test).
  function tfPointXY(i) {
    const r = tf.getBoundingClientRect();
    const [x, y] = tfToXY(m.alpha[i], tfDomain(), tfAmax());
    return [r.left + x * r.width / tf.width, r.top + y * r.height / tf.height];
  }

  // ---- colour bar -----------------------------------------------------
  const cbar = $("cbar");
  const cctx = cbar.getContext("2d");
  function cmapPoints() {
    if (m.cmap.points) return m.cmap.points;
    const pre = PRESETS[m.cmap.name] || PRESETS.gray;
    return pre.map(([t, r, g, b]) => [m.cmapLo + t * (m.cmapHi - m.cmapLo), r, g, b]);
  }
  function colourAt(pts, v) {
    if (v <= pts[0][0]) return pts[0].slice(1);
    for (let i = 1; i < pts.length; i++) {
      if (v <= pts[i][0]) {
        const a = pts[i - 1], b = pts[i], t = b[0] > a[0] ? (v - a[0]) / (b[0] - a[0]) : 1;
        return [1, 2, 3].map((k) => a[k] + t * (b[k] - a[k]));
      }
    }
    return pts[pts.length - 1].slice(1);
  }
  function drawCbar() {
    const W = cbar.width, H = cbar.height, top = 24, bot = H - 10, x0 = 4, sw = 22;
    cctx.clearRect(0, 0, W, H);
    if (!m.var) return;
    const pts = cmapPoints();
    const lo = pts[0][0], hi = pts[pts.length - 1][0];
    for (let y = top; y < bot; y++) {
      const v = hi - (y - top) / (bot - top - 1) * (hi - lo);
      const c = colourAt(pts, v).map((x) => Math.round(255 * Math.min(1, Math.max(0, x))));
      cctx.fillStyle = `rgb(${c[0]},${c[1]},${c[2]})`;
      cctx.fillRect(x0, y, sw, 1);
    }
    cctx.fillStyle = "#e8e8e8";
    cctx.font = "11px sans-serif";
    cctx.textBaseline = "middle";
    const labels = [];
    for (let k = 0; k < 5; k++) {
      const v = hi - k / 4 * (hi - lo);
      const y = top + k / 4 * (bot - top - 1);
      const t = num(v, 4);
      labels.push(t);
      cctx.fillRect(x0 + sw, y, 4, 1);
      cctx.fillText(t, x0 + sw + 6, y);
    }
    cctx.textBaseline = "top";
    cctx.fillText(m.units || "", x0, 4);
    api.colorbar = {lo, hi, units: m.units, labels};
  }

  // ---- lighting, render settings --------------------------------------
  function bindLight(k) {
    const l = m.lights[k];
    const ids = [`l${k}az`, `l${k}el`, `l${k}i`];
    $(ids[0]).value = String(Math.round(l.az));
    $(ids[1]).value = String(Math.round(l.el));
    $(ids[2]).value = String(l.i);
    for (const id of ids) {
      $(id).addEventListener("input", () => {
        l.az = +$(ids[0]).value;
        l.el = +$(ids[1]).value;
        l.i = +$(ids[2]).value;
        l.touched = true;
        schedule();
      });
    }
  }
  bindLight(0);
  bindLight(1);
  $("shade").addEventListener("change", () => { m.shade = $("shade").checked; schedule(); });
  $("renderer").addEventListener("change", () => { m.renderer = $("renderer").value; schedule(); });
  $("kernel").addEventListener("change", () => { m.kernel = $("kernel").value; schedule(); });
  $("quality").addEventListener("input", () => {
    m.quality = +$("quality").value;
    $("qval").textContent = String(m.quality);
    schedule();
  });
  $("reset").addEventListener("click", () => { m.az = 0; m.el = 0; m.zoom = 1; schedule(); });

  // ---- save: the frame's PNG, downloaded by the browser --------------
  $("save").addEventListener("click", async () => {
    let blob = lastPng;
    if (!blob || (lastFrame && !lastFrame.lossless)) {
      const r = await serial(() => http("api/frame?s=" + session));
      if (r.status !== 200) { setStatus(`save: HTTP ${r.status}`, true); return; }
      blob = await r.blob();
    }
    const a = $("download");
    const ext = blob.type === "image/jpeg" ? "jpg" : "png";
    a.download = `splatd-${m.var || "frame"}-${lastFrame ? lastFrame.id : 0}.${ext}`;
    if (a.href.startsWith("blob:")) URL.revokeObjectURL(a.href);
    a.href = URL.createObjectURL(blob);
    a.click();
    api.saved = {name: a.download, bytes: blob.size, type: blob.type};
  });

  // ---- the token, asked once ------------------------------------------
  let asking = false;
  function askToken() {
    if (asking) return;
    asking = true;
    $("auth").classList.remove("hidden");
    $("token").focus();
  }
  $("auth").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const tok = $("token").value;
    if (/[\s"]/.test(tok) || !tok) { setStatus("AUTH: the token is one word", true); return; }
    const [rep] = await serial(() => send(["AUTH " + tok]));
    $("token").value = "";
    if (!rep.ok) return;
    asking = false;
    $("auth").classList.add("hidden");
    setStatus("authenticated");
    loadList();
  });

  const api = {cmd, session, idle, stats, model: m, sent, tfPointXY,
               get lastFrame() { return lastFrame; }, get status() { return lastStatus; },
               colorbar: null, lastProbe: null, saved: null, openFile, selectVar};
  window.splatd = api;
  drawTf();
  if (session && !/SPLATD/.test(session)) loadList();
  else setStatus("open this page from splatd --http-port", true);
})();
