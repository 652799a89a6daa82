// GET /view/{id}: the DAG streamed root level first and traced on the GPU
// as each level arrives. Options in the query string: lod (pixels a cube may
// span before a ray stops at it; default 1, 0: every ray to its voxel),
// budget (MB of GPU memory for the levels; default 1024), width and height
// (the canvas in pixels, at most kMaxSide a side; default: the window), timing=1 (frame times, at
// the cost of waiting for the GPU after each frame), stall (seconds the
// server may send nothing before the page gives up; default 30), steps
// (the steps a ray may take, at most and by default 4096: a ray out of
// steps is drawn magenta), colours=0 (grey, as `svodag render` with
// "colours": false; the Colours button toggles it). The camera is in the
// fragment (camera.js). window.viewerState says how far it is, for people
// and for the tests (tests/view_test.py).

import { planOf, coarseBox } from './svdag.js';
import { LevelDecoder } from './decode.js';
import { fetchRange, fetchText, setStallSeconds } from './stream.js';
import { OrbitCamera } from './camera.js';
import { Tracer } from './tracer.js';

// A canvas past this many pixels a side is cut to it: a frame of 1e9 x 1e9
// pixels (a hostile or mistyped address) would hang the browser's renderer.
const kMaxSide = 4096;
const side = (x) => Math.min(kMaxSide, Math.floor(x));
// The most a /meta or a shader may be (a /meta at depth 21 with colour is some 20 KB).
const kMaxTextBytes = 4 * 2 ** 20;

const query = new URLSearchParams(location.search);
const number = (key, fallback) => {
  const x = Number(query.get(key));
  return query.has(key) && Number.isFinite(x) && x >= 0 ? x : fallback;
};
const options = {
  lod: number('lod', 1),
  budgetBytes: number('budget', 1024) * 2 ** 20,
  width: side(number('width', 0)),
  height: side(number('height', 0)),
  timing: query.get('timing') === '1',
  stallSeconds: number('stall', 30) || 30,
  maxSteps: Math.min(4096, Math.floor(number('steps', 4096))),
  colours: query.get('colours') !== '0',
};
setStallSeconds(options.stallSeconds);
const id = decodeURIComponent(location.pathname.replace(/^\/view\//, ''));
const dagUrl = `/v1/dags/${encodeURIComponent(id)}`;
const light = (() => {
  const l = [0.3, 1, 0.5], n = Math.hypot(...l);
  return l.map((x) => x / n);
})();

const state = {
  id,
  levelCount: 0,      // levels in the file
  levelsPlanned: 0,   // levels the budget admits
  levelsLoaded: 0,
  bytesPlanned: 0,
  bytesLoaded: 0,     // level bytes received
  waiting: null,      // the range the stream waits for: {first, last (its levels), got, bytes}
  gpuBytes: 0,        // of the texture the levels placed take
  budgetStop: null,   // why the stream stops short of the last level
  colour: false,      // the file has colours
  colours: options.colours,  // and the picture shows them
  frames: [],         // {levels, bytes, camera, at, ms}: the pictures drawn (ms: with timing=1)
  arrivals: [],       // {level, bytes, at}: when each level was in (at: ms since the page's start)
  done: false,
  error: null,
};
window.viewerState = state;

const canvas = document.getElementById('view');
const title = document.getElementById('title');
const bar = document.getElementById('progress');
const status = document.getElementById('status');
const camera = new OrbitCamera();
let tracer = null, plan = null, cameraSet = false, drawPending = false;

function megabytes(n) {
  return `${(n / 2 ** 20).toFixed(n < 2 ** 20 ? 2 : 1)} MB`;
}

function showProgress() {
  bar.max = Math.max(1, state.bytesPlanned);
  bar.value = state.bytesLoaded;
  let text = `level ${state.levelsLoaded} of ${state.levelCount} · ${megabytes(state.bytesLoaded)} of ${megabytes(state.bytesPlanned)}`;
  if (state.budgetStop) text += ` · ${state.budgetStop}`;
  const w = state.waiting;
  if (w) text += ` · waiting for the server: ${megabytes(w.got)} of ${megabytes(w.bytes)} of DAG level${w.first === w.last ? ` ${w.first}` : `s ${w.first} .. ${w.last}`}`;
  if (state.error) text = state.error;
  status.textContent = text;
}

function requestDraw() {
  if (drawPending || !tracer || !tracer.ready || tracer.loaded === 0 || !cameraSet) return;
  drawPending = true;
  requestAnimationFrame(draw);
}

function draw() {
  drawPending = false;
  const started = performance.now();
  // The drawing buffer, which the browser may make smaller than the canvas asked for.
  const width = tracer.gl.drawingBufferWidth, height = tracer.gl.drawingBufferHeight;
  const rays = camera.rays(plan, width, height);
  const coneSlope = (options.lod * 2 * rays.tanHalfFov) / height;
  lastTraceable = camera.copy();
  tracer.draw(rays, coneSlope, light, options.maxSteps, state.colours);
  const frame = { levels: tracer.loaded, bytes: state.bytesLoaded, camera: camera.fragment(), colours: state.colours && state.colour, at: started, ms: null };
  if (options.timing) {
    tracer.finish();
    frame.ms = performance.now() - started;
  }
  if (state.frames.length >= 1000) state.frames.splice(1, 1);  // the first and the latest
  state.frames.push(frame);
}

// A move (a drag, the wheel, a key, a pinch) that leaves no camera the
// shader can trace is undone: the view stays the last one drawn.
let lastTraceable = null;  // the camera of the last picture
function cameraMoved() {
  if (plan && !camera.traceable(plan) && lastTraceable) Object.assign(camera, lastTraceable.copy());
  history.replaceState(null, '', location.pathname + location.search + camera.fragment());
  requestDraw();
}

function sizeCanvas() {
  const ratio = window.devicePixelRatio || 1;
  if (options.width > 0 && options.height > 0) {
    canvas.width = options.width;
    canvas.height = options.height;
    canvas.style.width = `${options.width / ratio}px`;
    canvas.style.height = `${options.height / ratio}px`;
  } else {
    canvas.width = Math.max(1, side(Math.round(canvas.clientWidth * ratio)));
    canvas.height = Math.max(1, side(Math.round(canvas.clientHeight * ratio)));
  }
  requestDraw();
}

// --- mouse, touch and keys ----------------------------------------------------

const pointers = new Map();  // pointerId -> {x, y}
let pinch = null;            // {distance, x, y} of two pointers

// Two pointers' distance and midpoint.
function pinchOf() {
  const [a, b] = [...pointers.values()];
  return { distance: Math.hypot(a.x - b.x, a.y - b.y), x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 };
}

canvas.addEventListener('pointerdown', (e) => {
  canvas.setPointerCapture(e.pointerId);
  pointers.set(e.pointerId, { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey || e.ctrlKey });
  pinch = pointers.size === 2 ? pinchOf() : null;
});
canvas.addEventListener('pointermove', (e) => {
  const p = pointers.get(e.pointerId);
  if (!p) return;
  const dx = e.clientX - p.x, dy = e.clientY - p.y;
  if (pointers.size === 1) {
    if (p.pan) camera.pan(-dx / canvas.clientHeight, dy / canvas.clientHeight);
    else camera.orbit(dx * 0.4, dy * 0.4);
  } else if (pointers.size === 2) {
    p.x = e.clientX, p.y = e.clientY;
    const now = pinchOf();
    if (pinch) {
      if (now.distance > 0 && pinch.distance > 0) camera.zoom(pinch.distance / now.distance);
      camera.pan(-(now.x - pinch.x) / canvas.clientHeight, (now.y - pinch.y) / canvas.clientHeight);
    }
    pinch = now;
  }
  p.x = e.clientX, p.y = e.clientY;
  cameraMoved();
});
const release = (e) => {
  pointers.delete(e.pointerId);
  pinch = null;
};
canvas.addEventListener('pointerup', release);
canvas.addEventListener('pointercancel', release);
canvas.addEventListener('contextmenu', (e) => e.preventDefault());
canvas.addEventListener(
  'wheel',
  (e) => {
    e.preventDefault();
    camera.zoom(Math.exp(e.deltaY * 0.001));
    cameraMoved();
  },
  { passive: false },
);
window.addEventListener('keydown', (e) => {
  const step = 5, panStep = 0.05;
  const moves = {
    ArrowLeft: () => (e.shiftKey ? camera.pan(panStep, 0) : camera.orbit(-step, 0)),
    ArrowRight: () => (e.shiftKey ? camera.pan(-panStep, 0) : camera.orbit(step, 0)),
    ArrowUp: () => (e.shiftKey ? camera.pan(0, -panStep) : camera.orbit(0, step)),
    ArrowDown: () => (e.shiftKey ? camera.pan(0, panStep) : camera.orbit(0, -step)),
    '+': () => camera.zoom(1 / 1.1),
    '=': () => camera.zoom(1 / 1.1),
    '-': () => camera.zoom(1.1),
    f: () => fitCamera(),
  };
  const move = moves[e.key];
  if (!move || !plan) return;
  e.preventDefault();
  move();
  cameraMoved();
});
window.addEventListener('hashchange', () => {
  if (plan && camera.readFragment(location.hash, plan)) requestDraw();
});

document.getElementById('save').addEventListener('click', () => {
  canvas.toBlob((blob) => {
    const link = document.createElement('a');
    link.href = URL.createObjectURL(blob);
    link.download = `${id}.png`;
    link.click();
    setTimeout(() => URL.revokeObjectURL(link.href), 10000);
  }, 'image/png');
});
const colourButton = document.getElementById('colours');
function showColourButton() {
  colourButton.hidden = !state.colour;
  colourButton.textContent = state.colours ? 'Colours: on' : 'Colours: off';
  colourButton.setAttribute('aria-pressed', String(state.colours));
}
colourButton.addEventListener('click', () => {
  state.colours = !state.colours;
  showColourButton();
  requestDraw();
});
document.getElementById('fit').addEventListener('click', () => {
  if (!plan) return;
  fitCamera();
  cameraMoved();
});

// --- the stream -----------------------------------------------------------------

let coarseWords = [];  // the first interior levels' words, for the fit camera
let fitLevel = 0;      // the deepest of them

function fitCamera() {
  if (coarseWords.length <= fitLevel) return;  // not in yet
  camera.fit(plan, coarseBox(plan, coarseWords, fitLevel));
  cameraSet = true;
}

// The first DAG levels (each with its colour sections, svdag.js groupsOf)
// that lie within 64 KB of the first one's start and a 20th of the file
// (the file packs them in order, with at most 7 bytes of padding between),
// so the first picture always comes from a small part of the file:
// {count, offset, length} of the one range that holds them.
function coarsePrefix(groups, fileBytes) {
  const limit = Math.min(64 * 1024, fileBytes / 20);
  let count = 1;
  while (count < groups.length && groups[count].end - groups[0].offset <= limit) ++count;
  return { count, offset: groups[0].offset, length: groups[count - 1].end - groups[0].offset };
}

// The words DAG level l takes in the texture: the file's own sizes (a
// compact level's expansion is larger, and known once it is in).
function wordsOf(plan, l) {
  const depth = plan.depth, c = plan.colour;
  const level = Math.ceil(plan.levels[l].bytes / 4);
  if (!c) return level;
  let words = level;
  if (l >= 1 && l <= depth - 3) words += 2 * Math.ceil(level / 32) + c.counts[l].items * (depth - l - 1);
  const ks = l === 0 ? [0, 1] : l < depth - 2 ? [l + 1] : [depth - 1, depth];
  for (const k of ks) words += Math.ceil(c.data[k].bytes / 4);
  return words;
}

async function start() {
  title.textContent = id;
  document.title = `${id} · svodag`;
  const [vertex, fragment, metaText] = await Promise.all([
    fetchText('/web/fullscreen.vert.glsl', kMaxTextBytes),
    fetchText('/web/trace.frag.glsl', kMaxTextBytes),
    fetchText(`${dagUrl}/meta`, kMaxTextBytes),
  ]);
  let meta;
  try {
    meta = JSON.parse(metaText);
  } catch (e) {
    throw new Error(`the /meta is not JSON (${e.message})`);
  }
  plan = planOf(meta);
  state.colour = plan.colour !== null;
  showColourButton();
  // The coarse levels in one request, asked for before the GPU is set up
  // (which takes a second on a software rasteriser): one round trip before
  // the first picture instead of one per level.
  // A range's bytes as they come, counted for the bar and for the status
  // line, which says what the page waits for (a slow server is seen as such).
  const rangeOf = (first, last, bytes) => ({ first, last, got: 0, bytes });
  const receiving = (range) => (got) => {
    range.got += got;
    state.bytesLoaded += got;
    showProgress();
  };
  const prefix = coarsePrefix(plan.groups, plan.bytes);
  const prefixRange = rangeOf(0, prefix.count - 1, prefix.length);
  const prefixBytes = fetchRange(dagUrl, plan, prefix.offset, prefix.length, receiving(prefixRange));
  prefixBytes.catch(() => {});  // awaited in the stream below, or the stream failed first
  tracer = new Tracer(canvas, { vertex, fragment });
  tracer.maxError = plan.colour ? plan.colour.maxError : 0;
  const linked = tracer.linked().then(requestDraw, fail);
  sizeCanvas();
  window.addEventListener('resize', sizeCanvas);

  // The deepest level whose levels, with every one above it, fit the budget.
  const budget = Math.min(options.budgetBytes, tracer.capacityBytes());
  const rowBytes = 4 * 2 ** tracer.rowShift;
  const maxRows = Math.min(tracer.maxTextureSize, Math.floor(budget / rowBytes));
  const limit = options.budgetBytes <= tracer.capacityBytes() ? 'the budget (?budget=MB)' : 'the largest texture this GPU has';
  const stopMessage = (n, rows) =>
    `stopped at ${n} of ${plan.levels.length} levels: ${n + 1} would need ${megabytes(rows * rowBytes)} of GPU memory, over ${megabytes(budget)}, ${limit}`;
  state.levelCount = plan.levels.length;
  const rowsBefore = [0];
  for (let l = 0; l < plan.levels.length; ++l) rowsBefore.push(rowsBefore[l] + tracer.rowsOf(wordsOf(plan, l)));
  let n = 0;
  while (n < plan.levels.length && rowsBefore[n + 1] <= maxRows) ++n;
  if (n === 0) throw new Error(`not even the root level fits in ${megabytes(budget)} of GPU memory`);
  if (n < plan.levels.length) state.budgetStop = stopMessage(n, rowsBefore[n + 1]);
  state.levelsPlanned = n;
  state.bytesPlanned = prefix.length + plan.groups.slice(prefix.count, n).reduce((sum, g) => sum + g.bytes, 0);
  tracer.allocate(plan, rowsBefore[n]);
  cameraSet = camera.readFragment(location.hash, plan);
  fitLevel = Math.min(2, plan.depth - 3, n - 1);
  showProgress();

  const decoder = new LevelDecoder(plan, maxRows * 2 ** tracer.rowShift);
  for (let l = 0; l < n && !state.error; ++l) {
    const g = plan.groups[l];
    const range = l < prefix.count ? prefixRange : rangeOf(l, l, g.bytes);
    state.waiting = range.got < range.bytes ? range : null;  // a prefix already in: no wait
    showProgress();
    const bytes = l < prefix.count ? (await prefixBytes).subarray(g.offset - prefix.offset, g.end - prefix.offset) : await fetchRange(dagUrl, plan, g.offset, g.bytes, receiving(range));
    state.waiting = null;
    const { parts, words, above } = await decoder.add(l, bytes);
    if (!parts) {
      // A compact level whose expansion alone passes the budget.
      state.budgetStop = `stopped at ${l} of ${plan.levels.length} levels: ${l + 1} would need more than ${megabytes(budget)} of GPU memory, ${limit}`;
      state.levelsPlanned = l;
      break;
    }
    // A compact level above has its references now: to the GPU again.
    if (above) tracer.place(l - 1, above, maxRows);
    if (!tracer.place(l, parts, maxRows)) {
      // A compact level expanded past what the budget holds.
      state.budgetStop = stopMessage(l, tracer.usedRows + tracer.rowsOf(parts.level.length));
      state.levelsPlanned = l;
      break;
    }
    if (l <= fitLevel) coarseWords.push(words);
    if (!cameraSet && l === fitLevel) {
      fitCamera();
      history.replaceState(null, '', location.pathname + location.search + camera.fragment());
    }
    state.levelsLoaded = l + 1;
    state.gpuBytes = tracer.usedRows * rowBytes;
    state.arrivals.push({ level: l, bytes: g.bytes, at: performance.now() });
    showProgress();
    requestDraw();
  }
  await linked;
  if (state.error) return;
  state.done = true;
  showProgress();
}

canvas.addEventListener('webglcontextlost', (e) => {
  e.preventDefault();
  state.error = 'the GPU context was lost: reload the page';
  showProgress();
});

function fail(e) {
  if (state.error) return;
  state.error = String(e.message || e);
  showProgress();
  console.error(`svodag viewer: ${state.error}`);
}

start().catch(fail);
