// Exports end to end in real Chromium: every file the page writes, it reads back. A
// fitted model's .bsdf carries its λ and analyzer, warns when the model reflects more
// light than it receives, and reopens in the page as the fitted curve (its values against
// `specula eval` of the page's own fits JSON); a small dataset's CSV and JSON reopen with
// the same points; the demo's 2.9 M-point CSV streams from a worker with a progress bar
// and no long stall of the page's thread, and Cancel stops an export (no download, the
// worker terminated). Timings go to target/e2e/exports-timings.json.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdirSync, mkdtempSync, readFileSync, writeFileSync, statSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { cli, exportTo, fitAndWait, launch, openExplorerIn, outDir, upload } from './browser.mjs';

const work = mkdtempSync(join(tmpdir(), 'specula-exports-'));
const timings = {};
let browser;

before(async () => {
  browser = await launch();
});
after(async () => {
  await browser?.close();
  writeFileSync(join(outDir, 'exports-timings.json'), `${JSON.stringify(timings, null, 2)}\n`);
});

const openExplorer = () => openExplorerIn(browser, { waitDemoMs: 90000 });


// Clicks an export and saves the download; its path.
const exportFile = (page, kind, timeout = 60000) => exportTo(page, kind, work, timeout);

// Opens bytes in the page as a user's file would be (a worker parses them).
async function reopen(page, name, path) {
  const bytes = [...readFileSync(path)];
  const handle = await page.evaluate(async ([n, b]) => window.specula.openFile(n, new Uint8Array(b)), [name, bytes]);
  const label = await page.$eval('#dataset', (s) => s.selectedOptions[0].textContent);
  return { handle, label };
}

// The curves of a file as the page's parser reads them (a wasm Explorer of the test's own).
async function curvesOf(page, name, path, selection) {
  const bytes = [...readFileSync(path)];
  return page.evaluate(([n, b, sel]) => {
    /* global wasm_bindgen */
    const ex = new wasm_bindgen.Explorer();
    const h = ex.open_encoded(n, wasm_bindgen.parse_file(n, new Uint8Array(b), '{}'));
    return JSON.parse(ex.curves_json(h, JSON.stringify(sel)));
  }, [name, bytes, selection]);
}

test('a fitted model .bsdf says its λ, warns about its energy and reopens as the fitted curve', async () => {
  mkdirSync(join(work, 'in'));
  const csv = join(work, 'in', 'demo-4.csv');
  execFileSync(cli, ['demo', '--out', csv, '--samples', '4#', '--wavelengths', '1550', '--theta-i', '30']);
  const { context, page, errors } = await openExplorer();
  await upload(page, csv);
  await page.uncheck('input[name=model][value=paper-exp]');
  await fitAndWait(page);
  assert.match(await page.textContent('#results caption'), /4# s, λ 1550 nm, θi 30° — beckmann/);
  const fits = await exportFile(page, 'fits-json');
  const bsdf = await exportFile(page, 'bsdf');
  const text = readFileSync(bsdf, 'utf8');
  assert.match(text, /^#specula lambda_nm 1550$/m);
  assert.match(text, /^#specula polarization s$/m);
  assert.match(text, /^# albedo 0:[\d.]+ 5:/m);
  // The paper's Eq. (2) normalization (the page's default) fitted to aluminium reflects more
  // than it receives: the file and the page say so, with the number.
  const warning = text.match(/^# WARNING: this model reflects ([\d.]+) % of the incident light at AOI = (\d+) deg/m);
  assert.ok(warning, 'the file warns');
  const message = await page.textContent('#message');
  assert.match(message, new RegExp(`reflects ${warning[1].replace('.', '\\.')} % of the incident light at θi = ${warning[2]}° \\(s, 1550 nm`));
  assert.match(message, /the paper's Eq\. \(2\) normalization does not conserve energy/);
  timings.model_bsdf_ms = Number(await page.evaluate(() => document.body.dataset.exportMs));
  // The fit panel's albedo is the file's.
  const fitted = JSON.stringify(JSON.parse(readFileSync(fits, 'utf8')).fits[0].params);
  const [rho30, rhoText, albedoMs] = await page.evaluate((p) => {
    /* global wasm_bindgen */
    const t0 = performance.now();
    const r = wasm_bindgen.model_albedo(p, 1550, 30, 's');
    const ms = performance.now() - t0;
    return [r, wasm_bindgen.model_albedo_text(p, 1550, 30, 's'), ms];
  }, fitted);
  const inFile = Number(text.match(/^# albedo .* 30:([\d.]+) /m)[1]);
  assert.ok(Math.abs(rho30 - inFile) <= 5e-5, `model_albedo ${rho30}, the file's ${inFile}`);
  assert.match(rhoText, /^this model reflects \d+ % of the incident light at θi = 30° \(s, 1550 nm; directional albedo [\d.]+\): /);
  timings.model_albedo_theta_i_30_ms = Math.round(albedoMs);
  timings.model_bsdf_albedo_max_percent = Number(warning[1]);

  // Reopened in the page with no reading options: one analyzer at the file's λ.
  const { label } = await reopen(page, 'demo-4-model.bsdf', bsdf);
  assert.match(label, /demo-4-model\.bsdf \([\d,]+ points\)/);
  await page.waitForTimeout(300);
  assert.match(await page.textContent('#status'), /^demo-4-model\.bsdf: .* λ = 1550 nm/);
  // Its in-plane curve at θi = 30° is the fitted model, as `specula eval` evaluates the
  // page's fits JSON (the retro-reflection point, where Eq. (2) is undefined, aside).
  const [curve] = await curvesOf(page, 'm.bsdf', bsdf, { samples: [], pols: ['s'], lambda_nm: 1550, theta_i_deg: 30 });
  const pts = curve.theta_r_deg.map((t, i) => [t, curve.brdf[i]]).filter(([t]) => Math.abs(t + 30) > 1e-6 && Math.abs(t) < 89);
  assert.ok(pts.length > 100, `${pts.length} in-plane points`);
  const evald = JSON.parse(execFileSync(cli, ['eval', '--model', fits, '--theta-r', pts.map(([t]) => t).join(','), '--pol', 's', '--json']).toString());
  assert.equal(evald.lambda_nm, 1550);
  assert.equal(evald.theta_i_deg, 30);
  for (const [i, [t, f]] of pts.entries()) {
    const want = evald.points[i].brdf_sr;
    assert.ok(Math.abs(f - want) <= 1e-12 * want, `θr ${t}°: file ${f}, specula eval ${want}`);
  }

  // The small dataset's CSV and JSON reopen with the same points.
  const original = await page.$$eval('#dataset option', (os) => os.find((o) => o.textContent.startsWith('demo-4.csv ')).value);
  await page.selectOption('#dataset', original);
  const n = Number((await page.$eval('#dataset', (s) => s.selectedOptions[0].textContent)).match(/\(([\d,]+) points\)/)[1].replace(/,/g, ''));
  const outCsv = await exportFile(page, 'csv');
  // The page writes the project CSV as `specula demo` does: the same bytes.
  assert.ok(readFileSync(outCsv).equals(readFileSync(csv)), 'the exported CSV is the uploaded one');
  const outJson = await exportFile(page, 'json');
  assert.equal(JSON.parse(readFileSync(outJson, 'utf8')).points.length, n);
  const back = await reopen(page, 'demo-4-back.json', outJson);
  assert.match(back.label, new RegExp(`demo-4-back\\.json \\(${n.toLocaleString('en-US')} points\\)`));
  const sel = { samples: [], pols: [], lambda_nm: 1550, theta_i_deg: 30 };
  assert.deepEqual(await curvesOf(page, 'a.json', outJson, sel), await curvesOf(page, 'a.csv', csv, sel));
  // And the reopened JSON, exported again as CSV, is the original file.
  const again = await exportFile(page, 'csv');
  assert.ok(readFileSync(again).equals(readFileSync(csv)), 'CSV of the reopened JSON');
  // The binary .sdb: the bytes `specula convert` writes from the CSV; reopened (known by
  // its magic), the CSV's rows; exported again as CSV, the original file.
  await page.selectOption('#dataset', original);
  const outSdb = await exportFile(page, 'sdb');
  const cliSdb = join(work, 'demo-4-cli.sdb');
  execFileSync(cli, ['convert', csv, cliSdb]);
  assert.ok(readFileSync(outSdb).equals(readFileSync(cliSdb)), 'the page writes the .sdb the CLI writes');
  const backSdb = await reopen(page, 'demo-4-back.sdb', outSdb);
  assert.match(backSdb.label, new RegExp(`demo-4-back\\.sdb \\(${n.toLocaleString('en-US')} points\\)`));
  assert.deepEqual(await curvesOf(page, 'a.sdb', outSdb, sel), await curvesOf(page, 'a.csv', csv, sel));
  const fromSdb = await exportFile(page, 'csv');
  assert.ok(readFileSync(fromSdb).equals(readFileSync(csv)), 'CSV of the reopened .sdb');
  assert.deepEqual(errors, []);
  await context.close();
});

test('the demo dataset CSV streams from a worker without stalling the page, and Cancel stops an export', async () => {
  const { context, page, errors } = await openExplorer();
  // The page's longest task while exporting: a timer that re-arms itself measures the
  // longest gap between its runs, and the Long Tasks API the longest task.
  const probe = () => page.evaluate(() => {
    const s = { max: 0, at: 0, last: performance.now(), on: true, longtask: 0 };
    window.stallProbe = s;
    const tick = () => {
      const now = performance.now();
      if (now - s.last > s.max) {
        s.max = now - s.last;
        s.at = s.last;
      }
      s.last = now;
      if (s.on) setTimeout(tick, 0);
    };
    tick();
    new PerformanceObserver((list) => {
      for (const e of list.getEntries()) s.longtask = Math.max(s.longtask, e.duration);
    }).observe({ type: 'longtask' });
  });
  const stopProbe = () => page.evaluate(() => {
    window.stallProbe.on = false;
    return { max: window.stallProbe.max, at: window.stallProbe.at, longtask: window.stallProbe.longtask };
  });
  const made = await page.evaluate(() => window.workersMade);
  await probe();
  const t0 = Date.now();
  const [download] = await Promise.all([
    page.waitForEvent('download', { timeout: 180000 }),
    (async () => {
      await page.click('[data-export=csv]');
      // The bar shows and moves.
      await page.waitForFunction(() => {
        const b = document.getElementById('export-progress');
        return !b.hidden && b.value > 0;
      }, null, { timeout: 60000 });
      assert.equal(await page.isVisible('#export-cancel'), true);
    })(),
  ]);
  const csvMs = Date.now() - t0;
  const stall = await stopProbe();
  const path = join(work, download.suggestedFilename());
  await download.saveAs(path);
  assert.equal(download.suggestedFilename(), 'demo.csv');
  assert.equal(await page.evaluate(() => window.workersMade), made + 1, 'one worker');
  await page.waitForFunction(() => document.getElementById('export-progress').hidden);
  const text = readFileSync(path, 'latin1');
  let lines = 0;
  let comments = 0;
  for (let i = 0; i < text.length; i += 1) {
    if (text.charCodeAt(i) === 10) {
      lines += 1;
      if (text.charCodeAt(i + 1) === 35) comments += 1;
    }
  }
  // Every point is a line, after the header (the first line is a comment, the rest of the
  // comments follow newlines).
  assert.equal(lines - (comments + 1) - 1, 2878504, `${lines} lines, ${comments + 1} comments`);
  assert.match(await page.textContent('#message'), /demo\.csv: 2,878,504 points exported/);
  timings.demo_csv = {
    bytes: statSync(path).size,
    export_ms: Number(await page.evaluate(() => document.body.dataset.exportMs)),
    click_to_download_ms: csvMs,
    longest_main_thread_gap_ms: Math.round(stall.max),
    longest_task_ms: Math.round(stall.longtask),
    longest_piece_encoding_ms: Number(await page.evaluate(() => document.body.dataset.exportStepMs)),
  };
  // The issue measured 10.7 s of frozen page for this export: now no task is long.
  assert.ok(stall.max < 500, `the page's thread stalled ${stall.max.toFixed(0)} ms`);

  // The fits of Compare all (3,856 on the demo, 20 MB of JSON) are written on the page in
  // pieces between turns of its event loop.
  await page.click('#compare');
  await page.waitForFunction(() => !document.getElementById('fit').disabled && /fits, \d+ failed|failed:/.test(document.getElementById('fit-status').textContent), null, { timeout: 300000 });
  await probe();
  const [fd] = await Promise.all([page.waitForEvent('download'), page.click('[data-export=fits-json]')]);
  const fstall = await stopProbe();
  const fpath = join(work, 'demo-compare-fits.json');
  await fd.saveAs(fpath);
  const doc = JSON.parse(readFileSync(fpath, 'utf8'));
  assert.equal(doc.schema, 'specula-fit');
  assert.ok(doc.fits.length > 3000, `${doc.fits.length} fits`);
  timings.compare_all_fits_json = { fits: doc.fits.length, bytes: statSync(fpath).size, longest_main_thread_gap_ms: Math.round(fstall.max), longest_task_ms: Math.round(fstall.longtask), longest_piece_ms: Number(await page.evaluate(() => document.body.dataset.exportStepMs)), blob_and_download_ms: Number(await page.evaluate(() => document.body.dataset.exportEndMs)) };
  assert.ok(fstall.max < 500, `the fits export stalled the page ${fstall.max.toFixed(0)} ms`);

  // Cancel: the JSON export stops, nothing is downloaded, its worker is terminated.
  let downloads = 0;
  page.on('download', () => { downloads += 1; });
  const ended = await page.evaluate(() => window.workersEnded);
  await page.click('[data-export=json]');
  await page.waitForFunction(() => document.getElementById('export-progress').value > 200000, null, { timeout: 60000 });
  await page.click('#export-cancel');
  await page.waitForFunction(() => /export cancelled/.test(document.getElementById('message').textContent));
  assert.ok(await page.evaluate(() => window.workersEnded) > ended, 'the worker is terminated');
  assert.equal(await page.isVisible('#export-progress'), false);
  assert.equal(await page.isVisible('#export-cancel'), false);
  await page.waitForTimeout(3000);
  assert.equal(downloads, 0, 'nothing downloaded');
  // The page keeps working: the next export runs.
  const [svg] = await Promise.all([page.waitForEvent('download'), page.click('[data-export=svg]')]);
  assert.match(svg.suggestedFilename(), /\.svg$/);
  assert.deepEqual(errors, []);
  await context.close();
});
