// torchglare view: the response stage in a WebGL2 fragment shader on the stimulus the server sent.
"use strict";
(() => {
  const RESPONSE = ["ref_white", "ref_black", "k_cone", "k_rod", "rod_saturation", "background", "encoding"];
  const SCENE = ["exposure", "fov", "pupil_radius", "particle_density", "particle_seed", "particle_radius", "depiction",
                 "sources", "point_size", "method", "spectrum",
                 "max_wavelengths", "max_window", "max_pupil_size"];
  const INTEGERS = new Set(["particle_seed", "max_wavelengths", "max_window", "max_pupil_size", "point_size"]);
  const OPTIONAL = new Set(["pupil_radius", "particle_density", "particle_radius", "max_wavelengths", "max_window"]);
  const $ = (id) => document.getElementById(id);
  const canvas = $("view");
  let gl, program, texture, width = 0, height = 0, aliasing = NaN, state = {}, constants = null, posting = Promise.resolve();

  function showError(message) { $("error").textContent = message || ""; }
  function setReady(ready) { document.body.dataset.ready = ready ? "1" : "0"; $("busy").textContent = ready ? "" : "computing…"; }

  async function request(url, options) {
    const reply = await fetch(url, options);
    const type = reply.headers.get("Content-Type") || "";
    if (!reply.ok) {
      const body = type.includes("json") ? await reply.json() : { error: await reply.text() };
      throw new Error(body.error || reply.statusText);
    }
    return type.includes("json") ? reply.json() : reply;
  }

  function compile(type, source) {
    const shader = gl.createShader(type);
    gl.shaderSource(shader, source);
    gl.compileShader(shader);
    if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(shader));
    return shader;
  }

  const VERTEX = "#version 300 es\nvoid main() { vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));" +
                 " gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0); }";

  function uniform(name) { return gl.getUniformLocation(program, name); }

  function setConstants(c) {
    gl.useProgram(program);
    for (const kind of ["cone", "rod"]) {
      const fit = c[kind];
      if (fit.poly.length > 12) throw new Error(`the ${kind} fit has ${fit.poly.length} coefficients; the shader holds 12`);
      gl.uniform1f(uniform(kind + "_level_one"), fit.level_one);
      gl.uniform1f(uniform(kind + "_span"), fit.span);
      gl.uniform1f(uniform(kind + "_slope"), fit.slope);
      const poly = new Float32Array(12);
      poly.set(fit.poly);
      gl.uniform1fv(uniform(kind + "_poly[0]"), poly);
      gl.uniform1i(uniform(kind + "_degree"), fit.poly.length);
    }
    const m = c.lms_to_rgb;  // rows are RGB; GLSL matrices are column-major
    gl.uniformMatrix3fv(uniform("lms_to_rgb"), false, new Float32Array([0, 1, 2].flatMap((j) => [m[0][j], m[1][j], m[2][j]])));
    for (const k of ["threshold", "linear_slope", "scale", "offset", "exponent"]) gl.uniform1f(uniform("srgb_" + k), c.srgb[k]);
  }

  async function setup() {
    gl = canvas.getContext("webgl2", { preserveDrawingBuffer: true, antialias: false, premultipliedAlpha: false });
    if (!gl) throw new Error("this browser has no WebGL2");
    const fragment = await (await request("/static/response.frag")).text();
    program = gl.createProgram();
    gl.attachShader(program, compile(gl.VERTEX_SHADER, VERTEX));
    gl.attachShader(program, compile(gl.FRAGMENT_SHADER, fragment));
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error("shader: " + gl.getProgramInfoLog(program));
    gl.bindVertexArray(gl.createVertexArray());
    texture = gl.createTexture();
    setConstants(constants);
  }

  async function loadStimulus() {
    const reply = await request("/api/stimulus");
    width = +reply.headers.get("X-Width");
    height = +reply.headers.get("X-Height");
    aliasing = parseFloat(reply.headers.get("X-Pupil-Aliasing") || "NaN");
    const data = new Float32Array(await reply.arrayBuffer());
    upload(data, width, height);
  }

  function upload(data, w, h) {
    width = w; height = h;
    canvas.width = w; canvas.height = h;
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, texture);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, w, h, 0, gl.RGBA, gl.FLOAT, data);
    for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
    for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T]) gl.texParameteri(gl.TEXTURE_2D, p, gl.CLAMP_TO_EDGE);
  }

  function draw() {
    gl.useProgram(program);
    gl.viewport(0, 0, width, height);
    gl.uniform1i(uniform("stimulus"), 0);
    gl.uniform1i(uniform("image_height"), height);
    for (const name of ["ref_black", "ref_white", "k_cone", "k_rod", "rod_saturation", "background"]) gl.uniform1f(uniform(name), state[name]);
    gl.uniform1i(uniform("srgb"), state.encoding === "srgb" ? 1 : 0);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }

  function valueOf(name) {
    const el = $(name);
    if (el.tagName === "SELECT" || el.type === "text") return el.value;
    if (el.value.trim() === "") return OPTIONAL.has(name) ? null : NaN;
    return INTEGERS.has(name) ? parseInt(el.value, 10) : parseFloat(el.value);
  }

  function fillInputs() {
    for (const name of [...RESPONSE, ...SCENE]) {
      const v = state[name];
      $(name).value = v === null || v === undefined ? "" : v;
    }
    // the plan's bound on the particle halos folded back by a capped pupil grid (they tint the glare blue-green)
    const folded = aliasing > 1 ? ` · particle halos fold back at ${aliasing.toPrecision(2)} JND (raise max pupil size)` : "";
    $("status").textContent = `${state.source}: ${width}×${height}${folded}`;
  }

  function post(values) {  // in order; the promise says whether the stimulus changed
    const next = posting.then(() => request("/api/state", { method: "POST", headers: { "Content-Type": "application/json" },
                                                             body: JSON.stringify(values) }));
    posting = next.catch(() => {});
    return next;
  }

  let timer = null, pending = {};
  function onResponseInput(name) {
    const v = valueOf(name);
    if (typeof v === "number" && !(Number.isFinite(v) && v >= 0)) return showError(`${name}: expected a number ≥ 0`);
    state[name] = v;
    draw();
    pending[name] = v;
    clearTimeout(timer);
    timer = setTimeout(() => {
      const values = pending; pending = {};
      post(values).then(() => showError(""), (e) => showError(e.message));
    }, 100);
  }

  // a computation on the server: show its tqdm bars while it runs, then the new stimulus and settings
  async function computing(start) {
    setReady(false);
    const poll = setInterval(async () => {
      try {
        const p = await request("/api/progress");
        if (document.body.dataset.ready === "0") $("busy").textContent = "computing… " + p.bars.map((b) => `${b.desc} ${b.n}/${b.total ?? "?"}`).join(", ");
      } catch (e) { /* the next poll tries again */ }
    }, 250);
    try {
      const reply = await start();
      state = reply.state;
      if (reply.recomputed !== false) await loadStimulus();
      fillInputs();
      draw();
      showError("");
    } catch (e) {
      showError(e.message);
    } finally {
      clearInterval(poll);
      setReady(true);
    }
  }

  const recompute = (values) => computing(() => post(values));

  async function flush() {
    clearTimeout(timer);
    if (Object.keys(pending).length) { const values = pending; pending = {}; await post(values); }
    await posting;
  }

  function download(url, name) {
    const a = document.createElement("a");
    a.href = url; a.download = name; document.body.appendChild(a); a.click(); a.remove();
  }

  const onUpload = (file) => computing(() => request("/api/upload?name=" + encodeURIComponent(file.name),
                                                      { method: "POST", body: file }));

  async function onClick(event) {
    const rect = canvas.getBoundingClientRect();
    const x = Math.floor((event.clientX - rect.left) * width / rect.width);
    const y = Math.floor((event.clientY - rect.top) * height / rect.height);
    try {
      const info = await request(`/api/source?x=${x}&y=${y}`);
      const box = $("source");
      box.textContent = "";
      const text = document.createElement("pre");
      text.textContent = info.lines.join("\n");
      box.appendChild(text);
      for (const src of info.plots) { const img = document.createElement("img"); img.src = src; box.appendChild(img); }
      showError("");
    } catch (e) { showError(e.message); }
  }

  async function main() {
    setReady(false);
    try {
      [constants, state] = await Promise.all([request("/api/constants"), request("/api/state")]);
      for (const e of constants.encodings) { const o = document.createElement("option"); o.textContent = e; $("encoding").appendChild(o); }
      await setup();
      await loadStimulus();
      fillInputs();
      draw();
    } catch (e) {
      showError(e.message);
      throw e;
    } finally {
      setReady(true);
    }
    for (const name of RESPONSE) $(name).addEventListener("input", () => onResponseInput(name));
    for (const name of SCENE) $(name).addEventListener("change", () => recompute({ [name]: valueOf(name) }));
    $("apply").addEventListener("click", () => recompute(Object.fromEntries(SCENE.map((n) => [n, valueOf(n)]))));
    $("upload").addEventListener("change", (e) => e.target.files.length && onUpload(e.target.files[0]));
    $("export_png").addEventListener("click", async () => { await flush(); download("/api/export.png", "torchglare-view.png"); });
    $("export_exr").addEventListener("click", () => download("/api/export.exr", "torchglare-view.exr"));
    $("export_json").addEventListener("click", async () => {
      await flush();
      const s = await request("/api/state");
      download(URL.createObjectURL(new Blob([JSON.stringify(s, null, 2)], { type: "application/json" })), "torchglare-settings.json");
    });
    canvas.addEventListener("click", onClick);
  }

  // for tools and tests: the drawn pixels (RGBA, rows from the top) and the time of redraws
  window.torchglare = {
    flush,
    pixels() {
      const out = new Uint8Array(width * height * 4);
      gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, out);
      const rows = [];
      for (let y = height - 1; y >= 0; --y) rows.push(Array.from(out.subarray(y * width * 4, (y + 1) * width * 4)));
      return { width, height, rows };
    },
    // n redraws of a synthetic w×h stimulus (each finished with a one-pixel read): ms per frame
    benchmark(w, h, n) {
      const data = new Float32Array(w * h * 4);
      for (let i = 0; i < data.length; ++i) data[i] = Math.exp((i % 997) / 50.0) * 1e-3;
      const saved = [width, height];
      upload(data, w, h);
      const one = new Uint8Array(4);
      draw(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, one);
      const times = [];
      for (let i = 0; i < n; ++i) {
        state.ref_white *= 1.001;
        const t0 = performance.now();
        draw(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, one);
        times.push(performance.now() - t0);
      }
      times.sort((a, b) => a - b);
      return { median: times[n >> 1], min: times[0], max: times[n - 1], width: w, height: h, saved };
    },
  };
  main();
})();
