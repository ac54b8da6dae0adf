// The page's only script: loads the wasm module and hands it the canvas.
// Everything computed is Rust (web/src); this file only wires the page.
import init, { draw_demo_chart } from './pkg/specula_web.js';

const canvas = document.getElementById('chart-brdf');
const status = document.getElementById('status');

function draw() {
  const t0 = performance.now();
  draw_demo_chart(canvas);
  return performance.now() - t0;
}

try {
  await init();
  const ms = draw();
  status.textContent = `The paper's Fig. 1 on the demo dataset (s solid, p dashed), generated and drawn in wasm in ${ms.toFixed(0)} ms.`;
  document.body.dataset.ready = 'true';
  let pending = 0;
  new ResizeObserver(() => {
    cancelAnimationFrame(pending);
    pending = requestAnimationFrame(draw);
  }).observe(canvas);
} catch (error) {
  status.textContent = `The explorer failed to start: ${error}`;
  document.body.dataset.ready = 'error';
  throw error;
}
