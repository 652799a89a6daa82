// A version-2 file's compact levels (docs/format.md, section 14: nodes of
// bit-packed references, each a byte offset or leaf index with a cube
// transform) expanded level by level, root first, to the plain layout the
// shader walks (svdag.js checkLevel): each (node, composed transform) the
// walk from the root meets becomes one plain node, its children in real
// octant order, as decodeCompactDag (formats/compact_walk.cpp) visits them.
// The plain levels are those of the plain file of the same voxels (its
// nodes in another order), so the GPU holds what the plain file would.
// Before any of it is used every byte is checked as parseCompact checks it
// for bounds and references: each prefix (widths 1 <= w1 < w2 < w3 <= 64 in
// layouts 0 and 2, 1 <= w1 < w2 <= 64 and w3 = 0 in layout 1, group 8 or 48 on
// every level, layout 0 on every level or on none, the root transform on level 0 alone, zero
// bytes zero), each node (header not 0, no reference cut short, no first
// child that follows, transforms below the group size), each reference (an
// interior one at the start of a node of the level below, a leaf one below
// the leaf count; a layout-1 "follows" child, code 3, is the node after the
// earlier sibling's furthest into the level below), one root node.
// Not checked: the canonical order (the re-encoding), which neither bounds
// nor the picture depend on.

import { readBits } from './colour.js';

const kMaxInstances = 2 ** 24;
const kTooLarge = new Error('the expansion passes its bound');

const kPermutations = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];

// transformCoords of core/symmetry.cpp: coordinate i of the image is
// coordinate perm[i] of the source, mirrored when bit i of t is set.
function transformCoords(t, c, n) {
  const perm = kPermutations[Math.floor(t / 8)];
  return [0, 1, 2].map((i) => ((t >> i) & 1 ? n - 1 - c[perm[i]] : c[perm[i]]));
}

const tables = (() => {
  const octant = [], brickBit = [], compose = [], octantFrom = [];
  for (let t = 0; t < 48; ++t) {
    octant.push([...Array(8).keys()].map((o) => {
      const c = transformCoords(t, [o & 1, (o >> 1) & 1, (o >> 2) & 1], 2);
      return c[0] | (c[1] << 1) | (c[2] << 2);
    }));
    brickBit.push([...Array(64).keys()].map((b) => {
      const c = transformCoords(t, [(b & 1) | (((b >> 3) & 1) << 1), ((b >> 1) & 1) | (((b >> 4) & 1) << 1), ((b >> 2) & 1) | (((b >> 5) & 1) << 1)], 4);
      return (c[0] & 1) | ((c[1] & 1) << 1) | ((c[2] & 1) << 2) | ((c[0] >> 1) << 3) | ((c[1] >> 1) << 4) | ((c[2] >> 1) << 5);
    }));
  }
  // The group acts faithfully on the 8 corners: the octant tables name a transform.
  const named = new Map(octant.map((o, t) => [o.join(), t]));
  for (let a = 0; a < 48; ++a) compose.push([...Array(48).keys()].map((b) => named.get(octant[b].map((q) => octant[a][q]).join())));
  const inverse = [...Array(48).keys()].map((t) => compose[t].indexOf(0));
  for (let t = 0; t < 48; ++t) octantFrom.push([...Array(8).keys()].map((o) => octant[inverse[t]][o]));
  return { brickBit, compose, octantFrom };
})();

// A brick (two words, low first) under transform t.
function transformBrick(t, lo, hi) {
  const out = [0, 0], bits = tables.brickBit[t];
  for (const [word, first] of [[lo, 0], [hi, 32]])
    for (let x = word >>> 0; x; x &= x - 1) {
      const to = bits[first + 31 - Math.clz32(x & -x)];  // the lowest set bit's
      out[to >> 5] |= 1 << (to & 31);
    }
  return [out[0] >>> 0, out[1] >>> 0];
}

// A column of numbers that grows by doubling: a level's nodes and
// references in typed arrays, a few bytes each, not an object each.
class Column {
  constructor(Type, capacity = 1024) {
    this.Type = Type;
    this.data = new Type(capacity);
    this.length = 0;
  }
  push(value) {
    if (this.length === this.data.length) {
      const bigger = new this.Type(2 * this.data.length);
      bigger.set(this.data);
      this.data = bigger;
    }
    this.data[this.length++] = value;
  }
  done() {
    return this.data.subarray(0, this.length);
  }
}

// Set bits below octant o of an 8-bit mask: a node's reference index for o.
const kBelow = Uint8Array.from({ length: 256 * 8 }, (_, i) => {
  let m = (i >> 3) & ((1 << (i & 7)) - 1), c = 0;
  for (; m; m &= m - 1) ++c;
  return c;
});

export class CompactExpander {
  // maxWords: the most plain words the texture may hold (the budget): an
  // expansion past it stops before it is built (a hostile file's nodes,
  // each reached by many transforms, could otherwise fill the memory).
  constructor(plan, maxWords = Infinity) {
    this.depth = plan.depth;
    this.maxWords = maxWords;
    this.words = 0;  // of the levels expanded
    this.group = 0;
    this.above = null;  // the last level: {level, node, transform, words, starts}
  }

  // Level l's compact bytes; returns the plain words of level l (their
  // references filled in when level l+1 comes), each plain node's stored
  // node ({of, count}) and whether the words of
  // level l-1, which this call completes, changed (to go to the GPU again);
  // or {words: null} when the expansion would pass maxWords or the 2^24
  // nodes a level may expand to here (a JavaScript Map's most entries).
  addLevel(l, bytes) {
    const leaves = l === this.depth - 2;
    try {
      const level = leaves ? this.leafLevel(l, bytes) : this.interiorLevel(l, bytes);
      // The instances of this level: (node, transform) pairs, each once, in
      // the order the level above meets them.
      const node = new Column(Uint32Array), transform = new Column(Uint8Array), index = new Map();
      let words = this.words;  // with this level's instances so far
      const instance = (n, t) => {
        const key = n * 48 + t;
        let i = index.get(key);
        if (i === undefined) {
          words += leaves ? 2 : 1 + level.refStart[n + 1] - level.refStart[n];
          if (node.length >= kMaxInstances || words > this.maxWords) throw kTooLarge;
          index.set(key, (i = node.length));
          node.push(n), transform.push(t);
        }
        return i;
      };
      const children = this.instancesOf(l, level, leaves, instance);
      return this.plainLevel(l, level, leaves, { node: node.done(), transform: transform.done() }, children);
    } catch (e) {
      if (e === kTooLarge) return { words: null, abovePatched: false };
      throw e;
    }
  }

  // The instances of level l the level above reaches, and each one's
  // children's instances in real octant order ({start, of}: instance i's
  // are of[start[i] .. start[i + 1]]).
  instancesOf(l, level, leaves, instance) {
    if (l === 0) {
      if (level.count !== 1) throw new Error(`level 0 of the DAG: ${level.count} nodes, not one root`);
      instance(0, level.rootTransform);
      return null;
    }
    const above = this.above, a = above.level;
    // The references of the level above, each into this level.
    for (let n = 0; n < a.count; ++n)
      for (let r = a.refStart[n]; r < a.refStart[n + 1]; ++r) {
        if (a.follows[r]) {
          // The node after the earlier sibling's furthest into the level below.
          let furthest = 0;
          for (let k = a.refStart[n]; k < r; ++k) furthest = Math.max(furthest, a.child[k]);
          const child = furthest + 1;
          if (child >= level.count)
            throw new Error(`level ${l - 1} of the DAG: node at byte ${a.at[n]}: a child follows the last ${leaves ? 'leaf' : 'node'} of level ${l}`);
          a.child[r] = child;
          continue;
        }
        const position = a.position[r];
        const child = leaves ? (position < level.count ? position : -1) : level.nodeAt(position);
        if (child < 0)
          throw new Error(`level ${l - 1} of the DAG: node at byte ${a.at[n]} refers to ${leaves ? 'leaf' : 'byte'} ${position}, not a ${leaves ? 'leaf' : 'node'} of level ${l}`);
        a.child[r] = child;
      }
    const start = new Uint32Array(above.node.length + 1), of = new Column(Uint32Array);
    for (let i = 0; i < above.node.length; ++i) {
      const n = above.node[i], t = above.transform[i], mask = a.mask[n], from = tables.octantFrom[t];
      for (let o = 0; o < 8; ++o) {
        const q = from[o];
        if (!((mask >> q) & 1)) continue;
        const r = a.refStart[n] + kBelow[(mask << 3) | q];
        of.push(instance(a.child[r], tables.compose[t][a.transform[r]]));
      }
      start[i + 1] = of.length;
    }
    return { start, of: of.done() };
  }

  plainLevel(l, level, leaves, instances, children) {
    // This level's plain words: a node's mask in real octants, then its
    // references (filled when the next level is in); a leaf's brick transformed.
    const count = instances.node.length;
    let words, starts = null;
    if (leaves) {
      words = new Uint32Array(2 * count);
      for (let i = 0; i < count; ++i) {
        const n = instances.node[i];
        words.set(transformBrick(instances.transform[i], level.masks[2 * n], level.masks[2 * n + 1]), 2 * i);
      }
    } else {
      starts = new Uint32Array(count);
      let size = 0;
      for (let i = 0; i < count; ++i) {
        const n = instances.node[i];
        starts[i] = size;
        size += 1 + level.refStart[n + 1] - level.refStart[n];
      }
      words = new Uint32Array(size);
      for (let i = 0; i < count; ++i) {
        const mask = level.mask[instances.node[i]], from = tables.octantFrom[instances.transform[i]];
        let real = 0;
        for (let o = 0; o < 8; ++o) if ((mask >> from[o]) & 1) real |= 1 << o;
        words[starts[i]] = real;
      }
    }
    // The level above's references, now that this level's places are known.
    if (l > 0) {
      const above = this.above;
      for (let i = 0; i < above.node.length; ++i)
        for (let k = children.start[i]; k < children.start[i + 1]; ++k) {
          const c = children.of[k];
          above.words[above.starts[i] + 1 + k - children.start[i]] = leaves ? c : starts[c];
        }
    }
    this.above = { level, node: instances.node, transform: instances.transform, words, starts };
    this.words += words.length;
    // Each plain node's stored node (its colour counts, which no transform changes).
    const stored = { of: instances.node, count: level.count };
    return { words, abovePatched: l > 0, stored };
  }

  // An interior level's prefix and nodes, as columns: node n starts at byte
  // at[n] with octant mask mask[n]; its references (in octant order) are
  // refStart[n] .. refStart[n + 1], each a position, a transform and (once
  // the level below is read) the child's index there.
  interiorLevel(l, bytes) {
    const where = `level ${l} of the DAG`;
    const fault = (what) => {
      throw new Error(`${where}: ${what}`);
    };
    if (bytes.length < 8) fault(`${bytes.length} bytes, shorter than its 8-byte prefix`);
    const [w1, w2, w3, group, root, layout] = bytes;
    if (layout > 2) fault(`layout ${layout} is unknown (0, 1 or 2)`);
    // Layout 2 codes a level as 0 does; 0 is never mixed with 1 or 2 (their once-runs' orders differ).
    if (l === 0) this.layout = layout;
    else if ((layout === 0) !== (this.layout === 0)) fault(`layout ${layout} where level 0 has ${this.layout}`);
    const follows = layout === 1;
    if (follows ? !(w1 >= 1 && w1 < w2 && w2 <= 64 && w3 === 0) : !(w1 >= 1 && w1 < w2 && w2 < w3 && w3 <= 64))
      fault(`reference widths ${w1}, ${w2}, ${w3} are not ${follows ? 'two increasing in 1 .. 64 and a 0' : 'increasing in 1 .. 64'}`);
    if (group !== 8 && group !== 48) fault(`group of ${group} transforms, not 8 or 48`);
    if (l === 0) this.group = group;
    else if (group !== this.group) fault(`group of ${group} transforms where level 0 has ${this.group}`);
    if (l === 0 ? root >= group : root !== 0) fault(`root transform ${root} ${l === 0 ? 'is not in the group' : 'on a level below the root'}`);
    if (bytes[6] | bytes[7]) fault('prefix bytes 6 .. 7 are not zero');
    const tbits = group === 48 ? 6 : 3;
    const width = [0, w1, w2, follows ? tbits : w3];
    const body = bytes.subarray(8);
    const end = body.length;
    const at = new Column(Uint32Array), mask = new Column(Uint8Array), refStart = new Column(Uint32Array);
    const position = new Column(Float64Array), transform = new Column(Uint8Array), followsOf = new Column(Uint8Array);
    refStart.push(0);
    // Each node is an instance (every node below the root is referred to)
    // of at least two plain words: past these the level cannot be built,
    // so its nodes are not all read in.
    const most = Math.min(kMaxInstances, Math.floor((this.maxWords - this.words) / 2));
    for (let offset = 0; offset < end; ) {
      if (at.length >= most) throw kTooLarge;
      if (end - offset < 2) fault(`node at byte ${offset} is cut short`);
      const header = body[offset] | (body[offset + 1] << 8);
      if (header === 0) fault(`node at byte ${offset} is empty`);
      if (follows && ((header >> (31 - Math.clz32(header & -header) & ~1)) & 3) === 3)
        fault(`node at byte ${offset}: its first child follows (code 3), but follows no sibling`);
      let bit = 8 * offset + 16, octants = 0;
      for (let o = 0; o < 8; ++o) {
        const code = (header >> (2 * o)) & 3;
        if (code === 0) continue;
        const w = width[code];
        if (8 * end - bit < w) fault(`node at byte ${offset} is cut short`);
        const lo = readBits(body, bit, Math.min(w, 32)), hi = w > 32 ? readBits(body, bit + 32, w - 32) : 0;
        bit += w;
        const t = lo % 2 ** tbits;
        if (t >= group) fault(`node at byte ${offset}: octant ${o}'s transform ${t} is not in the group of ${group}`);
        // Past 2^53 a position lies past any level: keep it as such.
        position.push(hi >= 2 ** 21 ? Infinity : (hi * 2 ** 32 + lo - t) / 2 ** tbits);
        transform.push(t);
        followsOf.push(follows && code === 3 ? 1 : 0);
        octants |= 1 << o;
      }
      at.push(offset), mask.push(octants), refStart.push(position.length);
      offset = Math.ceil(bit / 8);
    }
    const starts = at.done();
    // The node starting at byte p, or -1: the starts are increasing.
    const nodeAt = (p) => {
      let lo = 0, hi = starts.length - 1;
      while (lo <= hi) {
        const mid = (lo + hi) >> 1;
        if (starts[mid] === p) return mid;
        if (starts[mid] < p) lo = mid + 1;
        else hi = mid - 1;
      }
      return -1;
    };
    return {
      count: starts.length, at: starts, mask: mask.done(), refStart: refStart.done(),
      position: position.done(), transform: transform.done(), follows: followsOf.done(), child: new Int32Array(position.length),
      nodeAt, rootTransform: root,
    };
  }

  leafLevel(l, bytes) {
    if (bytes.length % 8 !== 0) throw new Error(`leaf level ${l} of the DAG: ${bytes.length} bytes, not whole leaves`);
    const masks = new Uint32Array(bytes.buffer, bytes.byteOffset, bytes.length / 4);
    return { masks, count: masks.length / 2 };
  }
}
