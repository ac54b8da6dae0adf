// The single-file explorer (dist/specula-explorer.html) opened from disk in Firefox:
// Debian's firefox-esr, headless, driven through geckodriver with the W3C WebDriver HTTP
// API (playwright-core drives only its own patched Firefox builds, never a stock one).
// The page must start, draw the demo chart, generate the demo dataset in a worker made
// from a Blob URL, and fit a curve there to the SSE of `specula fit --json`.
//
// `cargo xtask test` installs both programs (firefox-esr by apt-get, geckodriver by
// `cargo install`) and names them in SPECULA_FIREFOX and SPECULA_GECKODRIVER; without
// them this test fails, saying which is missing.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, writeFileSync } from 'node:fs';
import { createServer } from 'node:net';
import { createInterface } from 'node:readline';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { pathToFileURL } from 'node:url';
import { countPixels, nativeDemoFit, screenshotPath, singleFile } from './browser.mjs';

const firefox = process.env.SPECULA_FIREFOX ?? '/usr/bin/firefox-esr';
const geckodriver = process.env.SPECULA_GECKODRIVER ?? 'geckodriver';

// ---- a minimal WebDriver client -------------------------------------------------------
const ELEMENT = 'element-6066-11e4-a52e-4f735466cecf';

function freePort() {
  return new Promise((resolve, reject) => {
    const server = createServer();
    server.on('error', reject);
    server.listen(0, '127.0.0.1', () => {
      const { port } = server.address();
      server.close(() => resolve(port));
    });
  });
}

// geckodriver on a free loopback port, its output (and Firefox's) kept in `log`.
async function startDriver() {
  const version = spawnSync(geckodriver, ['--version'], { encoding: 'utf8' });
  assert.ok(
    version.status === 0,
    `geckodriver (${geckodriver}) does not run: ${version.error?.message ?? version.stderr}; ` +
      '`cargo xtask test` installs it with `cargo install geckodriver`',
  );
  assert.ok(existsSync(firefox), `Firefox is missing at ${firefox}; \`cargo xtask test\` installs Debian's firefox-esr`);
  const port = await freePort();
  const log = [];
  const child = spawn(geckodriver, ['--host', '127.0.0.1', '--port', String(port)], {
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  for (const stream of [child.stdout, child.stderr]) {
    createInterface({ input: stream }).on('line', (line) => log.push(line));
  }
  let exited = null;
  child.on('exit', (code) => {
    exited = code;
  });
  const url = `http://127.0.0.1:${port}`;
  const deadline = Date.now() + 15000;
  for (;;) {
    assert.equal(exited, null, `geckodriver exited with ${exited}:\n${log.join('\n')}`);
    try {
      const status = await (await fetch(`${url}/status`)).json();
      if (status.value?.ready) break;
    } catch {
      // Not listening yet.
    }
    assert.ok(Date.now() < deadline, `geckodriver did not answer on ${url}:\n${log.join('\n')}`);
    await new Promise((r) => setTimeout(r, 100));
  }
  return { url, log, stop: () => child.kill() };
}

async function command(url, method, path, body) {
  const response = await fetch(`${url}${path}`, {
    method,
    headers: body === undefined ? {} : { 'content-type': 'application/json' },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const reply = await response.json();
  if (!response.ok) {
    const { error, message } = reply.value ?? {};
    throw new Error(`WebDriver ${method} ${path}: ${error}: ${message}`);
  }
  return reply.value;
}

// One headless Firefox session and the commands the test uses.
async function newSession(driver) {
  const { sessionId } = await command(driver.url, 'POST', '/session', {
    capabilities: {
      alwaysMatch: {
        browserName: 'firefox',
        'moz:firefoxOptions': {
          binary: firefox,
          args: ['-headless'],
          // The page's console messages on Firefox's stdout, which geckodriver passes
          // on: they end up in `driver.log`.
          prefs: { 'devtools.console.stdout.content': true },
        },
      },
    },
  });
  const at = (path) => `/session/${sessionId}${path}`;
  const session = {
    do: (method, path, body) => command(driver.url, method, at(path), body),
    // Runs `fn` (a function or its source) in the page with `args`; returns its result.
    run: (fn, ...args) => session.do('POST', '/execute/sync', { script: `return (${fn}).apply(null, arguments);`, args }),
    // Waits for `fn` to return something truthy in the page; returns it.
    async waitFor(what, fn, timeoutMs) {
      const deadline = Date.now() + timeoutMs;
      for (;;) {
        const value = await session.run(fn);
        if (value) return value;
        if (Date.now() > deadline) {
          const status = await session.run(() => document.getElementById('status')?.textContent);
          throw new Error(`timed out after ${timeoutMs} ms waiting for ${what}; the page says: ${status}`);
        }
        await new Promise((r) => setTimeout(r, 200));
      }
    },
    async click(selector) {
      const element = await session.do('POST', '/element', { using: 'css selector', value: selector });
      await session.do('POST', `/element/${element[ELEMENT]}/click`, {});
    },
    // The whole page (geckodriver's full-page screenshot), as target/e2e/<name>.png.
    async screenshot(name) {
      const png = Buffer.from(await session.do('GET', '/moz/screenshot/full'), 'base64');
      writeFileSync(screenshotPath(name), png);
    },
    close: () => command(driver.url, 'DELETE', `/session/${sessionId}`),
  };
  await session.do('POST', '/timeouts', { pageLoad: 60000, script: 60000 });
  await session.do('POST', '/window/rect', { width: 1000, height: 900 });
  return session;
}

// ---- the test -------------------------------------------------------------------------
let driver;
let session;
before(async () => {
  driver = await startDriver();
  session = await newSession(driver);
});
after(async () => {
  await session?.close().catch(() => {});
  driver?.stop();
});

// What Firefox printed about the page: its script errors and the strings it passed to
// console.error and console.warn. (Firefox's own messages name resource: or chrome:
// sources and are not quoted.)
function printedProblems(log) {
  return log.filter((line) => /^JavaScript error: (file|blob):|^console\.(error|warn): "/.test(line));
}

// Records, from now on, the page's uncaught errors, unhandled rejections and console
// errors and warnings in `window.pageProblems` (for errors before the page has loaded,
// see printedProblems).
function recordProblems() {
  const problems = [];
  window.pageProblems = problems;
  window.addEventListener('error', (e) => problems.push(`error: ${e.message} (${e.filename}:${e.lineno})`));
  window.addEventListener('unhandledrejection', (e) => problems.push(`unhandled rejection: ${e.reason}`));
  for (const kind of ['error', 'warn']) {
    const original = console[kind];
    console[kind] = (...args) => {
      problems.push(`console.${kind}: ${args.join(' ')}`);
      original.apply(console, args);
    };
  }
}

test('the single-file explorer works opened from disk in Firefox (file://)', async () => {
  assert.ok(existsSync(singleFile), `${singleFile} is missing: \`cargo xtask dist\` writes it (and \`cargo xtask test\` one for the tests)`);
  // Nothing next to the file can stand in for what it inlines.
  assert.ok(!existsSync(join(dirname(singleFile), 'web')), `${dirname(singleFile)} holds a web/ directory`);
  const fileUrl = pathToFileURL(singleFile).href;
  await session.do('POST', '/url', { url: fileUrl });
  await session.run(recordProblems);
  assert.match(await session.do('GET', '/title'), /Specula/);

  // First paint: Fig. 1 drawn in wasm in the page.
  const ready = await session.waitFor('the page to start', () => document.body.dataset.ready, 30000);
  assert.equal(ready, 'true', `the page reports: ${await session.run(() => document.getElementById('status').textContent)}`);
  const inline = await session.run(() => typeof window.SPECULA_INLINE?.wasm === 'string' && typeof window.SPECULA_INLINE.worker === 'string');
  assert.equal(inline, true, 'the page runs from its inlined wasm and worker');
  const stats = await session.run(`(selector) => (${countPixels})(document.querySelector(selector))`, '#chart-brdf');
  assert.ok(stats.width > 0 && stats.height > 0, 'the chart has a backing store');
  assert.ok(stats.nonWhite > 2000, `the chart is drawn (${stats.nonWhite} non-white pixels)`);
  assert.ok(stats.colours > 10, `more than a flat fill (${stats.colours} colours)`);

  // The full demo dataset, generated in a worker made from a Blob URL.
  const demo = await session.waitFor(
    'the demo dataset',
    () => document.body.dataset.demo ?? (document.body.dataset.ready === 'error' ? 'error' : null),
    120000,
  );
  assert.equal(demo, 'true', `the page reports: ${await session.run(() => document.getElementById('status').textContent)}`);
  assert.match(await session.run(() => document.querySelector('#dataset option').textContent), /demo \(2,878,504 points\)/);
  const controlled = await session.run(() => Boolean(navigator.serviceWorker?.controller));
  assert.equal(controlled, false, 'no service worker from file://');
  const offline = await session.run(() => document.body.dataset.offline ?? null);
  assert.equal(offline, null, 'the single file has no service worker registration');
  await session.screenshot('firefox-single-file');

  // A file of the command line's, opened in the page (parsed in a worker) and fitted
  // in another to the SSE `specula fit --json` prints for it.
  const work = mkdtempSync(join(tmpdir(), 'specula-firefox-'));
  const csv = join(work, 'demo-4.csv');
  const want = nativeDemoFit(csv);
  const opened = await session.do('POST', '/execute/async', {
    script: `const [text, done] = arguments;
      window.specula.openFile('demo-4.csv', new TextEncoder().encode(text)).then(
        () => done(document.getElementById('message').textContent),
        (e) => done('failed: ' + (e.message ?? e)),
      );`,
    args: [readFileSync(csv, 'utf8')],
  });
  assert.match(opened, /demo-4\.csv opened/);
  await session.click('input[name=model][value=paper-exp]');
  assert.equal(await session.run(() => document.querySelector('input[name=model][value=paper-exp]').checked), false);
  await session.click('#fit');
  const fitStatus = await session.waitFor(
    'the fit',
    () => {
      const text = document.getElementById('fit-status').textContent;
      return !document.getElementById('fit').disabled && /fits, \d+ failed|failed:/.test(text) && text;
    },
    120000,
  );
  assert.match(fitStatus, /^1 fits, 0 failed/);
  const got = Number(await session.run(() => document.querySelector('#results td.stats')?.dataset.sse));
  assert.ok(Math.abs(got - want) / want <= 1e-9, `Firefox SSE ${got}, CLI SSE ${want}`);
  assert.match(await session.run(() => document.querySelector('#results caption').textContent), /4# s, λ 1550 nm, θi 30° — beckmann/);
  // The view is in the URL hash (history.replaceState on a file:// page).
  assert.match(await session.run(() => location.hash), /view=fit/);
  await session.screenshot('firefox-single-file-fit');

  assert.deepEqual(await session.run(() => window.pageProblems), []);
  assert.deepEqual(printedProblems(driver.log), []);
});
