// What the viewer knows of the .svdag file (docs/format.md), from GET
// /v1/dags/{id}/meta: the grid and where each section lies. Version 1 has
// interior levels and a leaf level; a later file may add sections (colour
// attributes, another encoding) as further kinds, which a plan carries
// along as `sections` of their own and this viewer leaves out.

export const kMaxDepth = 21;

// The plan of a DAG from its /meta: the levels root first, as the file
// holds them.
export function planOf(meta) {
  const object = (x) => typeof x === 'object' && x !== null && !Array.isArray(x);
  if (!object(meta) || !object(meta.header) || !Array.isArray(meta.levels) || !meta.levels.every(object))
    throw new Error('the /meta is not an object with a header and a list of sections');
  const header = meta.header;
  const depth = header.depth;
  if (!Number.isInteger(depth) || depth < 3 || depth > kMaxDepth) throw new Error(`the DAG's depth ${depth} is not 3..${kMaxDepth}`);
  const finite = (x) => typeof x === 'number' && Number.isFinite(x);
  if (!Array.isArray(header.origin) || header.origin.length !== 3 || !header.origin.every(finite) || !(finite(header.voxel_size) && header.voxel_size > 0))
    throw new Error(`the /meta's grid (origin ${JSON.stringify(header.origin)}, voxel size ${header.voxel_size}) is not three finite numbers and a positive one`);
  const levels = [];
  const sections = [];
  for (const s of meta.levels) {
    if (s.kind === 'interior' || s.kind === 'leaves') levels.push(s);
    else sections.push(s);
  }
  if (levels.length !== depth - 1) throw new Error(`the DAG has ${levels.length} levels, its depth ${depth} needs ${depth - 1}`);
  levels.forEach((s, i) => {
    const kind = i === depth - 2 ? 'leaves' : 'interior';
    if (s.level !== i || s.kind !== kind) throw new Error(`level ${i} of the /meta is not the ${kind} level`);
    if (!(s.bytes > 0) || s.bytes % (kind === 'leaves' ? 8 : 4) !== 0) throw new Error(`level ${i}: ${s.bytes} bytes`);
  });
  // Every section where the file has room for it, in order, none overlapping:
  // a /meta that says otherwise would have the page read other bytes as a level.
  if (!Number.isSafeInteger(meta.bytes) || meta.bytes <= 0) throw new Error(`the /meta gives the file ${meta.bytes} bytes`);
  let end = 0;
  for (const s of [...meta.levels].sort((a, b) => a.offset - b.offset)) {
    const what = `the /meta's ${s.kind} section at ${s.offset} (${s.bytes} bytes)`;
    if (!Number.isSafeInteger(s.offset) || !Number.isSafeInteger(s.bytes) || s.offset % 4 !== 0 || s.bytes < 0)
      throw new Error(`${what} is not a 4-aligned byte range`);
    if (s.offset < end) throw new Error(`${what} overlaps the section before it`);
    if (s.offset + s.bytes > meta.bytes) throw new Error(`${what} runs past the file's ${meta.bytes} bytes`);
    end = s.offset + s.bytes;
  }
  return {
    id: meta.id,
    bytes: meta.bytes,
    checksum: meta.checksum,
    depth,
    origin: header.origin,
    voxelSize: header.voxel_size,
    levels,
    sections,
  };
}

// The box of the set voxels as far as interior levels 0 .. last of `words`
// (one Uint32Array per level) show it: cubes of 2^(depth-last-1) voxels.
// What a fit camera frames before the deep levels are in.
export function coarseBox(plan, words, last) {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  const visit = (level, word, corner) => {
    const mask = words[level][word] & 0xff;
    const half = 2 ** (plan.depth - level - 1);
    let rank = 0;
    for (let octant = 0; octant < 8; ++octant) {
      if (!((mask >> octant) & 1)) continue;
      const child = [0, 1, 2].map((a) => corner[a] + ((octant >> a) & 1) * half);
      const ref = words[level][word + 1 + rank++];
      if (level < last) {
        visit(level + 1, ref, child);
      } else {
        for (let a = 0; a < 3; ++a) lo[a] = Math.min(lo[a], child[a]), hi[a] = Math.max(hi[a], child[a] + half);
      }
    }
  };
  visit(0, 0, [0, 0, 0]);
  return { lo, hi };
}

// Checks level l's words (a Uint32Array) as the shader will walk them, before
// they go to the GPU: interior nodes a non-zero 8-bit mask and its references
// back to back to the level's end, leaves non-zero; and the references of
// level l-1 (`above`, checked before) each a node of this level. So no
// bytes, however garbled, make a ray read outside the levels or a wrong
// node: a level that breaks this stops the stream with a message.
// Returns what checkLevel needs of it for level l+1.
export function checkLevel(plan, l, words, above) {
  const where = `level ${l} of the DAG`;
  const isNode = new Uint8Array(words.length);  // interior: a node starts at this word
  if (l === plan.depth - 2) {
    for (let i = 0; i < words.length; i += 2)
      if ((words[i] | words[i + 1]) === 0) throw new Error(`${where}: leaf ${i / 2} is empty`);
  } else {
    for (let i = 0; i < words.length; ) {
      const mask = words[i];
      if (mask === 0 || mask > 0xff) throw new Error(`${where}: word ${i} is not a node's child mask (${mask})`);
      isNode[i] = 1;
      i += 1 + popcount8(mask);
      if (i > words.length) throw new Error(`${where}: the node at its end runs past it`);
    }
  }
  if (above) {
    const leaves = l === plan.depth - 2;
    for (let i = 0; i < above.words.length; ) {
      const count = popcount8(above.words[i]);
      for (let k = 1; k <= count; ++k) {
        const ref = above.words[i + k];
        const ok = leaves ? ref < words.length / 2 : ref < words.length && isNode[ref] === 1;
        if (!ok) throw new Error(`level ${l - 1} of the DAG: word ${i + k} refers to ${ref}, not a ${leaves ? 'leaf' : 'node'} of level ${l}`);
      }
      i += 1 + count;
    }
  }
  return { words };
}

function popcount8(x) {
  let n = 0;
  for (; x; x &= x - 1) ++n;
  return n;
}
