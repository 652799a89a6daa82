// The colour attribute (docs/format.md, section 16) as it streams in, DAG
// level by DAG level, checked as ColourAttribute::parse
// (formats/colour_attribute.cpp) checks it before any of it goes to the GPU:
// the directory, every count (against the counts the levels give, each as
// soon as the level below it is in), every data section's header, group
// offsets, block widths, residuals, length and padding. What the shader
// then needs of a level, in 32-bit words:
//   - per interior level 1 .. depth-3: the node index of a word offset (per
//     32 words, the nodes that start before them and a bit per node start),
//     and the counts decoded, one word each, depth-l-1 per node;
//   - per octree level k: the data section as the file has it (the shader
//     decodes a value from its block: group offset, block headers, residuals).
// Ranks are kept in 32 bits: a level of 2^31 cells or more is refused.

const kMinBlockLog2 = 4, kMaxBlockLog2 = 7, kBlocksPerGroup = 8, kBlockHeaderBits = 36;
export const kMaxCells = 2 ** 31 - 1;

// `width` (<= 32) bits from bit `bit` of `bytes`, least significant first; 0
// past the end (a caller checks lengths before it reads).
export function readBits(bytes, bit, width) {
  if (width <= 25) {  // the common case: four bytes hold it (a byte past the end reads as 0)
    const at = (bit / 8) | 0;
    const word = (bytes[at] | (bytes[at + 1] << 8) | (bytes[at + 2] << 16) | (bytes[at + 3] << 24)) >>> (bit - 8 * at);
    return width === 0 ? 0 : (word & ((1 << width) - 1)) >>> 0;
  }
  let value = 0, got = 0;
  let at = Math.floor(bit / 8), used = bit % 8;
  while (got < width) {
    const take = Math.min(width - got, 8 - used);
    const byte = at < bytes.length ? bytes[at] : 0;
    value += ((byte >> used) & ((1 << take) - 1)) * 2 ** got;
    got += take;
    used = 0;
    ++at;
  }
  return value;
}

// The bits x (< 2^32) needs.
const bitWidthExact = (x) => 32 - Math.clz32(x);
const popcount = (x) => {
  x -= (x >>> 1) & 0x55555555;
  x = (x & 0x33333333) + ((x >>> 2) & 0x33333333);
  return (Math.imul((x + (x >>> 4)) & 0x0f0f0f0f, 0x01010101) >>> 24);
};
// A brick's occupied octants (its non-zero bytes), from its two words.
const occupied = (lo, hi) => {
  let n = 0;
  for (let s = 0; s < 32; s += 8) n += (((lo >>> s) & 0xff) !== 0) + (((hi >>> s) & 0xff) !== 0);
  return n;
};

export class ColourStream {
  // plan: svdag.js planOf with plan.colour.
  constructor(plan) {
    this.plan = plan;
    this.depth = plan.depth;
    this.step = 2 * plan.colour.maxError + 1;
    this.cells = new Array(plan.depth + 1).fill(0);  // per octree level, once known
    this.multiplicity = null;  // per node of the last level, in word order: its instances in the octree
    this.nodeAt = null;        // the last level's node index of each word offset (interior)
    this.counts = null;        // the last interior level's counts, decoded (Uint32Array, n per node)
    this.lastWords = null;
    this.storedOf = null;      // of a compact last level: each plain node's stored node (its count record)
  }

  // The directory entry (72 bytes with its two count words), as parse checks it.
  checkDirectory(bytes) {
    const fault = (what) => {
      throw new Error(`attribute directory: ${what}`);
    };
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    if (view.getUint32(0, true) !== 1 || view.getUint32(4, true) !== 0) fault('not one attribute');
    const name = new TextDecoder().decode(bytes.subarray(8, 8 + 32)).replace(/\0+$/, '');
    if (name !== 'colour' || bytes.subarray(8 + 6, 8 + 32).some((b) => b !== 0)) fault(`attribute "${name}" is not colour`);
    const type = view.getUint32(40, true), encoding = view.getUint32(44, true), maxError = view.getUint32(48, true);
    if (type !== 1) fault(`type ${type} is not RGB8`);
    if (encoding !== this.plan.colour.encoding || maxError !== this.plan.colour.maxError)
      fault(`encoding ${encoding} with error ${maxError} where the /meta says ${this.plan.colour.encoding} with ${this.plan.colour.maxError}`);
    if (bytes.subarray(52, 72).some((b) => b !== 0)) fault('reserved bytes are not zero');
  }

  // DAG level l's words (plain, checked by checkLevel) and its colour
  // sections: {counts (bytes or null), data: [[k, bytes, items], ...]}.
  // Checks them against the levels before and returns the words for the
  // GPU: {starts, counts, data: [[k, words, blockLog2, streamWord]]}.
  // stored (a compact level expanded, compact.js): {of: each plain node's
  // stored node, count: the stored nodes}; the count section holds one
  // record per stored node, which each of its plain nodes takes.
  addLevel(l, words, sections, stored = null) {
    const depth = this.depth, brick = depth - 2;
    const out = { starts: null, counts: null, data: [] };
    // The instances of each node of this level in the octree, from those of
    // the level above (each reference one more path), and the cells of the
    // octree levels this level's masks give.
    let nodes = 0;
    if (l === brick) {
      const multiplicity = new Float64Array(words.length / 2);
      this.forEachReference((ref, m) => (multiplicity[ref] += m));
      let octants = 0, voxels = 0;
      for (let i = 0; i < multiplicity.length; ++i) {
        octants += multiplicity[i] * occupied(words[2 * i], words[2 * i + 1]);
        voxels += multiplicity[i] * (popcount(words[2 * i]) + popcount(words[2 * i + 1]));
      }
      this.setCells(depth - 1, octants);
      this.setCells(depth, voxels);
      nodes = multiplicity.length;
    } else {
      const nodeAt = new Int32Array(words.length).fill(-1);
      const starts = [];
      for (let i = 0; i < words.length; i += 1 + popcount(words[i] & 0xff)) nodeAt[i] = starts.push(i) - 1;
      const multiplicity = new Float64Array(starts.length);
      if (l === 0) multiplicity[0] = 1;
      else this.forEachReference((ref, m) => (multiplicity[nodeAt[ref]] += m));
      if (l === 0) this.setCells(0, 1);
      let cells = 0;
      starts.forEach((at, i) => (cells += multiplicity[i] * popcount(words[at] & 0xff)));
      this.setCells(l + 1, cells);
      this.nextMultiplicity = multiplicity;
      this.nextNodeAt = nodeAt;
      nodes = starts.length;
      if (l >= 1) {
        // Per 32 words: the node starts before them, and a bit per start.
        const table = new Uint32Array(2 * Math.ceil(words.length / 32));
        let before = 0;
        for (let w = 0; w < words.length; w += 32) {
          table[w / 16] = before;
          let bits = 0;
          for (let i = w; i < Math.min(w + 32, words.length); ++i) if (nodeAt[i] >= 0) bits |= 1 << (i - w), ++before;
          table[w / 16 + 1] = bits >>> 0;
        }
        out.starts = table;
      }
    }
    // This level's counts, then those of the level above, which this level gives.
    let own = null;
    if (l >= 1 && l <= depth - 3) own = out.counts = stored ? this.expandCounts(l, sections.counts, stored) : this.decodeCounts(l, sections.counts, nodes);
    if (l >= 2) this.checkCountsAbove(l, words, own);
    this.counts = own;
    this.storedOf = stored && stored.of;
    for (const [k, bytes, items] of sections.data) out.data.push([k, ...this.checkData(k, bytes, items)]);
    this.lastWords = words;
    this.multiplicity = this.nextMultiplicity;
    this.nodeAt = this.nextNodeAt;
    return out;
  }

  setCells(k, n) {
    if (n > kMaxCells) throw new Error(`colour level ${k}: ${n} cells, past the ${kMaxCells} this viewer ranks in 32 bits`);
    this.cells[k] = n;
  }

  // f(ref, instances) for every reference of the last level's nodes.
  forEachReference(f) {
    const words = this.lastWords;
    for (let i = 0, node = 0; i < words.length; ++node) {
      const n = popcount(words[i] & 0xff);
      for (let c = 1; c <= n; ++c) f(words[i + c], this.multiplicity[node]);
      i += 1 + n;
    }
  }

  // Level l's count section (docs/format.md, section 16) decoded: n counts
  // per node, the widths the least that hold them, the length exact.
  decodeCounts(l, bytes, nodes) {
    const where = `colour counts of level ${l}`;
    const fault = (what) => {
      throw new Error(`${where}: ${what}`);
    };
    const n = this.depth - l - 1;
    const headerBytes = 8 + Math.ceil(n / 8) * 8;
    if (bytes.length < headerBytes) fault(`section of ${bytes.length} bytes is shorter than its ${headerBytes}-byte header`);
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    if (view.getUint32(0, true) !== l + 2 || view.getUint32(4, true) !== n)
      fault(`header names levels ${view.getUint32(0, true)} (${view.getUint32(4, true)} of them) where ${l + 2} (${n}) are expected`);
    const widths = Array.from(bytes.subarray(8, 8 + n));
    widths.forEach((w, f) => {
      if (w < 1 || w > 32) fault(`width of level ${l + 2 + f} is ${w} bits, not 1 .. 32 (this viewer ranks in 32 bits)`);
    });
    for (let at = 8 + n; at < headerBytes; ++at) if (bytes[at] !== 0) fault(`header byte ${at} is not zero`);
    const record = widths.reduce((a, b) => a + b, 0);
    const length = headerBytes + Math.ceil((nodes * record) / 8);
    if (bytes.length !== length) fault(`section of ${bytes.length} bytes where ${nodes} nodes of ${record} bits need ${length}`);
    const stream = bytes.subarray(headerBytes);
    const counts = new Uint32Array(nodes * n);
    const largest = new Array(n).fill(0);
    let bit = 0;
    for (let i = 0; i < counts.length; ++i) {
      const f = i % n;
      counts[i] = readBits(stream, bit, widths[f]);
      largest[f] = Math.max(largest[f], counts[i]);
      bit += widths[f];
    }
    largest.forEach((x, f) => {
      if (Math.max(1, bitWidthExact(x)) !== widths[f]) fault(`width of level ${l + 2 + f} is ${widths[f]} bits where the largest count needs ${Math.max(1, bitWidthExact(x))}`);
    });
    if (bit % 8 && readBits(stream, bit, 8 - (bit % 8)) !== 0) fault('padding bits after the last count are not zero');
    return counts;
  }

  // A compact level's counts (one record per stored node) given to each of
  // its plain nodes. Every stored node must be one (format.md section 14:
  // each is referenced), so that every record is checked against the levels.
  expandCounts(l, bytes, stored) {
    const n = this.depth - l - 1;
    const counts = this.decodeCounts(l, bytes, stored.count);
    const reached = new Uint8Array(stored.count);
    const out = new Uint32Array(stored.of.length * n);
    stored.of.forEach((node, i) => {
      reached[node] = 1;
      out.set(counts.subarray(node * n, node * n + n), i * n);
    });
    const unreached = reached.indexOf(0);
    if (unreached >= 0) throw new Error(`colour counts of level ${l}: node ${unreached} is reached from no node of the level above`);
    return out;
  }

  // The counts of level l-1 (this.counts) against level l's nodes (words;
  // own: their counts): of level l+1 the popcounts of the children's masks
  // (bricks: their occupied octants, and of level depth their voxels), of
  // deeper levels the sums of the children's counts (checked in turn when
  // the level below those is in).
  checkCountsAbove(l, words, own) {
    const depth = this.depth, above = l - 1, n = depth - above - 1;
    const up = this.lastWords, counts = this.counts, nodeAt = this.nextNodeAt;
    const sums = new Float64Array(n);
    for (let i = 0, node = 0; i < up.length; ++node) {
      const m = popcount(up[i] & 0xff);
      sums.fill(0);
      for (let c = 1; c <= m; ++c) {
        const ref = up[i + c];
        if (l === depth - 2) {
          const lo = words[2 * ref], hi = words[2 * ref + 1];
          sums[0] += occupied(lo, hi);
          sums[1] += popcount(lo) + popcount(hi);
        } else {
          sums[0] += popcount(words[ref] & 0xff);
          for (let f = 1; f < n; ++f) sums[f] += own[nodeAt[ref] * (n - 1) + f - 1];
        }
      }
      for (let f = 0; f < n; ++f)
        if (sums[f] !== counts[node * n + f])
          throw new Error(`colour counts of level ${above}: node ${this.storedOf ? this.storedOf[node] : node}: count of level ${above + 2 + f} cells is ${counts[node * n + f]}, the levels hold ${sums[f]}`);
      i += 1 + m;
    }
  }

  // One data section (kind 8) of octree level k, every block checked;
  // returns [its words for the GPU, blockLog2, the word its block stream starts at].
  checkData(k, bytes, items) {
    const where = `colour level ${k}`;
    const fault = (what) => {
      throw new Error(`${where}: ${what}`);
    };
    const values = this.cells[k], step = this.step, maxError = this.plan.colour.maxError;
    if (items !== values) fault(`holds ${items} values, the level has ${values} cells`);
    if (bytes.length < 8) fault(`section of ${bytes.length} bytes has no header`);
    if (bytes.length >= 2 ** 29) fault(`section of ${bytes.length} bytes, past the 512 MB this viewer addresses in 32-bit bit offsets`);
    const blockLog2 = bytes[0];
    if (blockLog2 < kMinBlockLog2 || blockLog2 > kMaxBlockLog2) fault(`block of 2^${blockLog2} values outside [2^4, 2^7]`);
    if (bytes[1] !== this.plan.colour.encoding || bytes[2] !== maxError)
      fault(`encoding ${bytes[1]} with error ${bytes[2]} where the directory says ${this.plan.colour.encoding} with ${maxError}`);
    for (let at = 3; at < 8; ++at) if (bytes[at] !== 0) fault(`header byte ${at} is not zero`);
    const blockValues = 2 ** blockLog2;
    const blocks = Math.ceil(values / blockValues);
    const groups = Math.ceil(blocks / kBlocksPerGroup);
    if (Math.floor((bytes.length - 8) / 8) < groups || Math.floor(((bytes.length - 8 - 8 * groups) * 8) / kBlockHeaderBits) < blocks)
      fault(`section of ${bytes.length} bytes is too short for ${blocks} blocks`);
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    const stream = bytes.subarray(8 + 8 * groups);
    const streamBits = stream.length * 8;
    let bit = 0;
    const widthRoom = (base) => bitWidthExact(Math.floor((255 - base) / step));
    for (let b = 0; b < blocks; ++b) {
      if (b % kBlocksPerGroup === 0) {
        const at = 8 + 8 * (b / kBlocksPerGroup);
        const offset = view.getUint32(at, true) + view.getUint32(at + 4, true) * 2 ** 32;
        if (offset !== bit) fault(`group ${b / kBlocksPerGroup} starts at bit ${offset} where its blocks put it at ${bit}`);
      }
      if (streamBits - bit < kBlockHeaderBits) fault(`block ${b} runs past the end of the section`);
      const base = [0, 1, 2].map((c) => readBits(stream, bit + 8 * c, 8));
      const width = [0, 1, 2].map((c) => readBits(stream, bit + 24 + 4 * c, 4));
      bit += kBlockHeaderBits;
      const n = Math.min(blockValues, values - b * blockValues);
      for (let c = 0; c < 3; ++c)
        if (width[c] > widthRoom(base[c])) fault(`block ${b}: channel ${c} width ${width[c]} is wider than base ${base[c]} leaves room for`);
      const record = width[0] + width[1] + width[2];
      if (record > 0 && Math.floor((streamBits - bit) / record) < n) fault(`block ${b} runs past the end of the section`);
      // A value's three residuals in one read (at most 24 bits), split.
      const [w0, w1] = width, m0 = (1 << w0) - 1, m1 = (1 << w1) - 1, m2 = (1 << width[2]) - 1;
      const top = [0, 1, 2].map((c) => Math.floor((255 - base[c]) / step));  // the largest residual in range
      let lo0 = m0, lo1 = m1, lo2 = m2, hi0 = 0, hi1 = 0, hi2 = 0;
      for (let i = 0; i < n; ++i, bit += record) {
        const v = readBits(stream, bit, record);
        const q0 = v & m0, q1 = (v >>> w0) & m1, q2 = (v >>> (w0 + w1)) & m2;
        if (q0 > top[0] || q1 > top[1] || q2 > top[2]) {
          const c = q0 > top[0] ? 0 : q1 > top[1] ? 1 : 2, q = [q0, q1, q2][c];
          fault(`block ${b}: value ${i} channel ${c} is out of range (${base[c]} + ${q} x ${step} > 255)`);
        }
        lo0 = Math.min(lo0, q0), lo1 = Math.min(lo1, q1), lo2 = Math.min(lo2, q2);
        hi0 = Math.max(hi0, q0), hi1 = Math.max(hi1, q1), hi2 = Math.max(hi2, q2);
      }
      const lo = [lo0, lo1, lo2], hi = [hi0, hi1, hi2];
      for (let c = 0; c < 3; ++c)
        if (lo[c] !== 0 || bitWidthExact(hi[c]) !== width[c]) fault(`block ${b}: channel ${c} is not coded from its least value in the least width`);
    }
    if (Math.ceil(bit / 8) !== stream.length) fault(`section of ${bytes.length} bytes where its blocks end at byte ${8 + 8 * groups + Math.ceil(bit / 8)}`);
    if (bit % 8 && readBits(stream, bit, 8 - (bit % 8)) !== 0) fault('padding bits after the last block are not zero');
    // As 32-bit words, zero-padded (the stream starts on a multiple of 8 bytes).
    const padded = new Uint8Array(Math.ceil(bytes.length / 4) * 4);
    padded.set(bytes);
    return [new Uint32Array(padded.buffer), blockLog2, 2 + 2 * groups];
  }
}
