// Offline use: registers the service worker (web/sw.js, which the bridge
// serves at /sw.js so that it controls the whole page). After one visit the
// page then loads with the network gone; see web/sw.js for what is cached and
// how a new version replaces the old.
//
// Service workers need a secure context: http://127.0.0.1, http://localhost
// and https qualify; a bridge reached over plain http by a LAN address does
// not, and file:// never does (the single-file explorer,
// dist/specula-explorer.html, needs no worker: it is already offline).
// `document.body.dataset.offline` says what happened: 'ready' once the worker
// controls the page, 'unavailable' or 'error' otherwise.
(function () {
  'use strict';

  function say(state) {
    document.body.dataset.offline = state;
  }

  if (!('serviceWorker' in navigator) || !window.isSecureContext || !/^https?:$/.test(location.protocol)) {
    say('unavailable');
    return;
  }

  function register() {
    // Relative to the page (/ or /index.html): /sw.js, scope /.
    navigator.serviceWorker
      .register('sw.js', { scope: './' })
      .then(() => navigator.serviceWorker.ready)
      .then(() => {
        if (navigator.serviceWorker.controller) {
          say('ready');
        } else {
          // The first visit: the worker claims the page when it activates.
          navigator.serviceWorker.addEventListener('controllerchange', () => say('ready'), { once: true });
        }
      })
      .catch((err) => {
        say('error');
        console.warn(`offline use unavailable: ${err}`);
      });
  }

  // After the page has loaded, so the worker's downloads do not compete with
  // the page's own.
  if (document.readyState === 'complete') register();
  else window.addEventListener('load', register, { once: true });
})();
