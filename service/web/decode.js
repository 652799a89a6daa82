// DAG level l's bytes (its range of the file: the level and its colour
// sections, svdag.js groupsOf) checked and made into what the GPU holds of
// it (tracer.js place): the plain words the shader walks (a compact level
// expanded, compact.js) and, with colour, the colour words (colour.js).
// The one path from the fetched bytes to the texture, for the page and for
// tests/web_test.mjs.

import { checkLevel } from './svdag.js';
import { ColourStream } from './colour.js';
import { CompactExpander } from './compact.js';
import { xxh3HexPausing } from './xxh3.js';

// Between 8 MB of a checksum: the page's events (a drag, a redraw) run.
const pause = () => new Promise((resolve) => setTimeout(resolve, 0));

export class LevelDecoder {
  // maxWords: the words the texture may hold (a compact level expanded past them is not built).
  constructor(plan, maxWords = Infinity) {
    this.plan = plan;
    this.colours = plan.colour ? new ColourStream(plan) : null;
    this.expander = plan.compact ? new CompactExpander(plan, maxWords) : null;
    this.checked = null;  // the level before, checked
    this.placed = [];     // each level's parts
  }

  // Levels in order, root first. Resolves to {parts, words, above}: above,
  // the parts of level l-1 when this level completed them (a compact
  // level's references), to go to the GPU again; else null; parts null when
  // a compact level's expansion passes maxWords. Rejects on any fault.
  async add(l, bytes) {
    const plan = this.plan, g = plan.groups[l];
    const part = (s) => bytes.subarray(s.offset - g.offset, s.offset - g.offset + s.bytes);
    let words, above = null, stored = null;
    if (this.expander) {
      const expanded = this.expander.addLevel(l, part(plan.levels[l]));
      if (!expanded.words) return { parts: null, words: null, above: null };
      words = expanded.words;
      stored = expanded.stored;
      if (expanded.abovePatched) above = this.placed[l - 1];
    } else {
      const level = part(plan.levels[l]);
      words = new Uint32Array(level.buffer, level.byteOffset, level.byteLength / 4);
    }
    this.checked = checkLevel(plan, l, words, this.checked);
    const parts = { level: words, starts: null, counts: null, data: [] };
    if (this.colours) {
      const c = plan.colour, depth = plan.depth;
      if (l === 0) this.colours.checkDirectory(part(c.directory));
      const ks = l === 0 ? [0, 1] : l < depth - 2 ? [l + 1] : [depth - 1, depth];
      const got = this.colours.addLevel(l, words, {
        counts: l >= 1 && l <= depth - 3 ? part(c.counts[l]) : null,
        data: ks.map((k) => [k, part(c.data[k]), c.data[k].items]),
      }, stored);
      parts.starts = got.starts;
      parts.counts = got.counts;
      parts.data = got.data.map(([k, w, blockLog2, streamWord]) => [k, w, blockLog2, streamWord, this.colours.cells[k]]);
    }
    // Last, so that a fault the checks name is named: bytes that pass them
    // and are not the file's (a proxy, a cache, a file rewritten in place
    // while a range of it is sent) are never shown as the file.
    for (const s of g.sections) {
      const sum = await xxh3HexPausing(part(s), pause);
      if (sum !== s.xxh3)
        throw new Error(`level ${l} of the DAG: the ${s.kind} section's bytes (${s.offset} .. ${s.offset + s.bytes}) have XXH3-64 ${sum}, the /meta says ${s.xxh3}: they are not the file's bytes (reload the page)`);
    }
    this.placed.push(parts);
    return { parts, words, above };
  }
}
