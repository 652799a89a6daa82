// The DAG on the GPU: its levels' words in one R32UI texture (level l from
// a row of its own, so that a level goes up in at most two uploads as soon
// as it arrives), traced per pixel by trace.frag.glsl. The texture is
// allocated once for the levels the memory budget admits.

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
    this.levelBase = new Int32Array(kMaxDepth);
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

  // Where the first n levels go: the word each starts at (a row of its
  // own), and the rows they take.
  static layout(levels, n, rowShift) {
    const row = 2 ** rowShift;
    const bases = [];
    let rows = 0;
    for (let l = 0; l < n; ++l) {
      bases.push(rows * row);
      rows += Math.ceil(levels[l].bytes / 4 / row);
    }
    return { bases, rows };
  }

  // The bytes the first n levels take in the texture.
  static bytesOf(levels, n, rowShift) {
    return Tracer.layout(levels, n, rowShift).rows * 2 ** rowShift * 4;
  }

  // Allocates the texture for the first n levels of the plan.
  allocate(plan, n) {
    const gl = this.gl;
    const { bases, rows } = Tracer.layout(plan.levels, n, this.rowShift);
    this.levelBase.set(bases);
    this.texture = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.texture);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.R32UI, 2 ** this.rowShift, Math.max(1, rows));
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    this.depth = plan.depth;
  }

  // Level l's bytes (as the file holds them, little-endian words) into the texture.
  upload(l, bytes) {
    const gl = this.gl;
    const row = 2 ** this.rowShift;
    const words = new Uint32Array(bytes.buffer, bytes.byteOffset, bytes.byteLength / 4);
    const firstRow = this.levelBase[l] / row;
    const full = Math.floor(words.length / row), rest = words.length - full * row;
    gl.bindTexture(gl.TEXTURE_2D, this.texture);
    if (full > 0) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, firstRow, row, full, gl.RED_INTEGER, gl.UNSIGNED_INT, words, 0);
    if (rest > 0) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, firstRow + full, rest, 1, gl.RED_INTEGER, gl.UNSIGNED_INT, words, full * row);
    this.loaded = l + 1;
  }

  // One picture of the loaded levels. rays: OrbitCamera.rays(); coneSlope:
  // the level of detail (0: every ray to its voxel); light: unit vector;
  // maxSteps: the steps a ray may take (the shader's kMaxSteps at most).
  draw(rays, coneSlope, light, maxSteps) {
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
