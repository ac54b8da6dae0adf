// The Lab view end to end: real Chromium, the real bridge with the simulator
// on a pty. Most tests use the bridge `cargo xtask test` started
// (SPECULA_URL); the restart test starts (and kills) its own.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync, spawn } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { createInterface } from 'node:readline';
import { baseUrl, cli, launch, openPage, canvasStats, screenshotPath } from './browser.mjs';

const repoRoot = new URL('../../', import.meta.url).pathname;
const bridgeBinary = process.env.SPECULA_BRIDGE ??
  join(process.env.CARGO_TARGET_DIR ?? join(repoRoot, 'target'), 'debug', 'specula-bridge');

let browser;
before(async () => {
  browser = await launch();
});
after(async () => {
  await browser?.close();
});

// Errors the page may log that are not the Lab view's fault: a WebSocket to a
// bridge that was killed on purpose.
function realErrors(errors) {
  return errors.filter((e) => !/WebSocket connection to .* failed|ERR_CONNECTION_REFUSED/.test(e));
}

async function snapshot(page) {
  return page.evaluate(() => window.speculaLab.snapshot());
}

// Opens the page, shows the Lab tab and waits for the bridge's welcome.
async function openLab(url = baseUrl, options = {}) {
  const opened = await openPage(browser, { viewport: { width: 1280, height: 1700 }, ...options });
  const { page } = opened;
  const response = await page.goto(url);
  assert.equal(response.status(), 200);
  await showLab(page);
  return opened;
}

async function showLab(page) {
  await showLabTab(page);
  await page.waitForFunction(() => window.speculaLab?.snapshot().connected, null, { timeout: 15000 });
}

async function showLabTab(page) {
  // The explorer (app.js) wires the tabs once its wasm module is up: click
  // until the Lab view shows.
  for (let i = 0; i < 60; i++) {
    await page.click('#tab-lab');
    if (!(await page.$eval('#lab', (el) => el.hidden))) break;
    await page.waitForTimeout(500);
  }
  assert.equal(await page.$eval('#lab', (el) => el.hidden), false, 'the Lab tab shows the Lab view');
}

async function ensureControl(page) {
  const s = await snapshot(page);
  if (s.controller !== s.clientId) {
    await page.click('#lab-take-control');
  }
  await page.waitForFunction(() => {
    const s = window.speculaLab.snapshot();
    return s.controller === s.clientId;
  });
  await page.waitForSelector('#lab-role[data-role="controller"]');
}

// A small in-plane plan: λ 1550 nm (or `lambdas`), θi 30°, θr min..max in
// `step`° steps, s then p (the analyzer is the slow loop, so it changes once).
async function fillSmallPlan(page, { name, min, max, step = 2, integration = 10, lambdas = [1550], repeats = 1 }) {
  await page.selectOption('#lab-preset', 'quick');
  await page.click('#lab-apply-preset');
  await page.fill('#lab-plan-name', name);
  await page.fill('#lab-plan-sample', '3#');
  await page.fill('#lab-plan-lambda', lambdas.join(', '));
  await page.fill('#lab-plan-theta-i', '30');
  await page.fill('#lab-plan-tr-min', String(min));
  await page.fill('#lab-plan-tr-max', String(max));
  await page.fill('#lab-plan-tr-coarse', String(step));
  await page.fill('#lab-plan-tr-fine', '1');
  await page.fill('#lab-plan-tr-half', '0');
  await page.fill('#lab-plan-order', 'polarization, theta_i, phi_i, theta_r, wavelength');
  await page.fill('#lab-plan-integration', String(integration));
  await page.fill('#lab-plan-repeats', String(repeats));
  const n = (Math.floor((max - min) / step) + 1) * 2 * lambdas.length * repeats;
  // The page's own count, then the bridge's estimate with this instrument.
  await page.waitForFunction((n) => {
    const e = document.getElementById('lab-estimate');
    return e.dataset.points === String(n) && /about/.test(e.textContent);
  }, n, { timeout: 10000 });
  return n;
}

// Starts the plan in the form and waits until the page shows that scan running.
async function startScan(page, name) {
  await page.click('#lab-start');
  await page.waitForFunction((name) => {
    const s = window.speculaLab.snapshot().shown;
    return s && s.state === 'running' && document.getElementById('lab-scan-title').textContent.startsWith(name);
  }, name, { timeout: 15000 });
  return (await snapshot(page)).shown.id;
}

async function waitForState(page, state, timeout = 60000) {
  await page.waitForFunction((st) => window.speculaLab.snapshot().shown?.state === st, state, { timeout });
}

async function waitForPoints(page, n, timeout = 60000) {
  await page.waitForFunction((n) => (window.speculaLab.snapshot().shown?.have ?? 0) >= n, n, { timeout });
}

function assertComplete(shown, total) {
  assert.equal(shown.total, total);
  assert.equal(shown.have, total, 'every point of the plan is in the page');
  assert.deepEqual(shown.seqs, [...Array(total).keys()], 'seq 0..total-1, each once');
}

test('a small scan from the page: estimate, the plot grows, pause and resume, completes', async () => {
  const { context, page, errors } = await openLab();
  await ensureControl(page);
  const total = await fillSmallPlan(page, { name: 'lab e2e small', min: 10, max: 50, step: 2 });
  assert.equal(total, 42);
  assert.match(await page.textContent('#lab-estimate'), /^42 points · about /);

  await startScan(page, 'lab e2e small');

  // The chart grows as points arrive.
  await page.waitForFunction(() => Number(document.getElementById('lab-chart').dataset.points || 0) >= 3, null, { timeout: 30000 });
  const early = Number(await page.getAttribute('#lab-chart', 'data-points'));
  const earlyStats = await canvasStats(page, '#lab-chart');
  await page.waitForFunction((n) => Number(document.getElementById('lab-chart').dataset.points || 0) >= n + 6, early, { timeout: 30000 });
  const later = Number(await page.getAttribute('#lab-chart', 'data-points'));
  const laterStats = await canvasStats(page, '#lab-chart');
  assert.ok(later > early, `the plot grew from ${early} to ${later} points`);
  assert.ok(laterStats.nonWhite > 2000, `axes and curves are drawn (${laterStats.nonWhite} non-white pixels)`);
  // The axes fit the data, so a longer curve can cover as many pixels as a shorter one
  // (seen once: 20584 both times); the drawings themselves must differ.
  assert.notEqual(laterStats.hash, earlyStats.hash, 'the drawing changed as points arrived');
  await page.screenshot({ path: screenshotPath('lab-scan-running'), fullPage: true });

  // The status follows the scan: θr of the last point.
  assert.notEqual(await page.textContent('#lab-pos-theta_r'), '0°', 'θr in the status moves with the scan');

  // Progress: done / total and an ETA.
  assert.match(await page.textContent('#lab-progress-text'), /^\d+ \/ 42 points · ETA /);

  // Pause: no more points arrive; resume: they do again.
  await page.click('#lab-pause');
  await waitForState(page, 'paused', 15000);
  assert.equal(await page.isDisabled('#lab-pause'), true);
  assert.equal(await page.isEnabled('#lab-resume'), true);
  const paused = (await snapshot(page)).shown.have;
  assert.ok(paused < total, `paused before the end (${paused} of ${total})`);
  await page.waitForTimeout(1500);
  assert.equal((await snapshot(page)).shown.have, paused, 'no points while paused');
  // A person's pause is news in the state line, not an alert by the buttons.
  assert.match(await page.textContent('#lab-scan-state'), /^State: paused — paused by client \d+$/);
  assert.equal(await page.isHidden('#lab-scan-fault'), true, 'no fault alert for a pause');
  await page.screenshot({ path: screenshotPath('lab-scan-paused'), fullPage: true });
  await page.click('#lab-resume');
  await waitForState(page, 'running', 15000);
  await waitForState(page, 'finished', 90000);

  const shown = (await snapshot(page)).shown;
  assertComplete(shown, total);
  assert.match(await page.textContent('#lab-progress-text'), /^42 \/ 42 points/);
  // The scan is listed, with its downloads.
  const row = page.locator(`#lab-scans-body tr[data-scan-id="${shown.id}"]`);
  assert.equal(await row.getAttribute('data-state'), 'finished');
  const csvHref = await row.locator('a', { hasText: 'CSV' }).getAttribute('href');
  const csv = await page.request.get(new URL(csvHref, page.url()).href);
  assert.equal(csv.status(), 200);
  const lines = (await csv.text()).split('\n').filter((l) => l && !l.startsWith('#'));
  assert.equal(lines[0], 'sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr,sigma_sr');
  assert.equal(lines.length - 1, total, 'the CSV export has every point');
  await page.screenshot({ path: screenshotPath('lab-scan-finished'), fullPage: true });

  // Open in explorer: the explorer tab shows the scan as a dataset.
  const hasExplorer = await page.evaluate(() => typeof window.specula?.openFile === 'function');
  assert.ok(hasExplorer, 'the explorer is up');
  {
    await row.locator('button[data-open]').click();
    await page.waitForFunction(() => document.getElementById('tab-explorer').getAttribute('aria-selected') === 'true', null, { timeout: 30000 });
    await page.waitForFunction((id) => [...document.querySelectorAll('#dataset option')].some((o) => o.textContent.includes(id)), shown.id, { timeout: 30000 });
    // The fit panel takes the instrument's response the scan was measured through (the
    // simulator's default profile: a 2e-3 sr aperture and a 0.1° beam).
    await page.waitForFunction(() => document.getElementById('response-omega').value !== '', null, { timeout: 30000 });
    assert.equal(Number(await page.inputValue('#response-omega')), 2e-3);
    assert.equal(Number(await page.inputValue('#response-divergence')), 0.1);
    assert.match(await page.textContent('#lab-scans-msg'), /model the instrument's response \(Ω_r 0\.002 sr, beam 0\.1°\)/);
    // …and fits it at once.
    await page.click('#fit');
    await page.waitForSelector('#results [data-sse]', { timeout: 60000 });
    const sse = Number(await page.getAttribute('#results [data-sse]', 'data-sse'));
    assert.ok(Number.isFinite(sse) && sse >= 0, `a fit of the measured curve (SSE ${sse})`);
    // The same SSE as `specula fit --json` on the exported CSV, for the curve and model
    // the page fitted (its caption: "sample pol, λ L nm, θi T° — model").
    const caption = await page.textContent('#results caption');
    const m = caption.match(/^(\S+) (\S+), λ (\S+) nm, θi (\S+)° — (\S+)$/);
    assert.ok(m, caption);
    const file = join(mkdtempSync(join(tmpdir(), 'specula-lab-fit-')), 'scan.csv');
    writeFileSync(file, await csv.text());
    const native = JSON.parse(execFileSync(cli, [
      'fit', file, '--sample', m[1], '--pol', m[2], '--wavelength', m[3], '--theta-i', m[4],
      '--distribution', m[5], '--response-omega-r-sr', '0.002', '--beam-divergence-deg', '0.1', '--json',
    ]).toString());
    const want = native.fits[0].report.sse;
    assert.ok(Math.abs(sse - want) <= 1e-9 * Math.abs(want), `page SSE ${sse}, specula fit --json ${want}`);
    await page.screenshot({ path: screenshotPath('lab-open-in-explorer'), fullPage: true });
  }
  assert.deepEqual(realErrors(errors), []);
  await context.close();
});

// The (θr, φr) of each row of a scan's CSV export, through its link in the scans table.
async function exportedDirections(page, id) {
  const row = page.locator(`#lab-scans-body tr[data-scan-id="${id}"]`);
  const csvHref = await row.locator('a', { hasText: 'CSV' }).getAttribute('href');
  const csv = await page.request.get(new URL(csvHref, page.url()).href);
  const lines = (await csv.text()).split('\n').filter((l) => l && !l.startsWith('#'));
  const header = lines[0].split(',');
  const at = (l, col) => Number(l.split(',')[header.indexOf(col)]);
  return lines.slice(1).map((l) => [at(l, 'theta_r_deg'), at(l, 'phi_r_deg')]);
}

test('out of plane from the page: the hemisphere preset\'s count, a cross-plane arc runs and exports its φr', async () => {
  const { context, page, errors } = await openLab();
  await ensureControl(page);
  // Hemisphere at 1550 nm: θr 0..80° by 10° (9) × 12 azimuths × s, p = 216 points.
  await page.selectOption('#lab-preset', 'hemisphere');
  await page.click('#lab-apply-preset');
  assert.equal(await page.inputValue('#lab-plan-phi-r-arc'), 'hemisphere');
  assert.equal(await page.inputValue('#lab-plan-phi-r'), '-180:150:30');
  await page.waitForFunction(() => {
    const e = document.getElementById('lab-estimate');
    return e.dataset.points === '216' && /about/.test(e.textContent);
  }, null, { timeout: 10000 });
  // A signed θr grid is refused for a hemisphere, naming the field.
  await page.fill('#lab-plan-tr-min', '-10');
  await page.waitForFunction(() => /theta_r/.test(document.getElementById('lab-plan-msg').textContent), null, { timeout: 10000 });
  // The quick survey turned into a cross-plane arc of 3 azimuths: θr = θi = 30°, 3 × s, p.
  await page.selectOption('#lab-preset', 'quick');
  await page.click('#lab-apply-preset');
  assert.equal(await page.isDisabled('#lab-plan-phi-r'), true, 'no offsets in plane');
  await page.fill('#lab-plan-name', 'lab e2e arc');
  await page.fill('#lab-plan-integration', '10');
  await page.selectOption('#lab-plan-phi-r-arc', 'cross_plane');
  await page.fill('#lab-plan-phi-r', '-20, 0, 20');
  await page.waitForFunction(() => {
    const e = document.getElementById('lab-estimate');
    return e.dataset.points === '6' && /about/.test(e.textContent);
  }, null, { timeout: 10000 });
  await startScan(page, 'lab e2e arc');
  await waitForState(page, 'finished', 60000);
  const shown = (await snapshot(page)).shown;
  assertComplete(shown, 6);
  const geometry = await exportedDirections(page, shown.id);
  assert.deepEqual(geometry.map((g) => g[0]), [30, 30, 30, 30, 30, 30]);
  assert.deepEqual([...new Set(geometry.map((g) => g[1]))].sort((a, b) => a - b), [160, 180, 200]);
  // The live view keeps working with out-of-plane points (its caption says what it drew).
  assert.doesNotMatch(await page.textContent('#lab-chart-caption'), /failed/);
  // Its hemisphere view draws over (θr, φr): the arc's one ring of points at θr = 30° fills
  // none of the view's 45 × 90 cells (1° … 89° by 2°), so its 3 directions (of the analyzer
  // shown) are marked over the disc, and the caption says both (the native tests hold the
  // marks' positions and the cells' values).
  const draws = Number(await page.getAttribute('#lab-chart', 'data-draws') || 0);
  await page.click('#lab-view-hemisphere');
  await page.waitForFunction((n) => {
    const c = document.getElementById('lab-chart');
    return Number(c.dataset.draws || 0) > n
      && /^3 measured directions marked; 0 of 4050 cells with a value from 6 points: the hemisphere/.test(document.getElementById('lab-chart-caption').textContent);
  }, draws, { timeout: 15000 });
  assert.equal(await page.getAttribute('#lab-chart', 'data-marks'), '3');
  assert.equal(await page.getAttribute('#lab-view-hemisphere', 'aria-selected'), 'true');
  await page.screenshot({ path: screenshotPath('lab-cross-plane'), fullPage: true });
  assert.deepEqual(realErrors(errors), []);
  await context.close();
});

test('the great circle from the page: its preset\'s count, a typed arc runs and exports its θr and φr', async () => {
  const { context, page, errors } = await openLab();
  await ensureControl(page);
  // Great circle at 1550 nm: arc angles −60..60° by 5° (25) × s, p = 50 points.
  await page.selectOption('#lab-preset', 'great_circle');
  await page.click('#lab-apply-preset');
  assert.equal(await page.inputValue('#lab-plan-phi-r-arc'), 'great_circle');
  assert.equal(await page.inputValue('#lab-plan-phi-r'), '-60:60:5');
  // The field's help says what the offsets are on this arc: arc angles, not azimuths.
  const help = () => page.$eval('#lab-plan-phi-r', (i) => i.parentElement.querySelector('small').textContent);
  assert.match(await help(), /arc angles α from specular.*\(−90, 90\)/);
  await page.waitForFunction(() => {
    const e = document.getElementById('lab-estimate');
    return e.dataset.points === '50' && /about/.test(e.textContent);
  }, null, { timeout: 10000 });
  // The horizon is refused, naming the field.
  await page.fill('#lab-plan-phi-r', '-90, 0');
  await page.waitForFunction(() => /phi_r\.offsets_deg/.test(document.getElementById('lab-plan-msg').textContent), null, { timeout: 10000 });
  // The quick survey on the great circle at α −45°, 0, 45° (θi 30°): θr = acos(cos 45° cos 30°)
  // = 52.238756°, φr = 180 ± atan2(1, 1/2) = 180 ± 63.434949°; 3 × s, p.
  await page.selectOption('#lab-preset', 'quick');
  await page.click('#lab-apply-preset');
  await page.fill('#lab-plan-name', 'lab e2e great circle');
  await page.fill('#lab-plan-integration', '10');
  assert.match(await help(), /from φi \+ 180°/, 'the quick survey is in plane');
  await page.selectOption('#lab-plan-phi-r-arc', 'great_circle');
  assert.match(await help(), /arc angles α/);
  await page.fill('#lab-plan-phi-r', '-45, 0, 45');
  await page.waitForFunction(() => {
    const e = document.getElementById('lab-estimate');
    return e.dataset.points === '6' && /about/.test(e.textContent);
  }, null, { timeout: 10000 });
  await startScan(page, 'lab e2e great circle');
  await waitForState(page, 'finished', 60000);
  const shown = (await snapshot(page)).shown;
  assertComplete(shown, 6);
  const geometry = await exportedDirections(page, shown.id);
  const want = [[52.238756, 116.565051], [30, 180], [52.238756, 243.434949]];
  assert.equal(geometry.length, 6);
  for (const [r, f] of geometry) {
    assert.ok(want.some(([wr, wf]) => Math.abs(r - wr) < 1e-6 && Math.abs(f - wf) < 1e-6), `${r}, ${f}`);
  }
  for (const [wr, wf] of want) {
    assert.equal(geometry.filter(([r, f]) => Math.abs(r - wr) < 1e-6 && Math.abs(f - wf) < 1e-6).length, 2, `${wr}, ${wf}`);
  }
  // The hemisphere view marks the arc's 3 directions (of the analyzer shown).
  const draws = Number(await page.getAttribute('#lab-chart', 'data-draws') || 0);
  await page.click('#lab-view-hemisphere');
  await page.waitForFunction((n) => {
    const c = document.getElementById('lab-chart');
    return Number(c.dataset.draws || 0) > n
      && /^3 measured directions marked; \d+ of 4050 cells with a value from 6 points/.test(document.getElementById('lab-chart-caption').textContent);
  }, draws, { timeout: 15000 });
  await page.screenshot({ path: screenshotPath('lab-great-circle'), fullPage: true });
  assert.deepEqual(realErrors(errors), []);
  await context.close();
});

test('reloading mid-scan continues with the same points', async () => {
  const { context, page, errors } = await openLab();
  await ensureControl(page);
  const total = await fillSmallPlan(page, { name: 'lab e2e reload', min: 0, max: 60, step: 2 });
  await startScan(page, 'lab e2e reload');
  await waitForPoints(page, 6, 30000);
  const before = (await snapshot(page)).shown;
  assert.equal(before.state, 'running');

  await page.reload();
  await showLab(page);
  // The same scan, its points fetched again from seq 0 and then live.
  await page.waitForFunction((n) => {
    const s = window.speculaLab.snapshot().shown;
    return s && s.have > n;
  }, before.have, { timeout: 30000 });
  const after = (await snapshot(page)).shown;
  assert.equal(after.id, before.id);
  for (const seq of before.seqs) {
    assert.equal(after.brdf[seq], before.brdf[seq], `point ${seq} is the same after the reload`);
  }
  await waitForState(page, 'finished', 90000);
  assertComplete((await snapshot(page)).shown, total);
  assert.deepEqual(realErrors(errors), []);
  await context.close();
});

test('a second browser is view-only until it takes over', async () => {
  const a = await openLab();
  await ensureControl(a.page);
  const b = await openLab();
  const sa = await snapshot(a.page);
  const sb = await snapshot(b.page);
  assert.notEqual(sa.clientId, sb.clientId);
  assert.equal(sb.controller, sa.clientId);
  assert.match(await b.page.textContent('#lab-role'), new RegExp(`View only: client ${sa.clientId} controls`));
  for (const sel of ['#lab-start', '#lab-move-theta_r', '#lab-set-lambda', '#lab-shutter-open', '#lab-read']) {
    assert.equal(await b.page.isDisabled(sel), true, `${sel} is disabled for a viewer`);
  }
  assert.equal(await b.page.isEnabled('#lab-take-control'), true);

  // A watches B's view of A's scan: B sees the points live.
  await fillSmallPlan(a.page, { name: 'lab e2e viewers', min: 20, max: 40, step: 2 });
  const id = await startScan(a.page, 'lab e2e viewers');
  await b.page.waitForFunction((id) => {
    const s = window.speculaLab.snapshot().shown;
    return s && s.id === id && s.have >= 4;
  }, id, { timeout: 30000 });
  assert.match(await b.page.textContent('#lab-scan-title'), /lab e2e viewers/);
  await b.page.screenshot({ path: screenshotPath('lab-viewer'), fullPage: true });

  // Explicit take-over: B controls, A becomes the viewer.
  await b.page.click('#lab-take-control');
  await b.page.waitForSelector('#lab-role[data-role="controller"]');
  await a.page.waitForSelector('#lab-role[data-role="viewer"]');
  assert.match(await a.page.textContent('#lab-role'), new RegExp(`client ${sb.clientId} controls`));
  assert.equal(await b.page.isEnabled('#lab-pause'), true);
  assert.equal(await a.page.isDisabled('#lab-pause'), true);
  // B, now in control, finishes the job: abort the scan.
  b.page.once('dialog', (d) => d.accept());
  await b.page.click('#lab-abort');
  await waitForState(b.page, 'aborted', 30000);
  await waitForState(a.page, 'aborted', 30000);
  assert.deepEqual(realErrors(a.errors), []);
  assert.deepEqual(realErrors(b.errors), []);
  await a.context.close();
  await b.context.close();
});

test('an out-of-limit jog shows the refusal next to the control', async () => {
  const { context, page, errors } = await openLab();
  await ensureControl(page);
  await page.waitForFunction(() => /\[/.test(document.getElementById('lab-lim-theta_r').textContent));
  assert.equal(await page.textContent('#lab-lim-theta_r'), '[-90°, 90°]');
  // A jog within the limits moves the axis.
  const before = await page.textContent('#lab-pos-theta_r');
  await page.fill('#lab-jog-step', '5');
  await page.click('[data-jog="theta_r+"]');
  await page.waitForFunction(() => document.getElementById('lab-msg-theta_r').textContent === 'done', null, { timeout: 15000 });
  // The new position comes in the status event, which may follow the reply.
  await page.waitForFunction((b) => document.getElementById('lab-pos-theta_r').textContent !== b, before, { timeout: 15000 });
  const moved = await page.textContent('#lab-pos-theta_r');
  // A jog past the limit is refused by the bridge, and the page says so.
  await page.fill('#lab-jog-step', '200');
  await page.click('[data-jog="theta_r+"]');
  await page.waitForFunction(() => /outside the soft limits/.test(document.getElementById('lab-msg-theta_r').textContent), null, { timeout: 15000 });
  const msg = await page.textContent('#lab-msg-theta_r');
  assert.match(msg, /^Refused \(outside the limits\): move: theta_r: .*outside the soft limits \[-90°, 90°\]; nothing was sent/);
  assert.match(await page.getAttribute('#lab-msg-theta_r', 'class'), /lab-msg-error/);
  assert.equal(await page.textContent('#lab-pos-theta_r'), moved, 'the axis did not move');
  // The same for a typed target.
  await page.fill('#lab-target-theta_i', '-120');
  await page.click('#lab-move-theta_i');
  await page.waitForFunction(() => /outside the soft limits/.test(document.getElementById('lab-msg-theta_i').textContent), null, { timeout: 15000 });
  await page.locator('#lab-msg-theta_r').scrollIntoViewIfNeeded();
  await page.screenshot({ path: screenshotPath('lab-limit-refused'), fullPage: true });
  // Keyboard: the jog button is reachable and shows a focus ring.
  await page.fill('#lab-jog-step', '5');
  await page.focus('#lab-target-theta_r');
  await page.keyboard.press('Shift+Tab');
  await page.keyboard.press('Shift+Tab');
  assert.equal(await page.evaluate(() => document.activeElement.dataset.jog), 'theta_r-');
  const outline = await page.$eval('[data-jog="theta_r-"]', (b) => getComputedStyle(b).outlineStyle);
  assert.notEqual(outline, 'none');
  await page.keyboard.press('Enter');
  await page.waitForFunction(() => document.getElementById('lab-msg-theta_r').textContent === 'done', null, { timeout: 15000 });
  await page.waitForFunction((moved) => document.getElementById('lab-pos-theta_r').textContent !== moved, moved);
  assert.deepEqual(realErrors(errors), []);
  await context.close();
});

test('without the token the page asks for it, then keeps it for the tab', async () => {
  const bare = new URL(baseUrl);
  const token = bare.searchParams.get('token');
  bare.searchParams.delete('token');
  const { context, page, errors } = await openPage(browser, { viewport: { width: 1280, height: 1200 } });
  await page.goto(bare.href);
  await showLabTab(page);
  await page.waitForSelector('#lab-token-form', { state: 'visible', timeout: 15000 });
  assert.match(await page.textContent('#lab-connection'), /refused this page: hello: this bridge needs the token/);
  assert.equal(await page.isDisabled('#lab-start'), true);
  await page.screenshot({ path: screenshotPath('lab-token-needed'), fullPage: true });
  await page.fill('#lab-token', token);
  await page.press('#lab-token', 'Enter');
  await page.waitForFunction(() => window.speculaLab.snapshot().connected, null, { timeout: 15000 });
  assert.equal((await snapshot(page)).role, 'operator');
  assert.equal(await page.isHidden('#lab-token-form'), true);
  // Kept for the tab: a reload connects again without asking.
  await page.reload();
  await showLab(page);
  assert.equal((await snapshot(page)).role, 'operator');
  assert.equal(await page.isHidden('#lab-token-form'), true);
  assert.deepEqual(realErrors(errors), []);
  await context.close();
});

test('opened without a bridge, the Lab view says how to start one', async () => {
  const { context, page } = await openPage(browser, { viewport: { width: 1100, height: 900 } });
  await page.goto(`file://${repoRoot}index.html`);
  await page.click('#tab-lab').catch(() => {});
  await page.evaluate(() => { document.getElementById('lab').hidden = false; });
  await page.waitForSelector('#lab-no-bridge', { state: 'visible' });
  const help = await page.textContent('#lab-no-bridge');
  assert.match(help, /cargo xtask serve/);
  assert.match(help, /specula-bridge --profile lab\.toml/);
  assert.match(await page.textContent('#lab-connection'), /opened from file/);
  assert.equal(await page.isDisabled('#lab-start'), true);
  await page.screenshot({ path: screenshotPath('lab-no-bridge'), fullPage: true });
  await context.close();
});

// ------------------------------------------------------------ own bridge

// Starts the bridge binary with the simulator; resolves with its start URL.
function startBridge(args) {
  return new Promise((resolve, reject) => {
    const child = spawn(bridgeBinary, args, { cwd: repoRoot, stdio: ['ignore', 'pipe', 'ignore'] });
    const timer = setTimeout(() => reject(new Error('the bridge did not print its URL within 30 s')), 30000);
    child.on('error', (e) => { clearTimeout(timer); reject(e); });
    createInterface({ input: child.stdout }).on('line', (line) => {
      const m = line.match(/https?:\/\/\S+/);
      if (m) { clearTimeout(timer); resolve({ child, url: m[0] }); }
    });
  });
}

function stop(child) {
  return new Promise((resolve) => {
    if (child.exitCode !== null || child.signalCode !== null) return resolve();
    child.once('exit', () => resolve());
    child.kill('SIGKILL');
  });
}

const noBridge = !existsSync(bridgeBinary) && `no bridge binary at ${bridgeBinary}`;
const ownToken = 'lab-e2e-token-0123456789abcdef';

// The arguments of a simulating bridge of the test's own, storing in `data`.
function ownArgs(data, extra = []) {
  return ['--root', repoRoot, '--simulate', '--listen', '127.0.0.1', '--data-dir', data, '--token', ownToken, ...extra];
}

// Runs `body({url, data})` against a bridge of its own (simulator options in
// `extra`), then stops it and removes its data.
async function withOwnBridge(extra, body) {
  const data = mkdtempSync(join(tmpdir(), 'specula-lab-e2e-'));
  const bridge = await startBridge([...ownArgs(data, extra), '--port', '0']);
  try {
    await body({ url: bridge.url, data });
  } finally {
    await stop(bridge.child);
    rmSync(data, { recursive: true, force: true });
  }
}

// Sets the simulator's fault (`ERROR -240`, `NONE`, …) over the bridge's
// `POST /sim/fault`; resolves with the fault then in force.
async function simFault(url, fault) {
  const res = await fetch(new URL('sim/fault', url), {
    method: 'POST',
    headers: { Authorization: `Bearer ${ownToken}` },
    body: fault,
  });
  const text = await res.text();
  assert.equal(res.status, 200, `POST /sim/fault ${fault}: ${text}`);
  return text.trim();
}

// The points the bridge stored for a scan (its events.jsonl), in file order.
function storedPoints(data, scanId) {
  return readFileSync(join(data, scanId, 'events.jsonl'), 'utf8')
    .split('\n').filter(Boolean).map((line) => JSON.parse(line));
}

// The page holds exactly the stored points: each seq once, none missing, the
// same values; and the chart draws those at its wavelength (the last point's).
// Returns how many there are.
async function assertSameAsStored(page, data) {
  const shown = (await snapshot(page)).shown;
  const stored = storedPoints(data, shown.id);
  const n = stored.length;
  assert.deepEqual(stored.map((p) => p.seq), [...Array(n).keys()], 'the file has seq 0..n-1, each once');
  assert.equal(shown.have, n, 'the page has as many points as the file');
  assert.deepEqual(shown.seqs, [...Array(n).keys()], 'the page has seq 0..n-1, each once');
  for (const p of stored) assert.equal(shown.brdf[p.seq], p.brdf, `point ${p.seq}: the page's BRDF is the stored one`);
  const lambda = stored[n - 1].lambda_nm;
  // Log axes: a zero BRDF (θr = −θi, where the detector shadows the beam) is
  // not drawn.
  const drawn = stored.filter((p) => p.lambda_nm === lambda && p.brdf > 0).length;
  await page.waitForFunction((d) => document.getElementById('lab-chart').dataset.points === String(d), drawn, { timeout: 15000 })
    .catch(() => {});
  assert.equal(await page.getAttribute('#lab-chart', 'data-points'), String(drawn),
    `the chart draws the ${drawn} points at ${lambda} nm: ${await page.textContent('#lab-chart-caption')}`);
  assert.match(await page.textContent('#lab-chart-caption'), new RegExp(`^${drawn} of ${n} points drawn: .* λ = ${lambda} nm`));
  return n;
}

test('the bridge killed and restarted mid-scan: the page reconnects, resumes and completes', { skip: noBridge }, async () => {
  const data = mkdtempSync(join(tmpdir(), 'specula-lab-e2e-'));
  const common = ownArgs(data, ['--sim-fast', '2']);
  let bridge = await startBridge([...common, '--port', '0']);
  const port = new URL(bridge.url).port;
  try {
    const { context, page, errors } = await openLab(bridge.url);
    await ensureControl(page);
    const total = await fillSmallPlan(page, { name: 'lab e2e restart', min: 0, max: 80, step: 2 });
    await startScan(page, 'lab e2e restart');
    await waitForPoints(page, 8, 30000);

    await stop(bridge.child);
    await page.waitForFunction(() => !window.speculaLab.snapshot().connected);
    await page.waitForFunction(() => /reconnecting in/.test(document.getElementById('lab-connection').textContent));
    const before = (await snapshot(page)).shown;
    await page.screenshot({ path: screenshotPath('lab-bridge-lost'), fullPage: true });

    bridge = await startBridge([...common, '--port', port]);
    // The page reconnects by itself (backoff), finds the scan interrupted.
    await page.waitForFunction(() => window.speculaLab.snapshot().connected, null, { timeout: 30000 });
    await waitForState(page, 'interrupted', 15000);
    await ensureControl(page);
    const afterRestart = (await snapshot(page)).shown;
    assert.equal(afterRestart.id, before.id);
    for (const seq of before.seqs) assert.equal(afterRestart.brdf[seq], before.brdf[seq], `point ${seq} kept`);
    assert.equal(await page.isEnabled('#lab-resume'), true);
    await page.click('#lab-resume');
    await waitForState(page, 'running', 15000);
    await waitForState(page, 'finished', 120000);
    assertComplete((await snapshot(page)).shown, total);
    await page.screenshot({ path: screenshotPath('lab-resumed-after-restart'), fullPage: true });
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  } finally {
    await stop(bridge.child);
    rmSync(data, { recursive: true, force: true });
  }
});

test('a device fault mid-scan pauses it with the fault by the scan controls; cleared, Resume completes with every point once', { skip: noBridge }, async () => {
  await withOwnBridge(['--sim-fast', '2', '--sim-exact'], async ({ url, data }) => {
    const { context, page, errors } = await openLab(url);
    await ensureControl(page);
    const total = await fillSmallPlan(page, { name: 'lab e2e fault', min: 0, max: 60, step: 2 });
    await startScan(page, 'lab e2e fault');
    await waitForPoints(page, 5, 30000);

    assert.equal(await simFault(url, 'ERROR -240'), 'ERROR -240');
    await waitForState(page, 'paused', 30000);
    const paused = (await snapshot(page)).shown;
    assert.ok(paused.have < total, `paused before the end (${paused.have} of ${total})`);
    // In the scan card, by its buttons: the device, the operation and the
    // device's error, and the point that was being measured (the first one
    // not stored: nothing is lost).
    const fault = page.locator('section[aria-labelledby="lab-h-scan"] #lab-scan-fault');
    await fault.waitFor({ state: 'visible', timeout: 5000 });
    const text = await fault.textContent();
    const m = text.match(/^Scan paused: device fault at point (\d+): (goniometer|detector|wavelength|analyzer|shutter): [a-z_]+: device error -240: Hardware error; fix it and resume$/);
    assert.ok(m, text);
    assert.equal(Number(m[1]), paused.have, 'the fault was at the first point not stored');
    assert.match(await fault.getAttribute('class'), /lab-msg-error/);
    assert.equal(await fault.getAttribute('role'), 'alert');
    assert.equal(await page.textContent('#lab-scan-state'), 'State: paused', 'the reason is said once, by the buttons');
    // The instrument's status says it too.
    await page.waitForSelector('#lab-device-error', { state: 'visible', timeout: 5000 });
    assert.equal(await page.textContent('#lab-device-error'), `Device error: ${text.replace(/^Scan paused: /, '')}`);
    assert.equal(await page.isEnabled('#lab-resume'), true);
    assert.equal(await page.isDisabled('#lab-pause'), true);
    await page.waitForTimeout(1000);
    assert.equal((await snapshot(page)).shown.have, paused.have, 'no points while paused');
    await page.locator('#lab-resume').scrollIntoViewIfNeeded();
    await page.screenshot({ path: screenshotPath('lab-device-fault-paused'), fullPage: true });

    // Resume while the instrument still fails: refused, said by the Resume
    // button, and the scan stays paused.
    await page.click('#lab-resume');
    await page.waitForFunction(() => /resume failed/.test(document.getElementById('lab-scan-msg').textContent), null, { timeout: 30000 });
    assert.match(await page.textContent('#lab-scan-msg'), /^Instrument error: resume failed: reconnect: /);
    assert.match(await page.getAttribute('#lab-scan-msg', 'class'), /lab-msg-error/);
    assert.equal((await snapshot(page)).shown.state, 'paused');
    assert.equal((await snapshot(page)).shown.have, paused.have);

    // The fault cleared, Resume completes the scan.
    assert.equal(await simFault(url, 'NONE'), 'NONE');
    await page.click('#lab-resume');
    await waitForState(page, 'running', 30000);
    assert.equal(await fault.isHidden(), true, 'the fault message goes once the scan runs again');
    await page.waitForSelector('#lab-device-error', { state: 'hidden', timeout: 5000 });
    await waitForState(page, 'finished', 120000);
    assertComplete((await snapshot(page)).shown, total);
    assert.equal(await assertSameAsStored(page, data), total);
    await page.screenshot({ path: screenshotPath('lab-device-fault-resumed'), fullPage: true });
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  });
});

test('a device fault on a jog shows by the jog control and in the instrument status; cleared, the jog works', { skip: noBridge }, async () => {
  await withOwnBridge(['--sim-fast', '20', '--sim-exact'], async ({ url }) => {
    const { context, page, errors } = await openLab(url);
    await ensureControl(page);
    await page.waitForFunction(() => /\[/.test(document.getElementById('lab-lim-theta_r').textContent));
    const before = await page.textContent('#lab-pos-theta_r');
    await page.fill('#lab-jog-step', '5');

    assert.equal(await simFault(url, 'ERROR -240'), 'ERROR -240');
    await page.click('[data-jog="theta_r+"]');
    await page.waitForFunction(() => /error/.test(document.getElementById('lab-msg-theta_r').textContent), null, { timeout: 15000 });
    assert.equal(await page.textContent('#lab-msg-theta_r'), 'Instrument error: move: goniometer: move: device error -240: Hardware error');
    assert.match(await page.getAttribute('#lab-msg-theta_r', 'class'), /lab-msg-error/);
    for (const other of ['theta_i', 'phi_i', 'phi_r']) {
      assert.equal(await page.textContent(`#lab-msg-${other}`), '', `nothing by the ${other} controls`);
    }
    await page.waitForSelector('#lab-device-error', { state: 'visible', timeout: 5000 });
    assert.equal(await page.textContent('#lab-device-error'), 'Device error: move: goniometer: move: device error -240: Hardware error');
    assert.equal(await page.textContent('#lab-pos-theta_r'), before, 'the axis did not move');
    await page.locator('#lab-msg-theta_r').scrollIntoViewIfNeeded();
    await page.screenshot({ path: screenshotPath('lab-device-fault-jog'), fullPage: true });

    assert.equal(await simFault(url, 'NONE'), 'NONE');
    await page.click('[data-jog="theta_r+"]');
    await page.waitForFunction(() => document.getElementById('lab-msg-theta_r').textContent === 'done', null, { timeout: 15000 });
    await page.waitForSelector('#lab-device-error', { state: 'hidden', timeout: 5000 });
    await page.waitForFunction((before) => document.getElementById('lab-pos-theta_r').textContent !== before, before);
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  });
});

test('a page that falls behind the events to the end of a scan is resynced to exactly the stored points', { skip: noBridge }, async (t) => {
  // Two events buffered per client and a small kernel send buffer: a page
  // that stops reading soon makes the bridge drop events for it. Held until
  // the scan is over, the page gets no point after its gap, only the resync:
  // that alone must bring it every point it missed.
  await withOwnBridge(['--sim-fast', '1000', '--sim-exact', '--event-capacity', '2', '--send-buffer', '8192'], async ({ url, data }) => {
    const { context, page, errors } = await openLab(url);
    await ensureControl(page);
    const total = await fillSmallPlan(page, { name: 'lab e2e resync', min: -80, max: 80, step: 0.125, integration: 1 });
    assert.equal(total, 2562);
    const id = await startScan(page, 'lab e2e resync');
    await waitForPoints(page, 20, 30000);
    const stored = () => storedPoints(data, id).length;
    const finished = () => JSON.parse(readFileSync(join(data, id, 'run.json'), 'utf8')).state === 'finished';
    // Hold the page's main thread (its WebSocket is then not read): first
    // for 3 s, to learn how fast the scan runs meanwhile, then for as long as
    // the rest of it takes at that rate (again if that was not enough).
    const hold = (ms) => page.evaluate((ms) => {
      const end = performance.now() + ms;
      while (performance.now() < end) { /* busy: no event is handled */ }
    }, ms);
    const n0 = stored();
    const t0 = Date.now();
    await hold(3000);
    const perS = Math.max(1, (stored() - n0) / ((Date.now() - t0) / 1000));
    let held = 3000;
    for (let round = 0; round < 3 && !finished(); round++) {
      const ms = Math.min(60000, Math.ceil(((total - stored()) / perS) * 1200) + 2000);
      await hold(ms);
      held += ms;
      t.diagnostic(`held the page ${ms} ms (the scan stores ${perS.toFixed(0)} points/s); ${stored()} of ${total} stored`);
    }
    assert.ok(finished(), `the scan finished while the page was held (${held} ms)`);
    await waitForState(page, 'finished', 30000);
    await page.waitForFunction((n) => window.speculaLab.snapshot().shown.have >= n, total, { timeout: 30000 }).catch(() => {});
    assert.ok((await snapshot(page)).resyncs > 0, 'the bridge sent a resync');
    assertComplete((await snapshot(page)).shown, total);
    assert.equal(await assertSameAsStored(page, data), total);
    await page.screenshot({ path: screenshotPath('lab-resynced'), fullPage: true });
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  });
});

// --------------------------------------------------- issue #15, item 11

test('a refusal by one control goes once a later command succeeds', async () => {
  const { context, page, errors } = await openLab();
  await ensureControl(page);
  await page.waitForFunction(() => /\[/.test(document.getElementById('lab-lim-theta_r').textContent));
  await page.fill('#lab-jog-step', '500');
  await page.click('[data-jog="theta_r+"]');
  await page.waitForFunction(() => /outside the soft limits/.test(document.getElementById('lab-msg-theta_r').textContent), null, { timeout: 15000 });
  await page.fill('#lab-target-theta_i', '-120');
  await page.click('#lab-move-theta_i');
  await page.waitForFunction(() => /outside the soft limits/.test(document.getElementById('lab-msg-theta_i').textContent), null, { timeout: 15000 });
  // A later command by another control succeeds: the instrument has moved
  // on, the refusals are about a state that is gone.
  await page.click('#lab-shutter-close');
  await page.waitForFunction(() => /done/.test(document.getElementById('lab-shutter-open').parentElement.textContent), null, { timeout: 15000 });
  assert.equal(await page.textContent('#lab-msg-theta_r'), '', 'the θr refusal is gone');
  assert.equal(await page.textContent('#lab-msg-theta_i'), '', 'the θi refusal is gone');
  // A new action by the refused control replaces its message.
  await page.click('[data-jog="theta_r+"]');
  await page.waitForFunction(() => /outside the soft limits/.test(document.getElementById('lab-msg-theta_r').textContent), null, { timeout: 15000 });
  await page.fill('#lab-jog-step', '1');
  await page.click('[data-jog="theta_r+"]');
  await page.waitForFunction(() => document.getElementById('lab-msg-theta_r').textContent === 'done', null, { timeout: 15000 });
  assert.deepEqual(realErrors(errors), []);
  await context.close();
});

test('the README names the control button as the page does', async () => {
  const { context, page } = await openLab();
  const label = (await page.textContent('#lab-take-control')).trim();
  const readme = readFileSync(join(repoRoot, 'README.md'), 'utf8');
  assert.ok(readme.includes(`*${label}*`), `README.md names the button *${label}*`);
  assert.doesNotMatch(readme, /take over/i, 'README.md has no other wording for it');
  await context.close();
});

test('Copy viewer link: a link that shows the lab read-only, never the control token', async () => {
  const { context, page, errors } = await openLab(baseUrl, { permissions: ['clipboard-read', 'clipboard-write'] });
  await ensureControl(page);
  const operatorToken = new URL(baseUrl).searchParams.get('token');
  await page.waitForSelector('#lab-viewer-link:enabled', { timeout: 15000 });
  // What sharing grants is said next to the control.
  const note = await page.textContent('#lab-viewer-link-note');
  assert.match(note, /watch/i);
  assert.match(note, /cannot (move|control)/i);
  await page.click('#lab-viewer-link');
  await page.waitForFunction(() => /Copied/.test(document.getElementById('lab-viewer-link-msg').textContent), null, { timeout: 5000 });
  const link = await page.evaluate(() => navigator.clipboard.readText());
  assert.equal(link, await page.getAttribute('#lab-viewer-link', 'data-link'), 'the clipboard holds the link shown');
  const u = new URL(link);
  assert.equal(u.origin, new URL(baseUrl).origin);
  assert.ok(u.searchParams.get('token'), 'the link carries a token');
  assert.notEqual(u.searchParams.get('token'), operatorToken, 'not the operator token');
  assert.ok(!link.includes(operatorToken), 'the operator token is nowhere in the link');

  // A second viewer opens it: it sees the lab, read-only; taking control is refused.
  const b = await openLab(link);
  const sb = await snapshot(b.page);
  assert.equal(sb.role, 'viewer');
  assert.match(await b.page.textContent('#lab-role'), /Read-only viewer/);
  for (const sel of ['#lab-start', '#lab-take-control', '#lab-move-theta_r', '#lab-read']) {
    assert.equal(await b.page.isDisabled(sel), true, `${sel} is disabled for the link's viewer`);
  }
  const refused = await b.page.evaluate(() => new Promise((resolve) => {
    const ws = new WebSocket(`ws://${location.host}/ws`);
    ws.onopen = () => {
      ws.send(JSON.stringify({ v: 1, id: 1, cmd: 'hello', token: new URL(document.getElementById('lab-viewer-link').dataset.link || location.href).searchParams.get('token') || sessionStorage.getItem('specula.token') }));
      ws.send(JSON.stringify({ v: 1, id: 2, cmd: 'take_control' }));
    };
    ws.onmessage = (m) => { const r = JSON.parse(m.data); if (r.id === 2) { ws.close(); resolve(r); } };
  }));
  assert.equal(refused.error?.code, 'unauthorized', JSON.stringify(refused));
  assert.equal((await snapshot(page)).controller, (await snapshot(page)).clientId, 'the operator still controls');
  assert.deepEqual(realErrors(errors), []);
  assert.deepEqual(realErrors(b.errors), []);
  await b.context.close();
  await context.close();
});

test('Resume while the instrument still fails ends in a visible outcome', { skip: noBridge }, async () => {
  await withOwnBridge(['--sim-fast', '20', '--sim-exact'], async ({ url }) => {
    const { context, page, errors } = await openLab(url);
    await ensureControl(page);
    await fillSmallPlan(page, { name: 'lab e2e resume fault', min: -80, max: 80, step: 1 });
    await startScan(page, 'lab e2e resume fault');
    await waitForPoints(page, 5, 30000);
    assert.equal(await simFault(url, 'STALL 3'), 'STALL 3');
    await waitForState(page, 'paused', 60000);
    await page.click('#lab-resume');
    // Said at once that it is working on it, then an outcome: never a bare "…".
    await page.waitForFunction(() => /resum/i.test(document.getElementById('lab-scan-msg').textContent), null, { timeout: 5000 });
    await page.waitForFunction(() => !/busy/.test(document.getElementById('lab-scan-msg').className), null, { timeout: 90000 });
    const msg = await page.textContent('#lab-scan-msg');
    assert.match(msg, /^(Instrument error: resume failed: .*|Resumed\..*)$/, msg);
    if (/failed/.test(msg)) assert.equal((await snapshot(page)).shown.state, 'paused');
    assert.equal(await simFault(url, 'NONE'), 'NONE');
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  });
});

// The run's duration as the bridge measured it: run.json's creation to its
// last update (the end of the run).
function runSeconds(data, id) {
  const run = JSON.parse(readFileSync(join(data, id, 'run.json'), 'utf8'));
  assert.equal(run.state, 'finished');
  return (run.updated_unix_ms - run.created_unix_ms) / 1000;
}

test('the plan estimate matches the scan: from the profile, then from the last scan', { skip: noBridge }, async (t) => {
  await withOwnBridge(['--sim-fast', '3', '--sim-exact'], async ({ url, data }) => {
    const { context, page, errors } = await openLab(url);
    await ensureControl(page);
    const plan = { min: 10, max: 50, step: 2, integration: 20 };
    for (const [round, basis] of [[1, 'profile'], [2, 'last_scan']]) {
      await fillSmallPlan(page, { name: `lab e2e estimate ${round}`, ...plan });
      await page.waitForFunction((b) => document.getElementById('lab-estimate').dataset.basis === b, basis, { timeout: 10000 });
      const estimate = Number(await page.getAttribute('#lab-estimate', 'data-duration-s'));
      const text = await page.textContent('#lab-estimate');
      assert.match(text, basis === 'profile' ? /\(from the profile’s timing\)/ : /\(from the last scan’s [\d.]+ s per point\)/, text);
      const id = await startScan(page, `lab e2e estimate ${round}`);
      await waitForState(page, 'finished', 90000);
      const actual = runSeconds(data, id);
      t.diagnostic(`round ${round} (${basis}): estimate ${estimate.toFixed(2)} s, actual ${actual.toFixed(2)} s (${text})`);
      assert.ok(Math.abs(estimate - actual) <= 0.2 * actual, `estimate ${estimate} s within 20 % of the actual ${actual} s`);
    }
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  });
});

test('a scan damaged on disk says so in the list, and Resume measures the lost point again', { skip: noBridge }, async () => {
  const data = mkdtempSync(join(tmpdir(), 'specula-lab-e2e-'));
  const common = ownArgs(data, ['--sim-fast', '3']);
  let bridge = await startBridge([...common, '--port', '0']);
  try {
    let { context, page, errors } = await openLab(bridge.url);
    await ensureControl(page);
    const total = await fillSmallPlan(page, { name: 'lab e2e damage', min: 0, max: 20, step: 2 });
    const id = await startScan(page, 'lab e2e damage');
    await waitForState(page, 'finished', 60000);
    assert.deepEqual(realErrors(errors), []);
    await context.close();
    await stop(bridge.child);

    // One byte of the 5th stored point (seq 4) overwritten, as a bad sector would.
    const file = join(data, id, 'events.jsonl');
    const lines = readFileSync(file, 'utf8').split('\n');
    lines[4] = `${lines[4].slice(0, 10)}#${lines[4].slice(11)}`;
    writeFileSync(file, lines.join('\n'));

    bridge = await startBridge([...common, '--port', '0']);
    ({ context, page, errors } = await openLab(bridge.url));
    const row = `#lab-scans-body tr[data-scan-id="${id}"]`;
    await page.waitForSelector(`${row} .lab-damage`);
    assert.match(await page.textContent(`${row} .lab-damage`), /line 5/);
    assert.match(await page.textContent(`${row} td.lab-num`), new RegExp(`^${total - 1} / ${total}$`));
    await ensureControl(page);
    await page.click(`${row} [data-resume]`);
    await page.waitForFunction(([sel, t]) => document.querySelector(sel)?.querySelector('td.lab-num')?.textContent === `${t} / ${t}`
      && document.querySelector(sel)?.dataset.state === 'finished', [row, total], { timeout: 60000 });
    assert.deepEqual(storedPoints(data, id).map((p) => p.seq).sort((a, b) => a - b), [...Array(total).keys()]);
    await page.screenshot({ path: screenshotPath('lab-damaged-scan'), fullPage: true });
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  } finally {
    await stop(bridge.child);
    rmSync(data, { recursive: true, force: true });
  }
});

test('LAN mode over TLS: the page and its WebSocket are encrypted, and a scan runs from it', { skip: noBridge }, async () => {
  const data = mkdtempSync(join(tmpdir(), 'specula-lab-e2e-'));
  // --tls: the self-signed certificate LAN mode uses, on loopback.
  const bridge = await startBridge([...ownArgs(data, ['--sim-fast', '20', '--tls']), '--port', '0']);
  try {
    assert.match(bridge.url, /^https:\/\/127\.0\.0\.1:\d+\/\?token=/);
    // The user accepts the self-signed certificate (after comparing its fingerprint).
    const { context, page, errors } = await openLab(bridge.url, { ignoreHTTPSErrors: true });
    assert.equal(await page.evaluate(() => location.protocol), 'https:');
    assert.equal((await snapshot(page)).role, 'operator');
    await ensureControl(page);
    const total = await fillSmallPlan(page, { name: 'lab e2e tls', min: 0, max: 10, step: 2 });
    const id = await startScan(page, 'lab e2e tls');
    await waitForState(page, 'finished', 60000);
    assert.equal(storedPoints(data, id).length, total);
    // A certificate the user merely accepted cannot register the offline
    // service worker (Chromium says so itself; README, "The explorer offline").
    const swRefused = /An SSL certificate error occurred when fetching the script/;
    assert.deepEqual(realErrors(errors).filter((e) => !swRefused.test(e)), []);
    await context.close();
  } finally {
    await stop(bridge.child);
    rmSync(data, { recursive: true, force: true });
  }
});

test('with repeats the live chart has the export\'s rows: one per geometry, the mean and its σ', { skip: noBridge }, async () => {
  await withOwnBridge(['--sim-fast', '20'], async ({ url, data }) => {
    const { context, page, errors } = await openLab(url);
    await ensureControl(page);
    const total = await fillSmallPlan(page, { name: 'lab e2e repeats', min: 0, max: 20, step: 4, repeats: 3 });
    const id = await startScan(page, 'lab e2e repeats');
    await waitForState(page, 'finished', 60000);
    assert.equal(storedPoints(data, id).length, total);
    // The run's reduction for every point (a get_scan reply after the references).
    await page.waitForFunction(() => window.speculaLab.snapshot().shown?.reduced, null, { timeout: 15000 });
    const live = (await page.evaluate(() => window.speculaLab.chartRows(30, 1550))).trim().split('\n');
    const res = await fetch(new URL(`scans/${id}/export.csv`, url), { headers: { Authorization: `Bearer ${ownToken}` } });
    assert.equal(res.status, 200);
    const lines = (await res.text()).trim().split('\n').filter((l) => !l.startsWith('#'));
    const header = lines[0].split(',');
    const at = (row, col) => row.split(',')[header.indexOf(col)];
    const exported = lines.slice(1).filter((r) => Number(at(r, 'theta_i_deg')) === 30 && Number(at(r, 'lambda_nm')) === 1550 && Number(at(r, 'brdf_sr')) > 0);
    assert.equal(exported.length, total / 3, 'the export has one row per geometry');
    assert.ok(exported.every((r) => at(r, 'sigma_sr') !== ''), 'each with the σ of its three repeats');
    assert.deepEqual(live.filter((l) => !l.startsWith('#')).slice(1), exported, 'the live chart has the same rows');
    await page.waitForFunction((n) => document.getElementById('lab-chart').dataset.points === String(n), total / 3, { timeout: 15000 });
    // With the run's reduction (the get_scan reply): σ and σ_run are the export's GUM
    // budget's (the rows above are equal), and the newest point reads f ± U with
    // U = 2 · √(σ² + σ_run²) of its exported row (the p analyzer at θr = 20°).
    const last = lines.slice(1).find((r) => at(r, 'polarization') === 'p' && Number(at(r, 'theta_r_deg')) === 20 && Number(at(r, 'theta_i_deg')) === 30);
    const u = 2 * Math.hypot(Number(at(last, 'sigma_sr') || 0), Number(at(last, 'sigma_run_sr') || 0));
    // (Its three repeats: the read-out follows the points as they arrive.)
    await page.waitForFunction(() => /^Latest point \(.*θr = 20°.*3 repeats\): f = .* ± /.test(document.getElementById('lab-latest').textContent), null, { timeout: 15000 });
    const latest = await page.$eval('#lab-latest', (e) => ({ text: e.textContent, u: Number(e.dataset.expanded), f: Number(e.dataset.brdf) }));
    assert.ok(Math.abs(latest.u - u) <= 1e-9 * u, `${latest.text}: U ${latest.u} vs the export's ${u}`);
    assert.equal(latest.f, Number(at(last, 'brdf_sr')));
    assert.doesNotMatch(latest.text, /repeats only/);
    // The budget of the point under the pointer: each component and its share of u_c².
    const targets = await page.evaluate(() => window.speculaLab.hoverTargets());
    const t8 = targets.find((t) => /θr = 8\.0+°/.test(t.text));
    assert.ok(t8, JSON.stringify(targets.map((t) => t.text)));
    const box = await page.$eval('#lab-chart', (c) => { const r = c.getBoundingClientRect(); return { x: r.left, y: r.top }; });
    await page.mouse.move(box.x + t8.x, box.y + t8.y);
    await page.waitForFunction(() => /^Under the pointer, .*θr = 8°/.test(document.querySelector('#lab-budget p')?.textContent ?? ''));
    const parts = await page.$$eval('#lab-budget li', (l) => l.map((x) => ({ name: x.dataset.name, share: Number(x.dataset.share), text: x.textContent })));
    const names = parts.map((p) => p.name);
    for (const n of ['l_r', 'l_dark', 'l_o', 'omega_r', 'theta_r']) assert.ok(names.includes(n), `${n} in ${names}`);
    const sum = parts.reduce((a, p) => a + p.share, 0);
    assert.ok(Math.abs(sum - 1) < 1e-9, `the shares add to 1: ${JSON.stringify(parts)}`);
    for (const p of parts) assert.match(p.text, p.share > 0 ? / %$/ : /( %|not characterised)$/);
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  });
});

test('the emergency stop, by its button and by Esc, stops a move short of its target', { skip: noBridge }, async () => {
  // Real time (the simulated axes turn at 20°/s): a 0 → 80° move of θr takes 4 s.
  await withOwnBridge(['--sim-fast', '1', '--sim-exact'], async ({ url }) => {
    const { context, page, errors } = await openLab(url);
    await ensureControl(page);
    assert.equal(await page.isVisible('#lab-estop'), true, 'the emergency stop is on screen');
    assert.equal(await page.getAttribute('#lab-estop', 'aria-keyshortcuts'), 'Escape');
    const position = async () => Number.parseFloat(await page.textContent('#lab-pos-theta_r'));
    await page.waitForFunction(() => /\d/.test(document.getElementById('lab-pos-theta_r').textContent));
    for (const how of ['button', 'Escape']) {
      const start = await position();
      const target = start < 40 ? 80 : 0;
      await page.fill('#lab-target-theta_r', String(target));
      await page.click('#lab-move-theta_r');
      await page.waitForTimeout(1000);
      if (how === 'button') await page.click('#lab-estop');
      else await page.keyboard.press('Escape');
      await page.waitForFunction(() => /^Stopped/.test(document.getElementById('lab-estop-msg').textContent), null, { timeout: 15000 });
      // The move has had its reply (its refusal is cleared by the stop's success, as
      // any control's is by a later command); the axis rests between start and target.
      await page.waitForFunction(() => !/^…$/.test(document.getElementById('lab-msg-theta_r').textContent), null, { timeout: 15000 });
      const stopped = await position();
      const [lo, hi] = [Math.min(start, target), Math.max(start, target)];
      assert.ok(stopped > lo + 1 && stopped < hi - 1, `${how}: θr stopped at ${stopped}°, between ${start}° and ${target}°`);
      // And it stays there: no motion after the stop.
      await page.waitForTimeout(1500);
      await page.click('#lab-estop');
      await page.waitForFunction(() => /^Stopped/.test(document.getElementById('lab-estop-msg').textContent), null, { timeout: 15000 });
      assert.equal(await position(), stopped, `${how}: the axis did not move on`);
    }
    await page.screenshot({ path: screenshotPath('lab-emergency-stop'), fullPage: false });
    assert.deepEqual(realErrors(errors), []);
    await context.close();
  });
});
