// The explorer's worker: one wasm instance that parses files, generates the demo dataset
// and fits batches of curves, so the page never blocks. Everything computed is Rust
// (web/src/work.rs); this file only passes messages.
//
// In: {type: 'init', module: WebAssembly.Module | undefined, wasm: ArrayBuffer | undefined,
//      url: string | undefined} (the page's compiled module when it has one), then
//     {id, op: 'parse', name, bytes, options} | {id, op: 'demo'} | {id, op: 'fit', curves, request}
//     | {id, op: 'parse-parts', name, bytes, options}: as 'parse' (bytes: an ArrayBuffer, a
//       Uint8Array or a Blob — a file the page hands over unread — which is read here), the result
//       {dataset, grid}: a MERL file's grid values (Float64Array buffer) beside its curves, or null
//     | {id, op: 'csv-first', name, bytes, end, options}: a CSV the page reads in parallel,
//       the whole file (bytes transferred, or its Blob), of which this worker reads the first `end` bytes
//       (web/src/work.rs csv_first_part) and keeps them for 'csv-join'; the result null,
//       or, if the file is not to be read in parts, the whole file parsed here as by
//       'parse-parts'
//     | {id, op: 'csv-part', name, head, bytes, options, last}: a later part read on its
//       own (csv_part; head and bytes as bytes or Blobs); the result the part's bytes (an
//       ArrayBuffer, transferred)
//     | {id, op: 'csv-join', parts}: the later parts' bytes, in file order, joined to the
//       first (CsvFirst.add, finish); the result as 'parse-parts' gives it (the whole file
//       parsed here if a part needs the streaming reader)
//     | {id, op: 'material-fit', points, request}: a material fit (JSON MaterialPoints and
//       fit request; the result the MaterialFit's JSON, web/src/work.rs material_fit)
//     | {id, op: 'material-fit-merl', values, channel, name, request}: a material fit of every
//       valid cell of a MERL grid's channel (values: the grid, a Float64Array buffer,
//       transferred; work.rs material_fit_merl)
//     | {id, op: 'model-bsdf', params, lambda_nm, pol}
//     | {id, op: 'export-begin', format} then {id, op: 'export-piece', bytes}… then
//       {id, op: 'export-end', type}: a dataset export, the page handing the rows piece by
//       piece (web/src/export.rs); the result of 'export-end' is the file as a Blob.
// Out: {type: 'ready'} | {type: 'failed', error}, then {type: 'progress', id, done, total}…
//      and {id, ok: true, result} | {id, ok: false, error}.
// Dataset results are transferred (an ArrayBuffer), not copied.
// @ts-check
/// <reference lib="webworker" />
/* global wasm_bindgen, importScripts */
'use strict';

if (typeof wasm_bindgen === 'undefined') {
  importScripts('pkg/specula_web.js');
}

let ready = null;
// The dataset export in progress: the writer and the file's pieces so far.
let exporting = null;
// The first part of a CSV read in parallel, until the later parts join it.
let csvFirst = null;

// A message's bytes as a Uint8Array: an ArrayBuffer viewed, a Uint8Array as it is, a Blob
// (a file the page hands over unread, or a slice of one) read here.
async function bytesOf(b) {
  if (b instanceof Blob) return new Uint8Array(await b.arrayBuffer());
  return b instanceof Uint8Array ? b : new Uint8Array(b);
}

// A file parsed whole: {dataset, grid} (web/src/work.rs parse_file_parts), transferred.
async function parseParts(msg) {
  const progress = (done, total) => self.postMessage({ type: 'progress', id: msg.id, done, total });
  const out = wasm_bindgen.parse_file_parts(msg.name, await bytesOf(msg.bytes), msg.options || '{}', progress);
  const dataset = out.take_dataset();
  const grid = out.take_grid();
  out.free();
  const transfer = grid ? [dataset.buffer, grid.buffer] : [dataset.buffer];
  return { value: { dataset: dataset.buffer, grid: grid ? grid.buffer : null }, transfer };
}

// The first part of a CSV read in parts ('csv-first'): kept for 'csv-join' (the result
// null), or the file parsed whole.
async function csvFirstPart(msg) {
  const whole = msg.bytes;
  const size = whole instanceof Blob ? whole.size : whole.byteLength;
  const part = whole instanceof Blob ? await bytesOf(whole.slice(0, msg.end)) : (await bytesOf(whole)).subarray(0, msg.end);
  // The bar follows the first part, which the others keep pace with.
  const scale = size / Math.max(msg.end, 1);
  const progress = (done) => self.postMessage({ type: 'progress', id: msg.id, done: done * scale, total: size });
  const first = wasm_bindgen.csv_first_part(msg.name, part, msg.options || '{}', false, progress);
  if (!first) return parseParts(msg);
  csvFirst = { first, msg };
  return { value: null, transfer: [] };
}

// The later parts joined to the first ('csv-join'), or the file parsed whole if one of
// them needs the streaming reader.
function csvJoin(msg) {
  const { first, msg: whole } = csvFirst;
  csvFirst = null;
  let out;
  try {
    for (const part of msg.parts) first.add(new Uint8Array(part));
    out = first.finish();
  } finally {
    first.free();
  }
  if (!out) return parseParts({ ...whole, id: msg.id });
  return { value: { dataset: out.buffer, grid: null }, transfer: [out.buffer] };
}

function run(msg) {
  switch (msg.op) {
    case 'parse': {
      const progress = (done, total) => self.postMessage({ type: 'progress', id: msg.id, done, total });
      const out = wasm_bindgen.parse_file_with_progress(msg.name, new Uint8Array(msg.bytes), msg.options || '{}', progress);
      return { value: out.buffer, transfer: [out.buffer] };
    }
    case 'parse-parts':
      return parseParts(msg);
    case 'csv-first':
      return csvFirstPart(msg);
    case 'csv-part':
      return (async () => {
        const out = wasm_bindgen.csv_part(msg.name, await bytesOf(msg.head), await bytesOf(msg.bytes), msg.options || '{}', msg.last);
        return { value: out.buffer, transfer: [out.buffer] };
      })();
    case 'csv-join':
      return csvJoin(msg);
    case 'material-fit':
      return { value: wasm_bindgen.material_fit(msg.points, msg.request), transfer: [] };
    case 'material-fit-merl':
      return { value: wasm_bindgen.material_fit_merl(new Float64Array(msg.values), msg.channel, msg.name, msg.request), transfer: [] };
    case 'demo': {
      const out = wasm_bindgen.generate_demo();
      return { value: out.buffer, transfer: [out.buffer] };
    }
    case 'fit':
      // The batch's curves as columns (`Explorer.batch_curves_encoded`), transferred.
      return { value: wasm_bindgen.fit_batch_encoded(new Uint8Array(msg.curves), msg.request), transfer: [] };
    case 'model-bsdf': {
      const file = wasm_bindgen.model_bsdf(msg.params, msg.lambda_nm, msg.pol);
      const value = { text: file.text(), warning: file.warning() ?? null };
      file.free();
      return { value, transfer: [] };
    }
    case 'export-begin':
      exporting = { writer: new wasm_bindgen.DatasetWriter(msg.format), parts: [] };
      return { value: 0, transfer: [] };
    case 'export-piece':
      exporting.parts.push(exporting.writer.add(new Uint8Array(msg.bytes)));
      return { value: exporting.writer.written(), transfer: [] };
    case 'export-end': {
      exporting.parts.push(exporting.writer.finish());
      const blob = new Blob(exporting.parts, { type: msg.type });
      exporting.writer.free();
      exporting = null;
      return { value: blob, transfer: [] };
    }
    default:
      throw new Error(`unknown operation ${msg.op}`);
  }
}

self.onmessage = async (event) => {
  const msg = event.data;
  if (msg.type === 'init') {
    ready = wasm_bindgen({ module_or_path: msg.module ?? msg.wasm ?? msg.url });
    try {
      await ready;
      self.postMessage({ type: 'ready' });
    } catch (error) {
      self.postMessage({ type: 'failed', error: String(error) });
    }
    return;
  }
  await ready;
  try {
    // Reading a file's Blob makes some operations asynchronous.
    const { value, transfer } = await run(msg);
    self.postMessage({ id: msg.id, ok: true, result: value }, transfer);
  } catch (error) {
    self.postMessage({ id: msg.id, ok: false, error: error?.message ?? String(error) });
  }
};
