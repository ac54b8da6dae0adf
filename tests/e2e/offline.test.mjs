// Offline use: (a) after one visit the page reloads with the network gone
// (the service worker, web/sw.js, answers from its cache); (b) the single-file
// explorer, dist/specula-explorer.html, works opened from disk.
//
// `cargo xtask test` writes the single file for (b) before the browser tests
// and passes its path in SPECULA_SINGLE_FILE; run by hand, (b) uses
// dist/specula-explorer.html (`cargo xtask dist`) and is skipped, saying so,
// when that file is absent.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, statSync } from 'node:fs';
import { pathToFileURL } from 'node:url';
import { baseUrl, launch, openPage, canvasStats, screenshotPath, singleFile } from './browser.mjs';

let browser;
before(async () => {
  browser = await launch();
});
after(async () => {
  await browser?.close();
});

async function waitReady(page) {
  await page.waitForFunction(() => document.body.dataset.ready, null, { timeout: 30000 });
  assert.equal(
    await page.evaluate(() => document.body.dataset.ready),
    'true',
    `the page reports: ${await page.textContent('#status')}`,
  );
}

async function assertChartDrawn(page) {
  const stats = await canvasStats(page, '#chart-brdf');
  assert.ok(stats.width > 0 && stats.height > 0, 'the chart has a backing store');
  assert.ok(stats.nonWhite > 2000, `the chart is drawn (${stats.nonWhite} non-white pixels)`);
  assert.ok(stats.colours > 10, `more than a flat fill (${stats.colours} colours)`);
}

test('after one visit the page reloads and works with the network gone', async () => {
  const { context, page, errors } = await openPage(browser, { viewport: { width: 1000, height: 760 } });
  const response = await page.goto(baseUrl);
  assert.equal(response.status(), 200);
  await waitReady(page);

  // The worker installs (precaching the shell and the wasm) and claims the page.
  await page.waitForFunction(() => navigator.serviceWorker?.controller != null, null, { timeout: 30000 });
  await page.waitForFunction(() => document.body.dataset.offline === 'ready', null, { timeout: 10000 });
  const cached = await page.evaluate(async () => {
    const names = (await caches.keys()).filter((n) => n.startsWith('specula-'));
    const keys = [];
    for (const name of names) {
      for (const request of await (await caches.open(name)).keys()) keys.push(new URL(request.url).pathname);
    }
    return { names, keys };
  });
  assert.equal(cached.names.length, 1, `one specula cache (${cached.names})`);
  for (const path of ['/', '/index.html', '/web/app.js', '/web/worker.js', '/web/pkg/specula_web.js', '/web/pkg/specula_web_bg.wasm']) {
    assert.ok(cached.keys.includes(path), `${path} is cached (${cached.keys.join(' ')})`);
  }
  assert.ok(!cached.keys.some((p) => p.startsWith('/scans/') || p === '/ws'), 'no API endpoint is cached');

  await context.setOffline(true);
  // The network really is gone, for the page and for its service worker.
  const pageFetch = await page.evaluate(() =>
    fetch('/scans/none/export.json', { cache: 'no-store' }).then(
      (r) => `answered ${r.status}`,
      () => 'failed',
    ),
  );
  assert.equal(pageFetch, 'failed', 'an uncached request fails offline');
  const [worker] = context.serviceWorkers();
  assert.ok(worker, 'the service worker is visible to the test');
  const workerFetch = await worker.evaluate(() =>
    fetch('/index.html', { cache: 'no-store' }).then(
      (r) => `answered ${r.status}`,
      () => 'failed',
    ),
  );
  assert.equal(workerFetch, 'failed', 'the service worker has no network either');

  errors.length = 0;
  const again = await page.reload();
  assert.ok(again, 'the reload got a response');
  assert.equal(again.status(), 200);
  assert.ok(again.fromServiceWorker(), 'the service worker answered the reload');
  await waitReady(page);
  await assertChartDrawn(page);
  await page.screenshot({ path: screenshotPath('offline-reload'), fullPage: true });
  // Offline, the lab's WebSocket cannot connect; nothing else may fail.
  const unexpected = errors.filter((e) => !/\/ws\b|WebSocket|ERR_INTERNET_DISCONNECTED/i.test(e));
  assert.deepEqual(unexpected, []);
  await context.close();
});

const skipSingle =
  !process.env.SPECULA_SINGLE_FILE && !existsSync(singleFile)
    ? `${singleFile} is absent: run \`cargo xtask dist\` first`
    : false;

test('the single-file explorer works opened from disk (file://)', { skip: skipSingle }, async () => {
  assert.ok(existsSync(singleFile), `${singleFile} was written (see the xtask output above)`);
  const { context, page, errors } = await openPage(browser, {
    viewport: { width: 1000, height: 760 },
    deviceScaleFactor: 2,
  });
  // Everything is in the file: no request may leave it (data: and blob: URLs
  // are the file's own contents).
  const outside = [];
  page.on('request', (r) => {
    const url = r.url();
    if (!/^(data|blob):/.test(url) && url !== pathToFileURL(singleFile).href) outside.push(url);
  });
  const size = statSync(singleFile).size;
  await page.goto(pathToFileURL(singleFile).href);
  assert.match(await page.title(), /Specula/);
  await waitReady(page);
  await assertChartDrawn(page);
  const controlled = await page.evaluate(() => Boolean(navigator.serviceWorker?.controller));
  assert.equal(controlled, false, 'no service worker from file://');
  await page.screenshot({ path: screenshotPath('single-file'), fullPage: true });
  assert.deepEqual(outside, [], `the ${size}-byte file loads nothing else`);
  assert.deepEqual(errors, []);
  await context.close();
});
