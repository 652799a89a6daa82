#version 300 es
// One primary ray per pixel through the DAG's levels in uNodes, the walk of
// render/traverse.h (RayWalk) in 32-bit arithmetic: a stack of the nodes on
// the path, children front to back, an empty child crossed in one step,
// planes met at one time t(k) = (k - o) / |d| wherever they are used, ties
// crossed one axis at a time, the walk in a grid mirrored so that no
// direction is negative. It stops at the first set cube that is a voxel, no
// wider than the cone uConeSlope * t (level of detail), or whose level is not
// loaded yet (so the picture is whole at every stage of the stream). The
// hit is shaded as `svodag render` shades it (render/shading.cpp, Lambert),
// with the colour of the cell it hit where the file has colours: the cell's
// rank from the counts on its path (ColourAttribute::rank), its value from
// its block (ColourAttribute::value), sRGB decoded to linear light.
precision highp float;
precision highp int;
precision highp usampler2D;

const int kMaxDepth = 21;
const int kMaxSteps = 4096;
const float kFar = 3.0e38;  // the time of planes the ray never meets

// Every loaded level's 32-bit words, level l from word uLevelBase[l], the
// texture's rows 2^uRowShift words wide; a leaf is two words, low first.
uniform usampler2D uNodes;
uniform int uRowShift;
uniform int uLevelBase[kMaxDepth];
uniform int uDepth;   // the grid is 2^uDepth voxels a side; levels 0 .. uDepth-2
uniform int uLoaded;  // levels 0 .. uLoaded-1 are in uNodes
// The camera in voxel space (render/camera.h, CameraRays).
uniform vec3 uEye, uForward, uRight, uUp;
uniform float uTanHalfFov, uAspect;
uniform vec2 uSize;
uniform float uConeSlope;  // 0: every ray down to its voxel
uniform vec3 uLight;       // unit, towards the light
uniform int uMaxSteps;     // at most kMaxSteps: the steps a ray may take
// Colour (colour.js, tracer.js), words in uNodes: per DAG level l (1 ..
// depth-3) the word of its node-index table (per 32 words: the node starts
// before them, a bit per start) and of its counts (depth-l-1 per node);
// per octree level k the word of its data section, of its block stream,
// its block size (log 2) and its cell count.
uniform ivec4 uLevelAux[kMaxDepth];
uniform ivec4 uColourLevel[kMaxDepth + 1];
uniform int uColours;   // 1: shade with the file's colours
uniform int uMaxError;  // of the colour's encoding; 0: lossless

out vec4 outColour;

uint wordAt(int index) {
  int rowMask = (1 << uRowShift) - 1;
  return texelFetch(uNodes, ivec2(index & rowMask, index >> uRowShift), 0).r;
}

// GLSL ES 3.00 has no bitCount or findMSB.
int bitCount8(uint x) {
  x = x - ((x >> 1) & 0x55u);
  x = (x & 0x33u) + ((x >> 2) & 0x33u);
  return int((x + (x >> 4)) & 0x0fu);
}
int highestBit(int x) {  // x > 0; the steps are as many as the result, mostly few
  int b = 0;
  while ((x >> (b + 1)) != 0) ++b;
  return b;
}

// The 8-bit mask of the non-zero bytes of a brick (two words).
uint nonZeroBytes(uint lo, uint hi) {
  uint m = 0u;
  for (int k = 0; k < 4; ++k) {
    if (((lo >> (8 * k)) & 0xffu) != 0u) m |= 1u << k;
    if (((hi >> (8 * k)) & 0xffu) != 0u) m |= 1u << (k + 4);
  }
  return m;
}

// Walk state, as RayWalk's: the mirrored corner c of the cube the walk is
// in, 2^shift wide, and the stack of the nodes above it.
int stackRef[kMaxDepth];  // interior nodes: the word of their header
uint stackMask[kMaxDepth];
uint brickLo, brickHi;  // the brick on the path (its node is stackMask[1])
ivec3 c;
int shift;
float t;
int axis;
bool starting;
vec3 base, speedInv;
ivec3 fixedCell;
int flip;

float planeTime(int a, int k) { return (float(k) - base[a]) * speedInv[a]; }

void pickChild() {
  int width = 1 << shift;
  for (int a = 0; a < 3; ++a) {
    float m = planeTime(a, c[a] + width);
    bool upper = m < t || (starting && m == t) || ((fixedCell[a] >> shift) & 1) != 0;
    if (upper) c[a] += width;
  }
}

// Enters the child `octant` (real, not mirrored) of the node at stack[shift].
void descend(int octant) {
  int level = uDepth - 1 - shift;
  uint mask = stackMask[shift];
  if (shift == 1) {  // the brick's 2x2x2 groups: a byte each
    uint word = octant < 4 ? brickLo : brickHi;
    stackMask[0] = (word >> (8 * (octant & 3))) & 0xffu;
  } else {
    int at = stackRef[shift] + 1 + bitCount8(mask & ((1u << octant) - 1u));
    int ref = int(wordAt(at));
    if (level + 1 < uDepth - 2) {
      int child = uLevelBase[level + 1] + ref;
      stackRef[shift - 1] = child;
      stackMask[shift - 1] = wordAt(child) & 0xffu;
    } else {
      int leaf = uLevelBase[uDepth - 2] + 2 * ref;
      brickLo = wordAt(leaf);
      brickHi = wordAt(leaf + 1);
      stackMask[shift - 1] = nonZeroBytes(brickLo, brickHi);
    }
  }
  shift -= 1;
  pickChild();
}

// --- colour (docs/format.md, section 16) ---------------------------------------

int bitCount32(uint x) {
  x = x - ((x >> 1) & 0x55555555u);
  x = (x & 0x33333333u) + ((x >> 2) & 0x33333333u);
  return int((((x + (x >> 4)) & 0x0f0f0f0fu) * 0x01010101u) >> 24);
}

// `width` (0 .. 32) bits from bit `bit` of the words from `base`, least significant first.
uint bitsAt(int base, uint bit, int width) {
  if (width == 0) return 0u;
  int word = base + int(bit >> 5);
  uint shiftIn = bit & 31u;
  uint v = wordAt(word) >> shiftIn;
  if (int(shiftIn) + width > 32) v |= wordAt(word + 1) << (32u - shiftIn);
  return width == 32 ? v : v & ((1u << uint(width)) - 1u);
}

// The node index of word `ref` of interior level `l`.
uint nodeIndex(int l, int ref) {
  int table = uLevelAux[l].x + 2 * (ref >> 5);
  uint below = (1u << uint(ref & 31)) - 1u;
  return wordAt(table) + uint(bitCount32(wordAt(table + 1) & below));
}

int occupiedOctants(uint lo, uint hi) { return bitCount8(nonZeroBytes(lo, hi)); }

// The cells of octree level k below the node `ref` of DAG level j.
uint countBelow(int j, int ref, int k) {
  if (k == j) return 1u;
  if (j == uDepth - 2) {
    int leaf = uLevelBase[j] + 2 * ref;
    uint lo = wordAt(leaf), hi = wordAt(leaf + 1);
    return uint(k == uDepth ? bitCount32(lo) + bitCount32(hi) : occupiedOctants(lo, hi));
  }
  if (k == j + 1) return uint(bitCount8(wordAt(uLevelBase[j] + ref) & 0xffu));
  int n = uDepth - j - 1;
  return wordAt(uLevelAux[j].y + int(nodeIndex(j, ref)) * n + (k - j - 2));
}

int octantOf(ivec3 cell, int bit) {
  return ((cell.x >> bit) & 1) | (((cell.y >> bit) & 1) << 1) | (((cell.z >> bit) & 1) << 2);
}

// The Morton rank of the set cell `cell` of octree level k >= 1.
uint rankOf(int k, ivec3 cell) {
  int brick = uDepth - 2;
  uint index = 0u;
  int node = uLevelBase[0], ref = 0;
  for (int l = 0; l < kMaxDepth; ++l) {
    if (l >= k || l >= brick) break;
    uint mask = wordAt(node) & 0xffu;
    int slot = bitCount8(mask & ((1u << octantOf(cell, k - 1 - l)) - 1u));
    for (int s = 0; s < 7; ++s) {
      if (s >= slot) break;
      index += countBelow(l + 1, int(wordAt(node + 1 + s)), k);
    }
    ref = int(wordAt(node + 1 + slot));
    if (l + 1 < brick) node = uLevelBase[l + 1] + ref;
  }
  if (k <= brick) return index;
  int leaf = uLevelBase[brick] + 2 * ref;
  uint lo = wordAt(leaf), hi = wordAt(leaf + 1);
  int octant = octantOf(cell, k - 1 - brick);
  if (k == brick + 1) return index + uint(bitCount8(nonZeroBytes(lo, hi) & ((1u << octant) - 1u)));
  int bit = 8 * octant + octantOf(cell, 0);
  uint below = bit < 32 ? uint(bitCount32(lo & ((1u << uint(bit)) - 1u))) : uint(bitCount32(lo) + bitCount32(hi & ((1u << uint(bit - 32)) - 1u)));
  return index + below;
}

// The 8-bit sRGB value of rank `rank` of octree level k, from its block.
uvec3 valueOf(int k, uint rank) {
  ivec4 level = uColourLevel[k];
  int stream = level.y, blockLog2 = level.z;
  uint block = rank >> uint(blockLog2);
  uint bit = wordAt(level.x + 2 + 2 * int(block >> 3));  // the group's first block (the low word)
  uint blockValues = 1u << uint(blockLog2);
  for (uint b = block & ~7u; b < block; ++b) {  // at most 7 full blocks before it in its group
    uint w = bitsAt(stream, bit + 24u, 12);
    bit += 36u + blockValues * ((w & 15u) + ((w >> 4) & 15u) + (w >> 8));
  }
  uint base = bitsAt(stream, bit, 24);
  uint w = bitsAt(stream, bit + 24u, 12);
  ivec3 width = ivec3(int(w & 15u), int((w >> 4) & 15u), int(w >> 8));
  bit += 36u + (rank & (blockValues - 1u)) * uint(width.x + width.y + width.z);
  uint step = uint(2 * uMaxError + 1);
  uvec3 v;
  for (int c = 0; c < 3; ++c) {
    uint q = bitsAt(stream, bit, width[c]);
    bit += uint(width[c]);
    v[c] = min(255u, ((base >> uint(8 * c)) & 255u) + q * step + uint(uMaxError));
  }
  return v;
}

float srgbToLinear(float c) {
  return c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
}

void main() {
  // The ray through the pixel's centre, as CameraRays::direction: x right,
  // y down from the top row.
  float px = gl_FragCoord.x, py = uSize.y - gl_FragCoord.y;
  float u = (2.0 * px / uSize.x - 1.0) * uTanHalfFov * uAspect;
  float v = (1.0 - 2.0 * py / uSize.y) * uTanHalfFov;
  vec3 d = normalize(uForward + uRight * u + uUp * v);
  vec3 background = vec3(0.11, 0.118, 0.141);
  outColour = vec4(background, 1.0);

  int gridSize = 1 << uDepth;
  flip = 0;
  bool moving[3];
  vec3 mo;
  t = 0.0;
  axis = -1;
  float tExit = kFar;
  for (int a = 0; a < 3; ++a) {
    moving[a] = abs(d[a]) >= 1.17549435e-38;
    mo[a] = uEye[a];
    if (moving[a] && d[a] < 0.0) {
      flip |= 1 << a;
      mo[a] = float(gridSize) - uEye[a];
    }
    base[a] = moving[a] ? mo[a] : -kFar;
    speedInv[a] = moving[a] ? 1.0 / abs(d[a]) : 1.0;
    fixedCell[a] = moving[a] ? 0 : int(floor(mo[a]));
    if (!moving[a]) {
      if (!(mo[a] >= 0.0 && mo[a] < float(gridSize))) return;
      continue;
    }
    // Into the grid: the ray starts where it enters it.
    float t0 = (0.0 - mo[a]) * speedInv[a], t1 = (float(gridSize) - mo[a]) * speedInv[a];
    if (t0 > t) {
      t = t0;
      axis = a;
    }
    tExit = min(tExit, t1);
  }
  if (!(t <= tExit) || uLoaded < 1) return;

  c = ivec3(0);
  shift = uDepth - 1;
  starting = true;
  stackRef[shift] = uLevelBase[0];
  stackMask[shift] = wordAt(uLevelBase[0]) & 0xffu;
  pickChild();

  bool hit = false;
  int step = 0;
  for (; step < kMaxSteps && step < uMaxSteps; ++step) {
    int width = 1 << shift;
    int octant = (((c.x >> shift) & 1) | (((c.y >> shift) & 1) << 1) | (((c.z >> shift) & 1) << 2)) ^ flip;
    if (((stackMask[shift] >> octant) & 1u) != 0u) {
      int childLevel = uDepth - shift;  // the DAG level the child's data would be in
      if (shift == 0 || float(width) <= uConeSlope * t || (childLevel >= uLoaded && childLevel <= uDepth - 2)) {
        hit = true;
        break;
      }
      descend(octant);
      continue;
    }
    // Past the empty cube, through the exit plane met first (ties: the
    // lowest axis first).
    float e0 = planeTime(0, c.x + width), e1 = planeTime(1, c.y + width), e2 = planeTime(2, c.z + width);
    float tNearXY = min(e0, e1);
    float tNext = min(tNearXY, e2);
    if (!(tNext < kFar)) break;
    bool onZ = e2 < tNearXY, onY = e1 < e0 && !onZ, onX = !onZ && !onY;
    ivec3 n = c + ivec3(onX ? width : 0, onY ? width : 0, onZ ? width : 0);
    if (((n.x | n.y | n.z) >> uDepth) != 0) break;
    t = max(t, tNext);
    axis = onZ ? 2 : (onY ? 1 : 0);
    starting = false;
    // The node whose mid-plane that is: the highest bit that changed.
    int up = highestBit((c.x ^ n.x) | (c.y ^ n.y) | (c.z ^ n.z));
    shift = up;
    c = n & ivec3(~((1 << up) - 1));
  }
  // A ray that ran out of steps is neither hit nor miss: magenta, never
  // the background, so the picture does not pass for a whole one.
  if (!hit && step >= min(kMaxSteps, uMaxSteps)) outColour = vec4(1.0, 0.0, 1.0, 1.0);
  if (!hit) return;

  // The face the ray entered its cube through (render/shading.cpp).
  int a = axis < 0 ? 0 : axis;
  vec3 normal = vec3(0.0);
  if (axis >= 0) normal[a] = ((flip >> a) & 1) != 0 ? 1.0 : -1.0;
  else normal[a] = d[a] > 0.0 ? -1.0 : 1.0;
  float direct = max(0.0, dot(normal, uLight));
  float shade = 0.22 + 0.78 * direct;
  vec3 albedo = vec3(0.86, 0.80, 0.70);
  int k = uDepth - shift;  // the octree level of the cube hit
  if (uColours == 1 && k >= 1 && (k <= uLoaded || uLoaded == uDepth - 1)) {
    // The cube's real (not mirrored) cell at its level.
    int width = 1 << shift;
    ivec3 corner = c;
    for (int i = 0; i < 3; ++i)
      if (((flip >> i) & 1) != 0) corner[i] = gridSize - c[i] - width;
    uint rank = rankOf(k, corner >> shift);
    // A rank past its level cannot come from checked counts: magenta, not
    // a read past the level's colours.
    if (rank >= uint(uColourLevel[k].w)) {
      outColour = vec4(1.0, 0.0, 1.0, 1.0);
      return;
    }
    vec3 srgb = vec3(valueOf(k, rank)) / 255.0;
    albedo = vec3(srgbToLinear(srgb.r), srgbToLinear(srgb.g), srgbToLinear(srgb.b));
  }
  outColour = vec4(clamp(albedo * shade, 0.0, 1.0), 1.0);
}
