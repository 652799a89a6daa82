#include "formats/encodings.h"

#include <bit>
#include <cstring>

#include "core/error.h"

namespace svodag {

std::string encodingName(Encoding e) {
  switch (e) {
    case Encoding::PointerSvo: return "pointer SVO";
    case Encoding::MaskPointerSvo: return "mask-pointer SVO";
    case Encoding::BreadthFirstSvo: return "breadth-first SVO";
    case Encoding::MaskPointerDag: return "mask-pointer DAG";
  }
  return "?";
}

std::string encodingKey(Encoding e) {
  switch (e) {
    case Encoding::PointerSvo: return "pointer_svo";
    case Encoding::MaskPointerSvo: return "mask_pointer_svo";
    case Encoding::BreadthFirstSvo: return "breadth_first_svo";
    case Encoding::MaskPointerDag: return "mask_pointer_dag";
  }
  return "?";
}

namespace {

class ByteWriter {
 public:
  // Each encoder knows its size up front: reserved once, a large encoding
  // never holds its old and its grown buffer at the same time.
  explicit ByteWriter(uint64_t size) { bytes.reserve(size_t(size)); }
  template <class T>
  void put(T value) {
    const size_t at = bytes.size();
    bytes.resize(at + sizeof(T));
    std::memcpy(bytes.data() + at, &value, sizeof(T));
  }
  std::vector<uint8_t> bytes;
};

class ByteReader {
 public:
  ByteReader(std::span<const uint8_t> bytes, std::string what) : bytes_(bytes), what_(std::move(what)) {}

  template <class T>
  T get(uint64_t at) const {
    if (at > bytes_.size() || sizeof(T) > bytes_.size() - at)
      throw Error(ErrorKind::Format, what_ + ": read of " + std::to_string(sizeof(T)) + " bytes at offset " +
                                         std::to_string(at) + " is past the end (" + std::to_string(bytes_.size()) + " bytes)");
    T value;
    std::memcpy(&value, bytes_.data() + at, sizeof(T));
    return value;
  }
  size_t size() const { return bytes_.size(); }
  [[noreturn]] void fail(const std::string& fault) const { throw Error(ErrorKind::Format, what_ + ": " + fault); }

 private:
  std::span<const uint8_t> bytes_;
  std::string what_;
};

bool isEmpty(const Svo& svo) { return svo.interior.empty() || svo.interior[0].empty(); }

int interiorLevelsOf(int depth) {
  if (depth < kMinDepth || depth > kMaxDepth) throw Error(ErrorKind::Usage, "depth " + std::to_string(depth) + " is out of range");
  return depth - kBrickLog2;
}

// --- pointer-only SVO --------------------------------------------------------

void decodePointerNode(const ByteReader& in, uint64_t wordOffset, int level, int interiorLevels, uint64_t key,
                       std::vector<Brick>& out) {
  if (level == interiorLevels) {
    const uint64_t mask = in.get<uint64_t>(wordOffset * 4);
    if (mask == 0) in.fail("leaf at word " + std::to_string(wordOffset) + " is empty");
    out.push_back({key, mask});
    return;
  }
  bool any = false;
  for (int octant = 0; octant < 8; ++octant) {
    const uint32_t child = in.get<uint32_t>((wordOffset + octant) * 4);
    if (child == 0) continue;
    // Children follow their parents in the buffer: this also rules out cycles.
    if (child <= wordOffset) in.fail("node at word " + std::to_string(wordOffset) + " points backwards");
    any = true;
    decodePointerNode(in, child, level + 1, interiorLevels, key << 3 | octant, out);
  }
  if (!any) in.fail("node at word " + std::to_string(wordOffset) + " has no children");
}

}  // namespace

uint64_t svoEncodingBytes(Encoding e, uint64_t interiorNodes, uint64_t leaves) {
  switch (e) {
    case Encoding::PointerSvo: return 32 * interiorNodes + 8 * leaves;         // 8 u32 words a node, a u64 a leaf
    case Encoding::MaskPointerSvo: return 4 + 5 * interiorNodes + 8 * leaves;  // the count, then mask and u32 index
    case Encoding::BreadthFirstSvo: return interiorNodes + 8 * leaves;         // a mask a node
    case Encoding::MaskPointerDag: break;
  }
  throw Error(ErrorKind::Usage, "svoEncodingBytes: " + encodingName(e) + " is not an SVO encoding");
}

namespace {
uint64_t svoInteriorNodes(const Svo& svo) {
  uint64_t nodes = 0;
  for (const auto& level : svo.interior) nodes += level.size();
  return nodes;
}
}  // namespace

std::vector<uint8_t> encodePointerSvo(const Svo& svo) {
  if (isEmpty(svo)) return {};
  // Levels in order, so the word offset of every node is known up front.
  std::vector<uint64_t> levelStart(svo.levelCount() + 1, 0);
  for (int l = 0; l < svo.levelCount(); ++l) {
    const uint64_t words = l + 1 < svo.levelCount() ? 8 * svo.interior[l].size() : 2 * svo.leaves.size();
    levelStart[l + 1] = levelStart[l] + words;
  }
  if (levelStart.back() > UINT32_MAX) throw Error(ErrorKind::Usage, "pointer SVO exceeds 2^32 words");
  ByteWriter out(svoEncodingBytes(Encoding::PointerSvo, svoInteriorNodes(svo), svo.leaves.size()));
  for (int l = 0; l + 1 < svo.levelCount(); ++l) {
    const uint64_t childWords = l + 2 < svo.levelCount() ? 8 : 2;
    for (const SvoNode& node : svo.interior[l]) {
      uint64_t child = node.firstChild;
      for (int octant = 0; octant < 8; ++octant)
        out.put<uint32_t>(node.childMask >> octant & 1 ? static_cast<uint32_t>(levelStart[l + 1] + childWords * child++) : 0);
    }
  }
  for (uint64_t mask : svo.leaves) out.put(mask);
  return std::move(out.bytes);  // a member: returned by copy unless moved
}

VoxelSet decodePointerSvo(std::span<const uint8_t> bytes, int depth) {
  VoxelSet set;
  set.depth = depth;
  const int interiorLevels = interiorLevelsOf(depth);
  if (bytes.empty()) return set;
  ByteReader in(bytes, "pointer SVO");
  decodePointerNode(in, 0, 0, interiorLevels, 0, set.bricks);
  return set;
}

// --- mask-pointer SVO --------------------------------------------------------

std::vector<uint8_t> encodeMaskPointerSvo(const Svo& svo) {
  if (isEmpty(svo)) return {};
  const uint64_t interiorNodes = svoInteriorNodes(svo);
  if (interiorNodes + svo.leaves.size() > UINT32_MAX) throw Error(ErrorKind::Usage, "mask-pointer SVO exceeds 2^32 nodes");
  ByteWriter out(svoEncodingBytes(Encoding::MaskPointerSvo, interiorNodes, svo.leaves.size()));
  out.put(static_cast<uint32_t>(interiorNodes));
  // Node indices run over all levels in order: interior nodes first, then leaves.
  uint64_t levelStart = 0;
  for (int l = 0; l + 1 < svo.levelCount(); ++l) {
    const uint64_t childStart = levelStart + svo.interior[l].size();
    for (const SvoNode& node : svo.interior[l]) {
      out.put(node.childMask);
      out.put(static_cast<uint32_t>(childStart + node.firstChild));
    }
    levelStart = childStart;
  }
  for (uint64_t mask : svo.leaves) out.put(mask);
  return std::move(out.bytes);  // a member: returned by copy unless moved
}

VoxelSet decodeMaskPointerSvo(std::span<const uint8_t> bytes, int depth) {
  VoxelSet set;
  set.depth = depth;
  const int interiorLevels = interiorLevelsOf(depth);
  if (bytes.empty()) return set;
  ByteReader in(bytes, "mask-pointer SVO");
  const uint64_t interiorNodes = in.get<uint32_t>(0);
  if (interiorNodes == 0) in.fail("no interior nodes");
  const uint64_t leafStart = 4 + 5 * interiorNodes;
  if (leafStart > in.size() || (in.size() - leafStart) % 8 != 0) in.fail("size does not match the interior node count");
  const uint64_t nodeCount = interiorNodes + (in.size() - leafStart) / 8;
  // Depth-first with an explicit stack: (node index, level, key).
  struct Item { uint64_t node; int level; uint64_t key; };
  std::vector<Item> stack{{0, 0, 0}};
  while (!stack.empty()) {
    const Item item = stack.back();
    stack.pop_back();
    if (item.level == interiorLevels) {
      if (item.node < interiorNodes) in.fail("node " + std::to_string(item.node) + " is interior where a leaf is expected");
      const uint64_t mask = in.get<uint64_t>(leafStart + 8 * (item.node - interiorNodes));
      if (mask == 0) in.fail("leaf " + std::to_string(item.node) + " is empty");
      set.bricks.push_back({item.key, mask});
      continue;
    }
    if (item.node >= interiorNodes) in.fail("node " + std::to_string(item.node) + " is a leaf where an interior node is expected");
    const uint8_t mask = in.get<uint8_t>(4 + 5 * item.node);
    const uint64_t first = in.get<uint32_t>(4 + 5 * item.node + 1);
    if (mask == 0) in.fail("node " + std::to_string(item.node) + " has no children");
    if (first <= item.node || first + std::popcount(mask) > nodeCount)
      in.fail("node " + std::to_string(item.node) + ": first child " + std::to_string(first) + " is out of range");
    // Push in reverse octant order so that bricks come out in Morton order.
    int slot = std::popcount(mask);
    for (int octant = 7; octant >= 0; --octant)
      if (mask >> octant & 1) stack.push_back({first + --slot, item.level + 1, item.key << 3 | octant});
  }
  return set;
}

// --- breadth-first SVO -------------------------------------------------------

std::vector<uint8_t> encodeBreadthFirstSvo(const Svo& svo) {
  if (isEmpty(svo)) return {};
  ByteWriter out(svoEncodingBytes(Encoding::BreadthFirstSvo, svoInteriorNodes(svo), svo.leaves.size()));
  for (const auto& level : svo.interior)
    for (const SvoNode& node : level) out.put(node.childMask);
  for (uint64_t mask : svo.leaves) out.put(mask);
  return std::move(out.bytes);  // a member: returned by copy unless moved
}

VoxelSet decodeBreadthFirstSvo(std::span<const uint8_t> bytes, int depth) {
  VoxelSet set;
  set.depth = depth;
  const int interiorLevels = interiorLevelsOf(depth);
  if (bytes.empty()) return set;
  ByteReader in(bytes, "breadth-first SVO");
  // Level by level: the keys of one level's nodes give the next level's keys.
  std::vector<uint64_t> keys{0};
  uint64_t at = 0;
  for (int l = 0; l < interiorLevels; ++l) {
    std::vector<uint64_t> childKeys;
    for (uint64_t key : keys) {
      const uint8_t mask = in.get<uint8_t>(at++);
      if (mask == 0) in.fail("interior node at byte " + std::to_string(at - 1) + " has no children");
      for (int octant = 0; octant < 8; ++octant)
        if (mask >> octant & 1) childKeys.push_back(key << 3 | octant);
    }
    keys = std::move(childKeys);
  }
  if (in.size() - at != 8 * keys.size())
    in.fail("holds " + std::to_string(in.size() - at) + " bytes of leaves, the masks call for " + std::to_string(8 * keys.size()));
  // Level order is Morton order within a level, but across parents the keys
  // are already sorted too: children of a smaller key have smaller keys.
  for (uint64_t key : keys) {
    const uint64_t mask = in.get<uint64_t>(at);
    if (mask == 0) in.fail("leaf at byte " + std::to_string(at) + " is empty");
    set.bricks.push_back({key, mask});
    at += 8;
  }
  return set;
}

// --- mask-pointer DAG --------------------------------------------------------

std::vector<uint8_t> encodeMaskPointerDag(const DagView& dag) {
  uint64_t size = 4 * (2 + dag.interior.size()) + 8 * dag.leaves.size();
  for (auto words : dag.interior) size += 4 * words.size();
  ByteWriter out(size);
  if (dag.interior.empty() || dag.interior[0].empty()) return out.bytes;
  for (auto words : dag.interior)
    if (words.size() > UINT32_MAX) throw Error(ErrorKind::Usage, "mask-pointer DAG level exceeds 2^32 words");
  if (dag.leaves.size() > UINT32_MAX / 2) throw Error(ErrorKind::Usage, "mask-pointer DAG leaf level exceeds 2^31 leaves");
  out.put(static_cast<uint32_t>(dag.levelCount()));
  for (auto words : dag.interior) out.put(static_cast<uint32_t>(words.size()));
  out.put(static_cast<uint32_t>(dag.leaves.size() * 2));
  for (auto words : dag.interior)
    for (uint32_t w : words) out.put(w);
  for (uint64_t mask : dag.leaves) out.put(mask);
  return std::move(out.bytes);  // a member: returned by copy unless moved
}

VoxelSet decodeMaskPointerDag(std::span<const uint8_t> bytes, int depth) {
  VoxelSet set;
  set.depth = depth;
  const int interiorLevels = interiorLevelsOf(depth);
  if (bytes.empty()) return set;
  ByteReader in(bytes, "mask-pointer DAG");
  if (in.get<uint32_t>(0) != static_cast<uint32_t>(interiorLevels + 1)) in.fail("level count does not match the depth");
  std::vector<uint64_t> levelWords(interiorLevels + 1), levelStart(interiorLevels + 1);
  uint64_t at = 4 + 4 * uint64_t(interiorLevels + 1);
  for (int l = 0; l <= interiorLevels; ++l) {
    levelWords[l] = in.get<uint32_t>(4 + 4 * l);
    levelStart[l] = at;
    at += 4 * levelWords[l];
  }
  if (at != in.size() || levelWords[interiorLevels] % 2 != 0) in.fail("level sizes do not match the buffer");
  struct Item { uint64_t ref; int level; uint64_t key; };
  std::vector<Item> stack{{0, 0, 0}};
  while (!stack.empty()) {
    const Item item = stack.back();
    stack.pop_back();
    if (item.level == interiorLevels) {
      if (item.ref >= levelWords[interiorLevels] / 2) in.fail("leaf reference " + std::to_string(item.ref) + " is out of range");
      const uint64_t mask = in.get<uint64_t>(levelStart[interiorLevels] + 8 * item.ref);
      if (mask == 0) in.fail("leaf " + std::to_string(item.ref) + " is empty");
      set.bricks.push_back({item.key, mask});
      continue;
    }
    if (item.ref >= levelWords[item.level]) in.fail("reference " + std::to_string(item.ref) + " is out of range");
    const uint32_t header = in.get<uint32_t>(levelStart[item.level] + 4 * item.ref);
    const uint32_t mask = childMaskOf(header);
    if (mask == 0 || header >> 8) in.fail("node at level " + std::to_string(item.level) + " word " + std::to_string(item.ref) + " is malformed");
    if (item.ref + 1 + std::popcount(mask) > levelWords[item.level]) in.fail("node runs past its level");
    int slot = std::popcount(mask);
    for (int octant = 7; octant >= 0; --octant)
      if (mask >> octant & 1) {
        const uint32_t child = in.get<uint32_t>(levelStart[item.level] + 4 * (item.ref + slot--));
        stack.push_back({child, item.level + 1, item.key << 3 | octant});
      }
  }
  return set;
}

VoxelSet decode(Encoding e, std::span<const uint8_t> bytes, int depth) {
  switch (e) {
    case Encoding::PointerSvo: return decodePointerSvo(bytes, depth);
    case Encoding::MaskPointerSvo: return decodeMaskPointerSvo(bytes, depth);
    case Encoding::BreadthFirstSvo: return decodeBreadthFirstSvo(bytes, depth);
    case Encoding::MaskPointerDag: return decodeMaskPointerDag(bytes, depth);
  }
  throw Error(ErrorKind::Internal, "unknown encoding");
}

}  // namespace svodag
