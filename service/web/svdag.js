// What the viewer knows of the .svdag file (docs/format.md), from GET
// /v1/dags/{id}/meta: the grid and where each section lies. Version 1 has
// interior levels and a leaf level; a later file may add sections (colour
// attributes, another encoding) as further kinds, which a plan carries
// along as `sections` of their own and this viewer leaves out.

export const kMaxDepth = 21;

// The plan of a DAG from its /meta: the levels root first, as the file
// holds them.
export function planOf(meta) {
  const header = meta.header || {};
  const depth = header.depth;
  if (!Number.isInteger(depth) || depth < 3 || depth > kMaxDepth) throw new Error(`the DAG's depth ${depth} is not 3..${kMaxDepth}`);
  const levels = [];
  const sections = [];
  for (const s of meta.levels || []) {
    if (s.kind === 'interior' || s.kind === 'leaves') levels.push(s);
    else sections.push(s);
  }
  if (levels.length !== depth - 1) throw new Error(`the DAG has ${levels.length} levels, its depth ${depth} needs ${depth - 1}`);
  levels.forEach((s, i) => {
    const kind = i === depth - 2 ? 'leaves' : 'interior';
    if (s.level !== i || s.kind !== kind) throw new Error(`level ${i} of the /meta is not the ${kind} level`);
    if (!(s.bytes > 0) || s.bytes % (kind === 'leaves' ? 8 : 4) !== 0) throw new Error(`level ${i}: ${s.bytes} bytes`);
  });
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
