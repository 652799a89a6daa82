// The DAG on the GPU: one R32UI texture holding, per DAG level l from a
// row of its own, the level's words and, with colour, what the shader needs
// of the level's colour sections (colour.js): the node-index table, the
// counts and the data sections, back to back. A level goes up in at most
// two uploads as soon as it arrives, and is traced per pixel by
// trace.frag.glsl. The texture is allocated for the levels the memory
// budget admits, and grows (the levels uploaded again from the copies kept
// here) when a compact file's expanded levels turn out larger.

import { kMaxDepth } from './svdag.js';

export class Tracer {
  // shaders: {vertex, fragment} source texts.
  constructor(canvas, shaders) {
    const gl = canvas.getContext('webgl2', { antialias: false, preserveDrawingBuffer: true, alpha: false });
    if (!gl) throw new Error('this browser has no WebGL 2');
    this.gl = gl;
    // Compiled while the first levels stream in: with KHR_parallel_shader_compile
    // the page waits for it without blocking (linked() below).
    this.parallel = gl.getExtension('KHR_parallel_shader_compile');
    this.program = startLinking(gl, shaders.vertex, shaders.fragment);
    this.ready = false;
    this.maxTextureSize = gl.getParameter(gl.MAX_TEXTURE_SIZE);
    this.rowShift = Math.min(Math.log2(this.maxTextureSize) | 0, 14);
    this.texture = null;
    this.rows = 0;       // allocated
    this.usedRows = 0;   // by the levels placed
    this.groups = [];    // per DAG level: {firstRow, words} as uploaded
    this.levelBase = new Int32Array(kMaxDepth);
    this.levelAux = new Int32Array(4 * kMaxDepth);        // per DAG level: node-index table, counts
    this.colourLevel = new Int32Array(4 * (kMaxDepth + 1));  // per octree level: data, stream, block log2, cells
    this.hasColour = false;
    this.maxError = 0;
    this.loaded = 0;
  }

  // Resolves once the program is linked (throws with the compiler's message
  // when it does not); draw() needs it.
  async linked() {
    const gl = this.gl;
    if (this.parallel)
      while (!gl.getProgramParameter(this.program, this.parallel.COMPLETION_STATUS_KHR)) await new Promise((resolve) => setTimeout(resolve, 5));
    checkLinked(gl, this.program);
    this.uniforms = {};
    const count = gl.getProgramParameter(this.program, gl.ACTIVE_UNIFORMS);
    for (let i = 0; i < count; ++i) {
      const name = gl.getActiveUniform(this.program, i).name.replace(/\[0\]$/, '');
      this.uniforms[name] = gl.getUniformLocation(this.program, name);
    }
    this.ready = true;
  }

  // The most bytes one texture can hold here.
  capacityBytes() {
    return 4 * 2 ** this.rowShift * this.maxTextureSize;
  }

  // The rows a group of `words` words takes.
  rowsOf(words) {
    return Math.ceil(words / 2 ** this.rowShift);
  }

  // Allocates the texture for `rows` rows (more when a level needs them).
  allocate(plan, rows) {
    this.depth = plan.depth;
    this.resize(Math.max(1, rows));
  }

  resize(rows) {
    const gl = this.gl;
    if (this.texture) gl.deleteTexture(this.texture);
    this.texture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.texture);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.R32UI, 2 ** this.rowShift, rows);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    this.rows = rows;
    for (const g of this.groups) this.uploadRows(g.firstRow, g.words);
  }

  // DAG level l into the texture: parts = {level (its words, as the shader
  // walks them), starts, counts (colour.js, or null), data: [[k, words,
  // blockLog2, streamWord, cells]]}. Level l placed again (a compact level
  // whose references the next level filled in) keeps its place. Returns
  // false, placing nothing, when the rows would pass `maxRows`.
  place(l, parts, maxRows) {
    const list = [parts.level, parts.starts, parts.counts, ...parts.data.map((d) => d[1])];
    const size = list.reduce((n, w) => n + (w ? w.length : 0), 0);
    const words = new Uint32Array(Math.max(1, size));
    const bases = [];
    let at = 0;
    for (const w of list) {
      bases.push(at);
      if (w) words.set(w, at), (at += w.length);
    }
    const again = l < this.groups.length;
    const firstRow = again ? this.groups[l].firstRow : this.usedRows;
    if (!again) {
      const rows = this.rowsOf(words.length);
      if (firstRow + rows > maxRows) return false;
      if (firstRow + rows > this.rows) this.resize(Math.min(maxRows, Math.max(firstRow + rows, 2 * this.rows)));
      this.usedRows = firstRow + rows;
      this.groups.push({ firstRow, words });
    } else {
      this.groups[l].words = words;
    }
    const base = firstRow * 2 ** this.rowShift;
    this.levelBase[l] = base;
    this.levelAux[4 * l] = base + bases[1];
    this.levelAux[4 * l + 1] = base + bases[2];
    parts.data.forEach(([k, , blockLog2, streamWord, cells], i) => {
      const dataBase = base + bases[3 + i];
      this.colourLevel.set([dataBase, dataBase + streamWord, blockLog2, cells], 4 * k);
      this.hasColour = true;
    });
    this.uploadRows(firstRow, words);
    if (!again) this.loaded = l + 1;
    return true;
  }

  uploadRows(firstRow, words) {
    const gl = this.gl;
    const row = 2 ** this.rowShift;
    const full = Math.floor(words.length / row), rest = words.length - full * row;
    gl.bindTexture(gl.TEXTURE_2D, this.texture);
    if (full > 0) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, firstRow, row, full, gl.RED_INTEGER, gl.UNSIGNED_INT, words, 0);
    if (rest > 0) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, firstRow + full, rest, 1, gl.RED_INTEGER, gl.UNSIGNED_INT, words, full * row);
  }

  // One picture of the loaded levels. rays: OrbitCamera.rays(); coneSlope:
  // the level of detail (0: every ray to its voxel); light: unit vector;
  // maxSteps: the steps a ray may take (the shader's kMaxSteps at most).
  // colours: shade with the file's colours (where it has them).
  draw(rays, coneSlope, light, maxSteps, colours) {
    const gl = this.gl, u = this.uniforms;
    const width = gl.drawingBufferWidth, height = gl.drawingBufferHeight;
    gl.viewport(0, 0, width, height);
    gl.useProgram(this.program);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, this.texture);
    gl.uniform1i(u.uNodes, 0);
    gl.uniform1i(u.uRowShift, this.rowShift);
    gl.uniform1iv(u.uLevelBase, this.levelBase);
    gl.uniform1i(u.uDepth, this.depth);
    gl.uniform1i(u.uLoaded, this.loaded);
    gl.uniform3fv(u.uEye, rays.eye);
    gl.uniform3fv(u.uForward, rays.forward);
    gl.uniform3fv(u.uRight, rays.right);
    gl.uniform3fv(u.uUp, rays.up);
    gl.uniform1f(u.uTanHalfFov, rays.tanHalfFov);
    gl.uniform1f(u.uAspect, rays.aspect);
    gl.uniform2f(u.uSize, width, height);
    gl.uniform1f(u.uConeSlope, coneSlope);
    gl.uniform3fv(u.uLight, light);
    gl.uniform1i(u.uMaxSteps, maxSteps);
    gl.uniform4iv(u.uLevelAux, this.levelAux);
    gl.uniform4iv(u.uColourLevel, this.colourLevel);
    gl.uniform1i(u.uColours, colours && this.hasColour ? 1 : 0);
    gl.uniform1i(u.uMaxError, this.maxError);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }

  // Waits until the GPU has drawn (a one-pixel read-back), for frame times.
  finish() {
    const gl = this.gl;
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
  }
}

function startLinking(gl, vertexSource, fragmentSource) {
  const program = gl.createProgram();
  for (const [type, source] of [
    [gl.VERTEX_SHADER, vertexSource],
    [gl.FRAGMENT_SHADER, fragmentSource],
  ]) {
    const shader = gl.createShader(type);
    gl.shaderSource(shader, source);
    gl.compileShader(shader);
    gl.attachShader(program, shader);
  }
  gl.linkProgram(program);
  return program;
}

function checkLinked(gl, program) {
  if (gl.getProgramParameter(program, gl.LINK_STATUS)) return;
  const names = ['fullscreen.vert.glsl', 'trace.frag.glsl'];
  const shaders = gl.getAttachedShaders(program);
  shaders.forEach((shader, i) => {
    if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(`${names[i]}: ${gl.getShaderInfoLog(shader)}`);
  });
  throw new Error(`the shaders do not link: ${gl.getProgramInfoLog(program)}`);
}
