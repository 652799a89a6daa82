#include "service/catalog.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <span>

#include <nlohmann/json.hpp>
#include <xxhash.h>

#include "core/symmetry.h"
#include "formats/compact.h"
#include "formats/svdag.h"
#include "service/failure.h"
#include "tests/support/scratch_dir.h"

namespace svodag::service {
namespace {

namespace fs = std::filesystem;

class CatalogTest : public ::testing::Test {
 protected:
  void SetUp() override { fs::create_directories(root); }

  // A valid DAG of `depth` levels, every node full: 8^(depth-2) × 64 voxels.
  void writeDag(const std::string& path, int depth) {
    const std::vector<uint32_t> node = {0xff, 0, 0, 0, 0, 0, 0, 0, 0};
    const std::span<const uint8_t> nodeBytes(reinterpret_cast<const uint8_t*>(node.data()),
                                             node.size() * 4);
    const uint64_t leaf = ~uint64_t{0};
    std::vector<LevelSource> levels(size_t(depth - 2), {nodeBytes, {}, 1});
    levels.push_back(
        {std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(&leaf), sizeof leaf), {}, 1});
    uint64_t voxels = 64;
    for (int l = 0; l + 2 < depth; ++l) voxels *= 8;
    writeSvdagLevels(path, depth, levels, {{0, 0, 0}, 1.0}, voxels,
                     R"({"sources":[{"name":"test"}]})");
  }

  void writeText(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary) << text;
  }

  Failure failureOf(Catalog& catalog, const std::string& id) {
    Failure failure{FailureKind::Unavailable, "unset"};
    EXPECT_FALSE(catalog.find(id, &failure).has_value()) << id;
    return failure;
  }

  testing::ScratchDir scratch{"svodag-catalog"};
  std::string root = scratch.file("root");
};

TEST_F(CatalogTest, AValidDagIsDescribedAndListed) {
  writeDag(root + "/lattice.svdag", 4);
  Catalog catalog(root);
  const auto dag = catalog.find("lattice");
  ASSERT_TRUE(dag.has_value());
  EXPECT_EQ(dag->name, "lattice.svdag");
  EXPECT_EQ(dag->depth, 4);
  EXPECT_EQ(dag->voxels, 64u * 8 * 8);
  EXPECT_EQ(dag->bytes, fs::file_size(root + "/lattice.svdag"));
  EXPECT_EQ(dag->checksum.size(), 16u);
  EXPECT_EQ(dag->sourceJson, R"([{"name":"test"}])");
  ASSERT_TRUE(dag->file);
  EXPECT_GE(dag->file->fd, 0);
  const std::vector<DagInfo> list = catalog.list();
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0].id, "lattice");
  EXPECT_FALSE(list[0].file);  // a listing holds no descriptor
}

// /meta's levels are byte ranges of the file whose XXH3 it states: for a
// compact file its compact sections (its DAG is expanded in memory, at
// addresses that are no offsets).
TEST_F(CatalogTest, TheMetaOfEachEncodingNamesTheFilesOwnLevelBytes) {
  writeDag(root + "/plain.svdag", 5);
  const SvdagFile plain = SvdagFile::open(root + "/plain.svdag");
  writeCompactSvdag(root + "/compact.svdag", plain.contents().dag, SymmetryGroup::Full,
                    plain.contents().transform, plain.contents().metadataJson);
  Catalog catalog(root);
  for (const std::string id : {"plain", "compact"}) {
    const auto dag = catalog.find(id);
    ASSERT_TRUE(dag.has_value()) << id;
    const auto meta = nlohmann::json::parse(dag->metaJson);
    EXPECT_EQ(meta["header"].value("encoding", std::string()), id);
    std::ifstream in(root + "/" + id + ".svdag", std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), {});
    ASSERT_EQ(meta["levels"].size(), 4u) << id;
    for (const auto& level : meta["levels"]) {
      const uint64_t offset = level["offset"], length = level["bytes"];
      ASSERT_LE(offset + length, bytes.size()) << id;
      char hex[17];
      std::snprintf(hex, sizeof hex, "%016llx",
                    static_cast<unsigned long long>(XXH3_64bits(bytes.data() + offset, length)));
      EXPECT_EQ(level["xxh3"], hex) << id << " level " << level["level"];
      EXPECT_EQ(std::string(level["kind"]).rfind("compact", 0) == 0, id == "compact");
    }
  }
}

TEST_F(CatalogTest, EachFailureHasItsKind) {
  writeDag(root + "/good.svdag", 3);
  writeText(root + "/bad.svdag",
            "not a DAG at all, but long enough to be read as a header of one ......");
  fs::create_directory(root + "/folder.svdag");
  fs::create_symlink(root + "/good.svdag", root + "/link.svdag");
  ASSERT_EQ(::mkfifo((root + "/fifo.svdag").c_str(), 0644), 0);
  Catalog catalog(root);
  EXPECT_EQ(failureOf(catalog, "missing").kind, FailureKind::NotFound);
  EXPECT_EQ(failureOf(catalog, "folder").kind, FailureKind::NotFound);
  EXPECT_EQ(failureOf(catalog, "link").kind, FailureKind::NotFound);  // never followed
  EXPECT_EQ(failureOf(catalog, "fifo").kind, FailureKind::NotFound);  // and never blocks
  EXPECT_EQ(failureOf(catalog, "../good").kind, FailureKind::BadName);
  EXPECT_EQ(failureOf(catalog, ".hidden").kind, FailureKind::BadName);
  const Failure bad = failureOf(catalog, "bad");
  EXPECT_EQ(bad.kind, FailureKind::InvalidFile);
  EXPECT_NE(bad.message.find("bad.svdag"), std::string::npos) << bad.message;
  // Asked again, the cached verdict is the same kind.
  EXPECT_EQ(failureOf(catalog, "bad").kind, FailureKind::InvalidFile);
  const std::vector<DagInfo> list = catalog.list();
  ASSERT_EQ(list.size(), 1u);  // only the valid one
  EXPECT_EQ(list[0].id, "good");
}

TEST_F(CatalogTest, AChangedFileIsValidatedAgain) {
  const std::string path = root + "/d.svdag";
  writeDag(path, 3);
  Catalog catalog(root);
  ASSERT_TRUE(catalog.find("d"));
  writeText(path + ".tmp", "garbage");
  fs::rename(path + ".tmp", path);  // another inode: the cache must not answer
  EXPECT_EQ(failureOf(catalog, "d").kind, FailureKind::InvalidFile);
  writeDag(path, 5);
  const auto dag = catalog.find("d");
  ASSERT_TRUE(dag);
  EXPECT_EQ(dag->depth, 5);
  fs::remove(path);
  EXPECT_EQ(failureOf(catalog, "d").kind, FailureKind::NotFound);
  EXPECT_TRUE(catalog.list().empty());
}

TEST_F(CatalogTest, AMissingRootIsAnError) {
  EXPECT_THROW(Catalog(root + "/absent"), std::exception);
}

TEST(ServiceFailures, EachKindHasOneStatus) {
  EXPECT_EQ(httpStatus(FailureKind::NotFound), 404u);
  EXPECT_EQ(httpStatus(FailureKind::BadName), 400u);
  EXPECT_EQ(httpStatus(FailureKind::InvalidFile), 500u);
  EXPECT_EQ(httpStatus(FailureKind::Unavailable), 500u);
}

TEST(ServiceFailures, OnlyAFullDiskIsInsufficientStorage) {
  EXPECT_EQ(storageStatus(ENOSPC), 507u);  // out of blocks or of inodes
  EXPECT_EQ(storageStatus(EDQUOT), 507u);
  EXPECT_EQ(storageStatus(EIO), 500u);
  EXPECT_EQ(storageStatus(EACCES), 500u);
  EXPECT_EQ(storageStatus(0), 500u);  // no errno: not the disk's
}

}  // namespace
}  // namespace svodag::service
