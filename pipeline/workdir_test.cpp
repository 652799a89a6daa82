// The work directory: its paths, what it counts as foreign, its lock, and
// the journal's torn and damaged lines.
#include "pipeline/workdir.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <vector>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {
namespace {

namespace fs = std::filesystem;

class WorkDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = (fs::temp_directory_path() / ("svodag-workdir-" + std::to_string(::getpid()))).string();
  }
  void TearDown() override { fs::remove_all(root_); }
  std::string root_;
};

TEST_F(WorkDirTest, PathsComeFromTheLayout) {
  const WorkLayout layout(root_);
  EXPECT_EQ(layout.manifest(), root_ + "/manifest.json");
  EXPECT_EQ(layout.journal(), root_ + "/journal");
  EXPECT_EQ(layout.plan(), root_ + "/plan.json");
  EXPECT_EQ(layout.shardJournal(3, 16), root_ + "/journal.shard-3-of-16");
  EXPECT_EQ(layout.shardLock(3, 16), root_ + "/journal.shard-3-of-16.lock");
  EXPECT_EQ(layout.bins(), root_ + "/bins/triangles.bin");
  EXPECT_EQ(layout.tile(0x2a), root_ + "/tiles/000000000000002a.svdag");
  EXPECT_EQ(layout.level(7), root_ + "/levels/level-07.bin");
  EXPECT_EQ(layout.scratch("map"), root_ + "/levels/map.scratch");
  EXPECT_FALSE(fs::exists(root_));  // a layout touches nothing
  const WorkDir work(root_);
  for (const std::string& folder : work.folders()) EXPECT_TRUE(fs::is_directory(folder)) << folder;
}

TEST_F(WorkDirTest, ForeignEntriesAreNamedAndOwnOnesAreNot) {
  const WorkDir work(root_);
  for (const std::string& own : {work.journal(), work.shardJournal(0, 2), work.bins(), work.tile(1),
                                 work.level(3), work.scratch("map")})
    std::ofstream(own) << "x";
  EXPECT_EQ(work.foreignEntry(), "");
  std::ofstream(work.tilesFolder() + "/notes.txt") << "mine";
  EXPECT_EQ(work.foreignEntry(), "tiles/notes.txt");
  fs::remove(work.tilesFolder() + "/notes.txt");
  std::ofstream(root_ + "/journal-mine") << "mine";
  EXPECT_EQ(work.foreignEntry(), "journal-mine");
}

TEST_F(WorkDirTest, TheLockRefusesASecondBuildButSharesBetweenShards) {
  {
    const WorkDir first(root_);
    try {
      const WorkDir second(root_);
      FAIL() << "a second build took the lock";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Busy);
      EXPECT_NE(std::string(e.what()).find("another build is using this work directory"),
                std::string::npos);
    }
  }
  const WorkDir shardA(root_, WorkDir::Lock::Shared);
  const WorkDir shardB(root_, WorkDir::Lock::Shared);
  EXPECT_THROW(WorkDir(root_, WorkDir::Lock::Exclusive), Error);
}

TEST_F(WorkDirTest, ShardJournalsAreListedAndOthersAreNot) {
  const WorkDir work(root_);
  for (const char* name :
       {"journal.shard-1-of-2", "journal.shard-0-of-2", "journal.shard-x-of-2",
        "journal.shard-1-of-", "journal.shard-1-of-2.lock", "journal.shard-1-of-2.tmp-host-1"})
    std::ofstream(root_ + "/" + name) << "";
  EXPECT_EQ(work.shardJournals(), (std::vector<std::string>{root_ + "/journal.shard-0-of-2",
                                                            root_ + "/journal.shard-1-of-2"}));
}

TEST_F(WorkDirTest, AJournalKeepsWholeLinesAndCutsATornTail) {
  const WorkDir work(root_);
  {
    Journal journal(work.journal());
    journal.append({"scan", "1", "2"});
    journal.append({"tile", "a"});
  }
  std::ofstream(work.journal(), std::ios::app) << "tile b 123";  // torn: no checksum, no newline
  const auto before = fs::file_size(work.journal());
  {
    const Journal reader(work.journal(), false);  // reads, does not cut
    EXPECT_EQ(reader.entries().size(), 2u);
    EXPECT_EQ(fs::file_size(work.journal()), before);
  }
  Journal journal(work.journal());
  ASSERT_EQ(journal.entries().size(), 2u);
  EXPECT_EQ(journal.entries()[1], (std::vector<std::string>{"tile", "a"}));
  journal.append({"done", "x"});
  EXPECT_EQ(Journal(work.journal()).entries().size(), 3u);  // appended after the last good line
  journal.clear();
  EXPECT_FALSE(fs::exists(work.journal()));
}

// An unreadable journal is an error naming it, never an empty journal that
// would make a resume start over (or trust a half state); a missing one is empty.
TEST_F(WorkDirTest, AJournalThatCannotBeReadIsAnErrorNamingIt) {
  const WorkDir work(root_);
  EXPECT_TRUE(Journal(work.journal()).entries().empty());  // none yet
  fs::create_directory(work.journal());                    // a directory in its place
  try {
    const Journal journal(work.journal());
    FAIL() << "a directory was read as an empty journal";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_EQ(std::string(e.what()), work.journal() + ": not a regular file (a directory)");
  }
  std::ofstream(root_ + "/file") << "";  // open() fails with ENOTDIR under it
  const std::string below = root_ + "/file/journal";
  try {
    const Journal journal(below, false);
    FAIL() << "an unopenable journal was read as an empty one";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_EQ(e.systemError(), ENOTDIR);
    EXPECT_EQ(std::string(e.what()), below + ": cannot open for reading: Not a directory");
  }
}

// A folder that cannot be listed is an error naming it (the listings read
// such a folder as empty); a folder not made yet holds no temporaries.
TEST_F(WorkDirTest, AFolderThatCannotBeListedIsAnErrorNamingIt) {
  fs::create_directories(root_);
  const std::string file = root_ + "/file";
  std::ofstream(file) << "";
  for (const auto& list : std::vector<std::function<void()>>{
           [&] { WorkLayout(file).shardJournals(); }, [&] { removeStaleTemporaries(file); }}) {
    try {
      list();
      FAIL() << "a regular file was listed as an empty folder";
    } catch (const Error& e) {
      EXPECT_EQ(e.systemError(), ENOTDIR);
      EXPECT_EQ(std::string(e.what()), file + ": cannot list: Not a directory");
    }
  }
  EXPECT_EQ(removeStaleTemporaries(root_ + "/not-yet"), 0);
}

}  // namespace
}  // namespace svodag
