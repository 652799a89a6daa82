// A version-2 file's compact levels (docs/format.md, section 14: nodes of
// bit-packed references, each a byte offset or leaf index with a cube
// transform) expanded level by level, root first, to the plain layout the
// shader walks (svdag.js checkLevel): each (node, composed transform) the
// walk from the root meets becomes one plain node, its children in real
// octant order, as decodeCompactDag (formats/compact_walk.cpp) visits them.
// The plain levels are those of the plain file of the same voxels (its
// nodes in another order), so the GPU holds what the plain file would.
// Before any of it is used every byte is checked as parseCompact checks it
// for bounds and references: each prefix (widths 1 <= w1 < w2 < w3 <= 64,
// group 8 or 48 on every level, the root transform on level 0 alone, zero
// bytes zero), each node (header not 0, no reference cut short, transforms
// below the group size), each reference (an interior one at the start of a
// node of the level below, a leaf one below the leaf count), one root node.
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

export class CompactExpander {
  // maxWords: the most plain words the texture may hold (the budget): an
  // expansion past it stops before it is built (a hostile file's nodes,
  // each reached by many transforms, could otherwise fill the memory).
  constructor(plan, maxWords = Infinity) {
    this.depth = plan.depth;
    this.maxWords = maxWords;
    this.words = 0;  // of the levels expanded
    this.group = 0;
    this.above = null;  // the last level: {nodes, instances, words}
  }

  // Level l's compact bytes; returns the plain words of level l (their
  // references filled in when level l+1 comes), each plain node's stored
  // node ({of, count}) and whether the words of
  // level l-1, which this call completes, changed (to go to the GPU again);
  // or {words: null} when the expansion would pass maxWords or the 2^24
  // nodes a level may expand to here (a JavaScript Map's most entries).
  addLevel(l, bytes) {
    const leaves = l === this.depth - 2;
    let level;
    try {
      level = leaves ? this.leafLevel(l, bytes) : this.interiorLevel(l, bytes);
    } catch (e) {
      if (e === kTooLarge) return { words: null, abovePatched: false };
      throw e;
    }
    // The instances of this level: (node, transform) pairs, each once, in
    // the order the level above meets them.
    const instances = [], index = new Map();
    let words = this.words;  // with this level's instances so far
    const instance = (node, t) => {
      const key = node * 48 + t;
      let i = index.get(key);
      if (i === undefined) {
        words += leaves ? 2 : 1 + level.nodes[node].refs.length;
        if (instances.length >= kMaxInstances || words > this.maxWords) throw kTooLarge;
        index.set(key, (i = instances.push([node, t]) - 1));
      }
      return i;
    };
    const children = [];  // per instance of the level above: its children's instances, real octant order
    try {
      this.instancesOf(l, level, leaves, instance, children);
    } catch (e) {
      if (e === kTooLarge) return { words: null, abovePatched: false };
      throw e;
    }
    return this.plainLevel(l, level, leaves, instances, children);
  }

  // The instances of level l the level above reaches, and each one's children.
  instancesOf(l, level, leaves, instance, children) {
    if (l === 0) {
      if (level.nodes.length !== 1) throw new Error(`level 0 of the DAG: ${level.nodes.length} nodes, not one root`);
      instance(0, level.rootTransform);
    } else {
      const above = this.above;
      // The references of the level above, each into this level.
      for (const node of above.nodes)
        for (const r of node.refs) {
          const child = leaves ? (r.position < level.count ? r.position : undefined) : level.nodeAt.get(r.position);
          if (child === undefined)
            throw new Error(`level ${l - 1} of the DAG: node at byte ${node.at} refers to ${leaves ? 'leaf' : 'byte'} ${r.position}, not a ${leaves ? 'leaf' : 'node'} of level ${l}`);
          r.child = child;
        }
      for (const [n, t] of above.instances) {
        const node = above.nodes[n];
        const kids = [];
        for (let o = 0; o < 8; ++o) {
          const r = node.byOctant[tables.octantFrom[t][o]];
          if (r) kids.push(instance(r.child, tables.compose[t][r.transform]));
        }
        children.push(kids);
      }
    }
  }

  plainLevel(l, level, leaves, instances, children) {
    // This level's plain words: a node's mask in real octants, then its
    // references (filled when the next level is in); a leaf's brick transformed.
    let words;
    if (leaves) {
      words = new Uint32Array(2 * instances.length);
      instances.forEach(([n, t], i) => words.set(transformBrick(t, level.masks[2 * n], level.masks[2 * n + 1]), 2 * i));
    } else {
      const starts = [];
      let size = 0;
      for (const [n] of instances) starts.push(size), (size += 1 + level.nodes[n].refs.length);
      words = new Uint32Array(size);
      instances.forEach(([n, t], i) => {
        let mask = 0;
        for (let o = 0; o < 8; ++o) if (level.nodes[n].byOctant[tables.octantFrom[t][o]]) mask |= 1 << o;
        words[starts[i]] = mask;
      });
      level.starts = starts;
    }
    // The level above's references, now that this level's places are known.
    if (l > 0) {
      const above = this.above;
      above.instances.forEach((_, i) => children[i].forEach((c, k) => (above.words[above.starts[i] + 1 + k] = leaves ? c : level.starts[c])));
    }
    this.above = { nodes: level.nodes, instances, words, starts: level.starts };
    this.words += words.length;
    // Each plain node's stored node (its colour counts, which no transform changes).
    const stored = { of: Uint32Array.from(instances, ([n]) => n), count: leaves ? level.count : level.nodes.length };
    return { words, abovePatched: l > 0, stored };
  }

  // An interior level's prefix and nodes: {nodes: [{at, refs, byOctant}], nodeAt: byte -> node, rootTransform}.
  interiorLevel(l, bytes) {
    const where = `level ${l} of the DAG`;
    const fault = (what) => {
      throw new Error(`${where}: ${what}`);
    };
    if (bytes.length < 8) fault(`${bytes.length} bytes, shorter than its 8-byte prefix`);
    const [w1, w2, w3, group, root] = bytes;
    if (!(w1 >= 1 && w1 < w2 && w2 < w3 && w3 <= 64)) fault(`reference widths ${w1}, ${w2}, ${w3} are not increasing in 1 .. 64`);
    if (group !== 8 && group !== 48) fault(`group of ${group} transforms, not 8 or 48`);
    if (l === 0) this.group = group;
    else if (group !== this.group) fault(`group of ${group} transforms where level 0 has ${this.group}`);
    if (l === 0 ? root >= group : root !== 0) fault(`root transform ${root} ${l === 0 ? 'is not in the group' : 'on a level below the root'}`);
    if (bytes[5] | bytes[6] | bytes[7]) fault('prefix bytes 5 .. 7 are not zero');
    const width = [0, w1, w2, w3];
    const tbits = group === 48 ? 6 : 3;
    const body = bytes.subarray(8);
    const end = body.length;
    const nodes = [], nodeAt = new Map();
    // Each node is an instance (every node below the root is referred to)
    // of at least two plain words: past these the level cannot be built,
    // so its nodes are not all read in (nor a Map past its 2^24 entries).
    const most = Math.min(kMaxInstances, Math.floor((this.maxWords - this.words) / 2));
    for (let at = 0; at < end; ) {
      if (nodes.length >= most) throw kTooLarge;
      if (end - at < 2) fault(`node at byte ${at} is cut short`);
      const header = body[at] | (body[at + 1] << 8);
      if (header === 0) fault(`node at byte ${at} is empty`);
      const node = { at, refs: [], byOctant: new Array(8).fill(null) };
      let bit = 8 * at + 16;
      for (let o = 0; o < 8; ++o) {
        const code = (header >> (2 * o)) & 3;
        if (code === 0) continue;
        const w = width[code];
        if (8 * end - bit < w) fault(`node at byte ${at} is cut short`);
        const lo = readBits(body, bit, Math.min(w, 32)), hi = w > 32 ? readBits(body, bit + 32, w - 32) : 0;
        bit += w;
        const transform = lo % 2 ** tbits;
        if (transform >= group) fault(`node at byte ${at}: octant ${o}'s transform ${transform} is not in the group of ${group}`);
        // Past 2^53 a position lies past any level: keep it as such.
        const position = hi >= 2 ** 21 ? Infinity : (hi * 2 ** 32 + lo - transform) / 2 ** tbits;
        const r = { position, transform, child: -1 };
        node.refs.push(r);
        node.byOctant[o] = r;
      }
      nodeAt.set(at, nodes.push(node) - 1);
      at = Math.ceil(bit / 8);
    }
    return { nodes, nodeAt, rootTransform: root };
  }

  leafLevel(l, bytes) {
    if (bytes.length % 8 !== 0) throw new Error(`leaf level ${l} of the DAG: ${bytes.length} bytes, not whole leaves`);
    const masks = new Uint32Array(bytes.buffer, bytes.byteOffset, bytes.length / 4);
    return { masks, count: masks.length / 2, nodes: [] };
  }
}
