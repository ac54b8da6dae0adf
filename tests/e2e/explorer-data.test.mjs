// The explorer on a scientist's own data (issue #15), in real Chromium: a scan from −60°
// to 60° drawn whole in every view, a file chosen again after changing the reading
// options, the sliders' model only over its own curve, a compared dataset with other
// sample ids, an empty view that says what to run, the controls while the demo loads,
// keyboard use, a chart that fills its pane, PNG at a chosen size and dpi, and fit
// reports that name what they show.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync, spawnSync } from 'node:child_process';
import { mkdtempSync, readFileSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { baseUrl, cli, exportTo, fitAndWait, launch, openExplorerIn, screenshotPath, upload } from './browser.mjs';

const work = mkdtempSync(join(tmpdir(), 'specula-explorer-data-'));
let browser;

before(async () => {
  browser = await launch();
});
after(async () => {
  await browser?.close();
});

const openExplorer = (options = {}) => openExplorerIn(browser, options);

// Shows view `kind` and waits for its drawing; what it resolved.
async function showView(page, kind) {
  await page.click(`[data-view=${kind}]`);
  await page.waitForFunction((k) => location.hash.includes(`view=${k}`), kind);
  await page.waitForTimeout(250);
  return page.evaluate(() => window.specula.drawn());
}

// The θr of the chart's hover targets (the read-out's "θr = …°"): min and max.
async function hoverSpan(page) {
  const t = await page.evaluate(() => window.specula.hoverTargets().map((h) => h.text));
  const th = t.map((s) => Number(s.match(/θr = (-?[\d.]+)°/)?.[1])).filter(Number.isFinite);
  return [Math.min(...th), Math.max(...th)];
}

// Two samples scanned from θr = −60° to 60° in 2° steps at θi = 30°, 1550 nm, s and p: a
// specular lobe at +30° over a diffuse floor, in the project's CSV.
function writeScan(path) {
  const rows = ['sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr'];
  for (const [id, w] of [['S1', 6], ['S2', 12]]) {
    for (const pol of ['s', 'p']) {
      for (let tr = -60; tr <= 60; tr += 2) {
        const f = 0.03 + (pol === 's' ? 2 : 1.4) * (6 / w) * Math.exp(-(((tr - 30) / w) ** 2));
        rows.push(`${id},30,0,${tr},180,1550,${pol},${f.toPrecision(8)}`);
      }
    }
  }
  writeFileSync(path, `${rows.join('\n')}\n`);
}

test('a first real scan: −60° to 60° drawn whole in every view, fitted, its model exported as .bsdf and re-opened as the same curve', async () => {
  const csv = join(work, 'scan.csv');
  writeScan(csv);
  const { context, page, errors } = await openExplorer();
  await upload(page, csv);
  assert.match(await page.textContent('#message'), /scan\.csv opened/);
  for (const kind of ['curves', 'family', 'polar']) {
    const drawn = await showView(page, kind);
    assert.deepEqual(await hoverSpan(page), [-60, 60], `${kind}: the hover targets cover −60..60`);
    if (kind !== 'polar') {
      const [lo, hi] = drawn.theta_r_range_deg;
      assert.ok(lo <= -60 && lo >= -70 && hi >= 60 && hi <= 70, `${kind}: axis ${lo}..${hi}`);
    }
  }
  const map = await showView(page, 'map');
  assert.ok(map.theta_r_range_deg[0] <= -60 && map.theta_r_range_deg[1] >= 60, `map axis ${map.theta_r_range_deg}`);
  await page.uncheck('input[name=model][value=paper-exp]');
  await fitAndWait(page);
  assert.match(await page.textContent('#fit-status'), /^1 fits, 0 failed/);
  const fit = await page.evaluate(() => window.specula.drawn());
  assert.ok(fit.theta_r_range_deg[0] <= -60 && fit.theta_r_range_deg[1] >= 60, `the Fit view and its residuals: ${fit.theta_r_range_deg}`);
  // Measured points and residuals on both sides, and the fitted curve across the axis.
  const [lo, hi] = await hoverSpan(page);
  assert.ok(lo <= -60 && hi >= 60, `fit: hover targets over ${lo}..${hi}`);
  await page.screenshot({ path: screenshotPath('explorer-scan-fit'), fullPage: true });
  // The fitted curve, as the Fit view's read-out gives it: θr → BRDF.
  const curveOf = (targets, label) => new Map(targets.filter((t) => t.startsWith(label)).map((t) => {
    const m = t.match(/θr = (-?[\d.]+)°, BRDF = ([\d.e+-]+) sr⁻¹/);
    return [Number(m[1]), Number(m[2])];
  }));
  const fitted = curveOf(await page.evaluate(() => window.specula.hoverTargets().map((h) => h.text)), 'beckmann (');
  assert.ok(fitted.size > 100, `${fitted.size} points of the fitted curve`);

  // Its model as a .bsdf, re-opened in the page: the same curve at θi = 30°.
  const bsdf = await exportTo(page, 'bsdf', work);
  assert.match(readFileSync(bsdf, 'utf8'), /#specula lambda_nm 1550/);
  await upload(page, bsdf);
  // It opens (the retro-reflection cells, where the paper's normalization is undefined, are
  // tabulated 0 and said so).
  assert.match(await page.textContent('#message'), /^scan-model\.bsdf(: \d+ points, 1 samples; warnings: \d+ non_positive_brdf| opened\.)$/);
  await page.selectOption('#theta-i', '30');
  await showView(page, 'curves');
  const reopened = curveOf(await page.evaluate(() => window.specula.hoverTargets().map((h) => h.text)), '');
  let compared = 0;
  for (const [tr, f] of reopened) {
    if (!fitted.has(tr) || Math.abs(tr) > 60) continue;
    // Both read-outs give 4 significant digits.
    assert.ok(Math.abs(f - fitted.get(tr)) <= 1.5e-3 * f, `θr = ${tr}°: .bsdf ${f}, fit ${fitted.get(tr)}`);
    compared += 1;
  }
  assert.ok(compared >= 100, `${compared} θr compared`);
  assert.deepEqual(errors, []);
  await context.close();
});

test('a file chosen again after changing the reading options opens again', async () => {
  // Two columns, θr and BRDF: the reader needs θi and λ from the reading options.
  const cols = join(work, 'two-columns.txt');
  writeFileSync(cols, Array.from({ length: 30 }, (_, i) => `${2 * i + 2} ${(0.02 + Math.exp(-(((2 * i + 2 - 30) / 6) ** 2))).toFixed(6)}`).join('\n'));
  const { context, page, errors } = await openExplorer();
  await upload(page, cols);
  assert.match(await page.textContent('#message'), /Cannot open/);
  // The input is emptied after each choice: the browser fires its change event for the
  // same file again (it does not for an unchanged value).
  assert.equal(await page.$eval('#file', (i) => i.value), '');
  await page.click('#read-options summary');
  await page.fill('#opt-theta-i', '30');
  await page.fill('#opt-lambda', '1550');
  await page.setInputFiles('#file', cols);
  await page.waitForFunction(() => /two-columns\.txt opened/.test(document.getElementById('message').textContent), null, { timeout: 30000 });
  assert.equal(await page.$eval('#file', (i) => i.value), '');
  assert.deepEqual(errors, []);
  await context.close();
});

test('the sliders draw their model over their own curve only, and not after Compare all', async () => {
  const { context, page, errors } = await openExplorer();
  const start = await showView(page, 'curves');
  // The demo at θi 30°, 1550 nm: 4 samples × s, p, and the sliders' start model on 1# s.
  assert.equal(start.series, 9);
  assert.match(await page.textContent('#status'), /9 series/);
  await page.uncheck('#samples input[value="1#"]');
  await page.waitForTimeout(250);
  assert.equal((await page.evaluate(() => window.specula.drawn())).series, 6, 'not over 2# s');
  await page.check('#samples input[value="1#"]');
  await fitAndWait(page, '#compare');
  const after = await showView(page, 'curves');
  assert.equal(after.series, 8, 'Compare all replaced the fits the sliders came from');
  assert.deepEqual(errors, []);
  await context.close();
});

test('a compared dataset with other sample ids is drawn, and the page says so', async () => {
  const csv = join(work, 'scan-ids.csv');
  writeScan(csv);
  const { context, page, errors } = await openExplorer();
  await upload(page, csv);
  await showView(page, 'curves');
  const alone = (await page.evaluate(() => window.specula.drawn())).series;
  await page.selectOption('#overlay', { label: 'demo' });
  await page.waitForTimeout(300);
  const drawn = await page.evaluate(() => window.specula.drawn());
  assert.ok(drawn.series > alone, `${drawn.series} series with the demo, ${alone} alone`);
  const notes = await page.$$eval('#notes li', (l) => l.map((x) => x.textContent));
  assert.ok(notes.some((n) => /demo has no sample S1, S2; its samples 1#, 2#, 3#, 4# are drawn instead/.test(n)), notes.join(' | '));
  assert.deepEqual(errors, []);
  await context.close();
});

test('the Spectra view before any per-λ fit says to run Fit all λ', async () => {
  const { context, page, errors } = await openExplorer();
  const drawn = await showView(page, 'spectra');
  assert.equal(drawn.series, 0);
  assert.match(await page.textContent('#notes'), /No per-λ fits of 1# \(Ra [\d.]+ µm\) s at θi = 30° yet: run Fit all λ/);
  assert.ok(await page.isVisible('#notes li'));
  assert.deepEqual(errors, []);
  await context.close();
});

test('while the demo loads, the controls that need it are off and the tab matches the chart', async () => {
  const url = new URL(baseUrl);
  url.hash = 'view=map';
  const { context, page, errors } = await openExplorer({ url: url.href, waitDemo: false });
  const during = await page.evaluate(() => ({
    demo: document.body.dataset.demo === 'true',
    fit: document.getElementById('fit').disabled,
    compare: document.getElementById('compare').disabled,
    exportCsv: document.querySelector('[data-export=csv]').disabled,
    selected: document.querySelector('[data-view][aria-selected=true]').dataset.view,
  }));
  assert.equal(during.demo, false, 'the demo takes seconds to generate');
  assert.deepEqual(during, { demo: false, fit: true, compare: true, exportCsv: true, selected: 'curves' });
  await page.waitForFunction(() => document.body.dataset.demo, null, { timeout: 60000 });
  assert.equal(await page.isDisabled('#fit'), false);
  assert.equal(await page.$eval('[data-view][aria-selected=true]', (b) => b.dataset.view), 'map');
  assert.deepEqual(errors, []);
  await context.close();
});

test('the keyboard moves between view tabs and through the chart’s points', async () => {
  const { context, page, errors } = await openExplorer();
  await showView(page, 'curves');
  // One tab of the list in the tab order; arrows select the next and previous.
  assert.deepEqual(await page.$$eval('.views [role=tab]', (t) => t.map((x) => x.tabIndex)), [0, -1, -1, -1, -1, -1, -1]);
  await page.focus('[data-view=curves]');
  await page.keyboard.press('ArrowRight');
  await page.waitForFunction(() => location.hash.includes('view=map'));
  assert.equal(await page.evaluate(() => document.activeElement.dataset.view), 'map');
  await page.keyboard.press('End');
  await page.waitForFunction(() => location.hash.includes('view=hemisphere'));
  await page.keyboard.press('ArrowRight');
  await page.waitForFunction(() => location.hash.includes('view=curves'));
  await page.waitForTimeout(250);
  // The read-out follows the keyboard's point.
  await page.focus('#chart-brdf');
  await page.keyboard.press('Home');
  const first = await page.textContent('#readout');
  assert.match(first, /θr = .*BRDF = .* sr⁻¹/);
  assert.ok(await page.isVisible('#focus-mark'));
  await page.keyboard.press('ArrowRight');
  const second = await page.textContent('#readout');
  assert.match(second, /θr = .*BRDF = /);
  assert.notEqual(second, first);
  assert.deepEqual(errors, []);
  await context.close();
});

// Width, height and pixels per metre of a PNG's IHDR and pHYs.
function pngInfo(bytes) {
  const width = bytes.readUInt32BE(16);
  const height = bytes.readUInt32BE(20);
  const at = bytes.indexOf('pHYs');
  return { width, height, ppm: at < 0 ? null : bytes.readUInt32BE(at + 4) };
}

test('the chart fills its pane at any window size and exports a PNG at a chosen dpi', async () => {
  // A wide screen: the chart takes the width beside the fit panel; crisp at 2 device
  // pixels per CSS pixel.
  const wide = await openExplorer({ viewport: { width: 1920, height: 1080 }, deviceScaleFactor: 2 });
  const w = await wide.page.evaluate(() => {
    const c = document.getElementById('chart-brdf').getBoundingClientRect();
    const p = document.querySelector('.fit-panel').getBoundingClientRect();
    const canvas = document.getElementById('chart-brdf');
    return { cw: c.width, ch: c.height, right: c.right, panelLeft: p.left, store: canvas.width, css: canvas.clientWidth };
  });
  assert.ok(w.cw >= 1150, `chart ${w.cw} px wide of 1920`);
  assert.ok(w.panelLeft >= w.right, `the fit panel (at ${w.panelLeft}) beside the chart (to ${w.right})`);
  assert.ok(w.ch <= 1080, `chart ${w.ch} px high`);
  assert.equal(w.store, Math.round(2 * w.css), 'backing store at the device pixel ratio');
  await wide.page.screenshot({ path: screenshotPath('explorer-1920') });
  // A PNG for a paper: 2100 × 1300 px at 300 dpi.
  await wide.page.fill('#png-width', '2100');
  await wide.page.fill('#png-height', '1300');
  await wide.page.fill('#png-dpi', '300');
  const [download] = await Promise.all([wide.page.waitForEvent('download'), wide.page.click('[data-export=png]')]);
  const path = join(work, download.suggestedFilename());
  await download.saveAs(path);
  // 300 dpi = 300 / 0.0254 = 11811 pixels per metre.
  assert.deepEqual(pngInfo(readFileSync(path)), { width: 2100, height: 1300, ppm: 11811 });
  assert.deepEqual(wide.errors, []);
  await wide.context.close();

  // A small screen: the whole chart fits in the window.
  const small = await openExplorer({ viewport: { width: 1024, height: 768 } });
  const s = await small.page.evaluate(() => document.getElementById('chart-brdf').getBoundingClientRect());
  assert.ok(s.height <= 768 - 80, `chart ${s.height} px high in a 768 px window`);
  assert.ok(s.width >= 900, `chart ${s.width} px wide of 1024`);
  assert.deepEqual(small.errors, []);
  await small.context.close();
});

test('fit reports name their statistics, flag a bound parameter, and group failures', async () => {
  const { context, page, errors } = await openExplorer();
  await page.uncheck('input[name=model][value=paper-exp]');
  assert.equal(await page.isChecked('#weighted'), true, 'the demo has σ');
  await page.fill('#sliders .param[data-param=m] .max', '0.02');
  await fitAndWait(page);
  // The fit's directional albedo, and the energy warning when it exceeds 1.
  assert.match(await page.textContent('#results td.albedo'), /^(directional albedo \d\.\d{3} at θi = 30°|this model reflects [\d.]+ % of the incident light at θi = 30°)/);
  const stats = await page.textContent('#results td.stats');
  assert.match(stats, /^χ² = Σ\(r\/σ\)² [\d.e+-]+ · χ²\/\(N − k\) [\d.e+-]+ · RMS r\/σ [\d.e+-]+ \(residuals r = ln f_model − ln f\) · AIC/);
  const flagged = await page.$$eval('#results tr.flagged', (r) => r.map((x) => [x.children[0].textContent, x.dataset.flags, x.children[2].textContent]));
  assert.ok(flagged.some(([name, flags, se]) => name === 'm' && flags.includes('at_bound') && /⚠ at bound/.test(se)), JSON.stringify(flagged));
  // Unweighted: an SSE, named as one.
  await page.uncheck('#weighted');
  await fitAndWait(page);
  assert.match(await page.textContent('#results td.stats'), /^SSE [\d.e+-]+ · RMSE [\d.e+-]+ \(residuals r = ln f_model − ln f\)/);
  // Failures in words, grouped, with every curve they hit.
  await page.fill('#sliders .param[data-param=m] .max', '');
  await page.fill('#theta-r-max', '1');
  await page.check('input[name=model][value=paper-exp]');
  await fitAndWait(page);
  assert.match(await page.textContent('#fit-status'), /^0 fits, 2 failed/);
  const groups = await page.$$eval('#results div.failures li', (l) => l.map((x) => ({ kind: x.dataset.kind, text: x.textContent })));
  assert.equal(groups.length, 1, JSON.stringify(groups));
  assert.equal(groups[0].kind, 'too_few_points');
  assert.match(groups[0].text, /^2 × too few points: \d+ left for \d+ free parameters — relax the point filter, or fix some parameters/);
  assert.match(groups[0].text, /beckmann on 1# s λ=1550 nm θi=30°; paper-exp on 1# s λ=1550 nm θi=30°/);
  await page.screenshot({ path: screenshotPath('explorer-failures'), fullPage: true });
  assert.deepEqual(errors, []);
  await context.close();
});

// A full-size MERL isotropic .binary file (issue #18), synthetic: no real one is on this
// machine. Header int32 90 90 180, then 3 × 1 458 000 doubles; every red cell stores 150
// (× 1/1500 = 0.1 sr⁻¹), green 150 / 1.15, blue 150 / 1.66, so every channel is 0.1 sr⁻¹.
// `value(c)`, if given, is the BRDF (sr⁻¹) of cell c = (θh index · 90 + θd index) · 180 + φd
// index in every channel (stored divided by the channel's scale factor).
function writeMerl(path, value = undefined) {
  const n = 90 * 90 * 180;
  const buf = Buffer.alloc(12 + 3 * n * 8);
  [90, 90, 180].forEach((d, k) => buf.writeInt32LE(d, 4 * k));
  [1 / 1500, 1.15 / 1500, 1.66 / 1500].forEach((scale, ch) => {
    for (let c = 0; c < n; c += 1) buf.writeDoubleLE((value ? value(c) : 0.1) / scale, 12 + (ch * n + c) * 8);
  });
  writeFileSync(path, buf);
}

// A hash of the chart canvas's pixels.
function canvasHash(page) {
  return page.evaluate(() => {
    const c = /** @type {HTMLCanvasElement} */ (document.getElementById('chart-brdf'));
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let h = 0;
    for (let i = 0; i < d.length; i += 3) h = (Math.imul(h, 31) + d[i]) >>> 0;
    return h;
  });
}

test('a dropped 35 MB MERL file opens in the worker as in-plane curves of its three channels', async () => {
  const file = join(work, 'synthetic.binary');
  writeMerl(file);
  const { context, page, errors } = await openExplorer();
  const t0 = Date.now();
  await upload(page, file);
  const ms = Date.now() - t0;
  assert.match(await page.textContent('#message'), /synthetic\.binary/);
  assert.doesNotMatch(await page.textContent('#message'), /Cannot open/);
  const summary = await page.evaluate(() => {
    const sel = document.getElementById('dataset');
    return sel.options[sel.options.length - 1].textContent;
  });
  assert.match(summary, /^synthetic\.binary \([\d,]+ points\)$/);
  const drawn = await showView(page, 'curves');
  const [lo, hi] = drawn.theta_r_range_deg;
  assert.ok(lo <= -80 && hi >= 80, `curves: axis ${lo}..${hi}`);
  // The parse runs in the worker; the page's longest step of opening (the dataset's rows
  // taken in in steps) is what could block it.
  const stepMs = await page.evaluate(() => document.body.dataset.openMs);
  console.log(`e2e: the 35 MB MERL file opened in ${ms} ms (page to dataset list), longest page step ${stepMs} ms (load-dependent)`);
  assert.deepEqual(errors, []);
  await context.close();
});

test('a large CSV parses on a worker per core, with the rows, warnings and first error of `specula convert`', async () => {
  // The demo at θi = 30° and 60° (24.5 MB), a BRDF ≤ 0 in its last quarter (a warning
  // from a later part); the same with a bad number ten lines further on.
  const csv = join(work, 'demo-two-angles.csv');
  execFileSync(cli, ['demo', '--out', csv, '--theta-i', '30,60']);
  const lines = readFileSync(csv, 'utf8').split('\n');
  const at = Math.floor((lines.length * 3) / 4);
  const fields = lines[at].split(',');
  fields[fields.length - 2] = '-0.001';
  lines[at] = fields.join(',');
  writeFileSync(csv, lines.join('\n'));
  lines[at + 10] = lines[at + 10].replace(',180,', ',18O,');
  const bad = join(work, 'demo-two-angles-bad.csv');
  writeFileSync(bad, lines.join('\n'));
  // What the CLI's reader says of both.
  const said = spawnSync(cli, ['convert', csv, join(work, 'two-angles.sdb')]).stderr.toString();
  const points = Number(said.match(/: (\d+) points, 4 samples; warnings: 1 non_positive_brdf/)?.[1]);
  assert.ok(points > 300000, said);
  let cliError = '';
  try {
    execFileSync(cli, ['convert', bad, join(work, 'bad.sdb')], { stdio: 'pipe' });
  } catch (e) {
    cliError = e.stderr.toString().trim();
  }
  assert.ok(cliError.startsWith(`${bad}:${at + 11}:`), cliError);

  const { context, page, errors } = await openExplorer();
  const size = readFileSync(csv).length;
  const parts = await page.evaluate((n) => Math.min(navigator.hardwareConcurrency || 1, 8, Math.floor(n / 8e6)), size);
  const made = await page.evaluate(() => window.workersMade);
  await upload(page, csv);
  const message = await page.textContent('#message');
  assert.match(message, /demo-two-angles\.csv: .*1 non_positive_brdf/);
  const summary = await page.evaluate(() => {
    const sel = document.getElementById('dataset');
    return sel.options[sel.options.length - 1].textContent;
  });
  assert.equal(summary, `demo-two-angles.csv (${points.toLocaleString('en-US')} points)`);
  // A worker per part (the machine's cores, at most 8, a part per 8 MB), or one.
  const used = (await page.evaluate(() => window.workersMade)) - made;
  assert.equal(used, parts >= 2 ? parts : 1, `${parts} parts`);
  // The same bytes handed to the page (as the Lab view hands a scan over): read in parts
  // too, with the same rows.
  await page.evaluate(() => {
    const input = document.createElement('input');
    input.type = 'file';
    input.id = 'test-bytes';
    input.hidden = true;
    document.body.append(input);
  });
  await page.setInputFiles('#test-bytes', csv);
  const viaBytes = await page.evaluate(async () => {
    const f = /** @type {HTMLInputElement} */ (document.getElementById('test-bytes')).files[0];
    const made = window.workersMade;
    await window.specula.openFile(`bytes-${f.name}`, new Uint8Array(await f.arrayBuffer()));
    const sel = /** @type {HTMLSelectElement} */ (document.getElementById('dataset'));
    return { summary: sel.options[sel.options.length - 1].textContent, workers: window.workersMade - made };
  });
  assert.deepEqual(viaBytes, { summary: `bytes-demo-two-angles.csv (${points.toLocaleString('en-US')} points)`, workers: used });
  await upload(page, bad);
  assert.equal(await page.textContent('#message'), `Cannot open demo-two-angles-bad.csv${cliError.slice(bad.length)}`);
  // A quoted analyzer in the last quarter: the parts leave the file to the streaming
  // reader, in the first worker, which opens it with the same rows.
  lines[at + 10] = lines[at + 10].replace(',18O,', ',180,').replace(/,([sp]),/, ',"$1",');
  const quoted = join(work, 'demo-two-angles-quoted.csv');
  writeFileSync(quoted, lines.join('\n'));
  const madeBefore = await page.evaluate(() => window.workersMade);
  // (`upload` would take the last file's "Cannot open" for this one's answer.)
  const listed = await page.$$eval('#dataset option', (o) => o.length);
  await page.setInputFiles('#file', quoted);
  await page.waitForFunction(
    (n) => document.querySelectorAll('#dataset option').length > n || /Cannot open demo-two-angles-quoted/.test(document.getElementById('message').textContent),
    listed,
    { timeout: 60000 },
  );
  assert.match(await page.textContent('#message'), /demo-two-angles-quoted\.csv: .*1 non_positive_brdf/);
  const quotedSummary = await page.evaluate(() => {
    const sel = document.getElementById('dataset');
    return sel.options[sel.options.length - 1].textContent;
  });
  assert.equal(quotedSummary, `demo-two-angles-quoted.csv (${points.toLocaleString('en-US')} points)`);
  // The first worker reads it whole.
  assert.equal((await page.evaluate(() => window.workersMade)) - madeBefore, parts >= 2 ? parts : 1);
  // Every worker ended.
  assert.equal(await page.evaluate(() => window.workersMade - window.workersEnded), 0);
  assert.deepEqual(errors, []);
  await context.close();
});

// One sample, s, θr = −60° … 60° by 2°: the lobe of writeScan with σ = 3 % of f and, when
// `shared`, σ_run = 2 % of f.
function writeScanWithSigma(path, shared) {
  const rows = [`sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr,sigma_sr${shared ? ',sigma_run_sr' : ''}`];
  for (let tr = -60; tr <= 60; tr += 2) {
    const f = Number((0.03 + 2 * Math.exp(-(((tr - 30) / 6) ** 2))).toPrecision(8));
    rows.push(`U1,30,0,${tr},180,1550,s,${f},${(0.03 * f).toPrecision(8)}${shared ? `,${(0.02 * f).toPrecision(8)}` : ''}`);
  }
  writeFileSync(path, `${rows.join('\n')}\n`);
}

test('the budget of the point under the pointer, and the fit panel splits each parameter’s uncertainty', async () => {
  const csv = join(work, 'sigma-run.csv');
  writeScanWithSigma(csv, true);
  const { context, page, errors } = await openExplorer();
  await upload(page, csv);
  assert.match(await page.textContent('#message'), /sigma-run\.csv opened/);
  await showView(page, 'curves');
  // Over the measured point at θr = 30°: its σ and σ_run and their shares of u_c²,
  // by hand 0.03² / (0.03² + 0.02²) = 9/13 and 4/13.
  const target = await page.evaluate(() => window.specula.hoverTargets().find((h) => /θr = 30\.0+°/.test(h.text)));
  assert.ok(target, 'a hover target at θr = 30°');
  const box = await page.$eval('#chart-brdf', (c) => { const r = c.getBoundingClientRect(); return { x: r.left, y: r.top }; });
  await page.mouse.move(box.x + target.x, box.y + target.y);
  await page.waitForSelector('#point-budget:not([hidden])');
  const lines = await page.$$eval('#point-budget li', (l) => l.map((x) => ({ name: x.dataset.name, share: Number(x.dataset.share), text: x.textContent })));
  assert.deepEqual(lines.map((l) => l.name), ['sigma', 'sigma_run']);
  assert.ok(Math.abs(lines[0].share - 9 / 13) < 1e-6 && Math.abs(lines[1].share - 4 / 13) < 1e-6, JSON.stringify(lines));
  assert.match(await page.textContent('#point-budget p'), /θr = 30°.*f = .* ± .* \(U, k = 2\)/);
  // U = 2 · √(σ² + σ_run²) = 2 f · √(0.03² + 0.02²), f = 2.03 sr⁻¹ at the peak.
  const f = 0.03 + 2;
  const want = 2 * f * Math.hypot(0.03, 0.02);
  const got = Number(await page.$eval('#point-budget', (b) => b.dataset.expanded));
  assert.ok(Math.abs(got - want) < 1e-6 * want, `U ${got} vs ${want}`);
  await page.mouse.move(1, 1);
  // The fit: statistical, systematic, combined and U per parameter, and the shared shift.
  await page.uncheck('input[name=model][value=paper-exp]');
  await fitAndWait(page);
  const heads = await page.$$eval('#results table.fit tr:first-of-type th', (t) => t.map((x) => x.textContent));
  assert.deepEqual(heads, ['parameter', 'value', '± s.e.', 'u stat.', 'u syst.', 'u_c', 'U (k = 2)']);
  const row = async () => page.$$eval('#results table.fit tr', (rows) => {
    const m = rows.find((r) => r.children[0]?.textContent === 'm');
    return m ? [...m.children].map((c) => c.textContent) : null;
  });
  const m = await row();
  assert.ok(m && Number.isFinite(Number(m[4])) && Number(m[4]) > 0, `m: ${m}`);
  // U = 2 u_c, as the table writes them (4 significant digits).
  assert.ok(Math.abs(Number(m[6]) - 2 * Number(m[5])) <= 1e-3 * Number(m[6]), `m: ${m}`);
  assert.match(await page.textContent('#results td.shared-shift'), /^shared shift: [+-]\d+\.\d\d u_run$/);
  // Without σ_run the systematic part is not characterised.
  const plain = join(work, 'sigma-only.csv');
  writeScanWithSigma(plain, false);
  await upload(page, plain);
  await fitAndWait(page);
  const m2 = await row();
  assert.deepEqual(m2.slice(4), ['not characterised', '—', '—'], `m: ${m2}`);
  assert.match(await page.textContent('#results td.shared-shift'), /not characterised/);
  assert.deepEqual(errors, []);
  await context.close();
});

// A glossy synthetic MERL file: BRDF 0.05 + 1.5·exp(−(θh index / 30)²) sr⁻¹ in every channel
// (a lobe about the specular direction, θh ≈ 10° at 1/e, the same at every θd and φd).
test('a dropped MERL file: its hemisphere, a material fit in a worker, the fit exported as the CLI writes it', async () => {
  const file = join(work, 'glossy.binary');
  writeMerl(file, (c) => 0.05 + 1.5 * Math.exp(-((Math.floor(c / (90 * 180)) / 30) ** 2)));
  const { context, page, errors } = await openExplorer();
  await upload(page, file);
  assert.match(await page.textContent('#message'), /^glossy\.binary: MERL file: in-plane curves/);
  await page.selectOption('#theta-i', '30');
  // The hemisphere of the green channel at θi = 30°: every cell of the disc drawn.
  await page.evaluate(() => {
    const lam = /** @type {HTMLInputElement} */ (document.getElementById('lambda'));
    lam.value = '1';
    lam.dispatchEvent(new Event('input'));
  });
  const drawn = await showView(page, 'hemisphere');
  assert.equal(drawn.kind, 'hemisphere');
  assert.equal(drawn.theta_i_deg, 30);
  assert.equal(drawn.lambda_nm, 546.1);
  assert.equal(drawn.cells, 45 * 90);
  assert.ok(drawn.missing < 0.05 * drawn.cells, `${drawn.missing} cells without data`);
  assert.match(drawn.source, /MERL channel green/);
  const at30 = await canvasHash(page);
  // Another θi, another hemisphere; the URL keeps the view.
  const ms = [];
  for (const t of ['60', '45', '30', '15', '60']) {
    await page.selectOption('#theta-i', t);
    await page.waitForFunction((x) => window.specula.drawn().theta_i_deg === Number(x), t);
    ms.push(Number(await page.$eval('#chart-brdf', (c) => c.dataset.drawMs)));
  }
  const at60 = await canvasHash(page);
  assert.notEqual(at30, at60, 'the disc changed with θi');
  ms.sort((a, b) => a - b);
  console.log(`e2e: hemisphere disc redraw ${ms.join(', ')} ms (median ${ms[2]}; load-dependent)`);
  let hash = new URLSearchParams((await page.evaluate(() => location.hash)).slice(1));
  assert.equal(hash.get('view'), 'hemisphere');
  assert.equal(hash.get('hemi_kind'), 'disc');
  // The 3-D lobe, turned by yaw.
  await page.selectOption('#hemi-kind', 'lobe');
  await page.waitForFunction(() => location.hash.includes('hemi_kind=lobe'));
  await page.waitForTimeout(250);
  const lobe = await canvasHash(page);
  console.log(`e2e: 3-D lobe redraw ${await page.$eval('#chart-brdf', (c) => c.dataset.drawMs)} ms (load-dependent)`);
  await page.$eval('#hemi-yaw', (e) => { e.value = '120'; e.dispatchEvent(new Event('input')); });
  await page.waitForFunction(() => location.hash.includes('yaw=120'));
  await page.waitForTimeout(250);
  assert.notEqual(await canvasHash(page), lobe, 'yaw turned the lobe');
  await page.screenshot({ path: screenshotPath('explorer-hemisphere-lobe'), fullPage: true });
  // The URL state round-trips: a page opened at this address shows the same view.
  hash = new URLSearchParams((await page.evaluate(() => location.hash)).slice(1));
  assert.equal(hash.get('yaw'), '120');
  await page.selectOption('#hemi-kind', 'disc');
  await page.waitForFunction(() => location.hash.includes('hemi_kind=disc'));
  // The material fit, in a worker: the page stays responsive while it runs.
  await page.click('#material-fit');
  await page.waitForSelector('#material-results table.material', { timeout: 180000 });
  const params = await page.$$eval('#material-results table.material tr[data-param]', (r) => r.map((x) => ({ name: x.dataset.param, value: Number(x.dataset.value) })));
  assert.ok(params.some((p) => p.name === 'm'), JSON.stringify(params));
  assert.match(await page.textContent('#material-results p.points'), /MERL channel green \(546\.1 nm\) resampled \(trilinear\) at θi 5°, 15° … 75°.*: \d+ points/);
  const rows = await page.$$eval('#material-results table.material-residuals tr', (r) => r.length);
  assert.equal(rows, 1 + 8, 'a residual row per θi');
  const fitMs = await page.$eval('#fit-status', (e) => e.dataset.materialMs);
  console.log(`e2e: material fit of the resampled MERL hemisphere in ${fitMs} ms (worker, load-dependent)`);
  // The fit's model and residual on the disc.
  await page.selectOption('#hemi-show', 'model');
  await page.waitForFunction(() => /material fit/.test(window.specula.drawn().source));
  await page.selectOption('#hemi-show', 'residual');
  await page.waitForFunction(() => /against/.test(window.specula.drawn().source));
  await page.screenshot({ path: screenshotPath('explorer-hemisphere-residual'), fullPage: true });
  // The export: the CLI's document, with the page's numbers.
  const out = await exportTo(page, 'material-json', work);
  const doc = JSON.parse(readFileSync(out, 'utf8'));
  assert.equal(doc.schema, 'specula-fit-material');
  const mat = doc.materials[0].material;
  for (const p of params) {
    const q = mat.report.params.find((x) => x.name === p.name);
    assert.equal(q.value, p.value, p.name);
  }
  // The same points through `specula fit --material`: the same minimum — SSE to 1e-9 (as
  // the curve fits' e2e), each parameter to 1 % of its standard error: wasm's libm rounds
  // exp and pow otherwise than the native one, and Levenberg–Marquardt's stopping point
  // (ftol = xtol = 1e-8) moves with such rounding (measured: m by 1.4e-6 relative, the
  // poorly determined n by 8.5e-6).
  const pointsCsv = await exportTo(page, 'material-points', work);
  const native = JSON.parse(execFileSync(cli, ['fit', pointsCsv, '--material', '--no-curves', '--distribution', 'beckmann', '--unweighted', '--json']).toString());
  assert.equal(native.schema, doc.schema);
  assert.equal(native.model, doc.model);
  const nat = native.materials[0].material;
  assert.equal(nat.n_used, mat.n_used);
  assert.ok(Math.abs(nat.report.sse - mat.report.sse) <= 1e-9 * mat.report.sse, `SSE ${nat.report.sse} vs ${mat.report.sse}`);
  let worst = 0;
  let worstSe = 0;
  for (const q of mat.report.params) {
    const r = nat.report.params.find((x) => x.name === q.name);
    const rel = Math.abs(r.value - q.value) / Math.abs(q.value);
    worst = Math.max(worst, rel);
    // Within a hundredth of the parameter's own standard error: statistically the same.
    const inSe = Math.abs(r.value - q.value) / q.stderr;
    worstSe = Math.max(worstSe, inSe);
    assert.ok(inSe <= 0.01, `${q.name}: CLI ${r.value}, page ${q.value} ± ${q.stderr}`);
  }
  console.log(`e2e: material fit, page vs CLI: SSE ${mat.report.sse} vs ${nat.report.sse}, parameters within ${worst.toExponential(2)} relative, ${worstSe.toExponential(2)} of their standard errors`);
  // Every valid cell of the channel (the grid handed to the worker as a typed array): the
  // points of `specula fit --material FILE --merl-channel green`, the same minimum.
  await page.check('#material-all');
  await page.click('#material-fit');
  await page.waitForFunction(() => /every valid cell/.test(document.querySelector('#material-results p.points')?.textContent ?? ''), undefined, { timeout: 300000 });
  const allMs = Number(await page.$eval('#fit-status', (e) => e.dataset.materialMs));
  const allOut = await exportTo(page, 'material-json', work);
  const all = JSON.parse(readFileSync(allOut, 'utf8')).materials[0].material;
  const t0 = process.hrtime.bigint();
  const cliAll = JSON.parse(execFileSync(cli, ['fit', file, '--material', '--merl-channel', 'green', '--no-curves', '--distribution', 'beckmann', '--unweighted', '--json'], { maxBuffer: 1 << 26 }).toString()).materials[0].material;
  const cliMs = Number(process.hrtime.bigint() - t0) / 1e6;
  assert.equal(all.n_used, cliAll.n_used);
  assert.ok(all.n_used > 1_000_000, `${all.n_used} points`);
  assert.ok(Math.abs(all.report.sse - cliAll.report.sse) <= 1e-9 * cliAll.report.sse, `SSE ${all.report.sse} vs ${cliAll.report.sse}`);
  for (const q of all.report.params) {
    const r = cliAll.report.params.find((x) => x.name === q.name);
    assert.ok(Math.abs(r.value - q.value) <= 0.01 * q.stderr, `${q.name}: CLI ${r.value}, page ${q.value} ± ${q.stderr}`);
  }
  console.log(`e2e: material fit of every MERL cell (${all.n_used} points): page ${allMs.toFixed(0)} ms (one worker), CLI ${cliMs.toFixed(0)} ms (read, fit, both cores): ${(allMs / cliMs).toFixed(2)}× (load-dependent)`);
  await page.uncheck('#material-all');
  // A click on the disc: the plane through that φr opens in the curve view.
  await page.selectOption('#hemi-show', 'data');
  await page.waitForFunction(() => /^MERL channel/.test(window.specula.drawn().source));
  // The exports scrolled the page: the disc back in the viewport, then where it is.
  await page.$eval('#chart-brdf', (c) => c.scrollIntoView());
  const box = await page.$eval('#chart-brdf', (c) => { const r = c.getBoundingClientRect(); return { x: r.left, y: r.top }; });
  const target = await page.evaluate(() => window.specula.hoverTargets().find((h) => /^θr = 41\.00°, φr = 60\.00°/.test(h.text)));
  assert.ok(target, 'a cell at (41°, 60°)');
  await page.mouse.click(box.x + target.x, box.y + target.y);
  await page.waitForFunction(() => location.hash.includes('view=curves') || /No slice/.test(document.getElementById('message').textContent));
  assert.match(await page.textContent('#message'), /plane φr 60°\|240° at θi 60° opened in the curve view/);
  assert.deepEqual(errors, []);
  await context.close();
});

test('the hemisphere view’s URL state opens the same view, and an in-plane dataset’s hemisphere shows what is missing', async () => {
  const url = new URL(baseUrl);
  url.hash = 'view=hemisphere&hemi_show=data&hemi_kind=lobe&yaw=45&pitch=10&theta_i=30&lambda=1550';
  const { context, page, errors } = await openExplorer({ url: url.href });
  await page.waitForFunction(() => window.specula.drawn()?.kind === 'hemisphere');
  const controls = await page.evaluate(() => ({
    kind: document.getElementById('hemi-kind').value,
    yaw: document.getElementById('hemi-yaw').value,
    pitch: document.getElementById('hemi-pitch').value,
    hidden: document.getElementById('hemi-controls').hidden,
    tab: document.querySelector('[data-view][aria-selected=true]').dataset.view,
  }));
  assert.deepEqual(controls, { kind: 'lobe', yaw: '45', pitch: '10', hidden: false, tab: 'hemisphere' });
  const hash = new URLSearchParams((await page.evaluate(() => location.hash)).slice(1));
  assert.deepEqual([hash.get('hemi_kind'), hash.get('yaw'), hash.get('pitch')], ['lobe', '45', '10']);
  // The demo is measured in the plane of incidence only: on the disc, every cell off the
  // plane (beyond the 30° the resampling bridges) is drawn as missing.
  await page.selectOption('#hemi-kind', 'disc');
  await page.waitForFunction(() => location.hash.includes('hemi_kind=disc'));
  await page.waitForTimeout(250);
  const drawn = await page.evaluate(() => window.specula.drawn());
  assert.equal(drawn.cells, 4050);
  assert.ok(drawn.missing > 0.5 * drawn.cells && drawn.missing < drawn.cells, `${drawn.missing} missing`);
  assert.match(drawn.source, /its curves as polar tables/);
  // SVG export of the view.
  const svg = readFileSync(await exportTo(page, 'svg', work), 'utf8');
  assert.match(svg, /^<svg/);
  assert.match(svg, /over the hemisphere, θi = 30°/);
  assert.match(svg, /no data/);
  // PNG at a chosen size and dpi: 1500 × 1000 px at 300 dpi (11 811 px per metre).
  await page.fill('#png-width', '1500');
  await page.fill('#png-height', '1000');
  await page.fill('#png-dpi', '300');
  const png = pngInfo(readFileSync(await exportTo(page, 'png', work)));
  assert.deepEqual(png, { width: 1500, height: 1000, ppm: Math.round(300 / 0.0254) });
  assert.deepEqual(errors, []);
  await context.close();
});
