// The explorer's page script: wires the controls to the wasm module. Everything computed
// — parsing, the demo dataset, fits, charts, read-outs, exports — is Rust (web/src); this
// file keeps the page's state, talks to the workers and moves bytes around.
// @ts-check
/* global wasm_bindgen */
'use strict';

(() => {
  /**
   * An element of the page by id, as the markup (index.html) makes it: an input, a
   * select, a canvas… (`any`: tsc checks the calls into the wasm module, not the markup).
   * @param {string} id
   * @returns {any}
   */
  const $ = (id) => document.getElementById(id);
  /**
   * The elements under `root` matching `selector` (the page's inputs and buttons).
   * @param {string} selector
   * @param {ParentNode} [root]
   * @returns {any[]}
   */
  const all = (selector, root = document) => [...root.querySelectorAll(selector)];
  const canvas = $('chart-brdf');
  const status = $('status');
  const message = $('message');
  const dark = window.matchMedia('(prefers-color-scheme: dark)');
  const inline = window.SPECULA_INLINE;

  // ---- wasm in the page and in workers ------------------------------------------------
  function wasmBytes() {
    const bin = atob(inline.wasm);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i += 1) bytes[i] = bin.charCodeAt(i);
    return bytes;
  }
  const wasmUrl = new URL('web/pkg/specula_web_bg.wasm', document.baseURI).href;
  let workerUrl = null;
  // The module, compiled once by the page and handed to every worker (a
  // WebAssembly.Module is structured-cloneable): no worker fetches or compiles
  // it again — offline, nothing but the page's own first fetch is needed.
  /** @type {WebAssembly.Module | null} */
  let wasmModule = null;

  // A worker with its own wasm instance, ready when the promise resolves.
  function makeWorker() {
    let worker;
    if (inline) {
      workerUrl ??= URL.createObjectURL(new Blob([inline.pkg, '\n', inline.worker], { type: 'text/javascript' }));
      worker = new Worker(workerUrl);
      worker.postMessage(wasmModule ? { type: 'init', module: wasmModule } : { type: 'init', wasm: wasmBytes().buffer });
    } else {
      worker = new Worker(new URL('web/worker.js', document.baseURI));
      worker.postMessage(wasmModule ? { type: 'init', module: wasmModule } : { type: 'init', url: wasmUrl });
    }
    const pending = new Map();
    let nextId = 0;
    let failReady;
    const ready = new Promise((resolve, reject) => {
      failReady = reject;
      worker.onmessage = (e) => {
        const m = e.data;
        if (m.type === 'ready') return resolve();
        if (m.type === 'failed') return reject(new Error(m.error));
        if (m.type === 'progress') return pending.get(m.id)?.progress?.(m.done, m.total);
        const p = pending.get(m.id);
        pending.delete(m.id);
        if (p) (m.ok ? p.resolve(m.result) : p.reject(new Error(m.error)));
      };
      // Firefox reports a worker script that cannot load with a plain Event (no message).
      worker.onerror = (e) => reject(new Error(e.message || 'a worker could not start (its script did not load)'));
    });
    return {
      ready,
      call(msg, transfer = [], progress = undefined) {
        const id = nextId++;
        return new Promise((resolve, reject) => {
          pending.set(id, { resolve, reject, progress });
          worker.postMessage({ ...msg, id }, transfer);
        });
      },
      terminate() {
        worker.terminate();
        failReady(new Error('cancelled')); // no effect once ready
        for (const p of pending.values()) p.reject(new Error('cancelled'));
        pending.clear();
      },
    };
  }

  // ---- state ----------------------------------------------------------------------------
  let explorer = null;
  const sets = new Map(); // handle -> summary
  const state = {
    dataset: null,
    samples: [],
    pols: [],
    lambda: null, // the defaults come from Rust (Explorer.default_view) once wasm is in
    thetaI: null,
    view: 'curves',
    param: 'm',
    model: null, // slider model (JSON string)
    overlay: null, // another dataset drawn over this one
    // The hemisphere view: data, model or residual, as a disc or a 3-D lobe turned by yaw
    // and pitch (degrees).
    hemi: { show: 'data', kind: 'disc', yaw: 30, pitch: 20 },
  };
  let fits = []; // the fits shown in the results table (at most 12)
  let firstFit = null; // the first fit of the last batch (sliders, .bsdf export)
  let fitNames = []; // its parameter names (the spectra view's choices)
  let comparison = null;

  function readHash() {
    const h = new URLSearchParams(location.hash.slice(1));
    if (h.has('view')) state.view = h.get('view');
    if (h.has('samples')) state.samples = h.get('samples').split(',').filter(Boolean);
    if (h.has('pols')) state.pols = h.get('pols').split(',').filter(Boolean);
    if (h.has('lambda')) state.lambda = Number(h.get('lambda'));
    if (h.has('theta_i')) state.thetaI = Number(h.get('theta_i'));
    if (h.has('param')) state.param = h.get('param');
    if (h.has('hemi_show')) state.hemi.show = h.get('hemi_show');
    if (h.has('hemi_kind')) state.hemi.kind = h.get('hemi_kind');
    if (h.has('yaw')) state.hemi.yaw = Number(h.get('yaw'));
    if (h.has('pitch')) state.hemi.pitch = Number(h.get('pitch'));
    hemiControls();
    if (h.has('models')) {
      const want = h.get('models').split(',').filter(Boolean);
      for (const m of want) if (m.includes('+')) pairBox(m);
      for (const box of all('input[name=model]')) box.checked = want.includes(box.value);
    }
  }
  function writeHash() {
    const h = new URLSearchParams({
      view: state.view,
      samples: state.samples.join(','),
      pols: state.pols.join(','),
      lambda: String(state.lambda),
      theta_i: String(state.thetaI),
      param: state.param,
      models: selectedModels().join(','),
      hemi_show: state.hemi.show,
      hemi_kind: state.hemi.kind,
      yaw: String(state.hemi.yaw),
      pitch: String(state.hemi.pitch),
    });
    history.replaceState(null, '', `#${h}`);
  }

  function selectedModels() {
    return all('input[name=model]:checked').map((b) => b.value);
  }
  // The checkbox of the two- or three-lobe model `a+b` / `a+b+c` (lobe 1 a, lobe 2 b,
  // lobe 3 c), added to the model choices if it is not there yet.
  function pairBox(name) {
    let box = all('input[name=model]').find((b) => b.value === name);
    if (box) return box;
    const text = (v) => [...$('pair-a').options].find((o) => o.value === v)?.textContent ?? v;
    const label = document.createElement('label');
    box = document.createElement('input');
    box.type = 'checkbox';
    box.name = 'model';
    box.value = name;
    label.append(box, ` ${name.split('+').map(text).join(' + ')}`);
    $('models').append(label);
    return box;
  }
  function modelsChanged() {
    writeHash();
    slidersFromData();
  }
  function request(models = selectedModels()) {
    return JSON.stringify({
      models,
      normalization: $('normalization').value,
      fresnel: $('fresnel').value,
      shadowing: $('shadowing').value,
      scale: $('scale').value,
      weighted: $('weighted').checked,
      starts: Math.max(0, Math.floor(Number($('starts').value)) || 0),
      limits: limits(),
      filter: {
        theta_r_max_deg: $('theta-r-max').value === '' ? undefined : Number($('theta-r-max').value),
        min_brdf_sr: $('min-brdf').value === '' ? undefined : Number($('min-brdf').value),
      },
      // The instrument's response (FitRequest.response, checked in Rust): the detector's
      // Ω_r and the beam's divergence; no Ω_r, the point model.
      response: $('response-omega').value === '' ? undefined : {
        omega_r_sr: Number($('response-omega').value),
        beam_divergence_deg: $('response-divergence').value === '' ? 0 : Number($('response-divergence').value),
      },
    });
  }
  // Bounds and fixed values from the parameter rows: {name: {min, max, fixed}}.
  function limits() {
    const out = {};
    for (const row of all('#sliders .param')) {
      const name = row.dataset.param;
      const val = (sel) => { const v = /** @type {HTMLInputElement} */ (row.querySelector(sel)).value; return v === '' ? undefined : Number(v); };
      const l = { min: val('.min'), max: val('.max') };
      if (/** @type {HTMLInputElement} */ (row.querySelector('.fixed')).checked) l.fixed = Number(row.querySelector('output').dataset.value);
      if (l.min !== undefined || l.max !== undefined || l.fixed !== undefined) out[name] = l;
    }
    return out;
  }
  function view(extra = {}) {
    return JSON.stringify({
      kind: state.view,
      dataset: state.dataset,
      samples: state.samples,
      pols: state.pols,
      lambda_nm: state.lambda,
      theta_i_deg: state.thetaI,
      dark: dark.matches,
      param: state.param,
      overlay: state.overlay,
      ...extra,
    });
  }

  // The message line: errors (the default) in the alert colour, news plainly.
  function say(text, kind = 'error') {
    message.textContent = text;
    message.dataset.kind = kind;
  }

  // ---- drawing --------------------------------------------------------------------------
  let frame = 0;
  let lastDrawn = null; // what the last drawing resolved (series, θr axis, notes)
  function redraw() {
    cancelAnimationFrame(frame);
    frame = requestAnimationFrame(drawNow);
  }
  // The hemisphere view's description (HemisphereView, checked in Rust); free it after use.
  function hemiView(isDark = dark.matches) {
    return new wasm_bindgen.HemisphereView(state.dataset, state.samples[0] ?? '', state.pols[0] ?? 'unpolarized',
      state.lambda, state.thetaI, state.hemi.show, state.hemi.kind, state.hemi.yaw, state.hemi.pitch, isDark);
  }
  // The hemisphere controls as the state says.
  function hemiControls() {
    $('hemi-show').value = state.hemi.show;
    $('hemi-kind').value = state.hemi.kind;
    $('hemi-yaw').value = String(state.hemi.yaw);
    $('hemi-pitch').value = String(state.hemi.pitch);
    $('hemi-yaw-out').textContent = `${state.hemi.yaw}°`;
    $('hemi-pitch-out').textContent = `${state.hemi.pitch}°`;
  }
  function drawHemisphere() {
    const t0 = performance.now();
    let v;
    try {
      v = hemiView();
      const d = explorer.draw_hemisphere(canvas, v);
      const ms = performance.now() - t0;
      canvas.dataset.drawMs = ms.toFixed(1);
      const s = sets.get(state.dataset);
      status.textContent = `${s.name}: the hemisphere at θi = ${d.theta_i_deg}°, λ = ${d.lambda_nm} nm, ${d.cells - d.missing} of ${d.cells} cells with a value (drawn in ${ms.toFixed(0)} ms).`;
      $('notes').replaceChildren(cell('li', `Values: ${d.source}.`));
      lastDrawn = { kind: 'hemisphere', theta_i_deg: d.theta_i_deg, lambda_nm: d.lambda_nm, cells: d.cells, missing: d.missing, source: d.source, notes: [] };
      d.free();
      focusMark(null);
    } catch (error) {
      say(`Cannot draw this view: ${error.message ?? error}`);
    } finally {
      v?.free();
    }
    writeHash();
  }
  function drawNow() {
    if (state.dataset === null) {
      wasm_bindgen.draw_demo_chart(canvas, dark.matches);
      return;
    }
    if (state.view === 'hemisphere') return drawHemisphere();
    const t0 = performance.now();
    try {
      const drawn = JSON.parse(explorer.draw(canvas, view()));
      const ms = performance.now() - t0;
      canvas.dataset.drawMs = ms.toFixed(1);
      const s = sets.get(state.dataset);
      const where = `${drawn.points} points at θi = ${drawn.theta_i_deg}°, λ = ${drawn.lambda_nm} nm`;
      status.textContent = `${s.name}: ${drawn.series} series, ${where} (drawn in ${ms.toFixed(0)} ms).`;
      $('notes').replaceChildren(...drawn.notes.map((n) => cell('li', n)));
      lastDrawn = drawn;
      focusMark(null);
    } catch (error) {
      say(`Cannot draw this view: ${error.message ?? error}`);
    }
    writeHash();
  }

  // ---- datasets and selection controls --------------------------------------------------
  function choiceBoxes(container, values, chosen, labelOf, onChange) {
    container.replaceChildren(
      ...values.map((v) => {
        const label = document.createElement('label');
        const box = document.createElement('input');
        box.type = 'checkbox';
        box.value = v;
        box.checked = chosen.includes(v);
        box.addEventListener('change', () => onChange(all('input:checked', container).map((b) => b.value)));
        label.append(box, ` ${labelOf(v)}`);
        return label;
      }),
    );
  }

  function showDataset(handle) {
    state.dataset = handle;
    loading(false);
    const s = sets.get(handle);
    $('dataset').value = String(handle);
    const ids = s.samples.map((x) => x.id);
    state.samples = state.samples.filter((x) => ids.includes(x));
    if (!state.samples.length) state.samples = ids;
    state.pols = state.pols.filter((p) => s.polarizations.includes(p));
    if (!state.pols.length) state.pols = s.polarizations.slice(0, 2);
    const near = (vals, t) => vals.reduce((a, b) => (Math.abs(b - t) < Math.abs(a - t) ? b : a), vals[0]);
    state.lambda = near(s.wavelengths_nm, state.lambda);
    state.thetaI = near(s.theta_i_deg, state.thetaI);
    choiceBoxes($('samples'), ids, state.samples, (id) => {
      const m = s.samples.find((x) => x.id === id);
      return m.ra_um != null ? `${id} (Ra ${m.ra_um} µm)` : id;
    }, (v) => { state.samples = v; redraw(); });
    choiceBoxes($('pols'), s.polarizations, state.pols, (p) => p, (v) => { state.pols = v; redraw(); });
    const lam = $('lambda');
    lam.min = 0;
    lam.max = s.wavelengths_nm.length - 1;
    lam.value = s.wavelengths_nm.indexOf(state.lambda);
    $('lambda-out').textContent = `${state.lambda} nm`;
    $('theta-i').replaceChildren(...s.theta_i_deg.map((t) => new Option(`${t}°`, t, false, t === state.thetaI)));
    $('weighted').checked = s.has_sigma && $('weighted').dataset.touched !== 'true';
    fits = [];
    firstFit = null;
    fitNames = [];
    comparison = null;
    renderResults();
    setView(state.view);
  }

  // Opens a dataset the worker encoded a step per turn of the event loop, each sized to
  // take about 16 ms by the last one's rate, so the page stays responsive while a large
  // one (the demo: 2.9 M rows) is copied in and checked with its curve index, on a slow
  // or busy machine too.
  // One at a time: the page's instance opens one dataset in chunks.
  let opening = Promise.resolve();
  function addDataset(name, bytes) {
    const run = opening.then(() => openInChunks(name, bytes));
    opening = run.catch(() => {});
    return run;
  }
  async function openInChunks(name, bytes) {
    const begin = performance.now();
    const total = explorer.open_begin(name, new Uint8Array(bytes));
    const beginMs = performance.now() - begin;
    let longest = 0;
    let rows = 10000;
    for (let done = 0; done < total;) {
      const t0 = performance.now();
      const before = done;
      done = explorer.open_step(rows);
      const ms = performance.now() - t0;
      longest = Math.max(longest, ms);
      // By the rows this step did (the last of a stage may do fewer than asked), at most
      // twice the last step's (one fast step does not make the next one long).
      const next = Math.round((done - before) * 16 / Math.max(ms, 1));
      rows = Math.min(2 * rows, 1 << 24, Math.max(5000, next));
      await new Promise((resolve) => { setTimeout(resolve, 0); });
    }
    const t0 = performance.now();
    const handle = explorer.open_finish();
    const finish = performance.now() - t0;
    // The longest main-thread steps of opening (the browser bench reports them).
    document.body.dataset.openMs = Math.max(longest, finish).toFixed(0);
    document.body.dataset.openStepMs = longest.toFixed(0);
    document.body.dataset.openFinishMs = finish.toFixed(0);
    // The bytes' copy into the instance, and the whole open from it to the handle.
    document.body.dataset.openBeginMs = beginMs.toFixed(0);
    document.body.dataset.openTotalMs = (performance.now() - begin).toFixed(0);
    return listDataset(handle, name);
  }
  // A dataset the page's instance holds, in the dataset choices.
  function listDataset(handle, name) {
    const summary = JSON.parse(explorer.summary(handle));
    sets.set(handle, summary);
    $('dataset').append(new Option(`${name} (${summary.points.toLocaleString()} points)`, handle));
    $('overlay').append(new Option(name, handle));
    if (summary.warnings) say(`${name}: ${summary.warnings}`, 'warning');
    return handle;
  }

  function readOptions() {
    const num = (id) => ($(id).value === '' ? undefined : Number($(id).value));
    return JSON.stringify({
      format: $('opt-format').value || undefined,
      columns: $('opt-columns').value || undefined,
      angle_unit: $('opt-angles').value,
      sample: $('opt-sample').value || undefined,
      theta_i_deg: num('opt-theta-i'),
      lambda_nm: num('opt-lambda'),
      polarization: $('opt-pol').value || undefined,
    });
  }

  // A CSV of at least two parts of this size is parsed in parallel, a part per core.
  const PART_BYTES = 8e6;
  // A file to parse is its bytes (a Uint8Array) or the File itself (a Blob, which the
  // workers read themselves, each its own range: no copy of a large file through this page).
  const sizeOf = (src) => (src instanceof Blob ? src.size : src.length);
  // What a message carrying `x` (bytes or a Blob) transfers: the bytes' buffer.
  const transferOf = (x) => (x instanceof Blob ? [] : [x.buffer]);
  // The first `n` bytes of `src`.
  async function headOf(src, n) {
    return src instanceof Blob ? new Uint8Array(await src.slice(0, n).arrayBuffer()) : src.subarray(0, n);
  }
  // Where the first line feed at or after `t` in `src` is, or -1.
  async function lineFeedFrom(src, t) {
    if (!(src instanceof Blob)) return src.indexOf(10, t);
    for (let at = t; at < src.size; at += 1 << 16) {
      const i = new Uint8Array(await src.slice(at, at + (1 << 16)).arrayBuffer()).indexOf(10);
      if (i >= 0) return at + i;
    }
    return -1;
  }
  // Where a file is cut into `parts`: just after the first line feed at or past each
  // k/parts of it (web/src/work.rs checks each part but the last ends after one).
  async function csvCuts(src, parts) {
    const size = sizeOf(src);
    const at = [0];
    for (let k = 1; k < parts; k++) {
      const i = await lineFeedFrom(src, Math.max(Math.floor(size * k / parts), at[at.length - 1]));
      if (i < 0 || i + 1 >= size) break;
      at.push(i + 1);
    }
    at.push(size);
    return at;
  }
  // Parses a large CSV on a worker per core (web/src/work.rs csv_first_part, csv_part): the
  // whole file to the first worker, which reads the first part with the header; each later
  // part to its own worker with the file's first MiB for the header; then the later
  // parts' bytes joined in the first, in file order: the dataset one worker would give,
  // the same warnings and first error. What the parts cannot read (quotes, …) the first
  // worker parses whole. `null` if the file is not the project CSV (web/src/work.rs
  // reads_as_csv), too small for two parts, or there is one core: the caller then parses
  // it in one worker.
  async function parseInParts(name, src, options, onProgress) {
    const cores = Math.min(navigator.hardwareConcurrency || 1, 8);
    const n = Math.min(cores, Math.floor(sizeOf(src) / PART_BYTES));
    if (n < 2 || !wasm_bindgen.reads_as_csv(name, await headOf(src, 1 << 16), options)) return null;
    const at = await csvCuts(src, n);
    if (at.length < 3) return null;
    const workers = at.slice(1).map(() => makeWorker());
    try {
      // The later parts are sliced (bytes: copied) before the whole goes to the first worker.
      const head = src.slice(0, Math.min(at[1], 1 << 20));
      const later = workers.slice(1).map(async (w, j) => {
        const msg = { op: 'csv-part', name, head: head.slice(), bytes: src.slice(at[j + 1], at[j + 2]), options, last: j + 3 === at.length };
        await w.ready;
        return w.call(msg, [...transferOf(msg.head), ...transferOf(msg.bytes)]);
      });
      // Not awaited if the first part fails or is parsed whole (the workers are then stopped).
      for (const p of later) p.catch(() => {});
      await workers[0].ready;
      const whole = await workers[0].call({ op: 'csv-first', name, bytes: src, end: at[1], options }, transferOf(src), onProgress);
      if (whole) return { ...whole, workers: 1 };
      const parts = await Promise.all(later);
      const parsed = await workers[0].call({ op: 'csv-join', parts }, parts, onProgress);
      return { ...parsed, workers: workers.length };
    } finally {
      for (const w of workers) w.terminate();
    }
  }

  // Parses `data` (bytes, or a File the workers read) in fresh workers (a large file never
  // blocks the page) and opens the result.
  async function openBytes(name, data) {
    const progress = $('read-progress');
    progress.hidden = false;
    progress.removeAttribute('value');
    const src = data instanceof Blob || data instanceof Uint8Array ? data : new Uint8Array(data);
    const options = readOptions();
    let w = null;
    try {
      // Large files (a MERL file is 35 MB): the bar follows the parser through the file.
      const onProgress = sizeOf(src) >= 30e6 ? (done, total) => { progress.max = total; progress.value = done; } : undefined;
      const t0 = performance.now();
      let parsed = await parseInParts(name, src, options, onProgress);
      if (!parsed) {
        w = makeWorker();
        await w.ready;
        parsed = await w.call({ op: 'parse-parts', name, bytes: src, options }, transferOf(src), onProgress);
      }
      // The parse, from the file to the dataset encoded for this page (the browser bench
      // reports it), and the workers it took.
      document.body.dataset.parseMs = (performance.now() - t0).toFixed(0);
      document.body.dataset.parseWorkers = String(parsed.workers ?? 1);
      const handle = await addDataset(name, parsed.dataset);
      // A MERL file's grid stays with its curves: its hemisphere at any θi, its material fit.
      if (parsed.grid) explorer.attach_merl(handle, new Float64Array(parsed.grid));
      say(sets.get(handle).warnings ? `${name}: ${sets.get(handle).warnings}` : `${name} opened.`, sets.get(handle).warnings ? 'warning' : 'info');
      showDataset(handle);
      return handle;
    } catch (error) {
      // The previous dataset stays loaded and shown.
      say(`Cannot open ${error.message ?? error}`);
      throw error;
    } finally {
      w?.terminate();
      progress.hidden = true;
    }
  }

  // Files chosen or dropped: each to the workers as it is (they read it).
  async function openFiles(files) {
    for (const f of files) {
      try {
        await openBytes(f.name, f);
      } catch {
        // Shown in the message line.
      }
    }
  }


  // ---- fitting --------------------------------------------------------------------------
  // The fitting workers, kept from one batch to the next: each keeps its wasm instance
  // and the code V8 optimised while it fitted (a fresh worker runs its first few hundred
  // fits in baseline code, several times slower). Cancel terminates them.
  let pool = [];
  let batchRun = 0; // bumped by Cancel: a running batch stops handing out curves
  let materialWorker = null; // the material fit's worker, while it runs
  function cancelAll() {
    batchRun += 1;
    for (const w of pool) w.terminate();
    pool = [];
    materialWorker?.terminate();
    materialWorker = null;
  }

  // The material fit (web/src/explorer.rs material_input, work.rs material_fit): the
  // sample's points at this λ — a MERL file's channel resampled over its hemisphere — fitted
  // as one material in a worker with the first chosen model; the page keeps the fit (the
  // hemisphere view draws its model) and shows its parameters and per-θi residuals.
  async function materialFit() {
    if (state.dataset === null) return;
    const handle = state.dataset;
    const models = selectedModels();
    const req = request(models.length ? [models[0]] : ['beckmann']);
    // Every valid cell of a MERL file's channel goes to the worker as the grid itself (a
    // typed array, transferred); otherwise the points, as JSON.
    const all = /** @type {HTMLInputElement} */ ($('material-all')).checked;
    let note;
    let msg;
    let transfer = [];
    try {
      if (all) {
        const input = explorer.material_grid_input(handle, state.lambda);
        const values = input.take_values();
        msg = { op: 'material-fit-merl', values: values.buffer, channel: input.channel, name: input.name, request: req };
        transfer = [values.buffer];
        note = input.note;
        input.free();
      } else {
        const input = explorer.material_input(handle, state.samples[0] ?? '', state.pols[0] ?? 'unpolarized', state.lambda);
        msg = { op: 'material-fit', points: input.json(), request: req };
        note = input.note;
        input.free();
      }
    } catch (error) {
      $('fit-status').textContent = `Material fit: ${error.message ?? error}`;
      return;
    }
    busy(true, `material fit of ${note}…`);
    const t0 = performance.now();
    const w = makeWorker();
    materialWorker = w;
    try {
      await w.ready;
      const fit = await w.call(msg, transfer);
      const shown = explorer.set_material_fit(handle, fit, note, req);
      const ms = performance.now() - t0;
      renderMaterial(shown, ms);
      shown.free();
      $('fit-status').textContent = `Material fit in ${(ms / 1000).toFixed(2)} s.`;
      $('fit-status').dataset.materialMs = ms.toFixed(0);
      if (state.view === 'hemisphere') redraw();
    } catch (error) {
      $('fit-status').textContent = error.message === 'cancelled' ? 'Material fit cancelled.' : `Material fit failed: ${error.message ?? error}`;
    } finally {
      w.terminate();
      if (materialWorker === w) materialWorker = null;
      busy(false, $('fit-status').textContent);
    }
  }
  function renderMaterial(m, ms) {
    const box = $('material-results');
    const t = document.createElement('table');
    t.className = 'material';
    t.append(cell('caption', m.title));
    const head = document.createElement('tr');
    head.append(cell('th', 'parameter'), cell('th', 'value'), cell('th', '± s.e.'), cell('th', 'U (k = 2)'));
    t.append(head);
    const names = m.names;
    const values = m.values;
    const se = m.stderrs;
    const big = m.expanded;
    names.forEach((n, i) => {
      const r = document.createElement('tr');
      r.dataset.param = n;
      r.dataset.value = String(values[i]);
      r.append(cell('td', n), cell('td', num(values[i])), cell('td', Number.isNaN(se[i]) ? '—' : num(se[i])),
        cell('td', Number.isNaN(big[i]) ? 'not characterised' : num(big[i])));
      t.append(r);
    });
    const res = document.createElement('table');
    res.className = 'material-residuals';
    res.append(cell('caption', 'Residuals per θi (the fit\'s scale)'));
    const rh = document.createElement('tr');
    rh.append(cell('th', 'θi (°)'), cell('th', 'points'), cell('th', 'mean'), cell('th', 'RMS'));
    res.append(rh);
    const ti = m.theta_i_deg;
    const n = m.residual_n;
    const mean = m.residual_mean;
    const rms = m.residual_rms;
    ti.forEach((x, i) => {
      const r = document.createElement('tr');
      r.append(cell('td', String(x)), cell('td', String(n[i])), cell('td', num(mean[i])), cell('td', num(rms[i])));
      res.append(r);
    });
    box.replaceChildren(t, cell('p', m.stats, 'stats'), cell('p', `Points: ${m.points}.`, 'points'), res,
      cell('p', `Fitted in a worker in ${(ms / 1000).toFixed(2)} s; the Hemisphere view shows its model and residual.`));
  }
  function fitWorkers(n) {
    while (pool.length < n) pool.push(makeWorker());
    return pool.slice(0, n);
  }
  function busy(on, text = '') {
    for (const id of ['fit', 'compare', 'fit-all-lambda', 'material-fit']) $(id).disabled = on;
    $('cancel').disabled = !on;
    $('fit-progress').hidden = !on;
    $('fit-status').textContent = text;
  }

  // Fits the curves of `sel` with every selected model on a pool of workers. The page's
  // instance hands the curves out in chunks and gathers the results part by part, so no
  // step on this thread handles the whole batch at once.
  async function runBatch(sel, models = selectedModels()) {
    const total = explorer.batch_begin(state.dataset, JSON.stringify(sel));
    if (!total) throw new Error('no curve matches the selection');
    const req = request(models);
    const n = Math.max(1, Math.min(navigator.hardwareConcurrency || 2, 8, total));
    const run = batchRun;
    const mine = fitWorkers(n);
    const chunk = Math.max(1, Math.min(16, Math.ceil(total / (4 * n))));
    let done = 0;
    const bar = $('fit-progress');
    bar.max = total;
    bar.value = 0;
    const t0 = performance.now();
    let next = 0;
    let cancelled = false;
    try {
      // Two chunks in flight per worker: the next one waits in the worker's queue while
      // this thread takes in the last one's result, so no worker waits on this thread.
      await Promise.all(mine.flatMap((w) => [w, w]).map(async (w) => {
        await w.ready;
        while (next < total && run === batchRun) {
          const start = next;
          next += chunk;
          const count = Math.min(chunk, total - start);
          // The curves as columns, transferred (not copied, not JSON).
          const curves = explorer.batch_curves_encoded(start, count).buffer;
          const part = await w.call({ op: 'fit', curves, request: req }, [curves]);
          explorer.batch_add(part);
          done += count;
          bar.value = done;
          $('fit-status').textContent = `${done} / ${total} curves, ${((performance.now() - t0) / 1000).toFixed(1)} s`;
        }
      }));
    } catch (error) {
      if (error.message !== 'cancelled') {
        // The other workers stop too, and no instance that failed is reused: the next
        // batch starts fresh workers.
        cancelAll();
        throw error;
      }
      cancelled = true;
    }
    const out = JSON.parse(explorer.batch_end(12, cancelled));
    out.cancelled = cancelled;
    out.ms = performance.now() - t0;
    return out;
  }

  async function fitAction(kind) {
    if (state.dataset === null) return;
    const s0 = state.samples[0];
    const p0 = state.pols[0];
    let sel;
    if (kind === 'one') sel = { samples: [s0], pols: [p0], lambda_nm: state.lambda, theta_i_deg: state.thetaI };
    else if (kind === 'lambda') sel = { samples: [s0], pols: [p0], theta_i_deg: state.thetaI };
    else sel = { samples: state.samples, pols: state.pols, theta_i_deg: state.thetaI };
    const models = kind === 'all' && $('compare-set').value === 'all' ? ['all', 'pairs'] : selectedModels();
    busy(true, 'fitting…');
    try {
      const out = await runBatch(sel, models);
      fits = out.fits ?? [];
      firstFit = out.first;
      fitNames = firstFit ? firstFit.report.params.map((p) => p.name) : [];
      comparison = out.comparison;
      renderResults(out);
      const what = `${out.n_fits} fits, ${out.n_failures} failed, in ${(out.ms / 1000).toFixed(2)} s`;
      $('fit-status').textContent = out.cancelled ? `Cancelled: ${what}` : what;
      $('fit-status').dataset.ms = out.ms.toFixed(0);
      setView(kind === 'lambda' ? 'spectra' : 'fit');
      // The sliders and parameter rows: the fit with the most parameters (a pair's, if one
      // was fitted), so that every bound stays in view.
      if (kind === 'one' && firstFit) {
        const richest = fits.reduce((a, f) => (f.report.params.length > a.report.params.length ? f : a), firstFit);
        startSliders(JSON.stringify(richest.params), `the ${richest.model_name} fit`);
      } else {
        // The fits the sliders came from are replaced: their model is no longer drawn.
        explorer.clear_slider_model();
      }
    } catch (error) {
      $('fit-status').textContent = `Fit failed: ${error.message ?? error}`;
    } finally {
      busy(false, $('fit-status').textContent);
    }
  }

  // The budget of the measured point under the pointer (budget.rs PointBudget): its σ and
  // σ_run and their shares of u_c², or what is not characterised; hidden off a point.
  function showBudget(b) {
    const box = $('point-budget');
    if (!box) return;
    if (!b) { box.hidden = true; return; }
    const list = document.createElement('ul');
    for (let i = 0; i < b.len; i++) {
      const line = b.line(i);
      if (!line) continue;
      const li = cell('li', line.text(), line.characterised ? 'u' : 'nc');
      li.dataset.name = line.name;
      li.dataset.share = String(line.share);
      list.append(li);
      line.free();
    }
    box.replaceChildren(cell('p', `${b.what}: ${b.summary()}`), list);
    box.dataset.expanded = String(b.expanded);
    box.hidden = false;
    b.free();
  }

  function cell(tag, text, cls) {
    const c = document.createElement(tag);
    c.textContent = text;
    if (cls) c.className = cls;
    return c;
  }
  const num = (v) => (v == null ? '—' : Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0) ? v.toExponential(4) : v.toPrecision(5));

  function renderResults(out) {
    const box = $('results');
    box.replaceChildren();
    if (comparison) {
      const t = document.createElement('table');
      t.id = 'comparison';
      t.append(cell('caption', `Model comparison over ${comparison.n_curves} curves (Σ over curves fitted by every model)`));
      const head = document.createElement('tr');
      head.append(cell('th', 'sample'), ...comparison.models.flatMap((m) => [cell('th', `${m} ΣSSE`), cell('th', 'ΣAIC'), cell('th', 'ΣBIC')]), cell('th', 'best (SSE)'));
      t.append(head);
      for (const g of comparison.samples) {
        const r = document.createElement('tr');
        r.append(cell('td', g.sample));
        g.totals.forEach((tot) => {
          r.append(cell('td', num(tot.sse), tot.model === g.best_sse ? 'best' : ''), cell('td', num(tot.aic)), cell('td', num(tot.bic)));
        });
        r.append(cell('td', g.best_sse ?? '—', 'best'));
        t.append(r);
      }
      box.append(t);
    }
    if (fits.length && fits.length <= 12) {
      const cols = 7;
      fits.forEach((f, index) => {
        const t = document.createElement('table');
        t.className = 'fit';
        t.append(cell('caption', `${f.id.sample} ${f.id.polarization}, λ ${f.id.lambda_nm} nm, θi ${f.id.theta_i_deg}° — ${f.model_name}`));
        const head = document.createElement('tr');
        head.append(cell('th', 'parameter'), cell('th', 'value'), cell('th', '± s.e.'),
          cell('th', 'u stat.'), cell('th', 'u syst.'), cell('th', 'u_c'), cell('th', 'U (k = 2)'));
        t.append(head);
        // The split of each parameter's uncertainty (budget.rs FitUncertainty): statistical,
        // systematic (the run-shared σ_run; "not characterised" without it), combined, U.
        const unc = explorer.fit_uncertainty(state.dataset, index);
        for (const p of f.report.params) {
          const r = document.createElement('tr');
          // A parameter a warning names (on its bound, undetermined…) is flagged in its row.
          const flags = f.flags?.[p.name] ?? [];
          const se = cell('td', flags.length ? `${num(p.stderr)} ⚠ ${flags.join(', ').replaceAll('_', ' ')}` : num(p.stderr));
          if (flags.length) {
            r.className = 'flagged';
            r.dataset.flags = flags.join(' ');
          }
          r.append(cell('td', p.name), cell('td', num(p.value)), se);
          const parts = unc ? unc.cells(p.name) : undefined;
          for (const text of parts ?? ['fixed', '', '', '']) {
            r.append(cell('td', text, text === 'not characterised' ? 'nc' : 'u'));
          }
          t.append(r);
        }
        if (unc) {
          const sr = document.createElement('tr');
          const c = cell('td', unc.shared_shift_text(), 'shared-shift');
          c.colSpan = cols;
          c.dataset.characterised = String(unc.characterised);
          sr.append(c);
          t.append(sr);
          unc.free();
        }
        const stats = document.createElement('tr');
        const td = cell('td', f.stats_text);
        td.colSpan = cols;
        td.className = 'stats';
        td.dataset.sse = String(f.report.sse);
        stats.append(td);
        t.append(stats);
        // The model's directional albedo at the fitted θi (and a warning above 1): computed
        // at once for one or two fits, on request for more (3–60 ms each).
        const ar = document.createElement('tr');
        const ac = cell('td', '', 'albedo');
        ac.colSpan = cols;
        const showAlbedo = () => {
          try {
            const text = wasm_bindgen.model_albedo_text(JSON.stringify(f.params), f.id.lambda_nm, f.id.theta_i_deg, f.id.polarization);
            ac.textContent = text;
            ac.dataset.over = String(/^this model reflects/.test(text));
          } catch (error) {
            ac.textContent = `albedo: ${error.message ?? error}`;
          }
        };
        if (fits.length <= 2) showAlbedo();
        else {
          const b = cell('button', 'directional albedo');
          b.type = 'button';
          b.addEventListener('click', showAlbedo);
          ac.append(b);
        }
        ar.append(ac);
        t.append(ar);
        if (f.search_text) {
          const sr = document.createElement('tr');
          const c = cell('td', f.search_text, 'search');
          c.colSpan = cols;
          sr.append(c);
          t.append(sr);
        }
        if (f.warnings?.length) {
          const wr = document.createElement('tr');
          const c = document.createElement('td');
          c.colSpan = cols;
          const list = document.createElement('ul');
          list.className = 'warnings';
          list.setAttribute('role', 'alert');
          list.append(...f.warnings.map((w) => {
            const li = cell('li', `⚠ ${w.message}`, 'warning');
            li.dataset.kind = w.kind;
            return li;
          }));
          c.append(list);
          wr.append(c);
          t.append(wr);
        }
        const corr = f.report.correlation;
        if (corr) {
          const names = f.report.params.map((p) => p.name);
          const strong = [];
          corr.forEach((row, i) => row.forEach((c, j) => { if (j > i && Math.abs(c) > 0.5) strong.push(`${names[i]}–${names[j]} ${c.toFixed(3)}`); }));
          if (strong.length) {
            const cr = document.createElement('tr');
            const c = cell('td', `correlations > 0.5: ${strong.join(', ')}`);
            c.colSpan = cols;
            cr.append(c);
            t.append(cr);
          }
        }
        box.append(t);
      });
    } else if (out?.n_fits) {
      box.append(cell('p', `${out.n_fits} fits; see the Fit and Spectra views, or export them.`));
    }
    if (out?.filtered) box.append(cell('p', out.filtered, 'filtered'));
    if (out?.warned && !(fits.length && fits.length <= 12)) box.append(cell('p', `⚠ ${out.warned}`, 'warned'));
    if (out?.n_failures) {
      // Grouped by what went wrong, in words; each group lists every curve it hit.
      const p = cell('div', `${out.n_failures} fit${out.n_failures === 1 ? '' : 's'} failed:`, 'failures');
      p.setAttribute('role', 'alert');
      const list = document.createElement('ul');
      list.append(...out.failure_groups.map((g) => {
        const n = g.fits.length;
        const li = cell('li', n === 1 ? `${g.fits[0]}: ${g.reason}` : `${n} × ${g.reason} `);
        li.dataset.kind = g.kind;
        if (n === 1) return li;
        const more = document.createElement('details');
        more.append(cell('summary', `which ${n}`), cell('p', g.fits.join('; ')));
        li.append(more);
        return li;
      }));
      p.append(list);
      box.append(p);
    }
  }

  // ---- sliders ----------------------------------------------------------------------------
  const logParams = new Set(['rho_d', 'rho_s', 'rho_s2', 'rho_s3', 'm', 'm2', 'm3', 'rms_height_nm']);
  let sliderOrigin = '';
  // The sliders' model belongs to the curve shown now: it is drawn over that curve only.
  function attachSliders() {
    if (state.dataset === null || !state.model) return;
    try {
      explorer.set_slider_model(state.dataset, state.samples[0], state.pols[0], state.lambda, state.thetaI, state.model, sliderOrigin);
    } catch (error) {
      say(`The sliders' model cannot be drawn: ${error.message ?? error}`);
    }
  }
  function startSliders(paramsJson, origin) {
    state.model = paramsJson;
    sliderOrigin = origin;
    attachSliders();
    const { names, values } = JSON.parse(wasm_bindgen.model_parameters(paramsJson));
    const box = $('sliders');
    // Keep the user's bounds and fixed choices across refits.
    const kept = limits();
    box.replaceChildren(...names.map((name, i) => {
      const row = document.createElement('div');
      row.className = 'param';
      row.dataset.param = name;
      const label = document.createElement('label');
      const input = document.createElement('input');
      input.type = 'range';
      input.dataset.param = name;
      input.setAttribute('aria-label', `${name} value`);
      const v = values[i];
      if (logParams.has(name)) {
        const lv = Math.log10(Math.max(v, 1e-9));
        input.min = String(lv - 2);
        input.max = String(lv + 2);
        input.step = '0.005';
        input.value = String(lv);
      } else {
        input.min = name === 'k' ? '0' : '1';
        input.max = String(name === 'k' ? Math.max(20, 2 * v) : Math.max(6, 2 * v));
        input.step = '0.001';
        input.value = String(v);
      }
      const out = document.createElement('output');
      out.textContent = num(v);
      out.dataset.value = String(v);
      input.addEventListener('input', () => {
        const vals = all('input[type=range]', box).map((x) => (logParams.has(x.dataset.param) ? 10 ** Number(x.value) : Number(x.value)));
        try {
          state.model = wasm_bindgen.model_with(state.model, new Float64Array(vals));
          attachSliders();
          out.textContent = num(vals[i]);
          out.dataset.value = String(vals[i]);
          redraw();
        } catch (error) {
          say(`Parameter out of range: ${error.message ?? error}`);
        }
      });
      label.append(`${name} `, input, ' ', out);
      const bound = (cls, text) => {
        const l = document.createElement('label');
        const b = document.createElement('input');
        b.type = 'number';
        b.step = 'any';
        b.className = cls;
        b.size = 6;
        const k = kept[name]?.[cls];
        if (k !== undefined) b.value = k;
        l.append(`${text} `, b);
        return l;
      };
      const fixedLabel = document.createElement('label');
      const fixed = document.createElement('input');
      fixed.type = 'checkbox';
      fixed.className = 'fixed';
      fixed.checked = kept[name]?.fixed !== undefined;
      fixedLabel.append(fixed, ' fixed');
      row.append(label, bound('min', 'min'), bound('max', 'max'), fixedLabel);
      return row;
    }));
  }
  function slidersFromData() {
    if (state.dataset === null) return;
    try {
      const curves = explorer.curves_json(state.dataset, JSON.stringify({ samples: [state.samples[0]], pols: [state.pols[0]], lambda_nm: state.lambda, theta_i_deg: state.thetaI }));
      const c = JSON.parse(curves)[0];
      // The rows of the model with the most parameters: a triple's, else a pair's if one
      // is chosen.
      const chosen = selectedModels();
      const lobes = (m) => (m === 'mix' ? 2 : m.split('+').length);
      const model = chosen.length > 0 ? chosen.reduce((best, m) => (lobes(m) > lobes(best) ? m : best)) : 'beckmann';
      if (c) startSliders(wasm_bindgen.start_params(JSON.stringify(c), request([model])), `the ${model} start`);
    } catch (error) {
      say(`No starting model for this curve: ${error.message ?? error}`);
    }
  }

  // ---- views and exports ------------------------------------------------------------------
  function setView(v) {
    state.view = v;
    for (const b of all('[data-view]')) b.setAttribute('aria-selected', String(b.dataset.view === v));
    $('param-choice').hidden = v !== 'spectra';
    $('hemi-controls').hidden = v !== 'hemisphere';
    if (v === 'spectra') {
      const names = new Set(fitNames);
      if (!names.size) ['rho_d', 'rho_s', 'm', 'n'].forEach((n) => names.add(n));
      $('param').replaceChildren(...[...names].map((n) => new Option(n, n, false, n === state.param)));
      if (!names.has(state.param)) state.param = [...names][0];
    }
    redraw();
  }

  function download(name, data, type) {
    const url = URL.createObjectURL(data instanceof Blob ? data : new Blob([data], { type }));
    const a = document.createElement('a');
    a.href = url;
    a.download = name;
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  }
  // The chart as a PNG of the chosen size and resolution (a 300 dpi figure draws its text
  // and lines 300/96 times their screen size), with its dpi written in.
  function exportPng(name) {
    const dpi = Number($('png-dpi').value) || 96;
    const w = Math.round(Number($('png-width').value) || canvas.clientWidth * dpi / 96);
    const h = Math.round(Number($('png-height').value) || w * canvas.clientHeight / Math.max(canvas.clientWidth, 1));
    const out = document.createElement('canvas');
    if (state.view === 'hemisphere') {
      const v = hemiView(false);
      try {
        explorer.draw_hemisphere_image(out, v, w, h, dpi / 96);
      } finally {
        v.free();
      }
    } else explorer.draw_image(out, view({ dark: false }), w, h, dpi / 96);
    out.toBlob(async (b) => {
      try {
        const bytes = wasm_bindgen.png_with_dpi(new Uint8Array(await b.arrayBuffer()), dpi);
        download(name, new Blob([/** @type {BlobPart} */ (bytes)], { type: 'image/png' }), 'image/png');
      } catch (error) {
        say(`Export failed: ${error.message ?? error}`);
      }
    }, 'image/png');
  }

  // Exports that take long run in a worker (web/src/export.rs): the dataset's rows go to it
  // piece by piece, each piece a short step on this thread, and it writes the file; the
  // bar follows the rows and Cancel terminates it. One export at a time.
  let exportJob = null;
  function exportBusy(on, total = 0) {
    for (const b of all('[data-export]')) b.disabled = on;
    const bar = $('export-progress');
    bar.hidden = !on;
    bar.max = Math.max(total, 1);
    bar.value = 0;
    if (!total) bar.removeAttribute('value'); // indeterminate: a model .bsdf
    $('export-cancel').hidden = !on;
  }
  function cancelExport() {
    if (!exportJob) return;
    exportJob.cancelled = true;
    exportJob.worker.terminate();
  }
  async function inWorker(label, total, job) {
    const worker = makeWorker();
    const me = { worker, cancelled: false };
    exportJob = me;
    exportBusy(true, total);
    const t0 = performance.now();
    try {
      await worker.ready;
      return await job(worker, $('export-progress'));
    } catch (error) {
      if (me.cancelled) {
        say(`${label}: export cancelled.`, 'info');
        return null;
      }
      throw error;
    } finally {
      document.body.dataset.exportMs = (performance.now() - t0).toFixed(0);
      worker.terminate();
      if (exportJob === me) exportJob = null;
      exportBusy(false);
    }
  }
  const EXPORT_PIECE_ROWS = 65536;
  function exportDataset(handle, format, name, type) {
    const total = sets.get(handle).points;
    return inWorker(name, total, async (w, bar) => {
      await w.call({ op: 'export-begin', format });
      // Two pieces in flight: the page encodes the next while the worker writes one.
      const inFlight = [];
      let longest = 0;
      for (let start = 0; start < total; start += EXPORT_PIECE_ROWS) {
        const t = performance.now();
        const bytes = explorer.export_rows(handle, start, EXPORT_PIECE_ROWS);
        longest = Math.max(longest, performance.now() - t);
        const piece = w.call({ op: 'export-piece', bytes: bytes.buffer }, [bytes.buffer]).then((written) => { bar.value = written; });
        piece.catch(() => {}); // a cancel rejects every piece; the first awaited reports it
        inFlight.push(piece);
        if (inFlight.length >= 2) await inFlight.shift();
      }
      await Promise.all(inFlight);
      document.body.dataset.exportStepMs = longest.toFixed(0);
      const blob = await w.call({ op: 'export-end', type });
      download(name, blob, type);
      say(`${name}: ${total.toLocaleString()} points exported.`, 'info');
    });
  }
  function exportModel(name) {
    const model = firstFit ? JSON.stringify(firstFit.params) : state.model;
    if (!model) return say('Fit a curve (or start the sliders) first: the .bsdf tabulates a model.');
    const pol = firstFit?.id.polarization ?? state.pols[0] ?? 's';
    const lam = firstFit?.id.lambda_nm ?? state.lambda;
    return inWorker(name, 0, async (w) => {
      const out = await w.call({ op: 'model-bsdf', params: model, lambda_nm: lam, pol });
      download(name, out.text, 'text/plain');
      if (out.warning) say(`${name}: ${out.warning}`, 'warning');
      else say(`${name} exported.`, 'info');
    });
  }
  // The fits are the page's own: written here, 50 a turn of the event loop.
  async function exportFits(handle, format, name, type) {
    const parts = [];
    let longest = 0;
    for (let start = 0; ; start += 50) {
      const t = performance.now();
      const piece = explorer.export_fits(handle, format, start, 50);
      parts.push(new Blob([piece.text()]));
      const done = piece.done();
      piece.free();
      longest = Math.max(longest, performance.now() - t);
      if (done) break;
      await new Promise((resolve) => { setTimeout(resolve, 0); });
    }
    const t = performance.now();
    const blob = new Blob(parts, { type });
    download(name, blob, type);
    document.body.dataset.exportStepMs = longest.toFixed(0);
    document.body.dataset.exportEndMs = (performance.now() - t).toFixed(0);
  }
  function chartSvg() {
    if (state.view !== 'hemisphere') return explorer.svg(view({ dark: false }), 1200, 750);
    const v = hemiView(false);
    try {
      return explorer.hemisphere_svg(v, 1200, 750);
    } finally {
      v.free();
    }
  }
  async function exportAs(kind) {
    if (state.dataset === null) return say('Nothing to export yet.');
    if (exportJob) return say('An export is running: wait for it or cancel it.');
    const base = sets.get(state.dataset).name.replace(/\.[^.]*$/, '');
    try {
      switch (kind) {
        case 'fits-json': return await exportFits(state.dataset, 'json', `${base}-fits.json`, 'application/json');
        case 'fits-csv': return await exportFits(state.dataset, 'csv', `${base}-fits.csv`, 'text/csv');
        case 'png': return exportPng(`${base}-${state.view}.png`);
        case 'svg': return download(`${base}-${state.view}.svg`, chartSvg(), 'image/svg+xml');
        case 'material-json': return download(`${base}-material.json`, explorer.material_fit_json(state.dataset), 'application/json');
        case 'material-points': return download(`${base}-material-points.csv`, explorer.material_points_csv(state.dataset), 'text/csv');
        case 'bsdf': return await exportModel(`${base}-model.bsdf`);
        case 'csv': return await exportDataset(state.dataset, 'csv', `${base}.csv`, 'text/csv');
        case 'json': return await exportDataset(state.dataset, 'json', `${base}.json`, 'application/json');
        case 'sdb': return await exportDataset(state.dataset, 'sdb', `${base}.sdb`, 'application/octet-stream');
        default: return undefined;
      }
    } catch (error) {
      return say(`Export failed: ${error.message ?? error}`);
    }
  }

  // ---- wiring -------------------------------------------------------------------------------
  function wire() {
    for (const b of all('[data-view]')) b.addEventListener('click', () => setView(b.dataset.view));
    for (const b of all('[data-export]')) b.addEventListener('click', () => exportAs(b.dataset.export));
    $('export-cancel').addEventListener('click', cancelExport);
    $('param').addEventListener('change', () => { state.param = $('param').value; redraw(); });
    $('dataset').addEventListener('change', () => showDataset(Number($('dataset').value)));
    $('overlay').addEventListener('change', () => {
      state.overlay = $('overlay').value === '' ? null : Number($('overlay').value);
      redraw();
    });
    $('lambda').addEventListener('input', () => {
      const s = sets.get(state.dataset);
      state.lambda = s.wavelengths_nm[Number($('lambda').value)];
      $('lambda-out').textContent = `${state.lambda} nm`;
      redraw();
    });
    $('theta-i').addEventListener('change', () => { state.thetaI = Number($('theta-i').value); redraw(); });
    $('weighted').addEventListener('change', () => { $('weighted').dataset.touched = 'true'; });
    // Emptied after each choice, so that choosing the same file again (after changing the
    // reading options) opens it again.
    $('file').addEventListener('change', () => {
      const files = [...$('file').files];
      $('file').value = '';
      openFiles(files);
    });
    const drop = $('drop');
    drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('over'); });
    drop.addEventListener('dragleave', () => drop.classList.remove('over'));
    drop.addEventListener('drop', (e) => { e.preventDefault(); drop.classList.remove('over'); openFiles([...e.dataTransfer.files]); });
    drop.addEventListener('keydown', (e) => { if (e.key === 'Enter' || e.key === ' ') $('file').click(); });
    $('fit').addEventListener('click', () => fitAction('one'));
    $('compare').addEventListener('click', () => fitAction('all'));
    $('fit-all-lambda').addEventListener('click', () => fitAction('lambda'));
    $('material-fit').addEventListener('click', materialFit);
    $('hemi-show').addEventListener('change', () => { state.hemi.show = $('hemi-show').value; redraw(); });
    $('hemi-kind').addEventListener('change', () => { state.hemi.kind = $('hemi-kind').value; redraw(); });
    for (const [id, key] of [['hemi-yaw', 'yaw'], ['hemi-pitch', 'pitch']]) {
      $(id).addEventListener('input', () => {
        state.hemi[key] = Number($(id).value);
        $(`${id}-out`).textContent = `${state.hemi[key]}°`;
        redraw();
      });
    }
    // The in-plane slice of the hemisphere is the curve view at this θi and λ.
    $('hemi-in-plane').addEventListener('click', () => setView('curves'));
    // A click on the disc: the plane through that φr as a curve of its own.
    canvas.addEventListener('click', (e) => {
      if (state.dataset === null || state.view !== 'hemisphere' || state.hemi.kind !== 'disc') return;
      const r = canvas.getBoundingClientRect();
      const dir = explorer.hemisphere_direction(e.clientX - r.left, e.clientY - r.top);
      if (!dir) return;
      const v = hemiView();
      try {
        const handle = explorer.plane_slice(v, dir[1]);
        const s = JSON.parse(explorer.summary(handle));
        listDataset(handle, s.name);
        state.samples = [];
        showDataset(handle);
        setView('curves');
        say(`${s.name} opened in the curve view.`, 'info');
      } catch (error) {
        say(`No slice there: ${error.message ?? error}`);
      } finally {
        v.free();
      }
    });
    $('cancel').addEventListener('click', () => { cancelAll(); busy(false, 'Cancelled.'); });
    for (const id of ['normalization', 'fresnel', 'shadowing']) $(id).addEventListener('change', slidersFromData);
    $('models').addEventListener('change', modelsChanged);
    $('add-pair').addEventListener('click', () => {
      const third = $('pair-c').value;
      pairBox([$('pair-a').value, $('pair-b').value, third].filter(Boolean).join('+')).checked = true;
      modelsChanged();
    });
    canvas.addEventListener('mousemove', (e) => {
      if (state.dataset === null) return;
      const r = canvas.getBoundingClientRect();
      const x = e.clientX - r.left;
      const y = e.clientY - r.top;
      $('readout').textContent = explorer.hover(x, y) ?? '';
      showBudget(explorer.budget_under(x, y));
    });
    canvas.addEventListener('mouseleave', () => { $('readout').textContent = ''; showBudget(undefined); });
    // The keyboard's read-out: arrow keys step through the drawn points along θr (or λ).
    canvas.addEventListener('keydown', (e) => {
      if (state.dataset === null) return;
      const step = { ArrowRight: 1, ArrowUp: 1, ArrowLeft: -1, ArrowDown: -1, PageUp: 10, PageDown: -10, Home: -1e9, End: 1e9 }[e.key];
      if (step === undefined) return;
      e.preventDefault();
      const at = explorer.focus_move(step);
      const h = at ? JSON.parse(at) : null;
      $('readout').textContent = h?.text ?? '';
      focusMark(h);
    });
    canvas.addEventListener('blur', () => focusMark(null));
    for (const list of all('[role=tablist]')) tabKeys(list);
    dark.addEventListener('change', redraw);
    new ResizeObserver(redraw).observe(canvas);
    window.addEventListener('hashchange', () => { readHash(); if (state.dataset !== null) showDataset(state.dataset); });
  }

  // The keyboard's point on the chart, ringed (null: none).
  function focusMark(h) {
    const mark = $('focus-mark');
    mark.hidden = !h;
    if (h) {
      mark.style.left = `${canvas.offsetLeft + h.x}px`;
      mark.style.top = `${canvas.offsetTop + h.y}px`;
    }
  }

  // WAI-ARIA tabs: one tab of a list in the tab order; arrow keys, Home and End move
  // between tabs and select the one reached.
  function tabKeys(list) {
    const tabs = () => all('[role=tab]', list).filter((t) => !t.disabled);
    const rove = () => { for (const t of all('[role=tab]', list)) t.tabIndex = t.getAttribute('aria-selected') === 'true' ? 0 : -1; };
    rove();
    new MutationObserver(rove).observe(list, { attributes: true, subtree: true, attributeFilter: ['aria-selected'] });
    list.addEventListener('keydown', (e) => {
      const order = tabs();
      const i = order.indexOf(document.activeElement);
      if (i < 0) return;
      const to = { ArrowRight: i + 1, ArrowLeft: i - 1, Home: 0, End: order.length - 1 }[e.key];
      if (to === undefined) return;
      e.preventDefault();
      const t = order[(to + order.length) % order.length];
      t.focus();
      t.click();
    });
  }

  // Until a dataset is open, the controls that need one are off, and the chart is the
  // first paint (the paper's Fig. 1, a BRDF vs θr view).
  function loading(on) {
    for (const el of all('[data-view], [data-export], #fit, #compare, #fit-all-lambda, #material-fit')) el.disabled = on;
    document.body.dataset.loading = String(on);
  }

  function showTab(id) {
    for (const tab of all('nav [role=tab]')) {
      const mine = tab.getAttribute('aria-controls') === id;
      tab.setAttribute('aria-selected', String(mine));
      $(tab.getAttribute('aria-controls')).hidden = !mine;
    }
    if (id === 'explorer' && explorer) redraw();
  }

  // The tabs work before (and without) wasm: the Lab view needs no explorer.
  for (const tab of all('nav [role=tab]')) {
    tab.addEventListener('click', () => showTab(tab.getAttribute('aria-controls')));
  }

  // Compiles the module as it downloads; a server that does not say
  // application/wasm gets the bytes compiled whole (as wasm-bindgen's loader does).
  async function compileWasm(url) {
    const response = await fetch(url);
    try {
      return await WebAssembly.compileStreaming(response.clone());
    } catch (e) {
      if (response.headers.get('Content-Type') === 'application/wasm') throw e;
      return WebAssembly.compile(await response.arrayBuffer());
    }
  }

  async function main() {
    readHash();
    loading(true);
    for (const b of all('[data-view]')) b.setAttribute('aria-selected', String(b.dataset.view === 'curves'));
    wasmModule = inline ? await WebAssembly.compile(wasmBytes()) : await compileWasm(wasmUrl);
    await wasm_bindgen({ module_or_path: wasmModule });
    explorer = new wasm_bindgen.Explorer();
    const start = JSON.parse(wasm_bindgen.Explorer.default_view());
    state.lambda ??= start.lambda_nm;
    state.thetaI ??= start.theta_i_deg;
    resolveWasm();
    wire();
    // First paint: Fig. 1 from a one-wavelength slice of the demo, made on the spot.
    const t0 = performance.now();
    wasm_bindgen.draw_demo_chart(canvas, dark.matches);
    const ms = performance.now() - t0;
    status.textContent = `The paper's Fig. 1 on the demo dataset (s solid, p dashed), generated and drawn in wasm in ${ms.toFixed(0)} ms. Generating the full demo dataset…`;
    document.body.dataset.firstPaintMs = ms.toFixed(0);
    document.body.dataset.ready = 'true';
    // The full demo (2.9 M points) in a worker.
    const w = makeWorker();
    try {
      await w.ready;
      const bytes = await w.call({ op: 'demo' });
      const handle = await addDataset('demo', bytes);
      if (state.dataset === null) showDataset(handle);
      if (!state.model) slidersFromData();
      setView(state.view);
      document.body.dataset.demo = 'true';
    } finally {
      w.terminate();
    }
  }

  let resolveWasm;
  const wasmReady = new Promise((resolve) => { resolveWasm = resolve; });
  const ready = main();
  window.specula = {
    // The wasm module is initialised (the global `wasm_bindgen` is usable).
    ready: wasmReady,
    // Resolves when the full demo dataset is open.
    demo: ready,
    // The hover targets of the chart drawn last: [{x, y, text}] in CSS pixels.
    hoverTargets: () => (explorer ? JSON.parse(explorer.hover_targets()) : []),
    // What the chart drawn last resolved: {lambda_nm, theta_i_deg, series, points,
    // theta_r_range_deg, notes}.
    drawn: () => lastDrawn,
    async openFile(name, bytes) {
      await wasmReady;
      const handle = await openBytes(name, bytes);
      showTab('explorer');
      return handle;
    },
  };
  ready.catch((error) => {
    status.textContent = `The explorer failed to start: ${error.message ?? error}`;
    document.body.dataset.ready = 'error';
    console.error(error);
  });
})();
