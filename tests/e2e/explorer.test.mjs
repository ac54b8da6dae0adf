// The explorer end to end in real Chromium: the demo opens, a file uploaded through the
// file input is fitted in a worker and gives the same SSE as `specula fit --json` on that
// file, a malformed file shows where it is wrong and the page keeps working, the sliders
// move the model curve, every export downloads a file of its type, the URL hash
// restores the view, a lobe pair fits within a bound after a point filter, and a fit's
// warnings and failures are shown as the library words them.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdtempSync, readFileSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { baseUrl, cli, fitAndWait, launch, nativeDemoFit, openExplorerIn, canvasStats, screenshotPath, upload } from './browser.mjs';

const work = mkdtempSync(join(tmpdir(), 'specula-explorer-'));
let browser;

before(async () => {
  browser = await launch();
});
after(async () => {
  await browser?.close();
});

const openExplorer = (options = {}) => openExplorerIn(browser, options);

test('the demo opens and every view draws', async () => {
  const { context, page, errors, readyMs } = await openExplorer();
  assert.ok(readyMs < 10000, `first chart in ${readyMs} ms`);
  assert.match(await page.$eval('#dataset option', (o) => o.textContent), /demo \(2,878,504 points\)/);
  for (const v of ['curves', 'map', 'family', 'polar']) {
    await page.click(`[data-view=${v}]`);
    await page.waitForFunction((k) => location.hash.includes(`view=${k}`), v);
    await page.waitForTimeout(200);
    const stats = await canvasStats(page, '#chart-brdf');
    assert.ok(stats.colours > 20, `${v}: ${stats.colours} colours`);
    await page.screenshot({ path: screenshotPath(`explorer-${v}`) });
  }
  // The hover read-out names the value under the pointer.
  await page.click('[data-view=curves]');
  const box = await page.$eval('#chart-brdf', (c) => { const r = c.getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; });
  let readout = '';
  for (let i = 0; i < 60 && !readout; i += 1) {
    await page.mouse.move(box[0] + box[2] * (0.1 + 0.8 * (i / 60)), box[1] + box[3] * 0.5);
    readout = await page.textContent('#readout');
  }
  assert.match(readout, /θr = .*BRDF = .* sr⁻¹/);
  assert.deepEqual(errors, []);
  await context.close();
});

test('an uploaded CSV fits to the SSE of `specula fit --json`', async () => {
  const csv = join(work, 'demo-4.csv');
  const want = nativeDemoFit(csv);

  const { context, page, errors } = await openExplorer();
  await upload(page, csv);
  assert.match(await page.textContent('#message'), /demo-4\.csv opened/);
  assert.match(await page.$eval('#dataset', (s) => s.selectedOptions[0].textContent), /demo-4\.csv/);
  await page.uncheck('input[name=model][value=paper-exp]');
  await fitAndWait(page);
  const got = Number(await page.$eval('#results td.stats', (td) => td.dataset.sse));
  assert.ok(Math.abs(got - want) / want <= 1e-9, `page SSE ${got}, CLI SSE ${want}`);
  assert.match(await page.textContent('#results caption'), /4# s, λ 1550 nm, θi 30° — beckmann/);

  // The sliders move the model curve.
  await page.click('[data-view=fit]');
  await page.waitForTimeout(200);
  const before = await page.$eval('#chart-brdf', (c) => c.toDataURL());
  const slider = await page.$('#sliders input[data-param=m]');
  await slider.focus();
  for (let i = 0; i < 40; i += 1) await page.keyboard.press('ArrowRight');
  await page.waitForTimeout(200);
  const after = await page.$eval('#chart-brdf', (c) => c.toDataURL());
  assert.notEqual(after, before, 'dragging m redraws the model');
  const drawMs = Number(await page.$eval('#chart-brdf', (c) => c.dataset.drawMs));
  assert.ok(drawMs < 100, `a slider redraw takes ${drawMs} ms`);
  await page.screenshot({ path: screenshotPath('explorer-fit'), fullPage: true });

  // Every export downloads a file of its type.
  const expect = {
    'fits-json': [/\.json$/, (t) => JSON.parse(t).fits[0].report.sse === got],
    'fits-csv': [/\.csv$/, (t) => t.startsWith('sample,polarization,lambda_nm,theta_i_deg,model')],
    png: [/\.png$/, (t, b) => b.subarray(1, 4).toString() === 'PNG'],
    svg: [/\.svg$/, (t) => t.startsWith('<svg')],
    bsdf: [/\.bsdf$/, (t) => /AngleOfIncidence/.test(t) && /DataBegin/.test(t)],
    csv: [/\.csv$/, (t) => t.includes('theta_r_deg')],
    json: [/\.json$/, (t) => JSON.parse(t) !== null],
  };
  for (const [kind, [name, check]] of Object.entries(expect)) {
    const [download] = await Promise.all([page.waitForEvent('download'), page.click(`[data-export=${kind}]`)]);
    assert.match(download.suggestedFilename(), name, kind);
    const path = join(work, download.suggestedFilename());
    await download.saveAs(path);
    const bytes = readFileSync(path);
    assert.ok(check(bytes.toString(), bytes), `${kind}: ${download.suggestedFilename()} has the right content`);
  }
  // Two datasets compared: the demo's 4# curves over the uploaded ones.
  await page.click('[data-view=curves]');
  await page.waitForTimeout(200);
  assert.match(await page.textContent('#status'), /^demo-4\.csv: 3 series/);
  await page.selectOption('#overlay', { label: 'demo' });
  await page.waitForTimeout(300);
  assert.match(await page.textContent('#status'), /^demo-4\.csv: 5 series/);
  await page.screenshot({ path: screenshotPath('explorer-overlay') });
  assert.deepEqual(errors, []);
  await context.close();
});

test('a malformed file shows its line and the page keeps working', async () => {
  const bad = join(work, 'bad.csv');
  writeFileSync(bad, 'sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr\nA,30,0,10,180,1550,s,0.5\nA,30,0,abc,180,1550,s,0.5\n');
  const { context, page, errors } = await openExplorer();
  await upload(page, bad);
  const msg = await page.textContent('#message');
  assert.match(msg, /bad\.csv:3:4: field "theta_r_deg": expected a number, found "abc"/);
  // The demo stays loaded and drawn.
  assert.equal(await page.$$eval('#dataset option', (o) => o.length), 1);
  await page.click('[data-view=family]');
  await page.waitForTimeout(200);
  assert.match(await page.textContent('#status'), /^demo: 15 series/);
  await page.screenshot({ path: screenshotPath('explorer-malformed') });
  assert.deepEqual(errors, []);
  await context.close();
});

test('the URL hash restores the view on reload', async () => {
  const url = new URL(baseUrl);
  url.hash = 'view=map&samples=2%23&pols=p&lambda=2000&theta_i=45';
  const { context, page, errors } = await openExplorer({ url: url.href });
  await page.waitForTimeout(300);
  assert.match(await page.textContent('#status'), /θi = 45°, λ = 2000 nm/);
  assert.equal(await page.$eval('[data-view=map]', (b) => b.getAttribute('aria-selected')), 'true');
  assert.deepEqual(await page.$$eval('#samples input:checked', (b) => b.map((x) => x.value)), ['2#']);
  await page.reload();
  await page.waitForFunction(() => document.body.dataset.demo, null, { timeout: 60000 });
  await page.waitForTimeout(300);
  assert.match(await page.textContent('#status'), /θi = 45°, λ = 2000 nm/);
  assert.deepEqual(errors, []);
  await context.close();
});

test('Compare all ranks the models per sample', async () => {
  const { context, page, errors } = await openExplorer();
  await fitAndWait(page, '#compare');
  const rows = await page.$$eval('#comparison tr', (r) => r.map((x) => x.textContent));
  assert.equal(rows.length, 5, rows.join('\n'));
  const best = await page.$$eval('#comparison td:last-child', (t) => t.map((x) => x.textContent));
  assert.equal(best.length, 4);
  for (const b of best) assert.match(b, /beckmann|paper-exp/);
  const ms = Number(await page.$eval('#fit-status', (s) => s.dataset.ms));
  console.log(`# Compare all (4 samples × 2 analyzers × 241 λ × 2 models at θi = 30°): ${ms} ms`);
  await page.screenshot({ path: screenshotPath('explorer-compare'), fullPage: true });
  assert.deepEqual(errors, []);
  await context.close();
});

test('Fit all λ fills the parameter spectra', async () => {
  const { context, page, errors } = await openExplorer();
  await fitAndWait(page, '#fit-all-lambda');
  assert.match(await page.textContent('#fit-status'), /^482 fits, 0 failed/);
  assert.equal(await page.$eval('[data-view=spectra]', (b) => b.getAttribute('aria-selected')), 'true');
  await page.selectOption('#param', 'm');
  await page.waitForTimeout(300);
  // m(λ) for both models (line + ±1 s.e. markers each): 2 × 241 values and their bands.
  const status = await page.textContent('#status');
  const n = Number(status.match(/(\d+) points/)[1]);
  assert.ok(n >= 2 * 241, status);
  const stats = await canvasStats(page, '#chart-brdf');
  assert.ok(stats.colours > 20, `the spectra are drawn (${stats.colours} colours)`);
  await page.screenshot({ path: screenshotPath('explorer-spectra') });
  assert.deepEqual(errors, []);
  await context.close();
});

test('bounds and fixed parameters constrain the fit', async () => {
  const { context, page, errors } = await openExplorer();
  await page.uncheck('input[name=model][value=paper-exp]');
  await fitAndWait(page);
  const n0 = Number(await page.$eval('#sliders .param[data-param=n] output', (o) => o.dataset.value));
  await page.check('#sliders .param[data-param=n] .fixed');
  await page.fill('#sliders .param[data-param=m] .max', '0.1');
  await fitAndWait(page);
  const rows = await page.$$eval('#results table.fit tr', (r) => r.map((x) => [...x.children].map((c) => c.textContent)));
  const row = (name) => rows.find((r) => r[0] === name);
  assert.equal(Number(row('n')[1]), Number(n0.toPrecision(5)), 'n stays where it was held');
  assert.equal(row('n')[2], '—', 'a held parameter has no standard error');
  assert.ok(Number(row('m')[1]) <= 0.1, `m within its bound: ${row('m')[1]}`);
  assert.notEqual(row('rho_s')[2], '—', 'the others are fitted');
  assert.deepEqual(errors, []);
  await context.close();
});

test('Cancel stops a batch, the page keeps working, and later batches reuse their workers', async () => {
  const { context, page, errors } = await openExplorer();
  await page.click('#compare');
  await page.waitForFunction(() => !document.getElementById('cancel').disabled);
  await page.waitForTimeout(300);
  await page.click('#cancel');
  await page.waitForFunction(() => !document.getElementById('compare').disabled, null, { timeout: 5000 });
  assert.match(await page.textContent('#fit-status'), /Cancelled/);
  assert.equal(await page.isDisabled('#cancel'), true);
  // A fit right after runs to its end, in a new worker (Cancel ended the pool's).
  const made = await page.evaluate(() => window.workersMade);
  await fitAndWait(page);
  assert.match(await page.textContent('#fit-status'), /^2 fits, 0 failed/);
  assert.equal(await page.evaluate(() => window.workersMade), made + 1);
  // The next batches keep that worker (and the code V8 optimised in it): a fit starts
  // none, Compare all only the rest of the pool.
  await fitAndWait(page);
  assert.equal(await page.evaluate(() => window.workersMade), made + 1);
  const cores = await page.evaluate(() => Math.min(navigator.hardwareConcurrency || 2, 8));
  await fitAndWait(page, '#compare');
  assert.equal(await page.evaluate(() => window.workersMade), made + cores);
  await fitAndWait(page, '#compare');
  assert.equal(await page.evaluate(() => window.workersMade), made + cores);
  assert.deepEqual(errors, []);
  await context.close();
});

// The fit tables as a user reads them: caption, then [parameter, value, ± s.e.] rows.
async function fitTables(page) {
  return page.$$eval('#results table.fit', (ts) => ts.map((t) => ({
    caption: t.querySelector('caption').textContent,
    rows: [...t.querySelectorAll('tr')].map((r) => [...r.children].map((c) => c.textContent)),
    search: t.querySelector('td.search')?.textContent ?? null,
    warnings: [...t.querySelectorAll('ul.warnings[role=alert] li')].map((li) => ({ kind: li.dataset.kind, text: li.textContent })),
  })));
}

// The paper's two models unchecked and the lobes a+b (+c) added from the picker.
async function onlyLobes(page, a, b, c = '') {
  await page.uncheck('input[name=model][value=beckmann]');
  await page.uncheck('input[name=model][value=paper-exp]');
  await page.selectOption('#pair-a', a);
  await page.selectOption('#pair-b', b);
  await page.selectOption('#pair-c', c);
  await page.click('#add-pair');
}

test('a lobe pair fits within a bound, after a filter, and shows its second lobe', async () => {
  const { context, page, errors } = await openExplorer();
  await onlyLobes(page, 'beckmann', 'ggx');
  assert.equal(await page.isChecked('input[name=model][value="beckmann+ggx"]'), true);
  assert.match(await page.evaluate(() => location.hash), /models=beckmann%2Bggx/);
  // The parameter rows are the pair's: the second lobe's ρs2 and m2 have bounds too.
  await page.waitForSelector('#sliders .param[data-param=m2] .max');
  assert.ok(await page.$('#sliders .param[data-param=rho_s2] .min'));
  await page.fill('#sliders .param[data-param=m] .max', '0.1');
  await page.fill('#theta-r-max', '80');
  await fitAndWait(page);
  assert.match(await page.textContent('#fit-status'), /^1 fits, 0 failed/);
  const [t] = await fitTables(page);
  assert.match(t.caption, /1# s, λ 1550 nm, θi 30° — mix\(beckmann\+ggx\)/);
  const row = (name) => t.rows.find((r) => r[0] === name);
  for (const name of ['rho_d', 'rho_s', 'm', 'rho_s2', 'm2', 'n']) {
    assert.ok(row(name) && Number.isFinite(Number(row(name)[1])), `${name}: ${row(name)}`);
  }
  assert.ok(Number(row('m')[1]) <= 0.1, `m within its bound: ${row('m')[1]}`);
  assert.ok(Number(row('m2')[1]) > 0, `m2 fitted: ${row('m2')[1]}`);
  assert.match(t.search, /^search: \d+ starts? \(\d+ at the best SSE within 1e-9\), \d+ candidates screened; best from /);
  // The filter's counts, and the fit used no more than the points it kept.
  const filtered = await page.textContent('#results p.filtered');
  const m = filtered.match(/^filters dropped (\d+) at \|θr\| ≥ 80° \((\d+) points in 1 curve, (\d+) kept\)/);
  assert.ok(m, filtered);
  assert.ok(Number(m[1]) > 0 && Number(m[1]) + Number(m[3]) === Number(m[2]), filtered);
  const used = Number(t.rows.flat().join(' ').match(/· (\d+) points/)[1]);
  assert.ok(used <= Number(m[3]), `${used} points used of ${m[3]} kept`);
  // After the fit the rows are still the pair's, with the bound kept.
  assert.equal(await page.inputValue('#sliders .param[data-param=m] .max'), '0.1');
  assert.ok(await page.$('#sliders .param[data-param=m2]'));
  await page.screenshot({ path: screenshotPath('explorer-pair'), fullPage: true });
  assert.deepEqual(errors, []);
  await context.close();
});

test('a three-lobe model fits from the picker and shows its third lobe', async () => {
  const { context, page, errors } = await openExplorer();
  await onlyLobes(page, 'beckmann', 'ggx', 'paper-exp');
  assert.equal(await page.isChecked('input[name=model][value="beckmann+ggx+paper-exp"]'), true);
  assert.match(await page.evaluate(() => location.hash), /models=beckmann%2Bggx%2Bpaper-exp/);
  // The parameter rows are the triple's: the third lobe's ρs3 and m3, with bounds.
  await page.waitForSelector('#sliders .param[data-param=m3] .max');
  assert.ok(await page.$('#sliders .param[data-param=rho_s3] .min'));
  await page.fill('#sliders .param[data-param=m3] .min', '0.3');
  await fitAndWait(page);
  assert.match(await page.textContent('#fit-status'), /^1 fits, 0 failed/);
  const [t] = await fitTables(page);
  assert.match(t.caption, /mix\(beckmann\+ggx\+paper-exp\)/);
  const row = (name) => t.rows.find((r) => r[0] === name);
  for (const name of ['rho_d', 'rho_s', 'm', 'rho_s2', 'm2', 'rho_s3', 'm3', 'n']) {
    assert.ok(row(name) && Number.isFinite(Number(row(name)[1])), `${name}: ${row(name)}`);
  }
  assert.ok(Number(row('m3')[1]) >= 0.3, `m3 within its bound: ${row('m3')[1]}`);
  assert.ok(Number(row('rho_d')[1]) <= 1, `ρd within its default bound: ${row('rho_d')[1]}`);
  // After the fit the rows are still the triple's, with the bound kept.
  assert.equal(await page.inputValue('#sliders .param[data-param=m3] .min'), '0.3');
  assert.deepEqual(errors, []);
  await context.close();
});

test('a fit with warnings shows every one, as `specula fit` words them', async () => {
  // The demo's 2# s curve at 1550 nm, θi 30°, Beckmann, σ-weighted: a poor fit.
  const csv = join(work, 'demo-2.csv');
  execFileSync(cli, ['demo', '--out', csv, '--samples', '2#', '--wavelengths', '1550', '--theta-i', '30']);
  const native = JSON.parse(execFileSync(cli, [
    'fit', csv, '--sample', '2#', '--pol', 's', '--wavelength', '1550', '--theta-i', '30',
    '--distribution', 'beckmann', '--json',
  ]).toString()).fits[0];
  assert.ok(native.warnings.some((w) => w.kind === 'poor_fit'), JSON.stringify(native.warnings));

  // The page's first fit as it opens (demo 1# s, 1550 nm, θi 30°, Beckmann and the
  // paper's exponential, σ-weighted) says that it is a poor fit.
  const { context, page, errors } = await openExplorer();
  assert.equal(await page.isChecked('#weighted'), true, 'the demo has σ: weighted by default');
  await fitAndWait(page);
  const first = await fitTables(page);
  assert.equal(first.length, 2);
  for (const t of first) {
    assert.match(t.caption, /^1# s, λ 1550 nm, θi 30° — /);
    assert.ok(t.warnings.some((w) => w.kind === 'poor_fit' && /^⚠ reduced χ² = /.test(w.text)), `${t.caption}: ${JSON.stringify(t.warnings)}`);
  }
  assert.ok(await page.isVisible('#results ul.warnings li[data-kind=poor_fit]'));
  await page.screenshot({ path: screenshotPath('explorer-warnings'), fullPage: true });

  // The same warnings as the CLI's, word for word, on the same file.
  await upload(page, csv);
  await page.uncheck('input[name=model][value=paper-exp]');
  await fitAndWait(page);
  const [t] = await fitTables(page);
  assert.match(t.caption, /2# s, λ 1550 nm, θi 30° — beckmann$/);
  assert.deepEqual(t.warnings, native.warnings.map((w) => ({ kind: w.kind, text: `⚠ ${w.message}` })));

  // A Smith G with a distribution it is not derived for: the library's refusal, shown.
  await page.selectOption('#shadowing', 'smith-ggx');
  await fitAndWait(page);
  assert.match(await page.textContent('#fit-status'), /^0 fits, 1 failed/);
  const failure = await page.textContent('#results div.failures[role=alert]');
  assert.match(failure, /beckmann\/smith-ggx on 2# s λ=1550 nm θi=30°: the model cannot be evaluated here: .*smith-ggx shadowing is derived for the ggx distribution/);
  assert.ok(await page.isVisible('#results div.failures'));
  // Errors of the sliders' model (it cannot be drawn) go to the message line, not the console.
  assert.deepEqual(errors, []);
  await context.close();
});
