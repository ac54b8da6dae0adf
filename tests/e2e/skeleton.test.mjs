// The walking skeleton end to end: the bridge serves the page, the wasm module
// starts, the chart is drawn, and nothing complains.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { baseUrl, launch, openPage, canvasStats, screenshotPath } from './browser.mjs';

let browser;
before(async () => {
  browser = await launch();
});
after(async () => {
  await browser?.close();
});

test('the page loads from the bridge and draws the chart with no errors', async () => {
  const { context, page, errors } = await openPage(browser, {
    viewport: { width: 1000, height: 760 },
    deviceScaleFactor: 2,
  });
  const response = await page.goto(baseUrl);
  assert.equal(response.status(), 200);
  assert.match(await page.title(), /Specula/);

  await page.waitForFunction(() => document.body.dataset.ready, null, { timeout: 20000 });
  assert.equal(await page.evaluate(() => document.body.dataset.ready), 'true', await page.textContent('#status'));

  const stats = await canvasStats(page, '#chart-brdf');
  const css = await page.$eval('#chart-brdf', (c) => [c.clientWidth, c.clientHeight]);
  // Backing store = CSS size × devicePixelRatio (2 here): crisp on high-DPI.
  assert.equal(stats.width, css[0] * 2);
  assert.equal(stats.height, css[1] * 2);
  assert.equal(stats.opaque, stats.width * stats.height, 'the chart fills its canvas');
  assert.ok(stats.nonWhite > 2000, `axes, labels and curves are drawn (${stats.nonWhite} non-white pixels)`);
  assert.ok(stats.colours > 10, `more than a flat fill (${stats.colours} colours)`);

  await page.screenshot({ path: screenshotPath('skeleton'), fullPage: true });
  assert.deepEqual(errors, []);
  await context.close();
});
