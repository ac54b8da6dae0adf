// The Lab view: run and watch scans on the instrument through specula-bridge
// (docs/protocol.md). A classic script: it builds its own markup inside
// <section id="lab">, talks to the bridge over one WebSocket, and leaves every
// decision to the wasm module (web/src/lab.rs): the protocol version, the
// error headlines, the plan form ↔ plan, presets and counts, the points kept
// by seq and the live chart's dataset. It works when the explorer failed to
// start (it then initialises the module itself); without the module it says so.
// @ts-check
/* global wasm_bindgen */
(function () {
  'use strict';

  const root = document.getElementById('lab');
  if (!root) return;

  const TOKEN_KEY = 'specula.token';
  const AXES = [
    { axis: 'theta_i', label: 'θi', field: 'theta_i_deg' },
    { axis: 'phi_i', label: 'φi', field: 'phi_i_deg' },
    { axis: 'theta_r', label: 'θr', field: 'theta_r_deg' },
    { axis: 'phi_r', label: 'φr', field: 'phi_r_deg' },
  ];
  const REDRAW_MS = 500; // at most two redraws per second
  // The φr offsets field's help, in plane, on the hemisphere and on the cross-plane arc.
  const PHI_R_HELP = 'from φi + 180°, each in −180..180: list or start:stop:step';

  // ---------------------------------------------------------------- helpers

  function h(tag, attrs, ...children) {
    const el = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === undefined || v === null || v === false) continue;
      if (k === 'class') el.className = v;
      else if (k === 'text') el.textContent = v;
      else if (k.startsWith('on')) el.addEventListener(k.slice(2), v);
      else if (k === 'dataset') Object.assign(el.dataset, v);
      else el.setAttribute(k, v === true ? '' : String(v));
    }
    for (const c of children.flat()) {
      if (c === null || c === undefined || c === false) continue;
      el.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
    return el;
  }

  function fmtNum(v, digits) {
    if (v === null || v === undefined || !Number.isFinite(v)) return '—';
    return Number(v.toFixed(digits ?? 2)).toString();
  }

  function fmtReading(v) {
    if (v === null || v === undefined || !Number.isFinite(v)) return '—';
    return v.toPrecision(5);
  }

  function fmtDuration(s) {
    if (!Number.isFinite(s) || s < 0) return '—';
    s = Math.round(s);
    const d = Math.floor(s / 86400);
    const hh = Math.floor((s % 86400) / 3600);
    const mm = Math.floor((s % 3600) / 60);
    const ss = s % 60;
    if (d > 0) return `${d} d ${hh} h`;
    if (hh > 0) return `${hh} h ${mm} min`;
    if (mm > 0) return `${mm} min ${ss} s`;
    return `${ss} s`;
  }

  function fmtDate(ms) {
    if (!ms) return '';
    const d = new Date(ms);
    const p = (n) => String(n).padStart(2, '0');
    return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ${p(d.getHours())}:${p(d.getMinutes())}`;
  }

  // A message next to a control: '' clears it.
  function say(el, text, kind) {
    if (!el) return;
    el.textContent = text || '';
    el.className = 'lab-msg' + (kind ? ` lab-msg-${kind}` : '');
  }

  // An error reply (or the page's own `disconnected`) as the page words it:
  // the headline of its code (ErrorCode::headline), then the message.
  function errorText(e) {
    if (e && e.code) return wasm_bindgen.error_text(String(e.code), String(e.message || ''));
    return String(e && e.message ? e.message : e);
  }

  // ---------------------------------------------------------------- markup

  const ui = {};
  function build() {
    const axisRows = AXES.map((a) => {
      const pos = h('output', { id: `lab-pos-${a.axis}`, class: 'lab-value', text: '—' });
      const lim = h('span', { id: `lab-lim-${a.axis}`, class: 'lab-limits', text: '' });
      const target = h('input', {
        id: `lab-target-${a.axis}`, type: 'number', step: 'any', inputmode: 'decimal',
        'aria-label': `${a.label} target (°)`, size: 7,
      });
      const msg = h('span', { id: `lab-msg-${a.axis}`, class: 'lab-msg', role: 'status', 'aria-live': 'polite' });
      const jog = (sign) => () => {
        const step = Number(ui.jogStep.value);
        const cur = state.status ? state.status[a.field] : NaN;
        if (!Number.isFinite(step) || !Number.isFinite(cur)) {
          say(msg, 'Jog: need a step and a known position', 'error');
          return;
        }
        command(msg, 'move', { axis: a.axis, deg: Math.round((cur + sign * step) * 1e6) / 1e6 });
      };
      const row = h('div', { class: 'lab-axis', role: 'group', 'aria-label': `axis ${a.label}` },
        h('span', { class: 'lab-axis-name', text: a.label }), pos, lim,
        h('button', { type: 'button', class: 'lab-jog', dataset: { needs: 'manual', jog: `${a.axis}-` }, 'aria-label': `jog ${a.label} down`, onclick: jog(-1) }, '−'),
        h('button', { type: 'button', class: 'lab-jog', dataset: { needs: 'manual', jog: `${a.axis}+` }, 'aria-label': `jog ${a.label} up`, onclick: jog(1) }, '+'),
        target,
        h('button', {
          type: 'button', dataset: { needs: 'manual' }, id: `lab-move-${a.axis}`,
          onclick: () => {
            const deg = Number(target.value);
            if (target.value.trim() === '' || !Number.isFinite(deg)) {
              say(msg, 'Move: enter a target angle in degrees', 'error');
              return;
            }
            command(msg, 'move', { axis: a.axis, deg });
          },
        }, 'Move'),
        h('button', { type: 'button', dataset: { needs: 'manual' }, onclick: () => command(msg, 'home', { axis: a.axis }) }, 'Home'),
        msg);
      return row;
    });

    ui.jogStep = h('input', { id: 'lab-jog-step', type: 'number', value: '1', min: '0', step: 'any', size: 5 });
    ui.lambdaIn = h('input', { id: 'lab-lambda-in', type: 'number', step: 'any', min: '0', size: 7, 'aria-label': 'wavelength (nm)' });
    ui.lambdaMsg = h('span', { class: 'lab-msg', role: 'status', 'aria-live': 'polite' });
    ui.analyzerIn = h('select', { id: 'lab-analyzer-in', 'aria-label': 'analyzer' },
      h('option', { value: 's' }, 's'), h('option', { value: 'p' }, 'p'), h('option', { value: 'unpolarized' }, 'none (unpolarized)'));
    ui.analyzerMsg = h('span', { class: 'lab-msg', role: 'status', 'aria-live': 'polite' });
    ui.shutterMsg = h('span', { class: 'lab-msg', role: 'status', 'aria-live': 'polite' });
    ui.readMsg = h('span', { class: 'lab-msg', role: 'status', 'aria-live': 'polite' });

    // Status card.
    const dd = (id) => h('dd', { id, text: '—' });
    ui.status = h('dl', { class: 'lab-status' },
      h('dt', {}, 'Instrument'), dd('lab-identity'),
      h('dt', {}, 'θi, φi'), dd('lab-st-incidence'),
      h('dt', {}, 'θr, φr'), dd('lab-st-reflection'),
      h('dt', {}, 'λ'), dd('lab-st-lambda'),
      h('dt', {}, 'Analyzer'), dd('lab-st-analyzer'),
      h('dt', {}, 'Shutter'), dd('lab-st-shutter'),
      h('dt', {}, 'Last reading'), dd('lab-st-reading'));
    ui.deviceError = h('p', { id: 'lab-device-error', class: 'lab-msg lab-msg-error', role: 'alert', hidden: true });
    ui.role = h('p', { id: 'lab-role', class: 'lab-role', role: 'status', 'aria-live': 'polite', text: 'Not connected.' });
    ui.takeControl = h('button', { type: 'button', id: 'lab-take-control', dataset: { needs: 'operator' }, onclick: takeControl }, 'Take control');
    ui.controlMsg = h('span', { class: 'lab-msg', role: 'status', 'aria-live': 'polite' });
    ui.viewerLink = h('button', { type: 'button', id: 'lab-viewer-link', disabled: true, onclick: copyViewerLink }, 'Copy viewer link');
    ui.viewerLinkMsg = h('span', { id: 'lab-viewer-link-msg', class: 'lab-msg', role: 'status', 'aria-live': 'polite' });
    ui.viewerLinkNote = h('small', { id: 'lab-viewer-link-note', class: 'lab-hint' },
      'A second browser that opens this link can watch the instrument and the scans live and download them; it cannot move anything or take control. It works until the bridge restarts.');

    // Plan form.
    const field = (id, label, attrs, help) => {
      const input = h('input', Object.assign({ id, name: id }, attrs));
      return [h('label', { for: id }, label), h('span', { class: 'lab-field' }, input, help ? h('small', {}, help) : null)];
    };
    ui.preset = h('select', { id: 'lab-preset', 'aria-label': 'preset' },
      h('option', { value: 'quick' }, 'Quick 1550 nm survey'),
      h('option', { value: 'paper' }, 'Paper’s full grid'),
      h('option', { value: 'hemisphere' }, 'Hemisphere at 1550 nm (θr × φr)'),
      h('option', { value: 'cross_plane' }, 'Cross-plane arc at 1550 nm'),
      h('option', { value: 'great_circle' }, 'Great circle at 1550 nm'),
      h('option', { value: 'custom' }, 'Custom'));
    ui.phiRArc = h('select', { id: 'lab-plan-phi-r-arc', name: 'lab-plan-phi-r-arc' },
      h('option', { value: 'in_plane' }, 'In plane (φr = φi + 180°)'),
      h('option', { value: 'hemisphere' }, 'Hemisphere: every θr at every φr'),
      h('option', { value: 'cross_plane' }, 'Cross-plane arc: θr = θi, φr swept'),
      h('option', { value: 'great_circle' }, 'Great circle ⟂ plane, via specular'));
    ui.pol = {};
    const pols = h('span', { class: 'lab-field lab-pols', role: 'group', 'aria-label': 'analyzers' },
      ...['s', 'p', 'unpolarized'].map((p) => {
        ui.pol[p] = h('input', { type: 'checkbox', id: `lab-plan-pol-${p}`, value: p });
        return h('label', {}, ui.pol[p], p === 'unpolarized' ? ' none' : ` ${p}`);
      }));
    ui.planForm = h('form', { id: 'lab-plan', class: 'lab-plan', novalidate: true, onsubmit: (e) => { e.preventDefault(); startScan(); } },
      h('div', { class: 'lab-plan-presets' },
        h('label', { for: 'lab-preset' }, 'Preset '), ui.preset,
        h('button', { type: 'button', id: 'lab-apply-preset', onclick: () => applyPreset(ui.preset.value) }, 'Apply'),
        h('button', { type: 'button', id: 'lab-save-plan', onclick: savePlan }, 'Save plan…'),
        h('label', { class: 'lab-file', for: 'lab-load-plan' }, 'Load plan…'),
        h('input', { type: 'file', id: 'lab-load-plan', accept: '.json,application/json', class: 'lab-visually-hidden', onchange: loadPlanFile })),
      h('div', { class: 'lab-plan-grid' },
        ...field('lab-plan-name', 'Name', { type: 'text' }),
        ...field('lab-plan-sample', 'Sample', { type: 'text', required: true }),
        ...field('lab-plan-lambda', 'λ (nm)', { type: 'text', spellcheck: 'false' }, 'list “1310, 1550” or range “1200:2400:5”'),
        ...field('lab-plan-theta-i', 'θi (°)', { type: 'text', spellcheck: 'false' }, 'list or start:stop:step'),
        ...field('lab-plan-phi-i', 'φi (°)', { type: 'text', spellcheck: 'false' }),
        ...field('lab-plan-tr-min', 'θr min (°)', { type: 'number', step: 'any' }),
        ...field('lab-plan-tr-max', 'θr max (°)', { type: 'number', step: 'any' }),
        ...field('lab-plan-tr-fine', 'θr fine step (°)', { type: 'number', step: 'any', min: '0' }),
        ...field('lab-plan-tr-half', '… within ± (°) of specular', { type: 'number', step: 'any', min: '0' }),
        ...field('lab-plan-tr-coarse', 'θr coarse step (°)', { type: 'number', step: 'any', min: '0' }),
        h('label', { for: 'lab-plan-phi-r-arc' }, 'Detector azimuth'), h('span', { class: 'lab-field' }, ui.phiRArc),
        ...field('lab-plan-phi-r', 'φr offsets (°)', { type: 'text', spellcheck: 'false' }, PHI_R_HELP),
        h('span', { class: 'lab-label' }, 'Analyzers'), pols,
        ...field('lab-plan-order', 'Loop order', { type: 'text', spellcheck: 'false' }, 'slowest first; θr after θi; phi_r optional (default: inside θr)'),
        ...field('lab-plan-integration', 'Integration (ms)', { type: 'number', step: 'any', min: '0' }),
        ...field('lab-plan-averages', 'Averages', { type: 'number', step: '1', min: '1' }),
        ...field('lab-plan-repeats', 'Repeats', { type: 'number', step: '1', min: '1' })),
      ui.estimate = h('p', { id: 'lab-estimate', class: 'lab-estimate', role: 'status', 'aria-live': 'polite' }),
      ui.planMsg = h('p', { id: 'lab-plan-msg', class: 'lab-msg', role: 'status', 'aria-live': 'polite' }));
    ui.planForm.addEventListener('input', (e) => {
      if (e.target !== ui.preset && e.target.id !== 'lab-load-plan') ui.preset.value = 'custom';
      if (e.target === ui.phiRArc) {
        showPhiR();
        // Out of plane for the first time: the offsets of that arc's preset to start from.
        if (wasm && ui.phiRArc.value !== 'in_plane' && val('lab-plan-phi-r').trim() === '') {
          const form = /** @type {Record<string, string>} */ (wasm_bindgen.LabPlan.preset(ui.phiRArc.value, '4#').form());
          setVal('lab-plan-phi-r', form.phi_r);
        }
      }
      planChanged();
    });

    // Scan card.
    ui.scanTitle = h('p', { id: 'lab-scan-title', class: 'lab-scan-title', text: 'No scan yet.' });
    ui.scanState = h('p', { id: 'lab-scan-state', class: 'lab-scan-state', role: 'status', 'aria-live': 'polite' });
    ui.progress = h('progress', { id: 'lab-progress', max: '1', value: '0', 'aria-label': 'scan progress' });
    ui.progressText = h('output', { id: 'lab-progress-text', class: 'lab-progress-text' });
    ui.scanMsg = h('p', { id: 'lab-scan-msg', class: 'lab-msg', role: 'status', 'aria-live': 'polite' });
    // Why the bridge stopped the scan (a device fault, a failed resume), by
    // the buttons that resume or abort it.
    ui.scanFault = h('p', { id: 'lab-scan-fault', class: 'lab-msg lab-msg-error', role: 'alert', hidden: true });
    ui.start = h('button', { type: 'button', id: 'lab-start', dataset: { needs: 'control' }, onclick: startScan }, 'Start scan');
    ui.pause = h('button', { type: 'button', id: 'lab-pause', dataset: { needs: 'control' }, onclick: () => scanCommand('pause_scan', {}) }, 'Pause');
    ui.resume = h('button', { type: 'button', id: 'lab-resume', dataset: { needs: 'control' }, onclick: resumeShown }, 'Resume');
    ui.abort = h('button', { type: 'button', id: 'lab-abort', dataset: { needs: 'control' }, onclick: abortScan }, 'Abort');

    // Live plots.
    ui.canvas = h('canvas', { id: 'lab-chart', role: 'img', 'aria-label': 'live chart of the scan' });
    ui.chartCaption = h('figcaption', { id: 'lab-chart-caption', 'aria-live': 'polite', text: 'Points appear here as they are measured.' });
    // The newest point's f ± U, and the budget of the point under the pointer (or of the
    // newest one): each from the run's reduction in Rust (budget.rs, the export's budget).
    ui.latest = h('p', { id: 'lab-latest', class: 'lab-latest' });
    ui.budget = h('div', { id: 'lab-budget', class: 'lab-budget', 'aria-live': 'polite' });
    ui.viewCurves = h('button', { type: 'button', role: 'tab', id: 'lab-view-curves', 'aria-selected': 'true', onclick: () => setView('curves') }, 'BRDF vs θr');
    ui.viewMap = h('button', { type: 'button', role: 'tab', id: 'lab-view-map', 'aria-selected': 'false', onclick: () => setView('map') }, 'θr × λ map');
    // An out-of-plane plan's points over the hemisphere (θr radius, φr angle) at one θi and λ.
    ui.viewHemi = h('button', { type: 'button', role: 'tab', id: 'lab-view-hemisphere', 'aria-selected': 'false', onclick: () => setView('hemisphere') }, 'hemisphere');
    ui.chartLambda = h('select', { id: 'lab-chart-lambda', 'aria-label': 'chart wavelength', onchange: scheduleDraw }, h('option', { value: '' }, 'latest'));
    ui.chartThetaI = h('select', { id: 'lab-chart-theta-i', 'aria-label': 'chart θi', onchange: scheduleDraw }, h('option', { value: '' }, 'latest'));
    ui.chartPol = h('select', { id: 'lab-chart-pol', 'aria-label': 'analyzer of the map and the hemisphere', onchange: scheduleDraw },
      h('option', { value: '' }, 'first'), h('option', { value: 's' }, 's'), h('option', { value: 'p' }, 'p'), h('option', { value: 'unpolarized' }, 'none'));

    // Scans list.
    ui.scansBody = h('tbody', { id: 'lab-scans-body' });
    ui.scansMsg = h('p', { id: 'lab-scans-msg', class: 'lab-msg', role: 'status', 'aria-live': 'polite' });

    ui.banner = h('div', { id: 'lab-connection', class: 'lab-banner', role: 'status', 'aria-live': 'polite', text: 'Connecting to the bridge…' });
    // Always on screen while the Lab tab is: every device's stop command now and the
    // shutter closed, a running scan aborted (the bridge's `emergency_stop`). Esc too.
    ui.estop = h('button', {
      type: 'button', id: 'lab-estop', class: 'lab-estop', 'aria-keyshortcuts': 'Escape',
      title: 'Stop every moving device now and close the shutter (Esc)', onclick: emergencyStop,
    }, 'Emergency stop');
    ui.estopMsg = h('p', { id: 'lab-estop-msg', class: 'lab-msg', role: 'status', 'aria-live': 'assertive' });
    ui.help = h('div', { id: 'lab-no-bridge', class: 'lab-help', hidden: true },
      h('h2', {}, 'No bridge connected'),
      h('p', {}, 'The Lab view drives the instrument through ', h('code', {}, 'specula-bridge'),
        ', the small server on the lab PC. The Explorer tab works without it.'),
      h('p', {}, 'To start one from a checkout of Specula (with a simulated instrument):'),
      h('pre', {}, h('code', {}, 'cargo xtask serve')),
      h('p', {}, 'or, on the lab PC, the one-file binary built by ', h('code', {}, 'cargo xtask dist'), ':'),
      h('pre', {}, h('code', {}, './specula-bridge --profile lab.toml     # the real instrument\n./specula-bridge --simulate             # the simulator')),
      h('p', {}, 'Then open the address it prints (', h('code', {}, 'http://127.0.0.1:8080/?token=…'), '): the token in it gives this tab control.'));
    ui.tokenInput = h('input', { id: 'lab-token', type: 'password', autocomplete: 'off', size: 40, 'aria-label': 'access token' });
    ui.tokenForm = h('form', {
      id: 'lab-token-form', class: 'lab-token-form', hidden: true,
      onsubmit: (e) => { e.preventDefault(); setToken(ui.tokenInput.value.trim()); reconnectNow(); },
    },
    h('p', {}, 'This bridge needs its access token: open the start URL it printed (', h('code', {}, '…/?token=…'), ') or paste the token.'),
    h('label', { for: 'lab-token' }, 'Token '), ui.tokenInput, ' ', h('button', { type: 'submit' }, 'Connect'));

    root.replaceChildren(h('div', { class: 'lab' },
      h('h2', { class: 'lab-visually-hidden' }, 'Lab'),
      h('div', { class: 'lab-estop-bar' }, ui.estop, ui.estopMsg),
      ui.banner, ui.help, ui.tokenForm,
      h('div', { class: 'lab-grid' },
        h('section', { class: 'lab-card', 'aria-labelledby': 'lab-h-status' },
          h('h3', { id: 'lab-h-status' }, 'Instrument'),
          ui.status, ui.deviceError,
          h('div', { class: 'lab-control' }, ui.role, ui.takeControl, ui.controlMsg),
          h('div', { class: 'lab-control lab-share' }, ui.viewerLink, ui.viewerLinkMsg, ui.viewerLinkNote)),
        h('section', { class: 'lab-card', 'aria-labelledby': 'lab-h-manual' },
          h('h3', { id: 'lab-h-manual' }, 'Manual control'),
          h('p', { class: 'lab-hint' }, 'Soft limits are shown in brackets; the bridge refuses moves outside them. ',
            h('label', { for: 'lab-jog-step' }, 'Jog step (°) '), ui.jogStep),
          ...axisRows,
          h('div', { class: 'lab-row' },
            h('label', { for: 'lab-lambda-in' }, 'λ (nm) '), ui.lambdaIn,
            h('button', { type: 'button', id: 'lab-set-lambda', dataset: { needs: 'manual' }, onclick: () => {
              const nm = Number(ui.lambdaIn.value);
              if (ui.lambdaIn.value.trim() === '' || !Number.isFinite(nm)) { say(ui.lambdaMsg, 'Enter a wavelength in nm', 'error'); return; }
              command(ui.lambdaMsg, 'set_wavelength', { nm });
            } }, 'Set λ'), ui.lambdaMsg),
          h('div', { class: 'lab-row' },
            h('label', { for: 'lab-analyzer-in' }, 'Analyzer '), ui.analyzerIn,
            h('button', { type: 'button', id: 'lab-set-analyzer', dataset: { needs: 'manual' }, onclick: () => command(ui.analyzerMsg, 'set_analyzer', { analyzer: ui.analyzerIn.value }) }, 'Set analyzer'),
            ui.analyzerMsg),
          h('div', { class: 'lab-row' },
            h('span', {}, 'Shutter '),
            h('button', { type: 'button', id: 'lab-shutter-open', dataset: { needs: 'manual' }, onclick: () => command(ui.shutterMsg, 'set_shutter', { open: true }) }, 'Open'),
            h('button', { type: 'button', id: 'lab-shutter-close', dataset: { needs: 'manual' }, onclick: () => command(ui.shutterMsg, 'set_shutter', { open: false }) }, 'Close'),
            ui.shutterMsg),
          h('div', { class: 'lab-row' },
            h('button', { type: 'button', id: 'lab-read', dataset: { needs: 'manual' }, onclick: () => command(ui.readMsg, 'read_detector', {}, (r) => `Reading: ${fmtReading(r.value)}`) }, 'Read detector'),
            ui.readMsg)),
        h('section', { class: 'lab-card', 'aria-labelledby': 'lab-h-plan' },
          h('h3', { id: 'lab-h-plan' }, 'Scan plan'), ui.planForm),
        h('section', { class: 'lab-card', 'aria-labelledby': 'lab-h-scan' },
          h('h3', { id: 'lab-h-scan' }, 'Scan'),
          ui.scanTitle, ui.scanState,
          h('div', { class: 'lab-progress' }, ui.progress, ui.progressText),
          ui.latest,
          h('div', { class: 'lab-row' }, ui.start, ui.pause, ui.resume, ui.abort),
          ui.scanFault, ui.scanMsg),
        h('section', { class: 'lab-card lab-wide', 'aria-labelledby': 'lab-h-plots' },
          h('h3', { id: 'lab-h-plots' }, 'Live plots'),
          h('div', { class: 'lab-row' },
            h('span', { role: 'tablist', 'aria-label': 'chart kind', class: 'lab-views' }, ui.viewCurves, ui.viewMap, ui.viewHemi),
            h('label', {}, 'λ ', ui.chartLambda), h('label', {}, 'θi ', ui.chartThetaI), h('label', {}, 'map analyzer ', ui.chartPol)),
          h('figure', { class: 'lab-chart' }, ui.canvas, ui.chartCaption),
          ui.budget),
        h('section', { class: 'lab-card lab-wide', 'aria-labelledby': 'lab-h-scans' },
          h('h3', { id: 'lab-h-scans' }, 'Scans'),
          h('div', { class: 'lab-table-wrap' },
            h('table', { class: 'lab-scans' },
              h('thead', {}, h('tr', {}, ...['Created', 'Name', 'Sample', 'State', 'Points', ''].map((t) => h('th', { scope: 'col' }, t)))),
              ui.scansBody)),
          ui.scansMsg))));
  }

  // ----------------------------------------------------------------- state

  const state = {
    ws: null,
    connected: false, // welcome received on the current socket
    everConnected: false,
    attempts: 0,
    reconnectTimer: 0,
    nextId: 1,
    pending: new Map(),
    clientId: null,
    role: null, // 'operator' | 'viewer'
    viewerToken: null, // the bridge's read-only token, for the viewer link
    controller: null,
    status: null,
    scans: new Map(), // scan_id → ScanSummary
    active: null, // the open (running/paused) scan's summary, if any
    shown: null, // the scan in the plots: {id, summary, plan, pts, have, contig, ...}
    pinned: false, // the user chose the shown scan from the list
    progress: null, // {scan_id, done, total, eta_s}
    view: 'curves',
    resyncs: 0, // resync events received (the bridge dropped events for this page)
  };

  function token() {
    try { return sessionStorage.getItem(TOKEN_KEY) || ''; } catch { return ''; }
  }
  function setToken(t) {
    try {
      if (t) sessionStorage.setItem(TOKEN_KEY, t); else sessionStorage.removeItem(TOKEN_KEY);
    } catch { /* storage disabled: the token lives only in this page */ }
    memoryToken = t;
  }
  let memoryToken = '';
  function currentToken() { return token() || memoryToken; }

  // Take the token from the start URL, keep it for the tab, and drop it from
  // the address bar (it would otherwise end up in bookmarks and screenshots).
  function adoptUrlToken() {
    const url = new URL(location.href);
    const t = url.searchParams.get('token');
    if (t) {
      setToken(t);
      url.searchParams.delete('token');
      try { history.replaceState(history.state, '', url.pathname + url.search + url.hash); } catch { /* ignore */ }
    }
  }

  // ------------------------------------------------------------ connection

  // The token also goes in the upgrade request: a connection that shows it
  // there may send frames up to 1 MiB, one without it 64 KiB (the bridge's
  // limit for strangers). The hello still decides the role.
  function wsUrl() {
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const t = currentToken();
    return `${proto}//${location.host}/ws${t ? `?token=${encodeURIComponent(t)}` : ''}`;
  }

  function connect() {
    clearTimeout(state.reconnectTimer);
    state.reconnectTimer = 0;
    if (location.protocol !== 'http:' && location.protocol !== 'https:') {
      showNoBridge(`This page was opened from ${location.protocol.replace(':', '')}, not from a bridge.`);
      return;
    }
    if (!wasm) {
      banner('Starting the Lab view…', 'busy');
      startWasm().then(() => {
        if (wasm) connect();
        else showNoBridge(`The Lab view cannot start: its wasm module failed: ${wasmFailed}`);
      });
      return;
    }
    let ws;
    try {
      ws = new WebSocket(wsUrl());
    } catch (e) {
      showNoBridge(`Cannot open a WebSocket: ${e.message}`);
      return;
    }
    state.ws = ws;
    banner(state.everConnected ? 'Reconnecting to the bridge…' : 'Connecting to the bridge…', 'busy');
    ws.onopen = () => {
      if (ws !== state.ws) return;
      const t = currentToken();
      request('hello', t ? { token: t } : {}).then(welcome, (e) => {
        if (e.code === 'unauthorized') {
          state.role = null;
          ui.tokenForm.hidden = false;
          banner(`Connected, but the bridge refused this page: ${e.message}`, 'error');
          updateControls();
        } else {
          banner(errorText(e), 'error');
        }
      });
    };
    ws.onmessage = (m) => {
      if (ws !== state.ws) return;
      // The shown scan's points (events and get_points replies) go to its
      // follower, by seq, before the frame is routed.
      if (state.shown && state.shown.follower) state.shown.follower.take_frame(m.data);
      let msg;
      try { msg = JSON.parse(m.data); } catch { return; }
      if (msg.type === 'reply') onReply(msg);
      else if (msg.type === 'event') onEvent(msg);
    };
    ws.onclose = () => {
      if (ws !== state.ws) return;
      state.ws = null;
      state.connected = false;
      for (const [, p] of state.pending) p.reject({ code: 'disconnected', message: 'the connection to the bridge was lost' });
      state.pending.clear();
      updateControls();
      scheduleReconnect();
    };
    ws.onerror = () => { /* onclose follows */ };
  }

  function scheduleReconnect() {
    const delay = Math.min(10000, 500 * 2 ** Math.min(state.attempts, 5)) * (0.8 + 0.4 * Math.random());
    state.attempts += 1;
    const secs = Math.max(1, Math.round(delay / 1000));
    if (state.everConnected) {
      banner(`Lost the connection to the bridge; reconnecting in ${secs} s (attempt ${state.attempts}).`, 'error', true);
    } else {
      showNoBridge(`The bridge at ${location.host} does not answer; retrying in ${secs} s.`);
    }
    state.reconnectTimer = setTimeout(connect, delay);
  }

  function reconnectNow() {
    state.attempts = 0;
    clearTimeout(state.reconnectTimer);
    for (const [, p] of state.pending) p.reject({ code: 'disconnected', message: 'reconnecting' });
    state.pending.clear();
    if (state.ws) {
      const ws = state.ws;
      state.ws = null;
      state.connected = false;
      ws.close();
    }
    connect();
  }

  function showNoBridge(why) {
    ui.help.hidden = false;
    banner(why, 'error', !location.protocol.startsWith('file'));
    updateControls();
  }

  function banner(text, kind, retry) {
    ui.banner.replaceChildren(text);
    if (retry) {
      ui.banner.append(' ', h('button', { type: 'button', id: 'lab-retry', onclick: reconnectNow }, 'Retry now'));
    }
    ui.banner.className = `lab-banner lab-banner-${kind || 'ok'}`;
  }

  // Sends a request; `plan` (a LabPlan) goes in its wire form from Rust.
  function request(cmd, fields, plan) {
    return new Promise((resolve, reject) => {
      const ws = state.ws;
      if (!ws || ws.readyState !== WebSocket.OPEN) {
        reject({ code: 'disconnected', message: 'not connected to the bridge' });
        return;
      }
      const id = state.nextId++;
      state.pending.set(id, { resolve, reject });
      const head = JSON.stringify(Object.assign({ v: wasm_bindgen.protocol_version(), id, cmd }, fields));
      ws.send(plan ? `${head.slice(0, -1)},"plan":${plan.to_json(false)}}` : head);
    });
  }

  function onReply(msg) {
    if (msg.id === null || msg.id === undefined) {
      console.warn('bridge:', msg.error);
      return;
    }
    const p = state.pending.get(msg.id);
    if (!p) return;
    state.pending.delete(msg.id);
    if (msg.error) p.reject(msg.error); else p.resolve(msg.ok);
  }

  async function welcome(w) {
    state.connected = true;
    state.everConnected = true;
    state.attempts = 0;
    state.clientId = w.client_id;
    state.role = w.role;
    state.controller = w.controller;
    state.viewerToken = w.viewer_token || null;
    ui.help.hidden = true;
    ui.tokenForm.hidden = true;
    banner(`Connected to the bridge at ${location.host}.`, 'ok');
    if (w.active_scan) noteScan(w.active_scan);
    else state.active = null;
    updateControls();
    try {
      const [st, list] = await Promise.all([request('get_status', {}), request('list_scans', {})]);
      setStatus(st.status);
      state.scans = new Map(list.scans.map((s) => [s.scan_id, s]));
      for (const s of list.scans) noteScan(s, true);
      renderScans();
      // Resync what the plots show: refetch the shown scan from its first
      // missing point (events carry the rest; duplicates are dropped by seq).
      const target = !state.pinned && state.active ? state.active.scan_id : state.shown?.id;
      if (target) await show(target, state.pinned);
      else if (list.scans.length && !state.shown) await show(latestScan().scan_id, false);
    } catch (e) {
      if (e.code !== 'disconnected') say(ui.scanMsg, errorText(e), 'error');
    }
    planChanged();
  }

  function latestScan() {
    let best = null;
    for (const s of state.scans.values()) {
      if (!best || s.created_unix_ms > best.created_unix_ms) best = s;
    }
    return best;
  }

  // ---------------------------------------------------------------- events

  function onEvent(msg) {
    switch (msg.event) {
      case 'status':
        setStatus(msg.status);
        break;
      case 'control':
        state.controller = msg.controller;
        updateControls();
        break;
      case 'scan':
        noteScan(msg.scan);
        renderScans();
        if (state.active && state.active.scan_id === msg.scan.scan_id && !state.pinned &&
            (!state.shown || state.shown.id !== msg.scan.scan_id)) {
          show(msg.scan.scan_id, false);
        }
        break;
      case 'point': {
        livePosition(msg.point);
        const s = state.shown;
        if (s && s.id === msg.scan_id) tookPoints(s, true);
        else if (!state.pinned && (!s || s.id !== msg.scan_id)) show(msg.scan_id, false);
        break;
      }
      case 'progress': {
        state.progress = msg;
        const listed = state.scans.get(msg.scan_id);
        if (listed) {
          listed.done = msg.done;
          listed.total = msg.total;
          const cell = ui.scansBody.querySelector(`tr[data-scan-id="${CSS.escape(msg.scan_id)}"] .lab-num`);
          if (cell) cell.textContent = `${msg.done} / ${msg.total}`;
        }
        if (state.shown && state.shown.id === msg.scan_id) {
          state.shown.summary = Object.assign({}, state.shown.summary, { done: msg.done, total: msg.total });
        }
        renderScan();
        break;
      }
      case 'resync':
        // Events were dropped for this page: refetch what it misses.
        state.resyncs += 1;
        if (state.shown && state.shown.id === msg.scan_id) fill(state.shown);
        break;
      default:
        break;
    }
  }

  function noteScan(s, quiet) {
    state.scans.set(s.scan_id, s);
    if (s.state === 'running' || s.state === 'paused') state.active = s;
    else if (state.active && state.active.scan_id === s.scan_id) state.active = null;
    if (state.shown && state.shown.id === s.scan_id) {
      state.shown.summary = s;
      if (s.state !== 'running' && state.progress && state.progress.scan_id === s.scan_id) state.progress = null;
    }
    if (!quiet) {
      renderScan();
      updateControls();
    }
  }

  function setStatus(st) {
    state.status = st;
    const txt = (id, t) => { document.getElementById(id).textContent = t; };
    txt('lab-identity', st.identity || '—');
    txt('lab-st-incidence', `${fmtNum(st.theta_i_deg)}°, ${fmtNum(st.phi_i_deg)}°`);
    txt('lab-st-reflection', `${fmtNum(st.theta_r_deg)}°, ${fmtNum(st.phi_r_deg)}°`);
    txt('lab-st-lambda', `${fmtNum(st.wavelength_nm, 3)} nm`);
    txt('lab-st-analyzer', st.analyzer ? (st.analyzer === 'unpolarized' ? 'none' : st.analyzer) : '—');
    txt('lab-st-shutter', st.shutter_open ? 'open' : 'closed');
    txt('lab-st-reading', fmtReading(st.last_reading));
    for (const a of AXES) {
      document.getElementById(`lab-pos-${a.axis}`).textContent = `${fmtNum(st[a.field])}°`;
      const lim = (st.limits || []).find((l) => l.axis === a.axis);
      const limEl = document.getElementById(`lab-lim-${a.axis}`);
      const target = document.getElementById(`lab-target-${a.axis}`);
      if (lim) {
        limEl.textContent = `[${fmtNum(lim.min_deg)}°, ${fmtNum(lim.max_deg)}°]`;
        limEl.title = `soft limits of ${a.label}`;
        target.setAttribute('min', lim.min_deg);
        target.setAttribute('max', lim.max_deg);
      }
    }
    if (document.activeElement !== ui.lambdaIn && !ui.lambdaIn.value) ui.lambdaIn.value = st.wavelength_nm || '';
    ui.deviceError.hidden = !st.error;
    ui.deviceError.textContent = st.error ? `Device error: ${st.error}` : '';
  }

  // While a scan runs the bridge sends no status events (the scan holds the
  // instrument); each measured point says where the axes, λ and analyzer are.
  function livePosition(p) {
    if (!state.status) return;
    const st = Object.assign({}, state.status, {
      theta_i_deg: p.theta_i_deg,
      phi_i_deg: p.phi_i_deg,
      theta_r_deg: p.theta_r_deg,
      phi_r_deg: p.phi_r_deg,
      wavelength_nm: p.lambda_nm,
      analyzer: p.polarization,
      shutter_open: true,
      last_reading: p.signal,
    });
    setStatus(st);
  }

  // ---------------------------------------------------------- role/control

  function isController() {
    return state.connected && state.role === 'operator' && state.controller === state.clientId;
  }

  function updateControls() {
    const ctl = isController();
    const running = !!(state.active && state.active.state === 'running');
    for (const el of /** @type {NodeListOf<HTMLButtonElement>} */ (root.querySelectorAll('[data-needs]'))) {
      const need = el.dataset.needs;
      let on = false;
      if (need === 'control') on = ctl;
      else if (need === 'manual') on = ctl && !running;
      else if (need === 'operator') on = state.connected && state.role === 'operator' && !ctl;
      el.disabled = !on;
    }
    // Scan buttons by the state of the open or shown scan.
    const shown = state.shown?.summary;
    const open = state.active;
    ui.start.disabled = !ctl || !!open;
    ui.pause.disabled = !ctl || !(open && open.state === 'running');
    ui.resume.disabled = !ctl || !((open && open.state === 'paused') || (!open && shown && shown.resumable));
    ui.abort.disabled = !ctl || !open;
    // Any operator may stop the instrument, in control or not; a viewer may not.
    ui.estop.disabled = !(state.connected && state.role === 'operator');
    for (const b of ui.scansBody.querySelectorAll('button[data-resume]')) b.disabled = !ctl || !!open;

    let text;
    if (!state.connected) text = 'Not connected.';
    else if (state.role !== 'operator') text = 'Read-only viewer: you see the instrument and the scans live but cannot control the instrument.';
    else if (ctl) text = `You control the instrument (client ${state.clientId}).`;
    else if (state.controller === null || state.controller === undefined) text = 'View only: nobody controls the instrument. Take control to use it.';
    else text = `View only: client ${state.controller} controls the instrument. Take control to use it.`;
    ui.role.textContent = text;
    ui.viewerLink.disabled = !(state.connected && state.viewerToken);
    ui.viewerLink.dataset.link = state.viewerToken ? viewerLink() : '';
    ui.role.dataset.role = !state.connected ? 'none' : ctl ? 'controller' : 'viewer';
    root.dataset.role = ui.role.dataset.role;
  }

  async function takeControl() {
    say(ui.controlMsg, '');
    try {
      const r = await request('take_control', {});
      state.controller = r.controller;
      updateControls();
      outcome(ui.controlMsg, 'You took control.', 'ok');
    } catch (e) {
      outcome(ui.controlMsg, errorText(e), 'error');
    }
  }

  // The page's address with the bridge's read-only token: what a second
  // viewer opens. Never the operator token.
  function viewerLink() {
    const u = new URL(location.pathname, location.origin);
    u.searchParams.set('token', state.viewerToken);
    return u.href;
  }

  async function copyViewerLink() {
    const link = viewerLink();
    try {
      await navigator.clipboard.writeText(link);
      say(ui.viewerLinkMsg, 'Copied the viewer link.', 'ok');
    } catch {
      // No clipboard (not allowed here): show the link to copy by hand.
      say(ui.viewerLinkMsg, `Copy this link: ${link}`, 'ok');
    }
  }

  // The outcome messages by the controls. An error there is about the state
  // the instrument was in when its control was used: once another command
  // succeeds, that state is gone, and so is the message.
  function clearStale(except) {
    for (const el of root.querySelectorAll('.lab-msg.lab-msg-error[data-outcome]')) {
      if (el !== except) say(el, '');
    }
  }

  // Shows a command's outcome by its control; a success clears the stale
  // refusals elsewhere.
  function outcome(msg, text, kind) {
    say(msg, text, kind);
    if (msg) msg.dataset.outcome = '';
    if (kind === 'ok') clearStale(msg);
  }

  // A device command; its outcome is shown in `msg` next to the control.
  async function command(msg, cmd, fields, okText) {
    say(msg, '…', 'busy');
    try {
      const r = await request(cmd, fields);
      outcome(msg, okText ? okText(r) : 'done', 'ok');
      if (r.reply === 'reading' && state.status) {
        state.status.last_reading = r.value;
        setStatus(state.status);
      }
    } catch (e) {
      outcome(msg, errorText(e), 'error');
    }
  }

  // ------------------------------------------------------------------ plan

  function stepsText(s) {
    if (Array.isArray(s)) return s.join(', ');
    if (s && typeof s === 'object') return `${s.start}:${s.stop}:${s.step}`;
    return '';
  }

  function parseSteps(text, name) {
    const t = text.trim();
    if (!t) throw new Error(`${name}: enter a value, a list “a, b” or a range “start:stop:step”`);
    if (t.includes(':')) {
      const parts = t.split(':').map((x) => Number(x.trim()));
      if (parts.length !== 3 || parts.some((x) => !Number.isFinite(x))) throw new Error(`${name}: a range is start:stop:step, got “${t}”`);
      if (!(parts[2] > 0)) throw new Error(`${name}: the step must be > 0`);
      return { start: parts[0], stop: parts[1], step: parts[2] };
    }
    const vals = t.split(/[,;\s]+/).filter(Boolean).map(Number);
    if (vals.some((x) => !Number.isFinite(x))) throw new Error(`${name}: not a list of numbers: “${t}”`);
    return vals;
  }

  /** @param {string} id */
  function input(id) { return /** @type {HTMLInputElement} */ (document.getElementById(id)); }
  /** @param {string} id */
  function val(id) { return input(id).value; }
  /** @param {string} id @param {unknown} v */
  function setVal(id, v) { input(id).value = v == null ? '' : String(v); }

  // The form's inputs, by the keys of LabPlan.from_form / LabPlan.form.
  const FORM_INPUTS = {
    name: 'lab-plan-name', sample: 'lab-plan-sample', lambda: 'lab-plan-lambda',
    theta_i: 'lab-plan-theta-i', phi_i: 'lab-plan-phi-i', tr_min: 'lab-plan-tr-min',
    tr_max: 'lab-plan-tr-max', tr_fine: 'lab-plan-tr-fine', tr_half: 'lab-plan-tr-half',
    tr_coarse: 'lab-plan-tr-coarse', phi_r_arc: 'lab-plan-phi-r-arc', phi_r: 'lab-plan-phi-r',
    order: 'lab-plan-order', integration: 'lab-plan-integration',
    averages: 'lab-plan-averages', repeats: 'lab-plan-repeats',
  };

  // Shows a LabPlan in the form.
  function fillForm(plan) {
    const f = plan.form();
    for (const [key, id] of Object.entries(FORM_INPUTS)) setVal(id, f[key]);
    for (const p of Object.keys(ui.pol)) ui.pol[p].checked = f.polarizations.includes(p);
    showPhiR();
  }

  // The φr offsets matter out of plane only; on the cross-plane arc θr is θi and on the
  // great circle θi and the arc angle give θr, so the θr grid's fields are not used either.
  function showPhiR() {
    const arc = ui.phiRArc.value;
    input('lab-plan-phi-r').disabled = arc === 'in_plane';
    input('lab-plan-phi-r').title = arc === 'great_circle'
      ? 'Arc angles α from the specular direction along the great circle ⟂ the plane of incidence, each in (−90, 90)'
      : '';
    // The help under the field says what the offsets are on this arc.
    const help = input('lab-plan-phi-r').parentElement.querySelector('small');
    if (help) {
      help.textContent = arc === 'great_circle'
        ? 'arc angles α from specular, each in (−90, 90): list or start:stop:step'
        : PHI_R_HELP;
    }
    const unused = {
      cross_plane: 'Not used on the cross-plane arc (θr = θi), still checked',
      great_circle: 'Not used on the great circle (θr = acos(cos α cos θi)), still checked',
    }[arc] || '';
    for (const id of ['lab-plan-tr-min', 'lab-plan-tr-max', 'lab-plan-tr-fine', 'lab-plan-tr-half', 'lab-plan-tr-coarse']) {
      input(id).title = unused;
    }
  }

  // The form as a LabPlan; throws an Error naming the wrong field.
  function readForm() {
    const f = { polarizations: Object.keys(ui.pol).filter((p) => ui.pol[p].checked) };
    for (const [key, id] of Object.entries(FORM_INPUTS)) f[key] = val(id);
    return wasm_bindgen.LabPlan.from_form(f);
  }

  function applyPreset(name) {
    if (!wasm) return;
    if (name === 'custom') return;
    fillForm(wasm_bindgen.LabPlan.preset(name, val('lab-plan-sample').trim() || '4#'));
    ui.preset.value = name;
    planChanged();
  }

  let estimateTimer = 0;
  let estimateSeq = 0;
  function planChanged() {
    clearTimeout(estimateTimer);
    if (!wasm) return;
    let plan;
    try {
      plan = readForm();
    } catch (e) {
      ui.estimate.textContent = '';
      say(ui.planMsg, e.message, 'error');
      return;
    }
    say(ui.planMsg, '');
    const n = plan.count();
    ui.estimate.dataset.points = String(n);
    ui.estimate.textContent = `${n.toLocaleString('en')} points${state.connected ? ' · estimating the duration…' : ''}`;
    if (!state.connected) return;
    const mine = ++estimateSeq;
    estimateTimer = setTimeout(async () => {
      try {
        const r = await request('estimate_scan', {}, plan);
        if (mine !== estimateSeq) return;
        ui.estimate.dataset.points = String(r.points);
        ui.estimate.dataset.durationS = String(r.duration_s);
        const c = r.calibration;
        ui.estimate.dataset.basis = c ? 'last_scan' : 'profile';
        const basis = c
          ? `from the last scan’s ${fmtNum(c.s_per_point, c.s_per_point < 0.1 ? 3 : 2)} s per point`
          : 'from the profile’s timing';
        ui.estimate.title = c
          ? `The instrument profile’s speeds and settling, plus ${fmtNum(c.overhead_s * 1000, 1)} ms per point that scan ${c.scan_id} measured beyond them (over ${c.points} points).`
          : 'The instrument profile’s speeds and settling, the plan’s integration time, and the cost of storing each point; after a scan, also what it measured.';
        ui.estimate.textContent = `${r.points.toLocaleString('en')} points · about ${fmtDuration(r.duration_s)} (${basis})`;
      } catch (e) {
        if (mine !== estimateSeq) return;
        ui.estimate.textContent = `${n.toLocaleString('en')} points`;
        say(ui.planMsg, errorText(e), 'error');
      }
    }, 250);
  }

  function savePlan() {
    let plan;
    try { plan = readForm(); } catch (e) { say(ui.planMsg, e.message, 'error'); return; }
    const blob = new Blob([plan.to_json(true) + '\n'], { type: 'application/json' });
    const a = h('a', { href: URL.createObjectURL(blob), download: `${(plan.name || 'plan').replace(/[^\w.-]+/g, '_')}.json` });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    say(ui.planMsg, 'Plan saved.', 'ok');
  }

  async function loadPlanFile(e) {
    const file = e.target.files && e.target.files[0];
    e.target.value = '';
    if (!file) return;
    try {
      fillForm(wasm_bindgen.LabPlan.from_json(await file.text()));
      ui.preset.value = 'custom';
      planChanged();
      say(ui.planMsg, `Loaded ${file.name}.`, 'ok');
    } catch (err) {
      say(ui.planMsg, `${file.name}: ${err.message}`, 'error');
    }
  }

  // ----------------------------------------------------------------- scans

  async function startScan() {
    let plan;
    try { plan = readForm(); } catch (e) { say(ui.scanMsg, e.message, 'error'); return; }
    say(ui.scanMsg, 'Starting…', 'busy');
    try {
      const r = await request('start_scan', {}, plan);
      outcome(ui.scanMsg, `Scan ${r.scan_id} started.`, 'ok');
      state.pinned = false;
      await show(r.scan_id, false);
    } catch (e) {
      outcome(ui.scanMsg, errorText(e), 'error');
    }
  }

  async function scanCommand(cmd, fields) {
    // A resume after a device fault first reopens the instrument's ports,
    // which takes as long as the instrument needs to answer (or to time out).
    say(ui.scanMsg, {
      pause_scan: 'Pausing: stopping the point in progress…',
      abort_scan: 'Aborting…',
      resume_scan: 'Resuming: reconnecting to the instrument…',
    }[cmd] || '…', 'busy');
    try {
      const r = await request(cmd, fields);
      outcome(ui.scanMsg, {
        pause_scan: 'Paused: the interrupted point is measured again on resume.',
        abort_scan: 'Aborted.',
        resume_scan: 'Resumed.',
      }[cmd] || 'done', 'ok');
      if (r.reply === 'scan_started') {
        state.pinned = false;
        await show(r.scan_id, false);
      }
    } catch (e) {
      outcome(ui.scanMsg, errorText(e), 'error');
    }
  }

  function resumeShown() {
    const open = state.active;
    if (open && open.state === 'paused') scanCommand('resume_scan', { scan_id: open.scan_id });
    else if (state.shown) scanCommand('resume_scan', { scan_id: state.shown.id });
  }

  // The emergency stop: no confirmation, nothing between the click and the command.
  async function emergencyStop() {
    if (ui.estop.disabled) return;
    say(ui.estopMsg, 'Stopping…', 'busy');
    try {
      await request('emergency_stop', {});
      // Where the axes came to rest (the bridge asks the devices when no scan runs).
      const st = await request('get_status', {});
      setStatus(st.status);
      outcome(ui.estopMsg, 'Stopped: every device was sent its stop and the shutter closed.', 'ok');
    } catch (e) {
      outcome(ui.estopMsg, errorText(e), 'error');
    }
  }

  function abortScan() {
    if (!window.confirm('Abort the scan? The points measured so far are kept.')) return;
    scanCommand('abort_scan', {});
  }

  // Shows a scan in the plots: its summary and plan, and all its points.
  async function show(id, pinned) {
    state.pinned = pinned;
    let s = state.shown;
    if (!s || s.id !== id) {
      const old = state.shown;
      s = { id, summary: state.scans.get(id) || null, plan: null, follower: new wasm_bindgen.ScanFollower(id), have: 0, contig: 0, filling: false, again: false };
      if (s.summary) s.follower.set_sample(s.summary.sample);
      state.shown = s;
      // Nothing uses a follower once its scan is no longer shown.
      if (old && old.follower) { old.follower.free(); old.follower = null; }
      resetChartOptions();
      renderScan();
      scheduleDraw();
    }
    if (!state.connected) return;
    try {
      const r = await request('get_scan', { scan_id: id });
      if (state.shown !== s) return;
      s.summary = r.scan;
      s.plan = r.plan;
      s.follower.set_sample(r.scan.sample);
      state.scans.set(id, r.scan);
      renderScan();
      renderScans();
      updateControls();
    } catch (e) {
      if (e.code !== 'disconnected') say(ui.scanMsg, errorText(e), 'error');
      return;
    }
    await fill(s);
  }

  // Fetches every stored point of `s` from its first missing one, paging on
  // next_seq while `more`. One fill at a time per scan; a request made while
  // one runs makes it go round again.
  async function fill(s) {
    if (s.filling) { s.again = true; return; }
    s.filling = true;
    try {
      let rounds = 0;
      do {
        s.again = false;
        let seq = s.contig;
        for (;;) {
          const r = await request('get_points', { scan_id: s.id, from_seq: seq, limit: 5000 });
          if (state.shown !== s) return;
          tookPoints(s, false); // the follower took them from the reply's frame
          seq = r.next_seq;
          if (!r.more) break;
        }
        rounds += 1;
        // A point event past a hole (a dropped event) asks for another round.
      } while ((s.again || (state.shown === s && s.follower.has_gap())) && rounds < 5 && state.shown === s);
      renderScan();
      scheduleDraw();
      refreshRun(s);
    } catch (e) {
      // Lost the connection: the reconnect fills from s.contig again.
      if (e.code !== 'disconnected') say(ui.scanMsg, errorText(e), 'error');
    } finally {
      s.filling = false;
    }
  }

  // After the follower took points: what the page shows of it; a hole
  // before a live point (a lost event) starts a fill.
  function tookPoints(s, live) {
    s.have = s.follower.have();
    s.contig = s.follower.contig();
    if (live && s.follower.has_gap()) fill(s);
    if (live) { renderScan(); scheduleDraw(); refreshRun(s); }
  }

  // The run's reduction (references, Ω_r, the profile's uncertainty) comes with get_scan;
  // a reply from before a λ's references were measured lacks them, which the follower
  // says (wants_reduction): ask again, at most once a second. The follower takes the
  // reply from its frame.
  function refreshRun(s) {
    if (!state.connected || state.shown !== s || !s.follower || s.runAsking || !s.follower.wants_reduction()) return;
    const wait = 1000 - (performance.now() - (s.runAsked || 0));
    if (wait > 0) {
      if (!s.runTimer) s.runTimer = setTimeout(() => { s.runTimer = 0; refreshRun(s); }, wait);
      return;
    }
    s.runAsked = performance.now();
    s.runAsking = true;
    request('get_scan', { scan_id: s.id }).then(scheduleDraw, () => {}).finally(() => {
      s.runAsking = false;
      refreshRun(s);
    });
  }

  // ------------------------------------------------------------- rendering

  function renderScan() {
    const s = state.shown;
    if (!s) {
      ui.scanTitle.textContent = 'No scan yet. Fill in a plan and start one.';
      ui.scanState.textContent = '';
      ui.scanFault.hidden = true;
      ui.progress.value = 0;
      ui.progressText.textContent = '';
      updateControls();
      return;
    }
    const sum = s.summary || {};
    ui.scanTitle.textContent = `${sum.name || 'scan'} — ${sum.sample || ''} (${s.id})`;
    const st = sum.state || 'unknown';
    ui.scanState.dataset.state = st;
    // A reason that is not a person's pause or abort is a problem the bridge
    // met (a device fault, a failed resume, a disk error): it goes by the
    // scan's buttons, as an alert.
    const byClient = sum.stopped_by_client != null;
    const problem = sum.reason && !byClient && st !== 'finished' && st !== 'running' ? sum.reason : '';
    ui.scanState.textContent = `State: ${st}${sum.reason && !problem ? ` — ${sum.reason}` : ''}`;
    ui.scanState.className = 'lab-scan-state';
    if (problem && problem !== s.problem && /lab-msg-ok/.test(ui.scanMsg.className)) {
      say(ui.scanMsg, ''); // "Scan … started." is no longer the news
    }
    s.problem = problem;
    ui.scanFault.hidden = !problem;
    ui.scanFault.textContent = problem ? `Scan ${st}: ${problem}` : '';
    const total = sum.total || (state.progress && state.progress.scan_id === s.id ? state.progress.total : 0) || 0;
    const done = Math.max(s.have, sum.done || 0);
    ui.progress.max = Math.max(1, total);
    ui.progress.value = Math.min(done, total || 1);
    let eta = '';
    if (st === 'running' && state.progress && state.progress.scan_id === s.id) eta = ` · ETA ${fmtDuration(state.progress.eta_s)}`;
    ui.progressText.textContent = `${done.toLocaleString('en')} / ${total.toLocaleString('en')} points${eta}`;
    ui.progressText.dataset.done = String(done);
    ui.progressText.dataset.total = String(total);
    ui.progressText.dataset.have = String(s.have);
    updateControls();
  }

  function renderScans() {
    const list = [...state.scans.values()].sort((a, b) => b.created_unix_ms - a.created_unix_ms);
    const t = encodeURIComponent(currentToken());
    const rows = list.map((s) => {
      const base = `scans/${encodeURIComponent(s.scan_id)}/export`;
      const q = t ? `?token=${t}` : '';
      const resumable = s.resumable; // the bridge's rule (ScanSummary::resumable)
      return h('tr', { dataset: { scanId: s.scan_id, state: s.state }, class: state.shown && state.shown.id === s.scan_id ? 'lab-current' : '' },
        h('td', {}, fmtDate(s.created_unix_ms)),
        h('td', {}, s.name || s.scan_id),
        h('td', {}, s.sample),
        h('td', { class: `lab-state lab-state-${s.state}`, title: s.reason || '' }, s.state, s.reason ? h('small', {}, ` — ${s.reason}`) : null,
          // What the bridge found damaged on disk and did about it (kept as a record).
          s.damage ? h('p', { class: 'lab-damage', role: 'note' }, `⚠ ${s.damage}`) : null),
        h('td', { class: 'lab-num' }, `${s.done} / ${s.total}`),
        h('td', { class: 'lab-actions' },
          h('button', { type: 'button', 'data-show': s.scan_id, onclick: () => show(s.scan_id, true) }, 'Show'),
          resumable ? h('button', { type: 'button', 'data-resume': s.scan_id, onclick: () => scanCommand('resume_scan', { scan_id: s.scan_id }) }, 'Resume') : null,
          h('a', { href: `${base}.csv${q}`, download: `${s.scan_id}.csv` }, 'CSV'),
          h('a', { href: `${base}.json${q}`, download: `${s.scan_id}.json` }, 'JSON'),
          h('button', { type: 'button', 'data-open': s.scan_id, onclick: () => openInExplorer(s) }, 'Open in explorer')));
    });
    if (!rows.length) rows.push(h('tr', {}, h('td', { colspan: 6, class: 'lab-empty' }, 'No scans stored on this bridge yet.')));
    ui.scansBody.replaceChildren(...rows);
    updateControls();
  }

  // The response the scan was measured through (its run's [response], from get_scan), put
  // in the fit panel so that a fit of the scan models what was measured; a point detector
  // (or no bridge to ask) leaves the panel's fields empty: the point model.
  async function scanResponse(id) {
    let response = null;
    if (state.connected) {
      try {
        response = (await request('get_scan', { scan_id: id })).response || null;
      } catch (e) {
        response = null;
      }
    }
    const omega = /** @type {HTMLInputElement | null} */ (document.getElementById('response-omega'));
    const beam = /** @type {HTMLInputElement | null} */ (document.getElementById('response-divergence'));
    if (omega && beam) {
      omega.value = response ? String(response.omega_r_sr) : '';
      beam.value = response ? String(response.beam_divergence_deg) : '';
    }
    return response;
  }

  async function openInExplorer(s) {
    const sp = window.specula;
    if (!sp || typeof sp.openFile !== 'function') {
      say(ui.scansMsg, 'The explorer is not available in this page (it failed to start); download the CSV and open it there.', 'error');
      return;
    }
    say(ui.scansMsg, `Fetching ${s.scan_id}…`, 'busy');
    try {
      const t = currentToken();
      const res = await fetch(`scans/${encodeURIComponent(s.scan_id)}/export.csv`, {
        headers: t ? { Authorization: `Bearer ${t}` } : {},
        cache: 'no-store',
      });
      if (!res.ok) throw new Error(`export: HTTP ${res.status}: ${(await res.text()).trim()}`);
      const bytes = new Uint8Array(await res.arrayBuffer());
      await sp.openFile(`${s.scan_id}.csv`, bytes);
      const response = await scanResponse(s.scan_id);
      say(ui.scansMsg, response
        ? `Opened ${s.scan_id} in the explorer; its fits model the instrument's response (Ω_r ${response.omega_r_sr} sr, beam ${response.beam_divergence_deg}°).`
        : `Opened ${s.scan_id} in the explorer.`, 'ok');
    } catch (e) {
      say(ui.scansMsg, `Open in explorer: ${errorText(e)}`, 'error');
    }
  }

  // ----------------------------------------------------------------- chart

  function resetChartOptions() {
    ui.chartLambda.replaceChildren(h('option', { value: '' }, 'latest'));
    ui.chartThetaI.replaceChildren(h('option', { value: '' }, 'latest'));
  }

  function syncOptions(select, values, unit) {
    const have = new Set([...select.options].map((o) => o.value));
    const sorted = [...values].sort((a, b) => a - b);
    let added = false;
    for (const v of sorted) {
      if (!have.has(String(v))) { added = true; break; }
    }
    if (!added) return;
    const cur = select.value;
    select.replaceChildren(h('option', { value: '' }, 'latest'), ...sorted.map((v) => h('option', { value: String(v) }, `${v} ${unit}`)));
    select.value = cur;
  }

  function setView(v) {
    state.view = v;
    ui.viewCurves.setAttribute('aria-selected', String(v === 'curves'));
    ui.viewMap.setAttribute('aria-selected', String(v === 'map'));
    ui.viewHemi.setAttribute('aria-selected', String(v === 'hemisphere'));
    scheduleDraw();
  }

  let wasm = null; // {ex, handle}
  let wasmFailed = '';
  let wasmStarting = null;
  function startWasm() {
    if (wasmStarting) return wasmStarting;
    wasmStarting = (async () => {
      // The explorer's promise when it is there; else initialise the module
      // ourselves (the explorer may have failed to start).
      // wasm_bindgen() returns the pending initialisation when the explorer
      // started one, so falling back to it after a while is safe.
      // (`let wasm_bindgen` in a classic script: a global binding, not a
      // property of window.)
      if (typeof wasm_bindgen !== 'function') throw new Error('the wasm module (web/pkg) is missing');
      const own = new Promise((r) => setTimeout(r, 3000)).then(() => wasm_bindgen());
      const sp = window.specula;
      await (sp && sp.ready ? Promise.race([sp.ready, own]) : wasm_bindgen());
      wasm = { ex: new wasm_bindgen.Explorer(), handle: null };
      // The plan form starts from the quick preset once the module is up.
      if (!val('lab-plan-sample')) applyPreset('quick');
    })().catch((e) => {
      wasmFailed = String(e && e.message ? e.message : e);
      scheduleDraw();
    });
    return wasmStarting;
  }

  let drawTimer = 0;
  let lastDraw = 0;
  function scheduleDraw() {
    if (drawTimer) return;
    const wait = Math.max(0, REDRAW_MS - (performance.now() - lastDraw));
    drawTimer = setTimeout(() => {
      drawTimer = 0;
      lastDraw = performance.now();
      draw();
    }, wait);
  }

  function pick(select, values, latest) {
    const v = select.value;
    if (v !== '' && values.has(Number(v))) return Number(v);
    return latest;
  }

  // A point's budget in `el`: which point, f ± U, then each component and its share of
  // u_c² (or "not characterised").
  function budgetPanel(el, b, lead) {
    const items = [];
    for (let i = 0; i < b.len; i++) {
      const line = b.line(i);
      if (!line) continue;
      items.push(h('li', { class: line.characterised ? 'lab-u' : 'lab-nc', dataset: { name: line.name, share: String(line.share) } }, line.text()));
      line.free();
    }
    el.replaceChildren(h('p', {}, `${lead} ${b.what}: ${b.summary()}`), h('ul', {}, ...items));
    el.dataset.expanded = String(b.expanded);
  }

  // The newest point's f ± U in the scan card, and the budget panel (the point under the
  // pointer, else the newest one).
  let pointerBudget = false;
  function renderLatest(s) {
    let b;
    try {
      b = s.follower.latest_budget();
    } catch (e) {
      ui.latest.textContent = `Latest point: ${e && e.message ? e.message : e}`;
      return;
    }
    if (!b) { ui.latest.textContent = ''; return; }
    ui.latest.textContent = `Latest point (${b.what}): ${b.summary()}${s.follower.has_reduction() ? '' : ' — repeats only, until the run’s reduction arrives'}`;
    ui.latest.dataset.expanded = String(b.expanded);
    ui.latest.dataset.brdf = String(b.brdf);
    if (!pointerBudget) budgetPanel(ui.budget, b, 'Newest point,');
    b.free();
  }

  function pointerMoved(e) {
    const s = state.shown;
    if (!wasm || !s || !s.follower) return;
    const r = ui.canvas.getBoundingClientRect();
    let b;
    try {
      b = s.follower.budget_under(wasm.ex, e.clientX - r.left, e.clientY - r.top);
    } catch (err) {
      return;
    }
    pointerBudget = Boolean(b);
    if (b) {
      budgetPanel(ui.budget, b, 'Under the pointer,');
      b.free();
    } else renderLatest(s);
  }

  function draw() {
    const s = state.shown;
    if (root.hidden || !s) {
      if (!s) ui.chartCaption.textContent = 'Points appear here as they are measured.';
      return;
    }
    const lambdas = new Set(s.follower.lambdas_nm());
    const thetaIs = new Set(s.follower.theta_is_deg());
    syncOptions(ui.chartLambda, lambdas, 'nm');
    syncOptions(ui.chartThetaI, thetaIs, '°');
    if (!s.have) {
      ui.chartCaption.textContent = 'No points yet: the plot fills as they are measured.';
      ui.canvas.dataset.points = '0';
      return;
    }
    if (wasmFailed) {
      ui.chartCaption.textContent = `${s.have} points; the charts are unavailable: ${wasmFailed}`;
      return;
    }
    if (!wasm) {
      ui.chartCaption.textContent = `${s.have} points; loading the charts…`;
      startWasm().then(scheduleDraw);
      return;
    }
    renderLatest(s);
    const lambda = pick(ui.chartLambda, lambdas, s.follower.last_lambda_nm());
    const thetaI = pick(ui.chartThetaI, thetaIs, s.follower.last_theta_i_deg());
    const kind = state.view;
    try {
      // What the export has at this θi (and λ): repeats averaged (lab.rs).
      let handle;
      try {
        handle = wasm.ex.open_scan(s.follower, thetaI, kind === 'map' ? undefined : lambda);
      } catch (e) {
        ui.chartCaption.textContent = `${s.have} points; ${e && e.message ? e.message : e}.`;
        return;
      }
      if (wasm.handle !== null) wasm.ex.close(wasm.handle);
      wasm.handle = handle;
      const pol = ui.chartPol.value;
      const dark = window.matchMedia && window.matchMedia('(prefers-color-scheme: dark)').matches;
      const trMin = s.plan && s.plan.theta_r ? s.plan.theta_r.min_deg : -90;
      if (kind === 'hemisphere') {
        const d = wasm.ex.draw_scan_hemisphere(ui.canvas, handle, pol, lambda, thetaI, dark);
        ui.canvas.dataset.points = String(d.cells - d.missing);
        ui.canvas.dataset.marks = String(d.marks);
        ui.canvas.dataset.draws = String(Number(ui.canvas.dataset.draws || 0) + 1);
        ui.chartCaption.textContent = `${d.marks} measured directions marked; ${d.cells - d.missing} of ${d.cells} cells with a value from ${s.have} points: the hemisphere (θr radius, φr angle) at θi = ${d.theta_i_deg}°, λ = ${d.lambda_nm} nm.`;
        d.free();
        return;
      }
      const drawn = JSON.parse(wasm.ex.draw(ui.canvas, JSON.stringify({
        kind, dataset: handle, samples: [], pols: kind === 'map' && pol ? [pol] : [],
        lambda_nm: lambda, theta_i_deg: thetaI, theta_r_min_deg: Math.max(-90, Math.min(0, trMin)), dark,
      })));
      ui.canvas.dataset.points = String(drawn.points);
      ui.canvas.dataset.draws = String(Number(ui.canvas.dataset.draws || 0) + 1);
      ui.chartCaption.textContent = kind === 'curves'
        ? `${drawn.points} of ${s.have} points drawn: log BRDF vs θr at θi = ${drawn.theta_i_deg}°, λ = ${drawn.lambda_nm} nm (s solid, p dashed).`
        : `${drawn.points} cells of ${s.have} points: θr × λ at θi = ${drawn.theta_i_deg}°.`;
    } catch (e) {
      ui.chartCaption.textContent = `${s.have} points; the chart failed: ${e && e.message ? e.message : e}`;
    }
  }

  // ------------------------------------------------------------------ init

  // The tabs are the explorer's (app.js), which wires them once its wasm
  // module is up. Until then, or when it failed, a click on a tab that
  // nobody handled switches the sections here, so the Lab view stays usable.
  function tabFallback() {
    const tabs = [...document.querySelectorAll('[role=tab][aria-controls]')]
      .filter((t) => t.closest('header'));
    for (const tab of tabs) {
      tab.addEventListener('click', () => {
        setTimeout(() => {
          const target = document.getElementById(tab.getAttribute('aria-controls'));
          if (!target || !target.hidden || document.body.dataset.ready === 'true') return;
          for (const t of tabs) {
            const mine = t === tab;
            t.setAttribute('aria-selected', String(mine));
            const sec = document.getElementById(t.getAttribute('aria-controls'));
            if (sec) sec.hidden = !mine;
          }
        }, 0);
      });
    }
  }

  function init() {
    build();
    adoptUrlToken();

    renderScan();
    renderScans();
    updateControls();
    // Redraw when the Lab tab is shown (a hidden canvas has no size), on
    // resize and on a colour-scheme change.
    // Connect when the Lab view is first shown: a page used only as the
    // explorer does not say hello (and so never takes control).
    let started = false;
    const shown = () => {
      if (root.hidden) return;
      if (!started) { started = true; connect(); }
      scheduleDraw();
    };
    new MutationObserver(shown).observe(root, { attributes: true, attributeFilter: ['hidden'] });
    if (window.ResizeObserver) new ResizeObserver(() => scheduleDraw()).observe(ui.canvas);
    ui.canvas.addEventListener('mousemove', pointerMoved);
    // Esc on the Lab tab is the emergency stop (the button's `aria-keyshortcuts`).
    document.addEventListener('keydown', (e) => {
      if (e.key === 'Escape' && !root.hidden && !e.repeat) emergencyStop();
    });
    ui.canvas.addEventListener('mouseleave', () => { pointerBudget = false; if (state.shown) renderLatest(state.shown); });
    if (window.matchMedia) {
      const mq = window.matchMedia('(prefers-color-scheme: dark)');
      if (mq.addEventListener) mq.addEventListener('change', scheduleDraw);
    }
    // The tab's own switching is app.js's; open the Lab tab directly with #lab.
    window.speculaLab = {
      // For tests and the console: what the page holds.
      snapshot: () => ({
        connected: state.connected,
        clientId: state.clientId,
        role: state.role,
        controller: state.controller,
        resyncs: state.resyncs,
        shown: state.shown && {
          id: state.shown.id,
          state: state.shown.summary && state.shown.summary.state,
          have: state.shown.have,
          contig: state.shown.contig,
          total: state.shown.summary && state.shown.summary.total,
          seqs: state.shown.follower ? [...state.shown.follower.seqs()] : [],
          // The run's reduction is held for every point (σ and σ_run as the export's).
          reduced: state.shown.follower ? state.shown.follower.has_reduction() && !state.shown.follower.wants_reduction() : false,
          // By seq: brdf[seq].
          brdf: (() => {
            const f = state.shown.follower;
            const out = [];
            if (f) {
              const vals = f.brdf_values();
              f.seqs().forEach((q, i) => { out[q] = vals[i]; });
            }
            return out;
          })(),
        },
      }),
      reconnect: reconnectNow,
      // The live chart's rows at θi (and λ) in the export's CSV form.
      chartRows: (thetaI, lambda) => state.shown.follower.chart_rows_csv(thetaI, lambda),
      // The live chart's hover targets: [{x, y, text}] in CSS pixels of its canvas.
      hoverTargets: () => (wasm ? JSON.parse(wasm.ex.hover_targets()) : []),
    };
    tabFallback();
    banner('Not connected yet.', 'busy');
    shown();
  }

  if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', init);
  else init();
})();
