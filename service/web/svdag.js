// What the viewer knows of the .svdag file (docs/format.md), from GET
// /v1/dags/{id}/meta: the grid and where each section lies. The levels are
// plain (kinds 1 and 2) or compact (kinds 4 and 5, expanded by compact.js);
// a colour file (section 16) adds its directory, count and data sections,
// which the /meta lists under its colour attribute. Each DAG level l is
// fetched as one range with the colour sections that follow it in the file
// (section 13: a prefix that ends with them is a coloured level of detail).

export const kMaxDepth = 21;
const kHeaderBytes = 80, kTableEntryBytes = 40;  // docs/format.md, sections 3 and 4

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
  const plainKinds = ['interior', 'leaves'], compactKinds = ['compact-interior', 'compact-leaves'];
  for (const s of meta.levels) {
    if (plainKinds.includes(s.kind) || compactKinds.includes(s.kind)) levels.push(s);
    else sections.push(s);
  }
  if (levels.length !== depth - 1) throw new Error(`the DAG has ${levels.length} levels, its depth ${depth} needs ${depth - 1}`);
  const compact = compactKinds.includes(levels[0].kind);
  const kinds = compact ? compactKinds : plainKinds;
  levels.forEach((s, i) => {
    const kind = i === depth - 2 ? kinds[1] : kinds[0];
    if (s.level !== i || s.kind !== kind) throw new Error(`level ${i} of the /meta is not the ${kind} level`);
    const unit = compact ? (kind === kinds[1] ? 8 : 1) : kind === kinds[1] ? 8 : 4;
    if (!(s.bytes > 0) || s.bytes % unit !== 0) throw new Error(`level ${i}: ${s.bytes} bytes`);
  });
  const colour = colourOf(meta, depth);
  // Every section where the file has room for it, in order, none overlapping:
  // a /meta that says otherwise would have the page read other bytes as a level.
  if (!Number.isSafeInteger(meta.bytes) || meta.bytes <= 0) throw new Error(`the /meta gives the file ${meta.bytes} bytes`);
  // The ETag the ranges are asked with (If-Range): a header checksum's 16 hex
  // digits, so no /meta can put a quote or a line break into a request.
  if (typeof meta.checksum !== 'string' || !/^[0-9a-f]{16}$/.test(meta.checksum))
    throw new Error(`the /meta's checksum ${JSON.stringify(meta.checksum)} is not 16 hex digits`);
  const all = [...meta.levels, ...(colour ? colour.sections : [])];
  // No section inside the 80-byte header or the table of (at least) the sections listed.
  let end = kHeaderBytes + kTableEntryBytes * all.length;
  const fetched = new Set([...levels, ...(colour ? colour.sections : [])]);
  for (const s of all.sort((a, b) => a.offset - b.offset)) {
    const what = `the /meta's ${s.kind} section at ${s.offset} (${s.bytes} bytes)`;
    // Its XXH3-64, which the page checks the bytes it gets against (decode.js).
    if (fetched.has(s) && !(typeof s.xxh3 === 'string' && /^[0-9a-f]{16}$/.test(s.xxh3))) throw new Error(`${what} has no XXH3-64 of 16 hex digits`);
    if (!Number.isSafeInteger(s.offset) || !Number.isSafeInteger(s.bytes) || s.offset % 4 !== 0 || s.bytes < 0)
      throw new Error(`${what} is not a 4-aligned byte range`);
    if (s.offset < end) throw new Error(`${what} overlaps the section before it or the file's header and section table`);
    if (s.offset + s.bytes > meta.bytes) throw new Error(`${what} runs past the file's ${meta.bytes} bytes`);
    end = s.offset + s.bytes;
  }
  const groups = groupsOf(levels, colour, depth);
  // Root first, each range after the one before: the page reads the first
  // ones as one prefix, and a range's bytes are its sections' alone.
  groups.forEach((g, l) => {
    if (l > 0 && g.offset < groups[l - 1].end)
      throw new Error(`the /meta puts level ${l}'s sections (bytes ${g.offset} .. ${g.end}) before the end of level ${l - 1}'s (${groups[l - 1].end}): not root first`);
  });
  return {
    id: meta.id,
    bytes: meta.bytes,
    checksum: meta.checksum,
    depth,
    origin: header.origin,
    voxelSize: header.voxel_size,
    compact,
    levels,
    colour,
    groups,
    sections,
  };
}

// The colour attribute's sections from the /meta (docs/format.md, section
// 16), or null without one: {encoding, maxError, directory, counts[l] (l =
// 1 .. depth-3), data[k] (k = 0 .. depth), sections}.
function colourOf(meta, depth) {
  if (meta.attributes === undefined) return null;
  if (!Array.isArray(meta.attributes)) throw new Error('the /meta\'s attributes are not a list');
  const attribute = meta.attributes.find((a) => typeof a === 'object' && a !== null && a.name === 'colour');
  if (!attribute) return null;
  const encodings = { lossless: 1, 'bounded-error': 2 };
  const maxError = attribute.max_error;
  if (!(attribute.encoding in encodings) || !Number.isInteger(maxError) || maxError < 0 || maxError > 255 || (attribute.encoding === 'lossless') !== (maxError === 0))
    throw new Error(`the /meta's colour is encoded "${attribute.encoding}" with error ${maxError}, which this viewer does not read`);
  if (!Array.isArray(attribute.sections)) throw new Error('the /meta lists no colour sections');
  const colour = { encoding: encodings[attribute.encoding], maxError, directory: null, counts: [], data: [], sections: attribute.sections };
  for (const s of attribute.sections) {
    const what = `the /meta's ${s && s.kind} section of level ${s && s.level}`;
    if (typeof s !== 'object' || s === null || !Number.isInteger(s.level) || s.level < 0 || !Number.isSafeInteger(s.items) || s.items < 0) throw new Error(`${what} is not a section`);
    const slot = s.kind === 'colour-directory' ? null : s.kind === 'colour-counts' ? colour.counts : s.kind === 'colour-data' ? colour.data : undefined;
    if (slot === undefined) throw new Error(`${what} is of no kind this viewer knows`);
    if (slot === null) {
      if (colour.directory) throw new Error(`${what} is a second directory`);
      colour.directory = s;
    } else {
      if (slot[s.level]) throw new Error(`${what} is there twice`);
      slot[s.level] = s;
    }
  }
  const missing = (what, from, to, slot) => {
    for (let l = from; l <= to; ++l) if (!slot[l]) throw new Error(`the /meta lists no colour ${what} of level ${l}`);
    if (slot.length > to + 1) throw new Error(`the /meta lists colour ${what} of level ${slot.length - 1}, past ${to}`);
  };
  if (!colour.directory || colour.directory.bytes !== 72) throw new Error('the /meta lists no colour directory of 72 bytes');
  missing('counts', 1, depth - 3, colour.counts);
  missing('data', 0, depth, colour.data);
  if (colour.counts[0]) throw new Error('the /meta lists colour counts of level 0');
  return colour;
}

// Per DAG level l, the sections fetched with it (its level, its counts and
// the colours of the octree levels its masks give) and the one byte range
// [offset, end) that holds them ({offset, end, bytes, sections}); the
// directory goes with level 0.
function groupsOf(levels, colour, depth) {
  return levels.map((level, l) => {
    const parts = [level];
    if (colour) {
      if (l === 0) parts.push(colour.directory, colour.data[0], colour.data[1]);
      else if (l < depth - 2) parts.push(colour.counts[l], colour.data[l + 1]);
      else parts.push(colour.data[depth - 1], colour.data[depth]);
    }
    const offset = Math.min(...parts.map((s) => s.offset));
    const end = Math.max(...parts.map((s) => s.offset + s.bytes));
    return { offset, end, bytes: end - offset, sections: parts };
  });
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
