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
//     fault named, as the page shows it.
//   node tests/web_test.mjs BASE_URL PLAIN_ID COLOUR_ID COMPACT_ID...
import { planOf } from '../service/web/svdag.js';
import { LevelDecoder } from '../service/web/decode.js';

const [base, plainId, colourId, ...compactIds] = process.argv.slice(2);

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
// `change(l, groupBytes)` may garble a level's range first. Returns the decoder and the plain levels.
function decode(meta, bytes, change = () => {}) {
  const plan = planOf(meta);
  const decoder = new LevelDecoder(plan);
  const levels = [];
  plan.groups.forEach((g, l) => {
    const range = bytes.slice(g.offset, g.end);
    change(l, range, g);
    levels.push(decoder.add(l, range).words);
  });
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

function expectFault(what, meta, bytes, change, expected) {
  try {
    decode(meta, bytes, change);
  } catch (e) {
    if (!String(e.message).includes(expected)) fail(`${what}: "${e.message}", expected "${expected}"`);
    console.log(`web_test: ${what}: "${e.message}"`);
    return;
  }
  fail(`${what}: decoded without a fault`);
}

const plain = await load(plainId);
const plainBricks = bricksOf(plain.meta.header.depth, decode(plain.meta, plain.bytes).levels);
console.log(`web_test: ${plainId}: ${plainBricks.length} bricks`);

for (const id of compactIds) {
  const compact = await load(id);
  const { plan, levels } = decode(compact.meta, compact.bytes);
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
    const got = decoder.add(l, compact.bytes.slice(plan.groups[l].offset, plan.groups[l].end));
    if (got.parts) words += got.words.length;
    else stopped = l;
  }
  console.log(`web_test: ${id} expanded within 20000 words: stopped before level ${stopped}, after ${words} words`);
  if (stopped < 1 || words > 20000) fail(`${id}: the expansion did not stop at its bound`);
}

const coloured = await load(colourId);
const { plan, decoder } = decode(coloured.meta, coloured.bytes);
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
const depth = plan.depth;
expectFault('a count changed', coloured.meta, coloured.bytes, flip(2, colour.counts[2], countStream(2), 1), 'colour counts of level 1: node 1: count of level 4 cells is 15');
expectFault('a count width changed', coloured.meta, coloured.bytes, flip(3, colour.counts[3], 8, 0x20), 'colour counts of level 3');
const dataHeader = (k) => 8 + 8 * Math.ceil(Math.ceil(colour.data[k].items / 2 ** coloured.bytes[colour.data[k].offset]) / 8);
expectFault("a block header's width changed", coloured.meta, coloured.bytes, flip(depth - 2, colour.data[depth], dataHeader(depth) + 3, 0x0f), `colour level ${depth}: block 0`);
expectFault("a block's base of 255 with residuals", coloured.meta, coloured.bytes, (l, range, g) => {
  if (l === 3) range[at(g, colour.data[4]) + dataHeader(4)] = 255;
}, 'colour level 4: block 0: channel 0 width');
expectFault('a group offset changed', coloured.meta, coloured.bytes, flip(5, colour.data[6], 8, 1), 'colour level 6: group 0 starts at bit 1');
expectFault('a block size of 2^8', coloured.meta, coloured.bytes, (l, range, g) => {
  if (l === 4) range[at(g, colour.data[5])] = 8;
}, 'colour level 5: block of 2^8 values');

for (const id of compactIds) {
  const compact = await load(id);
  const cplan = planOf(compact.meta);
  const level1 = cplan.levels[1];
  // The first node of level 1: its first reference's position all ones, its transform 0.
  const refPast = (l, range, g) => {
    if (l !== 1) return;
    const o = at(g, level1);
    const header = range[o + 8] | (range[o + 9] << 8);
    let code = 0;
    for (let k = 0; k < 8 && !code; ++k) code = (header >> (2 * k)) & 3;
    const width = range[o + code - 1], tbits = range[o + 3] === 48 ? 6 : 3;
    for (let bit = 8 * (o + 10) + tbits; bit < 8 * (o + 10) + width; ++bit) range[bit >> 3] |= 1 << (bit & 7);
    for (let bit = 8 * (o + 10); bit < 8 * (o + 10) + tbits; ++bit) range[bit >> 3] &= ~(1 << (bit & 7));
  };
  expectFault(`${id}: a reference to no node of the level below`, compact.meta, compact.bytes, refPast, 'level 1 of the DAG: node at byte 0 refers to byte');
  expectFault(`${id}: reference widths not increasing`, compact.meta, compact.bytes, flip(1, level1, 0, 0xff), 'reference widths');
  expectFault(`${id}: a second group size`, compact.meta, compact.bytes, flip(2, cplan.levels[2], 3, 0x38 ^ 0x08), 'group of');
  expectFault(`${id}: an empty node header`, compact.meta, compact.bytes, (l, range, g) => {
    if (l === 1) range[at(g, level1) + 8] = range[at(g, level1) + 9] = 0;
  }, 'level 1 of the DAG: node at byte 0 is empty');
}
console.log('web_test: ok');
