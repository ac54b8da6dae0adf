// The browser side of the explorer's speed targets (issue #7), in headless Chromium:
// one in-plane fit in wasm (the demo 4# s curve, as web/benches/fit.rs natively), "Compare
// all" on the demo cube at θi = 30° through the page's worker pool, the first chart after
// load, and the wasm bundle's gzip size. Run by `cargo xtask bench` against a bridge
// serving the page (SPECULA_URL).
import { gzipSync } from 'node:zlib';
import { execFileSync } from 'node:child_process';
import { readFileSync, statSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { cli, launch } from '../e2e/browser.mjs';

const url = process.env.SPECULA_URL ?? 'http://127.0.0.1:8080/';
const pkg = new URL('../../web/pkg/', import.meta.url);
const wasm = readFileSync(new URL('specula_web_bg.wasm', pkg));
const js = readFileSync(new URL('specula_web.js', pkg));
console.log(`explorer/bundle: wasm ${wasm.length} B, gzip ${gzipSync(wasm, { level: 9 }).length} B; glue js gzip ${gzipSync(js, { level: 9 }).length} B`);

const browser = await launch();
const page = await (await browser.newContext({ viewport: { width: 1200, height: 900 } })).newPage();
const t0 = Date.now();
await page.goto(url);
await page.waitForFunction(() => document.body.dataset.ready, null, { timeout: 30000 });
console.log(`explorer/first chart after load: ${Date.now() - t0} ms (generated and drawn in wasm: ${await page.evaluate(() => document.body.dataset.firstPaintMs)} ms)`);
await page.waitForFunction(() => document.body.dataset.demo, null, { timeout: 120000 });
console.log(`explorer/full demo ready after load: ${Date.now() - t0} ms; the longest main-thread step of opening it: ${await page.evaluate(() => document.body.dataset.openMs)} ms (rows: ${await page.evaluate(() => document.body.dataset.openStepMs)} ms per step, index: ${await page.evaluate(() => document.body.dataset.openFinishMs)} ms)`);
for (const view of ['curves', 'map', 'fit', 'polar']) {
  await page.click(`[data-view=${view}]`);
  const ms = [];
  for (let i = 0; i < 9; i += 1) {
    await page.evaluate(() => window.dispatchEvent(new Event('resize')));
    await page.click(`[data-view=${view}]`);
    await page.waitForTimeout(120);
    ms.push(Number(await page.$eval('#chart-brdf', (c) => c.dataset.drawMs)));
  }
  ms.sort((a, b) => a - b);
  console.log(`explorer/redraw ${view}: median ${ms[4]} ms`);
}
/* global wasm_bindgen */
const fit = await page.evaluate(async () => {
  const sel = JSON.stringify({ samples: ['4#'], pols: ['s'], lambda_nm: 1550, theta_i_deg: 30 });
  // The page's own explorer is private; make a one-curve dataset the same way the page does.
  const bytes = wasm_bindgen.generate_demo();
  const ex = new wasm_bindgen.Explorer();
  const h = ex.open_encoded('demo', bytes);
  // As the Fit button hands its curve to a worker: the batch's columns, not JSON.
  ex.batch_begin(h, sel);
  const curve = ex.batch_curves_encoded(0, 1);
  ex.batch_end(0, true);
  const cfg = '{"models":["beckmann"]}';
  // performance.now() is coarse (0.1 ms) without cross-origin isolation: time batches of
  // 40 fits and take the median per fit.
  const batch = () => {
    const t = performance.now();
    for (let i = 0; i < 40; i += 1) wasm_bindgen.fit_batch_encoded(curve, cfg);
    return (performance.now() - t) / 40;
  };
  // Cold: the first batch this instance runs, in V8's baseline (Liftoff) code.
  const cold = batch();
  // Warm: V8 compiles hot functions again with its optimising compiler (TurboFan) in the
  // background while they run; on a blank page the fit reached its final time after 1–2 s
  // of fitting (and, in some runs, after slower phases of several seconds more, which
  // --no-liftoff did not remove: the machine's, see below). Fit for 5 s first, so that the
  // timed batches run that code, as every fit after the first few seconds does (one
  // "Compare all" is 3856 fits).
  const t0 = performance.now();
  while (performance.now() < t0 + 5000) batch();
  const warmupS = (performance.now() - t0) / 1000;
  // Then time batches for 3 s in six windows of 0.5 s: the median of all of them, and the
  // quietest window's median (this shared machine has phases of several seconds in which
  // everything runs ~1.7× slower; web/benches/fit.rs reports the native side the same way).
  const times = [];
  const windows = [];
  for (let k = 0; k < 6; k += 1) {
    const w = [];
    const end = performance.now() + 500;
    while (performance.now() < end) w.push(batch());
    w.sort((a, b) => a - b);
    windows.push(w[w.length >> 1]);
    times.push(...w);
  }
  ex.free();
  times.sort((a, b) => a - b);
  return { cold, warm: times[times.length >> 1], quiet: Math.min(...windows), warmupS };
});
console.log(`explorer/one in-plane fit in wasm (demo 4# s, Beckmann): median ${fit.warm.toFixed(3)} ms, quietest 0.5 s window ${fit.quiet.toFixed(3)} ms, after ${fit.warmupS.toFixed(1)} s of warm-up (the first 40 fits: ${fit.cold.toFixed(3)} ms each)`);
// The page's thread during a batch: its longest tasks (the Long Tasks API reports > 50 ms).
await page.evaluate(() => {
  window.benchLongTasks = [];
  new PerformanceObserver((list) => {
    for (const e of list.getEntries()) window.benchLongTasks.push(Math.round(e.duration));
  }).observe({ type: 'longtask' });
});
const runs = [];
for (let i = 0; i < 3; i += 1) {
  await page.click('#compare');
  await page.waitForFunction(() => !document.getElementById('compare').disabled && /fits, \d+ failed/.test(document.getElementById('fit-status').textContent), null, { timeout: 300000 });
  runs.push(Number(await page.$eval('#fit-status', (s) => s.dataset.ms)));
}
runs.sort((a, b) => a - b);
const workers = await page.evaluate(() => navigator.hardwareConcurrency);
console.log(`explorer/Compare all at θi = 30° (3856 fits, ${workers} workers): median ${runs[1]} ms (runs ${runs.join(', ')} ms)`);
const long = await page.evaluate(() => window.benchLongTasks);
console.log(`explorer/main-thread tasks over 50 ms during the three Compare all runs: ${long.length ? long.join(', ') + ' ms' : 'none'}`);

// Fit all λ: one sample and analyzer at θi = 30° over the 241 wavelengths, both models.
const lambdaRuns = [];
for (let i = 0; i < 3; i += 1) {
  await page.click('#fit-all-lambda');
  await page.waitForFunction(() => !document.getElementById('fit').disabled && /fits, \d+ failed/.test(document.getElementById('fit-status').textContent), null, { timeout: 300000 });
  lambdaRuns.push(Number(await page.$eval('#fit-status', (s) => s.dataset.ms)));
}
lambdaRuns.sort((a, b) => a - b);
console.log(`explorer/Fit all λ (1# s, θi = 30°, 241 λ × 2 models): median ${lambdaRuns[1]} ms (runs ${lambdaRuns.join(', ')} ms)`);

// A slider drag: each step redraws the Fit view with the sliders' model.
await page.click('#fit');
await page.waitForFunction(() => !document.getElementById('fit').disabled && /fits, \d+ failed/.test(document.getElementById('fit-status').textContent), null, { timeout: 60000 });
await page.click('[data-view=fit]');
await page.focus('#sliders input[data-param=m]');
const drag = [];
for (let i = 0; i < 21; i += 1) {
  await page.keyboard.press(i % 2 ? 'ArrowLeft' : 'ArrowRight');
  await page.waitForTimeout(60);
  drag.push(Number(await page.$eval('#chart-brdf', (c) => c.dataset.drawMs)));
}
drag.sort((a, b) => a - b);
console.log(`explorer/slider redraw (Fit view with residuals): median ${drag[10]} ms, slowest ${drag[20]} ms`);

// A large CSV of one's own: the demo's 1# sample (about 46 MB), opened through the file
// input; the page's longest task meanwhile.
// Opens `file` through the page's file input: the time until it is listed.
async function openThroughInput(file) {
  const before = await page.$$eval('#dataset option', (o) => o.length);
  const t = Date.now();
  await page.setInputFiles('#file', file);
  await page.waitForFunction((n) => document.querySelectorAll('#dataset option').length > n, before, { timeout: 300000 });
  return Date.now() - t;
}
const csv = join(tmpdir(), 'specula-bench-1.csv');
try {
  execFileSync(cli, ['demo', '--out', csv, '--samples', '1#']);
  await page.evaluate(() => { window.benchLongTasks = []; });
  const openMs = await openThroughInput(csv);
  const stalls = await page.evaluate(() => window.benchLongTasks);
  console.log(`explorer/open a ${(statSync(csv).size / 1e6).toFixed(0)} MB CSV: ${openMs} ms; main-thread tasks over 50 ms: ${stalls.length ? stalls.join(', ') + ' ms' : 'none'}`);
} catch (error) {
  console.log(`explorer/open a large CSV: not measured (${error.message})`);
}

// The whole demo (2 878 504 rows) as the CSV and as the binary .sdb (`specula convert`):
// the worker's parse in wasm (`parse_file`: the file's bytes to the dataset encoded for the
// page), here in the page's own instance, timed alone, 3 times each alternately; then the
// whole open through the file input once each (read, parse in a worker, the page's
// instance indexing it a step at a time).
const demoCsv = join(tmpdir(), 'specula-bench-demo.csv');
const demoSdb = join(tmpdir(), 'specula-bench-demo.sdb');
try {
  execFileSync(cli, ['demo', '--out', demoCsv]);
  execFileSync(cli, ['convert', demoCsv, demoSdb]);
  await page.evaluate(() => {
    for (const id of ['bench-csv', 'bench-sdb']) {
      const input = document.createElement('input');
      input.type = 'file';
      input.id = id;
      input.hidden = true;
      document.body.append(input);
    }
  });
  await page.setInputFiles('#bench-csv', demoCsv);
  await page.setInputFiles('#bench-sdb', demoSdb);
  const parse = await page.evaluate(async () => {
    const read = async (id) => {
      const f = /** @type {HTMLInputElement} */ (document.getElementById(id)).files[0];
      return { name: f.name, bytes: new Uint8Array(await f.arrayBuffer()) };
    };
    const files = { csv: await read('bench-csv'), sdb: await read('bench-sdb') };
    const ms = { csv: [], sdb: [] };
    for (let i = 0; i < 3; i += 1) {
      for (const k of i % 2 ? ['sdb', 'csv'] : ['csv', 'sdb']) {
        const t = performance.now();
        wasm_bindgen.parse_file(files[k].name, files[k].bytes, '{}');
        ms[k].push(performance.now() - t);
      }
    }
    const median = (v) => [...v].sort((a, b) => a - b)[1];
    return { csv: median(ms.csv), sdb: median(ms.sdb), all: ms };
  });
  const fmt = (v) => v.map((x) => x.toFixed(0)).join(', ');
  console.log(`explorer/parse the demo in wasm (${(statSync(demoCsv).size / 1e6).toFixed(0)} MB CSV, ${(statSync(demoSdb).size / 1e6).toFixed(0)} MB .sdb): CSV median ${parse.csv.toFixed(0)} ms (${fmt(parse.all.csv)}), .sdb median ${parse.sdb.toFixed(0)} ms (${fmt(parse.all.sdb)})`);
  for (const file of [demoCsv, demoSdb]) {
    const ms = await openThroughInput(file);
    const open = await page.evaluate(() => ({ ...document.body.dataset }));
    console.log(`explorer/open the demo from its ${file.endsWith('.sdb') ? '.sdb' : 'CSV'} through the file input: ${ms} ms (the parse ${open.parseMs} ms in ${open.parseWorkers} worker(s)); the longest main-thread step: ${open.openMs} ms; the page's side ${open.openTotalMs} ms (the bytes into its instance ${open.openBeginMs} ms, then the steps)`);
  }
} catch (error) {
  console.log(`explorer/the demo as CSV and .sdb: not measured (${error.message})`);
}
await browser.close();
