// XXH3-64 (xxHash 0.8's XXH3_64bits: seed 0, the default secret), the
// checksum of every section of a .svdag file (docs/format.md, section 3),
// so the page can tell a level's bytes are the file's before it shows them.
// The long inputs' inner loop works on 32-bit halves (exact in doubles);
// the rest, a few operations per input, in BigInt.

const kSecret = Uint8Array.from([
  0xb8, 0xfe, 0x6c, 0x39, 0x23, 0xa4, 0x4b, 0xbe, 0x7c, 0x01, 0x81, 0x2c, 0xf7, 0x21, 0xad, 0x1c, 0xde, 0xd4, 0x6d, 0xe9, 0x83, 0x90, 0x97, 0xdb,
  0x72, 0x40, 0xa4, 0xa4, 0xb7, 0xb3, 0x67, 0x1f, 0xcb, 0x79, 0xe6, 0x4e, 0xcc, 0xc0, 0xe5, 0x78, 0x82, 0x5a, 0xd0, 0x7d, 0xcc, 0xff, 0x72, 0x21,
  0xb8, 0x08, 0x46, 0x74, 0xf7, 0x43, 0x24, 0x8e, 0xe0, 0x35, 0x90, 0xe6, 0x81, 0x3a, 0x26, 0x4c, 0x3c, 0x28, 0x52, 0xbb, 0x91, 0xc3, 0x00, 0xcb,
  0x88, 0xd0, 0x65, 0x8b, 0x1b, 0x53, 0x2e, 0xa3, 0x71, 0x64, 0x48, 0x97, 0xa2, 0x0d, 0xf9, 0x4e, 0x38, 0x19, 0xef, 0x46, 0xa9, 0xde, 0xac, 0xd8,
  0xa8, 0xfa, 0x76, 0x3f, 0xe3, 0x9c, 0x34, 0x3f, 0xf9, 0xdc, 0xbb, 0xc7, 0xc7, 0x0b, 0x4f, 0x1d, 0x8a, 0x51, 0xe0, 0x4b, 0xcd, 0xb4, 0x59, 0x31,
  0xc8, 0x9f, 0x7e, 0xc9, 0xd9, 0x78, 0x73, 0x64, 0xea, 0xc5, 0xac, 0x83, 0x34, 0xd3, 0xeb, 0xc3, 0xc5, 0x81, 0xa0, 0xff, 0xfa, 0x13, 0x63, 0xeb,
  0x17, 0x0d, 0xdd, 0x51, 0xb7, 0xf0, 0xda, 0x49, 0xd3, 0x16, 0x55, 0x26, 0x29, 0xd4, 0x68, 0x9e, 0x2b, 0x16, 0xbe, 0x58, 0x7d, 0x47, 0xa1, 0xfc,
  0x8f, 0xf8, 0xb8, 0xd1, 0x7a, 0xd0, 0x31, 0xce, 0x45, 0xcb, 0x3a, 0x8f, 0x95, 0x16, 0x04, 0x28, 0xaf, 0xd7, 0xfb, 0xca, 0xbb, 0x4b, 0x40, 0x7e,
]);
const kSecretView = new DataView(kSecret.buffer);

const M64 = (1n << 64n) - 1n;
const P32_1 = 0x9e3779b1n, P32_2 = 0x85ebca77n, P32_3 = 0xc2b2ae3dn;
const P64_1 = 0x9e3779b185ebca87n, P64_2 = 0xc2b2ae3d27d4eb4fn, P64_3 = 0x165667b19e3779f9n;
const P64_4 = 0x85ebca77c2b2ae63n, P64_5 = 0x27d4eb2f165667c5n;
const kPrimeMx1 = 0x165667919e3779f9n, kPrimeMx2 = 0x9fb21c651e98df25n;

const read64 = (view, at) => BigInt(view.getUint32(at, true)) | (BigInt(view.getUint32(at + 4, true)) << 32n);
const secret64 = (at) => read64(kSecretView, at);
const mul = (a, b) => (a * b) & M64;
const fold = (a, b) => {
  const p = a * b;
  return (p & M64) ^ (p >> 64n);
};
const rotl = (x, r) => ((x << BigInt(r)) | (x >> BigInt(64 - r))) & M64;
const swap64 = (x) => {
  let y = 0n;
  for (let i = 0; i < 8; ++i) y = (y << 8n) | ((x >> BigInt(8 * i)) & 0xffn);
  return y;
};
const avalanche = (h) => {
  h = mul(h ^ (h >> 37n), kPrimeMx1);
  return h ^ (h >> 32n);
};
const avalanche64 = (h) => {
  h = mul(h ^ (h >> 33n), P64_2);
  h = mul(h ^ (h >> 29n), P64_3);
  return h ^ (h >> 32n);
};
const rrmxmx = (h, len) => {
  h ^= rotl(h, 49) ^ rotl(h, 24);
  h = mul(h, kPrimeMx2);
  h ^= ((h >> 35n) + BigInt(len)) & M64;
  h = mul(h, kPrimeMx2);
  return h ^ (h >> 28n);
};
const mix16 = (view, at, s) => fold(read64(view, at) ^ secret64(s), read64(view, at + 8) ^ secret64(s + 8));

// The checksum of `bytes` (a Uint8Array) as 16 hex digits, as the /meta gives it.
export function xxh3Hex(bytes) {
  return hex(run(steps(bytes)));
}

// The same, awaiting pause() after every 8 MB: a page stays responsive
// while a level of 100 MB is checked.
export async function xxh3HexPausing(bytes, pause) {
  const it = steps(bytes);
  for (let step = it.next(); ; step = it.next()) {
    if (step.done) return hex(step.value);
    await pause();
  }
}

const hex = (h) => h.toString(16).padStart(16, '0');
const run = (it) => {
  for (;;) {
    const step = it.next();
    if (step.done) return step.value;
  }
};

export function xxh3(bytes) {
  return run(steps(bytes));
}

// The hash as a generator that yields every 8 MB of a long input.
function* steps(bytes) {
  const len = bytes.length;
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (len === 0) return avalanche64(secret64(56) ^ secret64(64));
  if (len <= 3) {
    const combined = (bytes[0] << 16) | (bytes[len >> 1] << 24) | bytes[len - 1] | (len << 8);
    const flip = BigInt((kSecretView.getUint32(0, true) ^ kSecretView.getUint32(4, true)) >>> 0);
    return avalanche64(BigInt(combined >>> 0) ^ flip);
  }
  if (len <= 8) {
    const input = BigInt(view.getUint32(len - 4, true)) + (BigInt(view.getUint32(0, true)) << 32n);
    return rrmxmx(input ^ (secret64(8) ^ secret64(16)), len);
  }
  if (len <= 16) {
    const lo = read64(view, 0) ^ secret64(24) ^ secret64(32);
    const hi = read64(view, len - 8) ^ secret64(40) ^ secret64(48);
    return avalanche((BigInt(len) + swap64(lo) + hi + fold(lo, hi)) & M64);
  }
  if (len <= 128) {
    let acc = mul(BigInt(len), P64_1);
    const pairs = len > 96 ? 4 : len > 64 ? 3 : len > 32 ? 2 : 1;
    for (let i = pairs - 1; i >= 0; --i) acc += mix16(view, 16 * i, 32 * i) + mix16(view, len - 16 * (i + 1), 32 * i + 16);
    return avalanche(acc & M64);
  }
  if (len <= 240) {
    let acc = mul(BigInt(len), P64_1);
    for (let i = 0; i < 8; ++i) acc += mix16(view, 16 * i, 16 * i);
    acc = avalanche(acc & M64);
    for (let i = 8; i < Math.floor(len / 16); ++i) acc += mix16(view, 16 * i, 16 * (i - 8) + 3);
    acc += mix16(view, len - 16, 136 - 17);
    return avalanche(acc & M64);
  }
  return yield* long(bytes, len);
}

// acc[lane] as 32-bit halves: lo in acc[2 * lane], hi in acc[2 * lane + 1];
// a stripe of 16 words from words[w], the secret's from key[k].
function accumulate512(acc, words, w, key, k) {
  for (let lane = 0; lane < 8; ++lane) {
    const dLo = words[w + 2 * lane], dHi = words[w + 2 * lane + 1];
    const kLo = (dLo ^ key[k + 2 * lane]) >>> 0, kHi = (dHi ^ key[k + 2 * lane + 1]) >>> 0;
    // acc[lane ^ 1] += data
    const o = 2 * (lane ^ 1);
    let sum = acc[o] + dLo;
    acc[o] = sum >>> 0;
    acc[o + 1] = (acc[o + 1] + dHi + (sum > 0xffffffff ? 1 : 0)) >>> 0;
    // acc[lane] += kLo * kHi (32 x 32 -> 64): the low half exact from imul,
    // the high half the double product's, within 2^11 of it, rounded.
    const low = Math.imul(kLo, kHi) >>> 0;
    const high = Math.round((kLo * kHi - low) / 4294967296);
    const i = 2 * lane;
    sum = acc[i] + low;
    acc[i] = sum >>> 0;
    acc[i + 1] = (acc[i + 1] + high + (sum > 0xffffffff ? 1 : 0)) >>> 0;
  }
}

// Little-endian words of `bytes` (a copy where they are not 4-aligned).
const wordsOf = (bytes) => {
  const aligned = bytes.byteOffset % 4 === 0 ? bytes : bytes.slice();
  return new Uint32Array(aligned.buffer, aligned.byteOffset, Math.floor(aligned.length / 4));
};
const kSecretWords = wordsOf(kSecret);
const kLastSecret = wordsOf(kSecret.slice(kSecret.length - 64 - 7, kSecret.length - 7));

function scramble(acc, s) {
  for (let lane = 0; lane < 8; ++lane) {
    let a = BigInt(acc[2 * lane]) | (BigInt(acc[2 * lane + 1]) << 32n);
    a = mul(a ^ (a >> 47n) ^ secret64(s + 8 * lane), P32_1);
    acc[2 * lane] = Number(a & 0xffffffffn);
    acc[2 * lane + 1] = Number(a >> 32n);
  }
}

// Blocks [from, to) of 1 KB, each scrambled after.
function accumulateBlocks(acc, words, from, to) {
  for (let b = from; b < to; ++b) {
    for (let s = 0; s < 16; ++s) accumulate512(acc, words, 256 * b + 16 * s, kSecretWords, 2 * s);
    scramble(acc, kSecret.length - 64);
  }
}

function* long(bytes, len) {
  const acc = new Float64Array(16);
  [P32_3, P64_1, P64_2, P64_3, P64_4, P32_2, P64_5, P32_1].forEach((p, lane) => {
    acc[2 * lane] = Number(p & 0xffffffffn);
    acc[2 * lane + 1] = Number(p >> 32n);
  });
  const words = wordsOf(bytes);
  const stripesPerBlock = (kSecret.length - 64) / 8, blockBytes = 64 * stripesPerBlock;
  const blocks = Math.floor((len - 1) / blockBytes);
  const perPause = 8192;  // blocks: 8 MB
  for (let b = 0; b < blocks; b += perPause) {
    accumulateBlocks(acc, words, b, Math.min(blocks, b + perPause));
    if (b + perPause < blocks) yield;
  }
  const stripes = Math.floor((len - 1 - blockBytes * blocks) / 64);
  for (let s = 0; s < stripes; ++s) accumulate512(acc, words, (blocks * blockBytes + 64 * s) / 4, kSecretWords, 2 * s);
  accumulate512(acc, wordsOf(bytes.slice(len - 64)), 0, kLastSecret, 0);
  const lane = (i) => BigInt(acc[2 * i]) | (BigInt(acc[2 * i + 1]) << 32n);
  let result = mul(BigInt(len), P64_1);
  for (let i = 0; i < 4; ++i) result += fold(lane(2 * i) ^ secret64(11 + 16 * i), lane(2 * i + 1) ^ secret64(11 + 16 * i + 8));
  return avalanche(result & M64);
}
