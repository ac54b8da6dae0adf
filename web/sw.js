// The explorer's service worker: after one visit the page works with the
// network gone. The bridge serves this file (web/sw.js) at /sw.js, so its
// scope is the whole page; web/offline.js registers it.
//
// What is cached: the app shell and the wasm bundle (SHELL below), and any
// other same-origin GET under /web/. Never cached: /ws (a WebSocket, which a
// service worker never sees anyway), /scans/… (exports of live scan data),
// anything that is not a GET, other origins.
//
// Strategy: network first, then the cache. Online, every request goes to the
// bridge (revalidated, so a cheap 304 when nothing changed) and the answer
// refreshes the cached copy; only when the network fails does the cached copy
// answer. Cache-first or stale-while-revalidate would be faster on a slow
// network, but the bridge is on the lab PC or this machine, and with them the
// reload after an update still shows the old page (the new one only on the
// reload after that), and could mix an old index.html with new scripts and
// wasm. Network first keeps what a user expects: reload after an update gives
// the new version; with no network, the last one seen.
//
// Versions: VERSION is 'dev' in the repository (`cargo xtask serve`: the page
// from the source tree, the cache just the last copy seen). `cargo xtask dist`
// stages the site with VERSION rewritten to a content hash of every other
// staged file, so any change to the app changes this file's bytes: the
// browser then installs the new worker, which fills a fresh cache
// `specula-<hash>` and, when it takes over, deletes every other specula cache.
// @ts-check
/// <reference lib="webworker" />
'use strict';

/** This script's global scope, typed as what it is (tsc would take it for a page's). */
const sw = /** @type {ServiceWorkerGlobalScope} */ (/** @type {unknown} */ (self));

const VERSION = 'dev';
const CACHE = `specula-${VERSION}`;
const CACHE_PREFIX = 'specula-';

// Relative to this script's URL (/sw.js): the page root.
const SHELL = [
  './',
  'index.html',
  'web/style.css',
  'web/lab.css',
  'web/app.js',
  'web/lab.js',
  'web/worker.js',
  'web/offline.js',
  'web/pkg/specula_web.js',
  'web/pkg/specula_web_bg.wasm',
].map((path) => new URL(path, sw.location.href).href);

const SHELL_PATHS = new Set(SHELL.map((href) => new URL(href).pathname));

// The cache key of a request: origin and path only. The query (the start
// URL's ?token=…) and the fragment (the view) do not select another file.
/** @param {URL} url */
function keyOf(url) {
  return url.origin + url.pathname;
}

/** @param {Request} request @param {URL} url */
function handled(request, url) {
  return (
    request.method === 'GET' &&
    url.origin === sw.location.origin &&
    (SHELL_PATHS.has(url.pathname) || url.pathname.startsWith('/web/'))
  );
}

sw.addEventListener('install', (event) => {
  event.waitUntil(
    (async () => {
      const cache = await caches.open(CACHE);
      await Promise.all(
        SHELL.map(async (href) => {
          // A network error fails the install (the old worker and its cache
          // stay); a file this version of the site does not have is skipped.
          const response = await fetch(href, { cache: 'no-cache' });
          if (response.ok) {
            await cache.put(href, response);
          } else {
            console.warn(`specula sw: ${href}: HTTP ${response.status}, not cached`);
          }
        }),
      );
      // Both versions fetch network first, so the new one may take over an
      // open page at once.
      await sw.skipWaiting();
    })(),
  );
});

sw.addEventListener('activate', (event) => {
  event.waitUntil(
    (async () => {
      for (const name of await caches.keys()) {
        if (name.startsWith(CACHE_PREFIX) && name !== CACHE) await caches.delete(name);
      }
      // Control the page of the first visit too, so it works offline without
      // a second load.
      await sw.clients.claim();
    })(),
  );
});

sw.addEventListener('fetch', (event) => {
  const url = new URL(event.request.url);
  if (!handled(event.request, url)) return;
  event.respondWith(networkFirst(event, url));
});

/** @param {FetchEvent} event @param {URL} url */
async function networkFirst(event, url) {
  const { request } = event;
  const key = keyOf(url);
  try {
    // A navigation keeps the browser's own cache mode (a reload already
    // revalidates); subresources revalidate with the bridge every time.
    const response =
      request.mode === 'navigate' ? await fetch(request) : await fetch(request, { cache: 'no-cache' });
    if (response.status === 200 && response.type === 'basic') {
      const copy = response.clone();
      event.waitUntil(
        caches
          .open(CACHE)
          .then((cache) => cache.put(key, copy))
          .catch((e) => console.warn(`specula sw: caching ${key}: ${e}`)),
      );
    }
    return response;
  } catch (err) {
    const cached = await caches.match(key, { cacheName: CACHE });
    if (cached) return cached;
    throw err;
  }
}
