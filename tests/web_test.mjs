// The viewer's decoding (service/web: svdag.js, decode.js, colour.js,
// compact.js) in Node, without a browser, against svodag-serve:
//   - a plain file, a coloured one and compact ones (8 and 48 transforms)
//     decode level by level as the page decodes them;
//   - each compact file expands to the plain file's voxels, brick for brick
//     in Morton order, and stops before a level past its bound of words;
//   - the coloured file's cell counts per level are the file's;
//   - hostile bytes (a count, a block header, a block's residual width, a
//     group offset, compact references past their level or into a node,
//     a transform outside the group) each stop the decoding with the
//     fault named, as the page shows it;
//   - hostile /meta objects (a checksum that is no ETag, a section in the
//     header, levels not root first) and hostile answers to the page's
//     requests (no body, another file's ETag or size, an error, a /meta
//     without end), from a server of its own, each stop with our message;
//   - a DAG rewritten in place between its /meta and a range, in ROOT;
//   - a compact DAG of exponentially many paths expands to few words.
//   - the coloured file converted to compact: each expanded node's counts
//     are those of the plain file's node at its place, and a changed count
//     is refused;
//   node tests/web_test.mjs BASE_URL ROOT PLAIN_ID COLOUR_ID COLOUR_COMPACT_ID COMPACT_ID...
//     (ROOT: the server's --root; COLOUR_COMPACT_ID: COLOUR_ID in the compact encoding)
import { planOf } from '../service/web/svdag.js';
import { LevelDecoder } from '../service/web/decode.js';
import { fetchRange, fetchText } from '../service/web/stream.js';
import { xxh3Hex, xxh3HexPausing } from '../service/web/xxh3.js';
import fs from 'node:fs';
import http from 'node:http';

const [base, root, plainId, colourId, colourCompactId, ...compactIds] = process.argv.slice(2);

function fail(message) {
  console.error(`web_test: FAIL: ${message}`);
  process.exit(1);
}

async function load(id) {
  const meta = await (await fetch(`${base}/v1/dags/${id}/meta`)).json();
  const bytes = new Uint8Array(await (await fetch(`${base}/v1/dags/${id}`)).arrayBuffer());
  if (bytes.length !== meta.bytes) fail(`${id}: ${bytes.length} bytes, the /meta says ${meta.bytes}`);
  return { meta, bytes };
}

// Every level of the file through a LevelDecoder, as the page streams it;
// `change(l, groupBytes)` may garble a level's range first, and the /meta's
// XXH3-64 of its sections is made the garbled bytes' (a /meta that lies
// with them, so that the checks of their structure are what is tested),
// unless `sums` is 'kept'. Returns the decoder and the plain levels.
async function decode(meta, bytes, change = () => {}, sums = 'fixed') {
  const plan = planOf(JSON.parse(JSON.stringify(meta)));
  const decoder = new LevelDecoder(plan);
  const levels = [];
  for (const [l, g] of plan.groups.entries()) {
    const range = bytes.slice(g.offset, g.end);
    change(l, range, g);
    if (sums === 'fixed') for (const s of g.sections) s.xxh3 = xxh3Hex(range.subarray(s.offset - g.offset, s.offset - g.offset + s.bytes));
    levels.push((await decoder.add(l, range)).words);
  }
  return { plan, decoder, levels };
}

// The bricks, depth first in octant order (so in Morton order): "key lo hi" each.
function bricksOf(depth, levels) {
  const out = [];
  const visit = (l, at, key) => {
    const words = levels[l];
    const mask = words[at] & 0xff;
    for (let o = 0, slot = 0; o < 8; ++o) {
      if (!((mask >> o) & 1)) continue;
      const ref = words[at + 1 + slot++];
      const k = key * 8 + o;
      if (l + 1 === depth - 2) out.push(`${k} ${levels[l + 1][2 * ref]} ${levels[l + 1][2 * ref + 1]}`);
      else visit(l + 1, ref, k);
    }
  };
  visit(0, 0, 0);
  return out;
}

async function expectFault(what, meta, bytes, change, expected, sums = 'fixed') {
  try {
    await decode(meta, bytes, change, sums);
  } catch (e) {
    if (!String(e.message).includes(expected)) fail(`${what}: "${e.message}", expected "${expected}"`);
    console.log(`web_test: ${what}: "${e.message}"`);
    return;
  }
  fail(`${what}: decoded without a fault`);
}

const plain = await load(plainId);
const plainBricks = bricksOf(plain.meta.header.depth, (await decode(plain.meta, plain.bytes)).levels);
console.log(`web_test: ${plainId}: ${plainBricks.length} bricks`);

for (const id of compactIds) {
  const compact = await load(id);
  const { plan, levels } = await decode(compact.meta, compact.bytes);
  if (!plan.compact) fail(`${id} is not compact`);
  const bricks = bricksOf(plan.depth, levels);
  const words = levels.reduce((n, w) => n + w.length, 0);
  const plainWords = plain.meta.levels.reduce((n, s) => n + s.bytes / 4, 0);
  console.log(`web_test: ${id}: ${compact.bytes.length} bytes expand to ${4 * words} bytes of plain levels (the plain file's: ${4 * plainWords})`);
  if (bricks.length !== plainBricks.length || bricks.some((b, i) => b !== plainBricks[i])) fail(`${id}: the expanded bricks are not the plain file's`);
  // A node that is its own image under a transform is reached by two
  // composed transforms, and kept twice: more words than the plain file,
  // never fewer (docs/viewing.md gives the share).
  if (words < plainWords || words > 1.25 * plainWords) fail(`${id}: expanded to ${words} words, the plain file has ${plainWords}`);
}

// An expansion past its bound stops before the level is built: the level
// of the first instance past 20000 words.
for (const id of compactIds) {
  const compact = await load(id);
  const plan = planOf(compact.meta);
  const decoder = new LevelDecoder(plan, 20000);
  let words = 0, stopped = -1;
  for (let l = 0; l < plan.groups.length && stopped < 0; ++l) {
    const got = await decoder.add(l, compact.bytes.slice(plan.groups[l].offset, plan.groups[l].end));
    if (got.parts) words += got.words.length;
    else stopped = l;
  }
  console.log(`web_test: ${id} expanded within 20000 words: stopped before level ${stopped}, after ${words} words`);
  if (stopped < 1 || words > 20000) fail(`${id}: the expansion did not stop at its bound`);
}

const coloured = await load(colourId);
const { plan, decoder } = await decode(coloured.meta, coloured.bytes);
const cells = decoder.colours.cells;
plan.colour.data.forEach((s, k) => {
  if (cells[k] !== s.items) fail(`colour level ${k}: ${cells[k]} cells, the file's section holds ${s.items}`);
});
console.log(`web_test: ${colourId}: colours of ${cells.join(', ')} cells per level`);

// Hostile bytes: one field of one section changed.
const at = (g, s) => s.offset - g.offset;
const colour = plan.colour;
const countStream = (l) => 8 + Math.ceil((plan.depth - l - 1) / 8) * 8;
const flip = (l0, section, byte, mask) => (l, range, g) => {
  if (l === l0) range[at(g, section) + byte] ^= mask;
};

// Each interior node's decoded counts (levels 1 .. depth-3), depth first in
// octant order: "level key counts" each, so files of other node orders compare.
function countsByPlace(depth, levels, decoder) {
  const out = [];
  const nodeOf = levels.map((words, l) => {
    const index = new Map();
    if (l < depth - 2) for (let i = 0; i < words.length; i += 1 + popcount8(words[i])) index.set(i, index.size);
    return index;
  });
  const visit = (l, at, key) => {
    const n = depth - l - 1;
    if (l >= 1) out.push(`${l} ${key} ${decoder.placed[l].counts.subarray(nodeOf[l].get(at) * n, nodeOf[l].get(at) * n + n).join(',')}`);
    if (l + 1 >= depth - 2) return;
    const mask = levels[l][at] & 0xff;
    for (let o = 0, slot = 0; o < 8; ++o) if ((mask >> o) & 1) visit(l + 1, levels[l][at + 1 + slot++], key * 8 + o);
  };
  visit(0, 0, 0);
  return out;
}
const popcount8 = (x) => [...Array(8).keys()].filter((b) => (x >> b) & 1).length;

{
  const compact = await load(colourCompactId);
  const got = await decode(compact.meta, compact.bytes);
  if (!got.plan.compact) fail(`${colourCompactId} is not compact`);
  const plainColoured = await decode(coloured.meta, coloured.bytes);
  const want = countsByPlace(plan.depth, plainColoured.levels, plainColoured.decoder);
  const counts = countsByPlace(got.plan.depth, got.levels, got.decoder);
  const same = counts.length === want.length && counts.every((c, i) => c === want[i]);
  console.log(`web_test: ${colourCompactId}: ${counts.length} expanded nodes' counts, ${same ? 'each' : 'not each'} the plain file's`);
  if (!same) fail(`${colourCompactId}: the expanded nodes' counts are not the plain file's`);
  const cellsOk = got.decoder.colours.cells.every((c, k) => c === cells[k]);
  if (!cellsOk) fail(`${colourCompactId}: colours of ${got.decoder.colours.cells.join(', ')} cells per level, the plain file's ${cells.join(', ')}`);
  // A count of stored node 0 of level 1 (the first bit of its stream) changed.
  const kc = got.plan.colour.counts[1];
  await expectFault('a compact count changed', compact.meta, compact.bytes, flip(1, kc, countStream(1), 1), 'colour counts of level 1: node 0: count of level 3 cells');
}
const depth = plan.depth;
await expectFault('a count changed', coloured.meta, coloured.bytes, flip(2, colour.counts[2], countStream(2), 1), 'colour counts of level 1: node 1: count of level 4 cells is 15');
await expectFault('a count width changed', coloured.meta, coloured.bytes, flip(3, colour.counts[3], 8, 0x20), 'colour counts of level 3');
const dataHeader = (k) => 8 + 8 * Math.ceil(Math.ceil(colour.data[k].items / 2 ** coloured.bytes[colour.data[k].offset]) / 8);
await expectFault("a block header's width changed", coloured.meta, coloured.bytes, flip(depth - 2, colour.data[depth], dataHeader(depth) + 3, 0x0f), `colour level ${depth}: block 0`);
await expectFault("a block's base of 255 with residuals", coloured.meta, coloured.bytes, (l, range, g) => {
  if (l === 3) range[at(g, colour.data[4]) + dataHeader(4)] = 255;
}, 'colour level 4: block 0: channel 0 width');
await expectFault('a group offset changed', coloured.meta, coloured.bytes, flip(5, colour.data[6], 8, 1), 'colour level 6: group 0 starts at bit 1');
await expectFault('a block size of 2^8', coloured.meta, coloured.bytes, (l, range, g) => {
  if (l === 4) range[at(g, colour.data[5])] = 8;
}, 'colour level 5: block of 2^8 values');

// Bytes that pass every check of their structure but are not the file's
// (a voxel of a brick, a colour's residual, a compact leaf): the /meta's
// XXH3-64 of the section tells, before they are shown.
const leafLevel = plan.levels[depth - 2], lastColour = colour.data[depth];
// The first byte of a brick that has set and clear bits, rotated: a voxel
// moved, every count the same.
const moveVoxel = (range, from) => {
  let k = from;
  while (range[k] === 0 || range[k] === 0xff) ++k;
  range[k] = ((range[k] << 1) | (range[k] >> 7)) & 0xff;
};
await expectFault('a voxel moved in a brick', coloured.meta, coloured.bytes, (l, range, g) => {
  if (l === depth - 2) moveVoxel(range, at(g, leafLevel));
}, `level ${depth - 2} of the DAG: the leaves section's bytes (${leafLevel.offset} .. ${leafLevel.offset + leafLevel.bytes}) have XXH3-64`, 'kept');
await expectFault("a colour's last residual bit", coloured.meta, coloured.bytes, (l, range, g) => {
  if (l === depth - 2) range[at(g, lastColour) + lastColour.bytes - 1] ^= 0x01;
}, `the colour-data section's bytes (${lastColour.offset} .. ${lastColour.offset + lastColour.bytes}) have XXH3-64`, 'kept');
for (const id of compactIds) {
  const compact = await load(id);
  const cplan = planOf(compact.meta);
  const leaves = cplan.levels[cplan.depth - 2];
  await expectFault(`${id}: a voxel moved in a leaf`, compact.meta, compact.bytes, (l, range, g) => {
    if (l === cplan.depth - 2) moveVoxel(range, at(g, leaves));
  }, 'the compact-leaves section', 'kept');
  const level1 = cplan.levels[1];
  // The first stored reference of level 1 wide enough for position 1 (inside
  // the first node of level 2) given position 1, transform 0.
  const firstWide = (range, o) => {
    const tbits = range[o + 3] === 48 ? 6 : 3, follows = range[o + 5] === 1;
    const width = [0, range[o], range[o + 1], follows ? tbits : range[o + 2]];
    for (let node = 0; 8 + node + 2 <= level1.bytes; ) {
      const header = range[o + 8 + node] | (range[o + 9 + node] << 8);
      let bit = 8 * (o + 8 + node) + 16;
      for (let k = 0; k < 8; ++k) {
        const code = (header >> (2 * k)) & 3;
        if (code === 0) continue;
        if (!(follows && code === 3) && width[code] > tbits) return { node, bit, width: width[code], tbits };
        bit += width[code];
      }
      node = Math.ceil(bit / 8) - o - 8;
    }
    return null;
  };
  const wide = firstWide(compact.bytes, level1.offset);
  if (!wide) fail(`${id}: no reference of level 1 holds position 1`);
  const refPast = (l, range, g) => {
    if (l !== 1) return;
    const { bit, width, tbits } = firstWide(range, at(g, level1));
    for (let b = 0; b < width; ++b)
      if (b === tbits) range[(bit + b) >> 3] |= 1 << ((bit + b) & 7);
      else range[(bit + b) >> 3] &= ~(1 << ((bit + b) & 7));
  };
  await expectFault(`${id}: a reference to no node of the level below`, compact.meta, compact.bytes, refPast, `level 1 of the DAG: node at byte ${wide.node} refers to byte 1,`);
  await expectFault(`${id}: reference widths not increasing`, compact.meta, compact.bytes, flip(1, level1, 0, 0xff), 'reference widths');
  await expectFault(`${id}: a second group size`, compact.meta, compact.bytes, flip(2, cplan.levels[2], 3, 0x38 ^ 0x08), 'group of');
  await expectFault(`${id}: an empty node header`, compact.meta, compact.bytes, (l, range, g) => {
    if (l === 1) range[at(g, level1) + 8] = range[at(g, level1) + 9] = 0;
  }, 'level 1 of the DAG: node at byte 0 is empty');
  // The layouts (docs/format.md, section 14): a layout byte of 3, layout 0 beside 1 or 2,
  // and code 3 on a first child.
  await expectFault(`${id}: an unknown layout`, compact.meta, compact.bytes, (l, range, g) => {
    if (l === 1) range[at(g, level1) + 5] = 3;
  }, 'level 1 of the DAG: layout 3 is unknown (0, 1 or 2)');
  await expectFault(`${id}: layout 0 beside 1`, compact.meta, compact.bytes, (l, range, g) => {
    if (l === 1) range[at(g, level1) + 5] = 0;
  }, 'level 1 of the DAG: layout 0 where level 0 has 1');
  await expectFault(`${id}: a first child that follows`, compact.meta, compact.bytes, (l, range, g) => {
    if (l !== 1) return;
    const o = at(g, level1) + 8, header = range[o] | (range[o + 1] << 8);
    const edited = header | (3 << ((31 - Math.clz32(header & -header)) & ~1));
    range[o] = edited & 0xff, range[o + 1] = edited >> 8;
  }, 'level 1 of the DAG: node at byte 0: its first child follows (code 3), but follows no sibling');
}
// Hostile /meta objects: what planOf refuses, with its message.
function expectPlanFault(what, change, expected) {
  const meta = JSON.parse(JSON.stringify(coloured.meta));
  change(meta);
  try {
    planOf(meta);
  } catch (e) {
    if (e.constructor !== Error || !e.message.includes(expected)) fail(`${what}: ${e.constructor.name} "${e.message}", expected "${expected}"`);
    console.log(`web_test: ${what}: "${e.message}"`);
    return;
  }
  fail(`${what}: planned without a fault`);
}
expectPlanFault('a checksum with a line break', (m) => (m.checksum = '0123\n4567'), 'checksum "0123\\n4567" is not 16 hex digits');
expectPlanFault('no checksum', (m) => delete m.checksum, 'checksum undefined is not 16 hex digits');
expectPlanFault('a level in the section table', (m) => (m.levels[1].offset = 80), "overlaps the section before it or the file's header and section table");
expectPlanFault('a level without its XXH3-64', (m) => delete m.levels[2].xxh3, `interior section at ${coloured.meta.levels[2].offset} (${coloured.meta.levels[2].bytes} bytes) has no XXH3-64 of 16 hex digits`);
expectPlanFault('a colour section without its XXH3-64', (m) => (m.attributes[0].sections[3].xxh3 = 'x'), `colour-counts section at ${coloured.meta.attributes[0].sections[3].offset} (${coloured.meta.attributes[0].sections[3].bytes} bytes) has no XXH3-64`);
expectPlanFault('a colour section of level -1', (m) => {
  m.attributes[0].sections.push({ ...m.attributes[0].sections[3], level: -1, offset: 8 * Math.ceil(m.bytes / 8) });
  m.bytes += 8 * Math.ceil(m.bytes / 8) + 200;
}, 'colour-counts section of level -1 is not a section');
// Level 0 moved past the file's end (the file made longer to hold it): its range after level 1's.
expectPlanFault('level 0 after level 1', (m) => {
  const end = 8 * Math.ceil(m.bytes / 8);
  m.levels[0].offset = end;
  m.bytes = end + m.levels[0].bytes;
}, "before the end of level 0's");

// Hostile answers, from a server of our own: each ends with our message, not a TypeError.
const answers = {
  '/empty': (res) => res.writeHead(204).end(),
  '/other-etag': (res) => res.writeHead(206, { 'Content-Range': 'bytes 0-3/100', ETag: '"0000000000000002"' }).end(Buffer.alloc(4)),
  '/other-size': (res) => res.writeHead(206, { 'Content-Range': 'bytes 0-3/99', ETag: '"0000000000000001"' }).end(Buffer.alloc(4)),
  '/error': (res) => res.writeHead(500, { 'Content-Type': 'application/json' }).end('{"error": "the DAG x is not valid: x.svdag: file is truncated"}'),
  '/endless': (res) => {
    res.writeHead(200, { 'Content-Type': 'application/json' });
    const more = () => res.write(Buffer.alloc(64 * 1024, 32), () => !res.destroyed && setImmediate(more));
    res.on('close', () => res.destroy());
    more();
  },
};
const server = http.createServer((req, res) => answers[req.url](res));
await new Promise((resolve) => server.listen(0, '127.0.0.1', resolve));
const own = `http://127.0.0.1:${server.address().port}`;
async function expectRefused(what, request, expected) {
  try {
    await request();
  } catch (e) {
    if (e.constructor.name !== 'StreamError' || !e.message.includes(expected)) fail(`${what}: ${e.constructor.name} "${e.message}", expected "${expected}"`);
    console.log(`web_test: ${what}: "${e.message}"`);
    return;
  }
  fail(`${what}: accepted`);
}
const file = { checksum: '0000000000000001', bytes: 100 };
const range = (path) => () => fetchRange(own + path, file, 0, 4, () => {});
await expectRefused('a range answered with no body', range('/empty'), 'the server answered 204 to a range of the DAG');
await expectRefused("a range of another file's ETag", range('/other-etag'), 'the DAG changed on the server while it streamed');
await expectRefused("a range of another file's size", range('/other-size'), 'the DAG changed on the server while it streamed');
await expectRefused('a range answered with an error', range('/error'), 'answered 500 to a range of the DAG: the DAG x is not valid: x.svdag: file is truncated');
// No body reads as an empty text (which the page then calls no JSON), not a TypeError.
if ((await fetchText(`${own}/empty`, 1000).catch((e) => `${e.constructor.name} ${e.message}`)) !== '') fail('a /meta with no body: not read as empty');
await expectRefused('a /meta without end', () => fetchText(`${own}/endless`, 2 ** 20), 'the answer passes 1048576 bytes');
// A long section's checksum pauses every 8 MB (the page's events run
// between), and is xxHash's (XXH3_64bits of libxxhash 0.8.1 on these bytes).
{
  const long = new Uint8Array(17 * 2 ** 20).map((_, i) => Math.imul(i, 2654435761) >>> 24);
  let pauses = 0;
  const sum = await xxh3HexPausing(long, async () => ++pauses);
  console.log(`web_test: XXH3-64 of 17 MB: ${sum}, ${pauses} pauses`);
  if (sum !== '1134711f55d5878a' || sum !== xxh3Hex(long) || pauses !== 2) fail(`XXH3-64 of 17 MB with pauses: ${sum} after ${pauses} pauses, in one go ${xxh3Hex(long)}`);
}

// A plan of compact levels `parts` (Uint8Arrays) back to back, as planOf gives one.
function compactPlan(parts) {
  const plan = { depth: parts.length + 1, compact: true, colour: null, levels: [], groups: [] };
  let offset = 0;
  for (const b of parts) {
    const section = { kind: 'compact', offset, bytes: b.length, xxh3: xxh3Hex(b) };
    plan.levels.push(section);
    plan.groups.push({ offset, end: offset + b.length, bytes: b.length, sections: [section] });
    offset += b.length;
  }
  return plan;
}

// A compact DAG of 21 levels whose one node per level refers to the one
// node below it in all 8 octants, under 8 transforms: 8^19 paths, but
// at most 48 (node, transform) instances a level, so the expansion is
// small and quick (it keeps each instance once, never each path).
{
  const fanDepth = 21, transforms = [0, 9, 18, 27, 36, 45, 5, 14];
  const parts = [];
  for (let l = 0; l < fanDepth - 2; ++l) {
    const b = new Uint8Array(16);
    b.set([6, 7, 8, 48, l === 0 ? 3 : 0]);  // widths 6, 7, 8; the full group; root transform 3
    b[8] = b[9] = 0x55;  // every octant a 6-bit reference: position 0, a transform
    transforms.forEach((t, k) => {
      for (let i = 0; i < 6; ++i) if ((t >> i) & 1) b[(80 + 6 * k + i) >> 3] |= 1 << ((80 + 6 * k + i) & 7);
    });
    parts.push(b);
  }
  parts.push(new Uint8Array(new Uint32Array([1, 0x8000]).buffer));  // one leaf of no symmetry
  const fanDecoder = new LevelDecoder(compactPlan(parts), 2 ** 20);
  let words = 0;
  for (const [l, b] of parts.entries()) words += (await fanDecoder.add(l, b)).words.length;
  console.log(`web_test: a compact DAG of 8^19 paths expands to ${words} words`);
  if (words > (fanDepth - 2) * 48 * 9 + 48 * 2) fail(`a compact DAG of 8^19 paths expanded to ${words} words, past 48 instances a level`);
}

// A compact level of more nodes than its budget can build (30000 of 3
// bytes, one referred to, in 20000 words): it stops as a level past the
// budget, before its nodes are all read in as objects (or a Map is filled
// past its 2^24 entries, a RangeError).
{
  const level = (nodes) => {
    const b = new Uint8Array(8 + 3 * nodes);
    b.set([8, 9, 10, 48, 0]);  // widths 8, 9, 10; the full group
    for (let i = 0; i < nodes; ++i) b[8 + 3 * i] = 1;  // octant 0, an 8-bit reference to node 0, transform 0
    return b;
  };
  const parts = [level(1), level(30000), level(1), new Uint8Array(new Uint32Array([1, 0]).buffer)];
  const manyDecoder = new LevelDecoder(compactPlan(parts), 20000);
  let stopped = -1;
  for (let l = 0; l < parts.length && stopped < 0; ++l) if (!(await manyDecoder.add(l, parts[l])).parts) stopped = l;
  console.log(`web_test: a compact level of 30000 nodes in 20000 words: stopped before level ${stopped}`);
  if (stopped !== 1) fail(`a compact level of 30000 nodes in 20000 words: stopped before level ${stopped}, not 1`);
}

// A DAG rewritten in place (the same inode) between its /meta and a range:
// by a valid other file, then cut short (no longer valid): the range is
// refused, with the server's reason for the second.
{
  const path = `${root}/rewritten.svdag`;
  fs.copyFileSync(`${root}/${plainId}.svdag`, path);
  const rplan = planOf(await (await fetch(`${base}/v1/dags/rewritten/meta`)).json());
  const g = rplan.groups[2];
  const rangeOfRewritten = () => fetchRange(`${base}/v1/dags/rewritten`, rplan, g.offset, g.bytes, () => {});
  if ((await rangeOfRewritten()).length !== g.bytes) fail('a range of the file before it is rewritten');
  fs.writeFileSync(path, fs.readFileSync(`${root}/${colourId}.svdag`));
  await expectRefused('a DAG rewritten in place by another', rangeOfRewritten, 'the DAG changed on the server while it streamed');
  fs.writeFileSync(path, fs.readFileSync(`${root}/${plainId}.svdag`).subarray(0, g.end));
  await expectRefused('a DAG rewritten in place and cut short', rangeOfRewritten, 'a range of the DAG: the DAG rewritten is not valid: rewritten.svdag: ');
  fs.unlinkSync(path);
}

server.close();
console.log('web_test: ok');
