// Remakes the seed corpus of the .svdag reader in tests/corpus/svdag/:
//   make_corpus <output dir>        (or: ninja -C build remake_svdag_corpus)
//
// It writes one small valid file with svodag's own writer, then one broken
// variant per fault class the reader checks. Each variant is edited so that
// exactly the intended check fails: every checksum that covers the edited
// bytes is recomputed, unless the fault is the checksum itself. Before a file
// is written it is parsed and the reader's message must contain the expected
// fragment, so a change to the reader that moves a check shows up here.
// The fragments go to EXPECTED.tsv beside the files, where check_corpus
// holds the committed reader to them.
//
// The output is deterministic; the test suite uses the committed files, not
// this program.
#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <iterator>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/error.h"
#include "core/svo.h"
#include "core/voxel_set.h"
#include "formats/colour_attribute.h"
#include "formats/compact.h"
#include "formats/svdag.h"
#include "formats/svdag_layout.h"
#include "core/reduce.h"

namespace {

using namespace svodag;
using namespace svodag::svdag;
using Bytes = std::vector<uint8_t>;

constexpr const char* kExpectedFile = "EXPECTED.tsv";

Bytes readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot read");
  return Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void writeFile(const std::string& path, const Bytes& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
  if (!out) throw std::runtime_error(path + ": cannot write");
}

uint64_t xxh(const uint8_t* p, size_t n) { return XXH3_64bits(p, n); }

// --- byte-level access to a serialized file --------------------------------

FileHeader headerOf(const Bytes& b) {
  FileHeader h;
  std::memcpy(&h, b.data(), sizeof h);
  return h;
}

void putHeader(Bytes& b, const FileHeader& h) { std::memcpy(b.data(), &h, sizeof h); }

SectionEntry entryOf(const Bytes& b, size_t i) {
  SectionEntry e;
  std::memcpy(&e, b.data() + kTableOffset + i * sizeof e, sizeof e);
  return e;
}

void putEntry(Bytes& b, size_t i, const SectionEntry& e) {
  std::memcpy(b.data() + kTableOffset + i * sizeof e, &e, sizeof e);
}

void sealHeader(Bytes& b) {
  FileHeader h = headerOf(b);
  h.headerChecksum = xxh(b.data(), offsetof(FileHeader, headerChecksum));
  putHeader(b, h);
}

void sealTable(Bytes& b) {
  FileHeader h = headerOf(b);
  h.tableChecksum = xxh(b.data() + kTableOffset, size_t{h.sectionCount} * sizeof(SectionEntry));
  putHeader(b, h);
  sealHeader(b);
}

void sealSection(Bytes& b, size_t i) {
  SectionEntry e = entryOf(b, i);
  e.checksum = xxh(b.data() + e.offset, e.length);
  putEntry(b, i, e);
  sealTable(b);
}

// Edits applied in place, followed by the reseal that keeps them honest.
Bytes editHeader(Bytes b, const std::function<void(FileHeader&)>& edit) {
  FileHeader h = headerOf(b);
  edit(h);
  putHeader(b, h);
  sealHeader(b);
  return b;
}

Bytes editEntry(Bytes b, size_t i, const std::function<void(SectionEntry&)>& edit) {
  SectionEntry e = entryOf(b, i);
  edit(e);
  putEntry(b, i, e);
  sealTable(b);
  return b;
}

template <class T>
Bytes editItem(Bytes b, size_t section, size_t index, const std::function<void(T&)>& edit) {
  T value;
  std::memcpy(&value, b.data() + entryOf(b, section).offset + index * sizeof(T), sizeof value);
  edit(value);
  std::memcpy(b.data() + entryOf(b, section).offset + index * sizeof(T), &value, sizeof value);
  sealSection(b, section);
  return b;
}

// Rebuilds a whole file from section contents (as the writer lays it out),
// for faults that change a section's size. itemCounts are taken as given.
Bytes assemble(const FileHeader& header, std::vector<uint64_t> itemCounts,
               const std::vector<Bytes>& sections) {
  FileHeader h = header;
  h.sectionCount = static_cast<uint32_t>(sections.size());
  std::vector<SectionEntry> table(sections.size());
  uint64_t offset = kTableOffset + table.size() * sizeof(SectionEntry);
  for (size_t i = 0; i < sections.size(); ++i) {
    const bool isMeta = i + 1 == sections.size();
    const bool isLeaf = i + 2 == sections.size();
    offset = (offset + kSectionAlignment - 1) / kSectionAlignment * kSectionAlignment;
    table[i] = {isMeta   ? kMetadata
                : isLeaf ? kLeafLevel
                         : kInteriorLevel,
                isMeta ? 0u : uint32_t(i),
                offset,
                sections[i].size(),
                itemCounts[i],
                xxh(sections[i].data(), sections[i].size())};
    offset += sections[i].size();
  }
  Bytes b(offset, 0);
  putHeader(b, h);
  for (size_t i = 0; i < sections.size(); ++i) {
    putEntry(b, i, table[i]);
    std::memcpy(b.data() + table[i].offset, sections[i].data(), sections[i].size());
  }
  sealTable(b);
  return b;
}

std::vector<Bytes> sectionsOf(const Bytes& b) {
  std::vector<Bytes> out;
  for (size_t i = 0; i < headerOf(b).sectionCount; ++i) {
    const SectionEntry e = entryOf(b, i);
    out.emplace_back(b.begin() + e.offset, b.begin() + e.offset + e.length);
  }
  return out;
}

std::vector<uint64_t> itemCountsOf(const Bytes& b) {
  std::vector<uint64_t> out;
  for (size_t i = 0; i < headerOf(b).sectionCount; ++i) out.push_back(entryOf(b, i).itemCount);
  return out;
}

// --- checking ---------------------------------------------------------------

// Empty when the reader accepts the file, otherwise its message.
// A compact interior level's references (its section, prefix first): where each lies.
struct CompactRef {
  size_t node, bit;  // the node's byte offset after the prefix; the reference's bit in the section
  int slot, code, width;
  uint64_t value;  // the bits stored
};
std::vector<CompactRef> compactRefsOf(const Bytes& level) {
  const int tbits = level[3] == 8 ? 3 : 6;
  const int width[4] = {0, level[0], level[1], level[5] == 1 ? tbits : level[2]};
  std::vector<CompactRef> out;
  for (size_t at = 0; at + compact::kLevelPrefixBytes + 2 <= level.size();) {
    const uint8_t* node = level.data() + compact::kLevelPrefixBytes + at;
    const int header = node[0] | node[1] << 8;
    size_t bit = 8 * (compact::kLevelPrefixBytes + at) + 16;
    for (int o = 0, slot = 0; o < 8; ++o) {
      const int code = header >> (2 * o) & 3;
      if (code == 0) continue;
      uint64_t value = 0;
      for (int i = 0; i < width[code]; ++i)
        value |= uint64_t(level[(bit + i) / 8] >> ((bit + i) % 8) & 1) << i;
      out.push_back({at, bit, slot++, code, width[code], value});
      bit += size_t(width[code]);
    }
    at = (bit + 7) / 8 - compact::kLevelPrefixBytes;
  }
  return out;
}
void putBits(Bytes& b, size_t at, size_t bit, int width, uint64_t value) {
  for (int i = 0; i < width; ++i) {
    uint8_t& byte = b[at + (bit + size_t(i)) / 8];
    const int shift = int((bit + size_t(i)) % 8);
    byte = uint8_t((byte & ~(1 << shift)) | int(value >> i & 1) << shift);
  }
}

std::string parseMessage(const Bytes& b, const std::string& name) {
  std::vector<uint64_t> aligned((b.size() + 7) / 8);
  if (!b.empty()) std::memcpy(aligned.data(), b.data(), b.size());
  try {
    parseSvdag(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(aligned.data()), b.size()),
               name);
    return {};
  } catch (const Error& e) {
    return e.what();
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_corpus <output dir>\n";
    return 2;
  }
  const std::filesystem::path dir = argv[1];
  std::filesystem::create_directories(dir);

  // Depth 5: interior levels 0, 1, 2, leaf level 3, metadata section 4.
  // Octants 0 and 3 of the root hold the same bricks, so the DAG shares them.
  std::vector<uint64_t> keys;
  const uint64_t shared[] = {0, 1, 9};
  const int bits[] = {0, 7, 42, 63};
  for (uint64_t top : {0, 3})
    for (uint64_t brick : shared)
      for (int bit : bits) keys.push_back((top << 6 | brick) << 6 | uint64_t(bit));
  for (int bit : {1, 2}) keys.push_back((uint64_t{5} << 6 | 7) << 6 | uint64_t(bit));
  const VoxelSet set = voxelSetFromKeys(5, keys);
  const Dag dag = reduceToDag(buildSvo(set));
  const std::string metadata =
      R"({"generator":"make_corpus","purpose":"seed for the .svdag reader fuzzer"})";

  const std::filesystem::path validPath = dir / "valid-small.svdag";
  writeSvdag(validPath.string(), dag.view(), WorldTransform{{-1.5, 0.0, 2.25}, 0.125}, metadata);
  const Bytes valid = readFile(validPath.string());
  const uint32_t sectionCount = headerOf(valid).sectionCount;
  const size_t meta = sectionCount - 1, leaf = sectionCount - 2;

  // What the generator relies on below.
  const auto& root = dag.interior[0];
  if (sectionCount != 5 || root.size() != 4 || std::popcount(childMaskOf(root[0])) != 3 ||
      dag.leaves.size() < 2 || dag.interior[1].size() < 2) {
    std::cerr << "make_corpus: the DAG does not have the expected shape\n";
    return 1;
  }

  struct Variant {
    std::string name;
    Bytes bytes;
    std::string expect;  // a fragment of the reader's message; empty for a valid file
  };
  std::vector<Variant> variants;
  auto add = [&](std::string name, Bytes bytes, std::string expect) {
    variants.push_back({std::move(name), std::move(bytes), std::move(expect)});
  };
  auto prefix = [&](size_t n) { return Bytes(valid.begin(), valid.begin() + n); };

  add("valid-small.svdag", valid, "");
  {
    // The shallowest grid (the root sits right above the leaves) and a deeper
    // one with more sharing, so the fuzzer starts from several shapes.
    const std::filesystem::path d3 = dir / "valid-depth-3.svdag";
    writeSvdag(d3.string(),
               reduceToDag(buildSvo(voxelSetFromKeys(3, {0, 5, 64, 130, 200, 511}))).view(),
               WorldTransform{{0.0, 0.0, 0.0}, 1.0}, "{}");
    add("valid-depth-3.svdag", readFile(d3.string()), "");
    std::vector<uint64_t> deep;
    uint64_t x = 12345;
    for (int i = 0; i < 300; ++i) {
      x = x * 6364136223846793005ULL +
          1442695040888963407ULL;  // a fixed LCG: the file is reproducible
      const uint64_t key = (x >> 40) & ((uint64_t{1} << 24) - 1);
      deep.push_back(key & ~uint64_t{0x3f000});  // repeat patterns so subtrees are shared
    }
    const std::filesystem::path d8 = dir / "valid-depth-8.svdag";
    writeSvdag(d8.string(), reduceToDag(buildSvo(voxelSetFromKeys(8, deep))).view(),
               WorldTransform{{10.0, -20.0, 30.0}, 0.5}, R"({"source":"make_corpus","depth":8})");
    add("valid-depth-8.svdag", readFile(d8.string()), "");
    // Version 2: compact levels, under each group.
    const std::filesystem::path c8 = dir / "valid-compact-8.svdag",
                                c48 = dir / "valid-compact-48.svdag";
    writeCompactSvdag(c8.string(), dag.view(), SymmetryGroup::Reflections,
                      WorldTransform{{-1.5, 0.0, 2.25}, 0.125}, metadata);
    add("valid-compact-8.svdag", readFile(c8.string()), "");
    writeCompactSvdag(c48.string(), reduceToDag(buildSvo(voxelSetFromKeys(8, deep))).view(),
                      SymmetryGroup::Full, WorldTransform{{10.0, -20.0, 30.0}, 0.5}, "{}");
    add("valid-compact-48.svdag", readFile(c48.string()), "");
    // Layout 0, the bytes of files written before layout 1: still read.
    const std::filesystem::path c48old = dir / "valid-compact-48-layout0.svdag";
    writeCompactSvdag(c48old.string(), reduceToDag(buildSvo(voxelSetFromKeys(8, deep))).view(),
                      SymmetryGroup::Full, WorldTransform{{10.0, -20.0, 30.0}, 0.5}, "{}", {},
                      compact::kLayoutWidths);
    add("valid-compact-48-layout0.svdag", readFile(c48old.string()), "");
    // Layout 1 on every level, the bytes of files written before layout 2
    // (the old valid-compact-48.svdag byte for byte): still read.
    const std::filesystem::path c48one = dir / "valid-compact-48-layout1.svdag";
    writeCompactSvdag(c48one.string(), reduceToDag(buildSvo(voxelSetFromKeys(8, deep))).view(),
                      SymmetryGroup::Full, WorldTransform{{10.0, -20.0, 30.0}, 0.5}, "{}", {},
                      compact::kLayoutFollows);
    add("valid-compact-48-layout1.svdag", readFile(c48one.string()), "");
    const Bytes chosen = readFile(c48.string());
    {
      // The writer's file mixes the layouts: 1 above, 2 on the level above the leaves.
      const SectionEntry e = entryOf(chosen, 5);
      if (chosen[entryOf(chosen, 0).offset + 5] != 1 || chosen[e.offset + 5] != 2)
        throw std::runtime_error(
            "make_corpus: valid-compact-48.svdag does not mix layouts 1 and 2");
    }

    // attackl2: the writer's layout-2 level (5) given layout 1: its three widths are named.
    add("bad-compact-layout-1-on-widths.svdag",
        editItem<uint8_t>(chosen, 5, 5, [](uint8_t& v) { v = 1; }),
        "level 5: bytes 0-2: reference widths 4, 8, 10 are not two increasing within 1..64 bits "
        "and a 0 (byte 5: layout 1)");

    // The layouts' faults (docs/format.md, section 14), in the 48 files:
    // levels 0-5 in sections 0-5, the leaves in section 6; those of layout 1
    // in the file of layout 1 on every level.
    const Bytes good = readFile(c48one.string());
    add("bad-compact-layout-3.svdag", editItem<uint8_t>(good, 1, 5, [](uint8_t& v) { v = 3; }),
        "level 1: byte 5: layout 3 is unknown (0, 1 or 2)");
    add("bad-compact-layout-mixed.svdag", editItem<uint8_t>(good, 2, 5, [](uint8_t& v) { v = 0; }),
        "level 2: byte 5: layout 0 beside the root level's layout 1 (layout 0 stands on every "
        "level or on none)");
    add("bad-compact-layout-2-beside-0.svdag",
        editItem<uint8_t>(readFile(c48old.string()), 2, 5, [](uint8_t& v) { v = 2; }),
        "level 2: byte 5: layout 2 beside the root level's layout 0 (layout 0 stands on every "
        "level or on none)");
    {
      // Layout 2 on every level: well formed, but not the writer's choice where 1 takes fewer bits.
      const std::filesystem::path c48two = dir / "layout-2.tmp";
      writeCompactSvdag(c48two.string(), reduceToDag(buildSvo(voxelSetFromKeys(8, deep))).view(),
                        SymmetryGroup::Full, WorldTransform{{10.0, -20.0, 30.0}, 0.5}, "{}", {},
                        compact::kLayoutWidthsInParentOrder);
      const Bytes two = readFile(c48two.string());
      std::filesystem::remove(c48two);
      const std::string message = parseMessage(two, "x");
      if (message.find("but layout 1 takes fewer reference bits") == std::string::npos)
        throw std::runtime_error("make_corpus: layout 2 everywhere was accepted: " + message);
      add("bad-compact-layout-2-not-chosen.svdag", two, message.substr(message.find("level ")));
    }
    {
      Bytes b = good;
      const size_t header = entryOf(b, 1).offset + compact::kLevelPrefixBytes;
      const int h = b[header] | b[header + 1] << 8;
      const int first = std::countr_zero(unsigned(h)) & ~1;
      const int edited = h | 3 << first;
      b[header] = uint8_t(edited), b[header + 1] = uint8_t(edited >> 8);
      sealSection(b, 1);
      add("bad-compact-follows-first-child.svdag", b,
          "level 1: node at byte 0: its first child follows (code 3), but follows no sibling");
    }
    // A stored reference moved to the last node below: the child that follows it lies past it.
    const auto levelBytes = [&](const Bytes& file, size_t section) {
      const SectionEntry e = entryOf(file, section);
      return Bytes(file.begin() + e.offset, file.begin() + e.offset + e.length);
    };
    bool found = false;
    for (size_t section = 5; section >= 1 && !found; --section) {
      const Bytes level = levelBytes(good, section);
      const std::vector<CompactRef> refs = compactRefsOf(level);
      const bool leaves = section == 5;
      uint64_t last = entryOf(good, 6).itemCount - 1;
      if (!leaves) last = compactRefsOf(levelBytes(good, section + 1)).back().node;
      for (size_t r = 0; r + 1 < refs.size() && !found; ++r) {
        if (refs[r].code == 3 || refs[r + 1].code != 3 || refs[r + 1].node != refs[r].node)
          continue;
        const uint64_t value = last << 6 | (refs[r].value & 63);
        if (refs[r].width < 64 && value >> refs[r].width) continue;
        Bytes b = good;
        putBits(b, entryOf(b, section).offset, refs[r].bit, refs[r].width, value);
        sealSection(b, section);
        const std::string message = parseMessage(b, "x");
        if (message.find("follows its sibling to") == std::string::npos) continue;
        add("bad-compact-follows-past-level.svdag", b, message.substr(message.find("level ")));
        found = true;
      }
    }
    if (!found) throw std::runtime_error("make_corpus: no follows child to move past its level");
    // Two leaves referenced once swapped, with their references: the same
    // DAG, the once-referenced run out of its parents' order; below a level
    // of layout 1 and below one of layout 2 (the writer's file).
    for (const auto& [file, name] :
         {std::pair<const Bytes&, const char*>{good, "bad-compact-once-order.svdag"},
          {chosen, "bad-compact-once-order-layout-2.svdag"}}) {
      found = false;
      {
        const Bytes level = levelBytes(file, 5);
        const std::vector<CompactRef> refs = compactRefsOf(level);
        for (size_t r = 0; r < refs.size() && !found; ++r)
          for (size_t q = r + 1; q < refs.size() && !found; ++q) {
            if (refs[r].code == 3 || refs[q].code == 3) continue;
            const uint64_t a = refs[r].value >> 6, c = refs[q].value >> 6;
            const uint64_t va = c << 6 | (refs[r].value & 63), vc = a << 6 | (refs[q].value & 63);
            if (va >> refs[r].width || vc >> refs[q].width) continue;
            Bytes b = file;
            putBits(b, entryOf(b, 5).offset, refs[r].bit, refs[r].width, va);
            putBits(b, entryOf(b, 5).offset, refs[q].bit, refs[q].width, vc);
            sealSection(b, 5);
            const size_t leafAt = entryOf(b, 6).offset;
            for (int i = 0; i < 8; ++i)
              std::swap(b[leafAt + 8 * a + size_t(i)], b[leafAt + 8 * c + size_t(i)]);
            sealSection(b, 6);
            const std::string message = parseMessage(b, "x");
            // Both referenced once (else the DAG changes and a level above is named).
            if (message.find("out of its parent's order") == std::string::npos ||
                message.find("leaf level 6: leaf") == std::string::npos)
              continue;
            add(name, b, message.substr(message.find("leaf level 6: leaf")));
            found = true;
          }
      }
      if (!found) throw std::runtime_error("make_corpus: no two once-referenced leaves to swap");
    }
  }

  // Truncation, at every stage of the reader.
  add("bad-empty-file.svdag", {}, "header: file is truncated: 0 bytes");
  add("bad-truncated-in-header.svdag", prefix(40), "header: file is truncated: 40 bytes");
  add("bad-truncated-in-table.svdag", prefix(kTableOffset + 2 * sizeof(SectionEntry) + 12),
      "section table: file is truncated");
  {
    const SectionEntry e = entryOf(valid, 1);
    add("bad-truncated-in-section.svdag", prefix(e.offset + e.length / 2),
        "section 1 (interior level 1): file is truncated");
  }
  add("bad-truncated-last-byte.svdag", prefix(valid.size() - 1), "(metadata): file is truncated");

  // Magic bytes.
  {
    Bytes b = valid;
    std::memcpy(b.data(),
                "\x7f"
                "ELF\x02\x01\x01\x00",
                8);
    add("bad-magic.svdag", b, "wrong magic bytes: not a .svdag file");
  }
  {
    Bytes b = valid;
    b.erase(b.begin() + 4);  // \r\n -> \n, as a text-mode transfer does
    add("bad-magic-text-mode-crlf.svdag", b, "text-mode transfer");
  }
  {
    Bytes b = valid;
    b[0] &= 0x7f;  // a 7-bit channel
    add("bad-magic-8th-bit-stripped.svdag", b, "text-mode transfer");
  }

  // Header fields.
  {
    Bytes b = valid;
    FileHeader h = headerOf(b);
    h.voxelSize = 0.25;  // no reseal
    putHeader(b, h);
    add("bad-header-checksum.svdag", b, "header: checksum mismatch");
  }
  add("bad-version-3.svdag", editHeader(valid, [](FileHeader& h) { h.version = 3; }),
      "unknown version 3");
  add("bad-version-2-plain-levels.svdag", editHeader(valid, [](FileHeader& h) { h.version = 2; }),
      "where kind 4 is expected");
  add("bad-header-flags.svdag", editHeader(valid, [](FileHeader& h) { h.flags = 1; }),
      "unknown flags 1");
  add("bad-depth-22.svdag", editHeader(valid, [](FileHeader& h) { h.depth = 22; }),
      "depth 22 outside [3, 21]");
  add("bad-depth-2.svdag", editHeader(valid, [](FileHeader& h) { h.depth = 2; }),
      "depth 2 outside [3, 21]");
  add("bad-voxel-size-zero.svdag", editHeader(valid, [](FileHeader& h) { h.voxelSize = 0.0; }),
      "world transform");
  add("bad-origin-nan.svdag", editHeader(valid, [](FileHeader& h) { h.origin[1] = std::nan(""); }),
      "world transform");
  add("bad-section-count.svdag", editHeader(valid, [](FileHeader& h) { h.sectionCount = 4; }),
      "4 sections, depth 5 needs 5");
  add("bad-voxel-count.svdag", editHeader(valid, [](FileHeader& h) { h.voxelCount += 1; }),
      "header: voxel count");

  // Section table.
  {
    Bytes b = valid;
    SectionEntry e = entryOf(b, meta);
    e.itemCount += 1;  // no reseal
    putEntry(b, meta, e);
    add("bad-table-checksum.svdag", b, "section table: checksum mismatch");
  }
  {
    Bytes b = valid;
    const SectionEntry first = entryOf(b, 0), last = entryOf(b, meta);
    putEntry(b, 0, last);
    putEntry(b, meta, first);
    sealTable(b);
    add("bad-section-kind-order.svdag", b,
        "section 0 (interior level 0): kind 3 level 0 where kind 1 is expected");
  }
  add("bad-section-level.svdag", editEntry(valid, 2, [](SectionEntry& e) { e.level = 1; }),
      "kind 1 level 1 where kind 1 is expected");
  add("bad-section-misaligned.svdag", editEntry(valid, 2, [](SectionEntry& e) { e.offset += 4; }),
      "section 2 (interior level 2): offset");
  add("bad-section-overlap.svdag",
      editEntry(valid, 2, [&](SectionEntry& e) { e.offset = entryOf(valid, 1).offset; }),
      "section 2 (interior level 2): offset");
  {
    // A nonzero byte in the alignment padding between two sections.
    Bytes b = valid;
    size_t gap = 0;
    for (size_t i = 0; i + 1 < sectionCount && gap == 0; ++i) {
      const SectionEntry e = entryOf(b, i);
      if (e.offset + e.length < entryOf(b, i + 1).offset) gap = e.offset + e.length;
    }
    if (gap == 0) {
      std::cerr << "make_corpus: the valid file has no padding between sections\n";
      return 1;
    }
    b[gap] = 0xa5;
    add("bad-padding-not-zero.svdag", b, "padding byte " + std::to_string(gap));
  }
  {
    Bytes b = valid;
    b.insert(b.end(), 8, 0);
    add("bad-trailing-bytes.svdag", b, "8 bytes follow the last section");
  }
  add("bad-section-past-end.svdag",
      editEntry(valid, meta, [](SectionEntry& e) { e.length += 1000; }),
      "(metadata): file is truncated");
  add("bad-empty-level.svdag", editEntry(valid, 1, [](SectionEntry& e) { e.length = 0; }),
      "section 1 (interior level 1): the level is empty");
  add("bad-empty-leaf-level.svdag", editEntry(valid, leaf, [](SectionEntry& e) { e.length = 0; }),
      "(leaf level 3): the level is empty");
  {
    Bytes b = editEntry(valid, leaf, [](SectionEntry& e) { e.length -= 4; });
    sealSection(b, leaf);
    add("bad-leaf-level-length.svdag", b, "is not a multiple of 8");
  }
  {
    Bytes b = valid;
    b[entryOf(b, leaf).offset] ^= 0x10;  // one flipped bit, no reseal
    add("bad-section-checksum.svdag", b,
        "(leaf level 3): checksum mismatch: the section is corrupt");
  }
  {
    Bytes b = valid;
    b[entryOf(b, 0).offset + 4] ^= 0x01;  // a child reference of the root
    add("bad-section-checksum-root.svdag", b,
        "(interior level 0): checksum mismatch: the section is corrupt");
  }
  add("bad-metadata-item-count.svdag",
      editEntry(valid, meta, [](SectionEntry& e) { e.itemCount += 1; }), "(metadata): item count");
  add("bad-node-count.svdag", editEntry(valid, 1, [](SectionEntry& e) { e.itemCount += 1; }),
      "section 1 (interior level 1): holds");
  add("bad-leaf-count.svdag", editEntry(valid, leaf, [](SectionEntry& e) { e.itemCount -= 1; }),
      "leaves, the section table says");

  // Nodes.
  add("bad-node-reserved-bits.svdag",
      editItem<uint32_t>(valid, 0, 0, [](uint32_t& w) { w |= 0x100; }),
      "node 0 (word 0): reserved header bits are set");
  add("bad-node-no-children.svdag",
      editItem<uint32_t>(valid, 0, 0, [](uint32_t& w) { w &= ~0xffu; }),
      "node 0 (word 0) has no children");
  add("bad-node-runs-past-end.svdag",
      editItem<uint32_t>(valid, 0, 0, [](uint32_t& w) { w |= 0xff; }),
      "runs past the end of the level");
  add("bad-empty-leaf.svdag", editItem<uint64_t>(valid, leaf, 1, [](uint64_t& m) { m = 0; }),
      "leaf 1 is empty");
  {
    // A second root node: the level structure is fine, the root count is not.
    std::vector<Bytes> sections = sectionsOf(valid);
    std::vector<uint64_t> counts = itemCountsOf(valid);
    sections[0].insert(sections[0].end(), sections[0].begin(), sections[0].end());
    counts[0] = 2;
    add("bad-root-two-nodes.svdag", assemble(headerOf(valid), counts, sections),
        "the root level holds 2 nodes instead of 1");
  }

  // Child references.
  add("bad-child-ref-out-of-range.svdag",
      editItem<uint32_t>(valid, 0, 1,
                         [&](uint32_t& r) { r = static_cast<uint32_t>(dag.interior[1].size()); }),
      "is out of range (level 1 has");
  add("bad-child-ref-huge.svdag",
      editItem<uint32_t>(valid, 0, 2, [](uint32_t& r) { r = 0xffffffffu; }),
      "child reference 4294967295 is out of range");
  add("bad-child-ref-mid-node.svdag", editItem<uint32_t>(valid, 0, 1, [](uint32_t& r) { r += 1; }),
      "does not point to the start of a node of level 1");
  add("bad-leaf-ref-out-of-range.svdag",
      editItem<uint32_t>(valid, leaf - 1, 1,
                         [&](uint32_t& r) { r = static_cast<uint32_t>(dag.leaves.size()); }),
      "leaves)");

  // Metadata.
  {
    Bytes b = valid;
    const SectionEntry e = entryOf(b, meta);
    std::string text = "this is not JSON";
    text.resize(e.length, '!');
    std::memcpy(b.data() + e.offset, text.data(), e.length);
    sealSection(b, meta);
    add("bad-metadata-not-json.svdag", b, "(metadata): metadata is not a JSON object");
  }
  {
    Bytes b = valid;
    const SectionEntry e = entryOf(b, meta);
    std::string text(e.length, ' ');
    text.front() = '[';
    text.back() = ']';
    std::memcpy(b.data() + e.offset, text.data(), e.length);
    sealSection(b, meta);
    add("bad-metadata-json-array.svdag", b, "(metadata): metadata is not a JSON object");
  }
  // The valid file with other metadata, of any length.
  auto withMetadata = [&](const std::string& text) {
    std::vector<Bytes> sections = sectionsOf(valid);
    std::vector<uint64_t> counts = itemCountsOf(valid);
    sections[meta].assign(text.begin(), text.end());
    counts[meta] = text.size();
    return assemble(headerOf(valid), counts, sections);
  };
  // The metadata section is empty: not a JSON document at all.
  add("bad-metadata-empty.svdag", withMetadata(""), "metadata is not a JSON object");
  // Valid JSON nested 100 000 deep: copied or printed recursively it overflows
  // a thread's stack (svodag-serve's, once; tests/serve_hostile_dag_test.sh).
  add("bad-metadata-deep.svdag",
      withMetadata(R"({"a":)" + std::string(100000, '[') + std::string(100000, ']') + "}"),
      "(metadata): metadata is nested deeper than 64 objects and arrays");
  // Every byte counts: after a NUL, in strings, after the object.
  add("bad-metadata-nul.svdag", withMetadata(std::string(R"({"tool":"x"})") + '\0' + "junk"),
      "(metadata): metadata byte 12 is NUL");
  add("bad-metadata-not-utf8.svdag", withMetadata("{\"tool\":\"\xc0\xaf\"}"),
      "(metadata): metadata byte 9 is not UTF-8");
  add("bad-metadata-two-values.svdag", withMetadata(R"({"tool":"x"}{"tool":"y"})"),
      "(metadata): metadata is not one JSON object: text follows it at byte 12");

  // Colour (version 2, section 16): the small DAG with a colour per cell
  // of every level, lossless and bounded; then one fault per check.
  {
    const CellCounts cells = countCells(dag.view());
    std::vector<std::vector<uint8_t>> colours;
    WriteOptions options;
    for (int k = 0; k <= 5; ++k) {
      std::vector<uint8_t> level;
      for (uint64_t i = 0; i < cells.totals[size_t(k)]; ++i)
        for (int c = 0; c < 3; ++c) level.push_back(uint8_t(40 * k + 7 * i + 90 * c));
      colours.push_back(level);
    }
    for (int k = 0; k <= 5; ++k)
      options.colourLevels.push_back({colours[size_t(k)], {}, cells.totals[size_t(k)]});
    const std::filesystem::path lossless = dir / "valid-colour-lossless.svdag",
                                bounded = dir / "valid-colour-bounded.svdag";
    writeSvdag(lossless.string(), dag.view(), WorldTransform{{-1.5, 0.0, 2.25}, 0.125}, metadata,
               options);
    options.colourMaxError = 3;
    writeSvdag(bounded.string(), dag.view(), WorldTransform{{-1.5, 0.0, 2.25}, 0.125}, metadata,
               options);
    const Bytes c = readFile(lossless.string());
    add("valid-colour-lossless.svdag", c, "");
    add("valid-colour-bounded.svdag", readFile(bounded.string()), "");
    // Depth 5 with colour: 0 directory; 1 level 0, 2-3 colour 0-1; 4 level 1,
    // 5 counts 1, 6 colour 2; 7 level 2, 8 counts 2, 9 colour 3; 10 leaf
    // level 3, 11-12 colour 4-5; 13 metadata.
    add("bad-colour-section-count.svdag", editHeader(c, [](FileHeader& h) { h.sectionCount = 13; }),
        "or 14 with colour");
    add("bad-colour-kind-order.svdag", editEntry(c, 5, [](SectionEntry& e) { e.kind = 8; }),
        "section 5 (colour counts of level 1): kind 8 level 1 where kind 7 level 1 is expected");
    add("bad-colour-directory-name.svdag", editItem<uint8_t>(c, 0, 8, [](uint8_t& b) { b = 'C'; }),
        "attribute directory: attribute 0 is not named 'colour'");
    add("bad-colour-directory-encoding.svdag",
        editItem<uint32_t>(c, 0, 11, [](uint32_t& e) { e = 2; }),
        "attribute directory: colour encoding 2 with error 0 is neither");
    add("bad-colour-counts-value.svdag", editItem<uint8_t>(c, 5, 16, [](uint8_t& b) { b ^= 1; }),
        "colour counts of level 1: node 0: count of level 3 cells is");
    add("bad-colour-counts-width.svdag", editItem<uint8_t>(c, 5, 8, [](uint8_t& b) { b += 1; }),
        "colour counts of level 1: width of level 3 is");
    add("bad-colour-block-size.svdag", editItem<uint8_t>(c, 2, 0, [](uint8_t& b) { b = 9; }),
        "colour level 0: block of 2^9 values outside [2^4, 2^7]");
    add("bad-colour-data-encoding.svdag", editItem<uint8_t>(c, 9, 1, [](uint8_t& b) { b = 2; }),
        "colour level 3: encoding 2 with error 0 where the directory says 1 with 0");
    add("bad-colour-group-offset.svdag", editItem<uint64_t>(c, 12, 1, [](uint64_t& v) { v = 1; }),
        "colour level 5: group 0 starts at bit 1 where its blocks put it at 0");
    add("bad-colour-value-count.svdag", editEntry(c, 11, [](SectionEntry& e) { e.itemCount += 1; }),
        "colour level 4: holds");
    add("bad-colour-counts-item-count.svdag",
        editEntry(c, 5, [](SectionEntry& e) { e.itemCount += 1; }),
        "colour counts of level 1: holds");
    add("bad-colour-counts-item-count-huge.svdag",
        editEntry(c, 8, [](SectionEntry& e) { e.itemCount = uint64_t{1} << 40; }),
        "colour counts of level 2: holds");
    add("bad-colour-directory-type.svdag", editItem<uint32_t>(c, 0, 10, [](uint32_t& v) { v = 2; }),
        "attribute directory: colour has type 2");
    add("bad-colour-directory-count.svdag", editItem<uint32_t>(c, 0, 0, [](uint32_t& v) { v = 2; }),
        "attribute directory: names 2 attributes");
    // Colour with compact levels (the same colours; counts per stored node,
    // ranks through the transforms): the layout of the plain colour file,
    // kinds 4 and 5 for the levels.
    options.colourMaxError = 0;
    const std::filesystem::path compactColour = dir / "valid-colour-compact-48.svdag";
    writeCompactSvdag(compactColour.string(), dag.view(), SymmetryGroup::Full,
                      WorldTransform{{-1.5, 0.0, 2.25}, 0.125}, metadata, options);
    const Bytes cc = readFile(compactColour.string());
    add("valid-colour-compact-48.svdag", cc, "");
    options.colourMaxError = 3;
    const std::filesystem::path compactBounded = dir / "valid-colour-compact-8-bounded.svdag";
    writeCompactSvdag(compactBounded.string(), dag.view(), SymmetryGroup::Reflections,
                      WorldTransform{{-1.5, 0.0, 2.25}, 0.125}, metadata, options);
    add("valid-colour-compact-8-bounded.svdag", readFile(compactBounded.string()), "");
    add("bad-colour-compact-counts-value.svdag",
        editItem<uint8_t>(cc, 5, 16, [](uint8_t& b) { b ^= 1; }),
        "colour counts of level 1: node 0: count of level 3 cells is");
    {
      // The root's first reference given another transform: counts cannot
      // tell (a transform keeps them), the canonical form must. Some
      // transforms give another valid file; the first that does not is kept.
      const size_t root = entryOf(cc, 1).offset + compact::kLevelPrefixBytes;
      const int header = cc[root] | cc[root + 1] << 8;
      int code = 0;
      for (int o = 0; o < 8 && !code; ++o) code = header >> (2 * o) & 3;
      const int bits = std::min<int>(cc[entryOf(cc, 1).offset + size_t(code) - 1], 6);
      for (int t = 0; t < std::min(48, 1 << bits); ++t) {
        Bytes b = editItem<uint8_t>(cc, 1, 10,
                                    [&](uint8_t& v) { v = uint8_t((v & ~((1 << bits) - 1)) | t); });
        if (parseMessage(b, "x").find("canonical") == std::string::npos) continue;
        add("bad-colour-compact-transform.svdag", b, "canonical");
        break;
      }
    }
    {
      Bytes b = editEntry(cc, 5, [](SectionEntry& e) { e.kind = 8, e.level = 2; });
      add("bad-colour-compact-section-order.svdag",
          editEntry(b, 6, [](SectionEntry& e) { e.kind = 7, e.level = 1; }),
          "section 5 (colour counts of level 1): kind 8 level 2 where kind 7 level 1 is expected");
    }
    add("bad-colour-compact-plain-level.svdag",
        editEntry(cc, 7, [](SectionEntry& e) { e.kind = 1; }),
        "section 7 (interior level 2): kind 1 level 2 where kind 4 level 2 is expected");
    add("bad-colour-counts-first-level.svdag",
        editItem<uint32_t>(c, 8, 0, [](uint32_t& v) { v = 9; }),
        "colour counts of level 2: header names levels 9");
    add("bad-colour-counts-width-65.svdag", editItem<uint8_t>(c, 8, 8, [](uint8_t& b) { b = 65; }),
        "colour counts of level 2: width of level 4 is 65 bits");
    add("bad-colour-data-header-byte.svdag", editItem<uint8_t>(c, 3, 5, [](uint8_t& b) { b = 1; }),
        "colour level 1: header byte 5 is not zero");
    add("bad-colour-group-offset-huge.svdag",
        editItem<uint64_t>(c, 12, 1, [](uint64_t& v) { v = ~uint64_t{0}; }),
        "colour level 5: group 0 starts at bit 18446744073709551615");
    {
      std::vector<Bytes> sections = sectionsOf(c);
      sections[12].push_back(0);
      std::vector<SectionEntry> table;
      Bytes b(c.begin(), c.begin() + ptrdiff_t(entryOf(c, 0).offset));
      for (size_t i = 0; i < sections.size(); ++i) {
        while (b.size() % 8) b.push_back(0);
        SectionEntry e = entryOf(c, i);
        e.offset = b.size();
        e.length = sections[i].size();
        e.checksum = xxh(sections[i].data(), sections[i].size());
        putEntry(b, i, e);
        b.insert(b.end(), sections[i].begin(), sections[i].end());
      }
      sealTable(b);
      add("bad-colour-data-length.svdag", b, "colour level 5: section of");
    }
  }

  int failures = 0;
  std::vector<std::string> lines;  // of EXPECTED.tsv, for the files written
  for (const Variant& v : variants) {
    if (v.name.find_first_of("\t\n") != std::string::npos ||
        v.expect.find_first_of("\t\n") != std::string::npos) {
      std::cerr << "make_corpus: " << v.name
                << ": a tab or newline in the name or the expected fragment\n";
      return 1;
    }
    const std::string message = parseMessage(v.bytes, v.name);
    const bool ok = v.expect.empty()
                        ? message.empty()
                        : !message.empty() && message.find(v.expect) != std::string::npos &&
                              message.rfind(v.name + ": ", 0) == 0;
    if (!ok) {
      std::cerr << "make_corpus: " << v.name << ": expected "
                << (v.expect.empty() ? "acceptance" : "a message containing \"" + v.expect + "\"")
                << ", got " << (message.empty() ? "acceptance" : "\"" + message + "\"") << "\n";
      ++failures;
      continue;
    }
    writeFile((dir / v.name).string(), v.bytes);
    lines.push_back(v.name + "\t" + v.expect);
    std::cout << v.name << " (" << v.bytes.size()
              << " bytes): " << (message.empty() ? "accepted" : message) << "\n";
  }
  // What each file must be rejected with, for check_corpus: one line per file
  // written, "NAME<TAB>FRAGMENT", the fragment empty for a valid file.
  std::sort(lines.begin(), lines.end());
  std::string manifest =
      "# The message fragment the reader must report for each file (empty: the file must be "
      "accepted).\n"
      "# Written by tests/fuzz/make_corpus.cpp, read by tests/fuzz/check_corpus.cpp.\n";
  for (const std::string& line : lines) manifest += line + "\n";
  writeFile((dir / kExpectedFile).string(), Bytes(manifest.begin(), manifest.end()));

  if (failures) {
    std::cerr << "make_corpus: " << failures << " variant(s) did not fail the intended check\n";
    return 1;
  }
  std::cout << "make_corpus: wrote " << variants.size() << " files and " << kExpectedFile << " to "
            << dir.string() << "\n";
  return 0;
}
