#include "service/archive.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

namespace svodag::service {
namespace {

void putLittle(std::string& out, uint64_t value, int bytes) {
  for (int i = 0; i < bytes; ++i) out += char(value >> (8 * i) & 0xff);
}

// A zip of one stored member "m.obj" whose central directory lists it and
// then `extra` more entries of one-byte names and no local header: the
// directory libarchive reads whole, with every entry, before the first header.
std::string zipWithDirectoryEntries(uint64_t extra) {
  const std::string data = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  std::string zip = "PK\3\4";
  putLittle(zip, 10, 2);          // version
  putLittle(zip, 0, 2);           // flags
  putLittle(zip, 0, 2);           // stored
  putLittle(zip, 0, 4);           // time, date
  putLittle(zip, 0x2a6ef943, 4);  // the CRC-32 of `data`
  putLittle(zip, data.size(), 4);
  putLittle(zip, data.size(), 4);
  putLittle(zip, 5, 2);
  putLittle(zip, 0, 2);
  zip += "m.obj" + data;
  const uint64_t directory = zip.size();
  for (uint64_t k = 0; k <= extra; ++k) {
    zip += "PK\1\2";
    putLittle(zip, 10, 2);
    putLittle(zip, 10, 2);
    putLittle(zip, 0, 2);
    putLittle(zip, 0, 2);
    putLittle(zip, 0, 4);
    putLittle(zip, k == 0 ? 0x2a6ef943 : 0, 4);  // CRC-32
    putLittle(zip, k == 0 ? data.size() : 0, 4);
    putLittle(zip, k == 0 ? data.size() : 0, 4);
    putLittle(zip, k == 0 ? 5 : 1, 2);
    putLittle(zip, 0, 2);  // extra
    putLittle(zip, 0, 2);  // comment
    putLittle(zip, 0, 2);  // disk
    putLittle(zip, 0, 2);  // internal attributes
    putLittle(zip, 0, 4);  // external attributes
    putLittle(zip, 0, 4);  // local header at 0
    zip += k == 0 ? std::string("m.obj") : std::string(1, char('a' + k % 26));
  }
  const uint64_t size = zip.size() - directory;
  zip += "PK\5\6";
  putLittle(zip, 0, 4);
  putLittle(zip, std::min<uint64_t>(extra + 1, 0xffff), 2);
  putLittle(zip, std::min<uint64_t>(extra + 1, 0xffff), 2);
  putLittle(zip, size, 4);
  putLittle(zip, directory, 4);
  putLittle(zip, 0, 2);
  return zip;
}

std::string scratchFolder() {
  std::string folder = (std::filesystem::temp_directory_path() / "svodag-archive-XXXXXX").string();
  if (!::mkdtemp(folder.data())) throw std::runtime_error("mkdtemp failed");
  return folder;
}

ArchiveRefusal refusalOf(const std::string& bytes) {
  const std::string folder = scratchFolder();
  const std::string path = folder + ".zip";
  std::ofstream(path, std::ios::binary) << bytes;
  ArchiveRefusal refusal{0, ""};
  try {
    unpackArchive(path, ArchiveFormat::Zip, folder, {.maxBytes = 1 << 30}, std::nullopt);
  } catch (const ArchiveRefusal& r) {
    refusal = r;
  }
  std::filesystem::remove_all(folder);
  std::filesystem::remove(path);
  return refusal;
}

// The central directory is parsed whole, about 150 bytes of memory an entry,
// before the member count is seen: 1 GB of entries (--max-upload's default)
// held the server's GBs. Its bytes are capped before libarchive reads it.
TEST(Archive, AZipsCentralDirectoryOverItsCapIsRefusedBeforeItIsRead) {
  const uint64_t entries = ArchiveLimits::kMaxDirectoryBytes / 47 + 1;  // 46 + a 1-byte name
  const ArchiveRefusal refusal = refusalOf(zipWithDirectoryEntries(entries));
  EXPECT_EQ(refusal.status, 400);
  EXPECT_EQ(refusal.message, "the zip archive's central directory takes " +
                                 std::to_string(47 * (entries + 1) + 4) + " bytes (at most " +
                                 std::to_string(ArchiveLimits::kMaxDirectoryBytes) + ")");
}

TEST(Archive, AZipsCentralDirectoryWithinItsCapIsUnpacked) {
  // 1500 entries (70 kB) at the one local header: libarchive yields m.obj once.
  const ArchiveRefusal refusal = refusalOf(zipWithDirectoryEntries(1500));
  EXPECT_EQ(refusal.status, 0) << refusal.message;
}

// A zip cut short: libarchive set no error string for some cuts, and the
// server appended the null string and died (SIGSEGV); a cut inside the
// directory, its member whole, was unpacked. Every whole zip ends with its
// end-of-directory record.
TEST(Archive, AZipCutShortIsRefusedNotACrash) {
  const std::string whole = zipWithDirectoryEntries(0);
  const size_t directory = whole.find("PK\1\2");
  for (const size_t length :
       {size_t(20), size_t(40), directory, directory + 10, whole.size() - 1}) {
    const ArchiveRefusal refusal = refusalOf(whole.substr(0, length));
    EXPECT_EQ(refusal.status, 400) << length << ": " << refusal.message;
    EXPECT_EQ(refusal.message,
              "the upload is not a zip archive: it has no end of central directory record (a zip "
              "cut short, or another kind of file)");
  }
}

}  // namespace
}  // namespace svodag::service
