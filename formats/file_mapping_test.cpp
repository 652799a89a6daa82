#include "formats/file_mapping.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include "core/error.h"
#include "core/svo.h"
#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"
#include "formats/svdag.h"
#include "core/reduce.h"
#include "tests/support/meshes.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("svodag-test-" + std::to_string(::getpid()) + "-" + name)).string();
}

// Cuts the file short in place (same inode), as `cp new old` does first.
void truncateInPlace(const std::string& path, uint64_t bytes) { std::filesystem::resize_file(path, bytes); }

void expectChangedError(const std::function<void()>& read, const std::string& path) {
  try {
    read();
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io) << e.what();
    EXPECT_EQ(std::string(e.what()), fileChangedMessage(path));
  }
}

}  // namespace

TEST(FileMapping, AReadPastATruncationIsAnErrorNotASigbus) {
  const std::string path = scratch("mapped.bin");
  std::ofstream(path) << std::string(3 * 65536, 'x');
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  ASSERT_GE(fd, 0);
  const FileMapping mapping(fd, 3 * 65536, path);
  ::close(fd);
  EXPECT_FALSE(mapping.changed());
  truncateInPlace(path, 1000);
  // Every byte read: those past the new end come back as zeros.
  uint64_t xs = 0;
  for (uint64_t i = 0; i < mapping.size(); ++i) xs += mapping.data()[i] == 'x';
  EXPECT_EQ(xs, 1000u);
  EXPECT_TRUE(mapping.faulted());
  expectChangedError([&] { mapping.throwIfChanged(); }, path);
  std::filesystem::remove(path);
}

TEST(FileMapping, ARewriteOfTheSameSizeIsSeenAsAChange) {
  const std::string path = scratch("rewritten.bin");
  std::ofstream(path) << std::string(8192, 'x');
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  const FileMapping mapping(fd, 8192, path);
  ::close(fd);
  // A modification time from another second: the rewrite is seen even
  // where the file system's clock is coarse.
  std::filesystem::last_write_time(path, std::filesystem::last_write_time(path) - std::chrono::seconds(10));
  EXPECT_FALSE(mapping.faulted());
  expectChangedError([&] { mapping.throwIfChanged(); }, path);
  std::filesystem::remove(path);
}

TEST(FileMapping, ADagCutShortWhileOpenFailsItsReaderOnly) {
  const std::string path = scratch("cut.svdag");
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(8, 5)));
  writeSvdag(path, dag.view(), {}, "{}");
  const SvdagFile file = SvdagFile::open(path);
  const VoxelSet before = decodeDag(file.contents().dag);
  truncateInPlace(path, 0);
  // What a renderer or an export does after the file was validated: the
  // walk reads zero pages (references to node 0) and ends; the owner's
  // check says the result is void.
  const VoxelSet after = decodeDag(file.contents().dag);
  EXPECT_LE(after.bricks.size(), before.bricks.size());
  expectChangedError([&] { file.throwIfChanged(); }, path);
  std::filesystem::remove(path);
}

TEST(FileMapping, AMeshCutShortWhileItIsReadIsAnIoError) {
  const std::string path = scratch("cut.ply");
  writeBinaryPly(testing::sphere({0, 0, 0}, 1, 200, 200), path);
  auto stream = openTriangleStream(path);  // the header is read; the body is mapped
  truncateInPlace(path, 600);
  std::vector<Triangle> batch;
  expectChangedError([&] { while (stream->next(batch, 1024) > 0) {} }, path);
  std::filesystem::remove(path);
}

TEST(FileMapping, ASigbusElsewhereStillKills) {
  const std::string path = scratch("handler.bin");
  std::ofstream(path) << "x";
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  const FileMapping mapping(fd, 1, path);  // installs the handler
  ::close(fd);
  EXPECT_EXIT(::raise(SIGBUS), ::testing::KilledBySignal(SIGBUS), "");
  std::filesystem::remove(path);
}

}  // namespace svodag
