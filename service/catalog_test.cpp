#include "service/catalog.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <atomic>
#include <span>
#include <thread>

#include <nlohmann/json.hpp>
#include <xxhash.h>

#include "core/symmetry.h"
#include "formats/compact.h"
#include "formats/svdag.h"
#include "service/failure.h"
#include "tests/support/held_validation.h"
#include "tests/support/scratch_dir.h"

namespace svodag::service {
namespace {

namespace fs = std::filesystem;

class CatalogTest : public ::testing::Test {
 protected:
  void SetUp() override { fs::create_directories(root); }

  void writeDag(const std::string& path, int depth) { testing::writeFullDag(path, depth); }

  void writeText(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary) << text;
  }

  // The verdict on `id` once its validation has ended.
  Failure failureOf(Catalog& catalog, const std::string& id) {
    Failure failure{FailureKind::Unavailable, "unset"};
    EXPECT_FALSE(catalog.await(id, &failure).has_value()) << id;
    return failure;
  }

  testing::ScratchDir scratch{"svodag-catalog"};
  std::string root = scratch.file("root");
};

TEST_F(CatalogTest, AValidDagIsDescribedAndListed) {
  writeDag(root + "/lattice.svdag", 4);
  Catalog catalog(root);
  const auto dag = catalog.await("lattice");
  ASSERT_TRUE(dag.has_value());
  EXPECT_EQ(dag->name, "lattice.svdag");
  EXPECT_EQ(dag->depth, 4);
  EXPECT_EQ(dag->voxels, 64u * 8 * 8);
  EXPECT_EQ(dag->bytes, fs::file_size(root + "/lattice.svdag"));
  EXPECT_EQ(dag->checksum.size(), 16u);
  EXPECT_EQ(dag->sourceJson, R"([{"name":"test"}])");
  ASSERT_TRUE(dag->file);
  EXPECT_GE(dag->file->fd, 0);
  const std::vector<DagInfo> list = catalog.list().dags;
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
    const auto dag = catalog.await(id);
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
  catalog.await("good");  // the listing does not wait for it
  const Catalog::Listing list = catalog.list();
  ASSERT_EQ(list.dags.size(), 1u);  // only the valid one
  EXPECT_EQ(list.dags[0].id, "good");
  EXPECT_TRUE(list.validating.empty());
}

TEST_F(CatalogTest, AChangedFileIsValidatedAgain) {
  const std::string path = root + "/d.svdag";
  writeDag(path, 3);
  Catalog catalog(root);
  ASSERT_TRUE(catalog.await("d"));
  writeText(path + ".tmp", "garbage");
  fs::rename(path + ".tmp", path);  // another inode: the cache must not answer
  EXPECT_EQ(failureOf(catalog, "d").kind, FailureKind::InvalidFile);
  writeDag(path, 5);
  const auto dag = catalog.await("d");
  ASSERT_TRUE(dag);
  EXPECT_EQ(dag->depth, 5);
  fs::remove(path);
  EXPECT_EQ(failureOf(catalog, "d").kind, FailureKind::NotFound);
  EXPECT_TRUE(catalog.list().dags.empty());
}

using testing::gatedDescriber;
using testing::ValidationGate;

// However many ask for a file being validated, one validation runs (single
// flight): each is told Validating at once, none starts its own, and all
// get its verdict when it ends. It ran on the requesting thread, once per
// request: N clients were N validations, each holding an HTTP thread.
TEST_F(CatalogTest, OneValidationOfAFileHoweverManyAsk) {
  writeDag(root + "/held.svdag", 5);
  writeDag(root + "/other.svdag", 3);
  auto gate = std::make_shared<ValidationGate>();
  // Two validators: a second validation of `held` would have one free.
  Catalog catalog(root, 2, gatedDescriber(gate, "held"));
  catalog.list();                       // as a server does once it listens
  gate->waitEntered(1);                 // the validation of held, held
  ASSERT_TRUE(catalog.await("other"));  // the other validator goes on meanwhile
  std::vector<std::thread> askers;
  std::atomic<int> toldValidating{0};
  for (int t = 0; t < 8; ++t)
    askers.emplace_back([&] {
      for (int k = 0; k < 50; ++k) {
        Failure failure;
        if (!catalog.find("held", &failure) && failure.kind == FailureKind::Validating)
          ++toldValidating;
      }
    });
  for (std::thread& t : askers) t.join();
  EXPECT_EQ(toldValidating.load(), 400);
  // Nothing queued and one running: no second validation started or waits.
  ValidationCounts counts = catalog.counts();
  EXPECT_EQ(counts.started, 2u);  // held (still running) and other
  EXPECT_EQ(counts.queued, 0u);
  EXPECT_EQ(counts.running, 1u);
  // The listing does not wait: the valid DAG, and which is being validated.
  const Catalog::Listing listing = catalog.list();
  ASSERT_EQ(listing.dags.size(), 1u);
  EXPECT_EQ(listing.dags[0].id, "other");
  EXPECT_EQ(listing.validating, std::vector<std::string>{"held"});
  gate->release();
  const auto dag = catalog.await("held");
  ASSERT_TRUE(dag);
  EXPECT_EQ(dag->depth, 5);
  EXPECT_EQ(catalog.counts().started, 2u);
  EXPECT_EQ(catalog.list().dags.size(), 2u);
}

// A file that keeps changing while it is validated (written in place) is
// validated once more after, at its latest state: not once per request or
// listing that saw it change.
TEST_F(CatalogTest, AFileChangingWhileValidatedIsValidatedOnceMore) {
  const std::string path = root + "/held.svdag";
  writeDag(path, 3);
  auto gate = std::make_shared<ValidationGate>();
  Catalog catalog(root, 2, gatedDescriber(gate, "held"));
  catalog.list();
  gate->waitEntered(1);
  for (int depth = 4; depth <= 8; ++depth) {
    writeDag(path + ".tmp", depth);
    fs::rename(path + ".tmp", path);  // a new identity each time
    EXPECT_EQ(catalog.list().validating, std::vector<std::string>{"held"});
    Failure failure;
    EXPECT_FALSE(catalog.find("held", &failure));
    EXPECT_EQ(failure.kind, FailureKind::Validating);
    const ValidationCounts counts = catalog.counts();
    EXPECT_EQ(counts.queued, 1u) << "depth " << depth;  // one due, never one per change
    EXPECT_EQ(counts.running, 1u);
  }
  gate->release();
  const auto dag = catalog.await("held");
  ASSERT_TRUE(dag);
  EXPECT_EQ(dag->depth, 8);  // the file as it is now
  EXPECT_EQ(catalog.counts().started, 2u);
}

// A validation that fails for want of memory is not the file's fault: the
// requests that waited for it are told Unavailable, with the file's name.
TEST_F(CatalogTest, AValidationOutOfMemoryIsUnavailableNotInvalid) {
  writeDag(root + "/oom.svdag", 3);
  Catalog catalog(root, 1,
                  [](const std::string&, const std::string&, const struct stat&, int) -> DagInfo {
                    throw std::bad_alloc();
                  });
  const Failure failure = failureOf(catalog, "oom");
  EXPECT_EQ(failure.kind, FailureKind::Unavailable);
  EXPECT_EQ(failure.message, "out of memory while validating oom.svdag");
  EXPECT_TRUE(catalog.list().dags.empty());
}

// A catalogue that goes while a validation runs does not wait for it.
TEST_F(CatalogTest, ACatalogueGoesWithoutWaitingForAValidation) {
  writeDag(root + "/held.svdag", 3);
  auto gate = std::make_shared<ValidationGate>();
  {
    Catalog catalog(root, 1, gatedDescriber(gate, "held"));
    catalog.list();
    gate->waitEntered(1);
  }                 // returns with the validation still held
  gate->release();  // its thread ends after, on the state it shares
}

TEST_F(CatalogTest, AMissingRootIsAnError) {
  EXPECT_THROW(Catalog(root + "/absent"), std::exception);
}

TEST(ServiceFailures, EachKindHasOneStatus) {
  EXPECT_EQ(httpStatus(FailureKind::NotFound), 404u);
  EXPECT_EQ(httpStatus(FailureKind::BadName), 400u);
  EXPECT_EQ(httpStatus(FailureKind::InvalidFile), 500u);
  EXPECT_EQ(httpStatus(FailureKind::Unavailable), 500u);
  EXPECT_EQ(httpStatus(FailureKind::Validating), 503u);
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
