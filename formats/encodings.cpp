#include "formats/encodings.h"

#include <bit>
#include <cstring>

#include "core/error.h"
#include "formats/encoding_layout.h"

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
    return encoding::load<T>(bytes_.data() + at);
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
  using Layout = encoding::PointerSvo;
  if (level == interiorLevels) {
    const uint64_t mask = in.get<encoding::LeafMask>(Layout::leafAt(wordOffset));
    if (mask == 0) in.fail("leaf at word " + std::to_string(wordOffset) + " is empty");
    out.push_back({key, mask});
    return;
  }
  bool any = false;
  for (int octant = 0; octant < 8; ++octant) {
    const uint32_t child = in.get<Layout::Word>(Layout::childAt(wordOffset, octant));
    if (child == Layout::kNoChild) continue;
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
    case Encoding::PointerSvo: return encoding::PointerSvo::bytes(interiorNodes, leaves);
    case Encoding::MaskPointerSvo: return encoding::MaskPointerSvo::bytes(interiorNodes, leaves);
    case Encoding::BreadthFirstSvo: return encoding::BreadthFirstSvo::bytes(interiorNodes, leaves);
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
  using Layout = encoding::PointerSvo;
  if (isEmpty(svo)) return {};
  // Levels in order, so the word offset of every node is known up front.
  std::vector<uint64_t> levelStart(svo.levelCount() + 1, 0);
  for (int l = 0; l < svo.levelCount(); ++l) {
    const uint64_t words = l + 1 < svo.levelCount() ? Layout::kNodeWords * svo.interior[l].size() : Layout::kLeafWords * svo.leaves.size();
    levelStart[l + 1] = levelStart[l] + words;
  }
  if (levelStart.back() > UINT32_MAX) throw Error(ErrorKind::Usage, "pointer SVO exceeds 2^32 words");
  ByteWriter out(svoEncodingBytes(Encoding::PointerSvo, svoInteriorNodes(svo), svo.leaves.size()));
  for (int l = 0; l + 1 < svo.levelCount(); ++l) {
    const uint64_t childWords = l + 2 < svo.levelCount() ? Layout::kNodeWords : Layout::kLeafWords;
    for (const SvoNode& node : svo.interior[l]) {
      uint64_t child = node.firstChild;
      for (int octant = 0; octant < int(Layout::kNodeWords); ++octant)
        out.put<Layout::Word>(node.childMask >> octant & 1 ? static_cast<Layout::Word>(levelStart[l + 1] + childWords * child++)
                                                           : Layout::kNoChild);
    }
  }
  for (uint64_t mask : svo.leaves) out.put<encoding::LeafMask>(mask);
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
  out.put(encoding::MaskPointerSvo::Header{static_cast<uint32_t>(interiorNodes)});
  // Node indices run over all levels in order: interior nodes first, then leaves.
  uint64_t levelStart = 0;
  for (int l = 0; l + 1 < svo.levelCount(); ++l) {
    const uint64_t childStart = levelStart + svo.interior[l].size();
    for (const SvoNode& node : svo.interior[l])
      out.put(encoding::MaskPointerSvo::Node{node.childMask, static_cast<uint32_t>(childStart + node.firstChild)});
    levelStart = childStart;
  }
  for (uint64_t mask : svo.leaves) out.put<encoding::LeafMask>(mask);
  return std::move(out.bytes);  // a member: returned by copy unless moved
}

VoxelSet decodeMaskPointerSvo(std::span<const uint8_t> bytes, int depth) {
  VoxelSet set;
  set.depth = depth;
  const int interiorLevels = interiorLevelsOf(depth);
  if (bytes.empty()) return set;
  using Layout = encoding::MaskPointerSvo;
  ByteReader in(bytes, "mask-pointer SVO");
  const uint64_t interiorNodes = in.get<Layout::Header>(0).interiorNodes;
  if (interiorNodes == 0) in.fail("no interior nodes");
  const uint64_t leafStart = Layout::nodeAt(interiorNodes);
  if (leafStart > in.size() || (in.size() - leafStart) % encoding::kLeafBytes != 0)
    in.fail("size does not match the interior node count");
  const uint64_t nodeCount = interiorNodes + (in.size() - leafStart) / encoding::kLeafBytes;
  // Depth-first with an explicit stack: (node index, level, key).
  struct Item { uint64_t node; int level; uint64_t key; };
  std::vector<Item> stack{{0, 0, 0}};
  while (!stack.empty()) {
    const Item item = stack.back();
    stack.pop_back();
    if (item.level == interiorLevels) {
      if (item.node < interiorNodes) in.fail("node " + std::to_string(item.node) + " is interior where a leaf is expected");
      const uint64_t mask = in.get<encoding::LeafMask>(Layout::leafAt(interiorNodes, item.node));
      if (mask == 0) in.fail("leaf " + std::to_string(item.node) + " is empty");
      set.bricks.push_back({item.key, mask});
      continue;
    }
    if (item.node >= interiorNodes) in.fail("node " + std::to_string(item.node) + " is a leaf where an interior node is expected");
    const Layout::Node node = in.get<Layout::Node>(Layout::nodeAt(item.node));
    const uint8_t mask = node.childMask;
    const uint64_t first = node.firstChild;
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
    for (const SvoNode& node : level) out.put<encoding::BreadthFirstSvo::Mask>(node.childMask);
  for (uint64_t mask : svo.leaves) out.put<encoding::LeafMask>(mask);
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
      const uint8_t mask = in.get<encoding::BreadthFirstSvo::Mask>(encoding::BreadthFirstSvo::maskAt(at++));
      if (mask == 0) in.fail("interior node at byte " + std::to_string(at - 1) + " has no children");
      for (int octant = 0; octant < 8; ++octant)
        if (mask >> octant & 1) childKeys.push_back(key << 3 | octant);
    }
    keys = std::move(childKeys);
  }
  const uint64_t interiorNodes = at;
  if (in.size() != encoding::BreadthFirstSvo::bytes(interiorNodes, keys.size()))
    in.fail("holds " + std::to_string(in.size() - at) + " bytes of leaves, the masks call for " +
            std::to_string(encoding::kLeafBytes * keys.size()));
  // Level order is Morton order within a level, but across parents the keys
  // are already sorted too: children of a smaller key have smaller keys.
  for (uint64_t leaf = 0; leaf < keys.size(); ++leaf) {
    at = encoding::BreadthFirstSvo::leafAt(interiorNodes, leaf);
    const uint64_t mask = in.get<encoding::LeafMask>(at);
    if (mask == 0) in.fail("leaf at byte " + std::to_string(at) + " is empty");
    set.bricks.push_back({keys[leaf], mask});
  }
  return set;
}

// --- mask-pointer DAG --------------------------------------------------------

std::vector<uint8_t> encodeMaskPointerDag(const DagView& dag) {
  using Layout = encoding::MaskPointerDag;
  uint64_t size = Layout::levelsAt(dag.levelCount()) + encoding::kLeafBytes * dag.leaves.size();
  for (auto words : dag.interior) size += Layout::kWordBytes * words.size();
  ByteWriter out(size);
  if (dag.interior.empty() || dag.interior[0].empty()) return out.bytes;
  for (auto words : dag.interior)
    if (words.size() > UINT32_MAX) throw Error(ErrorKind::Usage, "mask-pointer DAG level exceeds 2^32 words");
  if (dag.leaves.size() > UINT32_MAX / Layout::kLeafWords) throw Error(ErrorKind::Usage, "mask-pointer DAG leaf level exceeds 2^31 leaves");
  out.put<Layout::Word>(static_cast<uint32_t>(dag.levelCount()));
  for (auto words : dag.interior) out.put<Layout::Word>(static_cast<uint32_t>(words.size()));
  out.put<Layout::Word>(static_cast<uint32_t>(dag.leaves.size() * Layout::kLeafWords));
  for (auto words : dag.interior)
    for (uint32_t w : words) out.put<Layout::Word>(w);
  for (uint64_t mask : dag.leaves) out.put<encoding::LeafMask>(mask);
  return std::move(out.bytes);  // a member: returned by copy unless moved
}

std::vector<MaskPointerDagLevel> maskPointerDagLevels(std::span<const uint8_t> bytes, int depth) {
  using Layout = encoding::MaskPointerDag;
  const int levels = interiorLevelsOf(depth) + 1;
  if (bytes.empty()) return {};
  ByteReader in(bytes, "mask-pointer DAG");
  if (in.get<Layout::Word>(Layout::kLevelCountAt) != static_cast<uint32_t>(levels)) in.fail("level count does not match the depth");
  std::vector<MaskPointerDagLevel> found(static_cast<size_t>(levels));
  uint64_t at = Layout::levelsAt(uint64_t(levels));
  for (int l = 0; l < levels; ++l) {
    found[size_t(l)] = {at, in.get<Layout::Word>(Layout::levelWordsAt(uint64_t(l)))};
    at += Layout::kWordBytes * found[size_t(l)].words;
  }
  if (at != in.size() || found.back().words % Layout::kLeafWords != 0) in.fail("level sizes do not match the buffer");
  return found;
}

DagView viewMaskPointerDag(std::span<const uint8_t> bytes, int depth, std::vector<uint64_t>& alignedLeaves) {
  DagView view;
  view.depth = depth;
  const std::vector<MaskPointerDagLevel> levels = maskPointerDagLevels(bytes, depth);
  if (levels.empty()) return view;
  for (size_t l = 0; l + 1 < levels.size(); ++l)  // 4-aligned in a buffer that is: they start 4 + 4k bytes in
    view.interior.emplace_back(reinterpret_cast<const uint32_t*>(bytes.data() + levels[l].at), size_t(levels[l].words));
  const uint8_t* leaves = bytes.data() + levels.back().at;
  const size_t leafCount = size_t(levels.back().words / encoding::MaskPointerDag::kLeafWords);
  if (reinterpret_cast<uintptr_t>(leaves) % alignof(uint64_t) == 0) {
    view.leaves = {reinterpret_cast<const uint64_t*>(leaves), leafCount};
  } else {
    alignedLeaves.resize(leafCount);
    std::memcpy(alignedLeaves.data(), leaves, leafCount * encoding::kLeafBytes);
    view.leaves = alignedLeaves;
  }
  return view;
}

VoxelSet decodeMaskPointerDag(std::span<const uint8_t> bytes, int depth) {
  using Layout = encoding::MaskPointerDag;
  VoxelSet set;
  set.depth = depth;
  const int interiorLevels = interiorLevelsOf(depth);
  if (bytes.empty()) return set;
  ByteReader in(bytes, "mask-pointer DAG");
  const std::vector<MaskPointerDagLevel> levels = maskPointerDagLevels(bytes, depth);
  const uint64_t leafCount = levels.back().words / Layout::kLeafWords;
  struct Item { uint64_t ref; int level; uint64_t key; };
  std::vector<Item> stack{{0, 0, 0}};
  while (!stack.empty()) {
    const Item item = stack.back();
    stack.pop_back();
    if (item.level == interiorLevels) {
      if (item.ref >= leafCount) in.fail("leaf reference " + std::to_string(item.ref) + " is out of range");
      const uint64_t mask = in.get<encoding::LeafMask>(levels.back().at + encoding::kLeafBytes * item.ref);
      if (mask == 0) in.fail("leaf " + std::to_string(item.ref) + " is empty");
      set.bricks.push_back({item.key, mask});
      continue;
    }
    const MaskPointerDagLevel& level = levels[size_t(item.level)];
    if (item.ref >= level.words) in.fail("reference " + std::to_string(item.ref) + " is out of range");
    const uint32_t header = in.get<Layout::Word>(level.at + Layout::kWordBytes * item.ref);
    const uint32_t mask = childMaskOf(header);
    if (mask == 0 || header >> 8) in.fail("node at level " + std::to_string(item.level) + " word " + std::to_string(item.ref) + " is malformed");
    if (item.ref + 1 + std::popcount(mask) > level.words) in.fail("node runs past its level");
    int slot = std::popcount(mask);
    for (int octant = 7; octant >= 0; --octant)
      if (mask >> octant & 1) {
        const uint32_t child = in.get<Layout::Word>(level.at + Layout::kWordBytes * (item.ref + slot--));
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
