#include "formats/mesh/vertex_store.h"

#include <filesystem>

#include "formats/mesh/mesh_test_support.h"

namespace svodag {

using namespace test;

TEST(VertexStore, StaysOnTheHeapWithinTheBudget) {
  VertexStore store(1 << 20, "");
  for (int i = 0; i < 1000; ++i) store.push({double(i), 0, 0});
  EXPECT_FALSE(store.spilled());
  EXPECT_EQ(store[999][0], 999.0);
}

TEST(VertexStore, SpillsToAnUnlinkedMappedFileAndKeepsEveryVertex) {
  const std::filesystem::path dir = tempPath("vertex-store-dir");
  std::filesystem::create_directories(dir);
  {
    VertexStore store(64, dir.string());
    const int n = 100000;  // several remaps
    for (int i = 0; i < n; ++i) store.push({double(i), -double(i), 0.5 * i});
    EXPECT_TRUE(store.spilled());
    ASSERT_EQ(store.size(), uint64_t(n));
    for (int i = 0; i < n; i += 997)
      EXPECT_EQ(store[uint64_t(i)], (Point3{double(i), -double(i), 0.5 * i}));
    EXPECT_EQ(store[n - 1][0], double(n - 1));
    // Unlinked as soon as made: nothing in the directory even while in use.
    EXPECT_TRUE(std::filesystem::is_empty(dir));
  }
  std::filesystem::remove_all(dir);
}

TEST(VertexStore, ReserveBeyondTheBudgetSpillsAtOnce) {
  VertexStore store(64, "");
  store.reserve(10);
  EXPECT_TRUE(store.spilled());
  for (int i = 0; i < 10; ++i) store.push({1, 2, double(i)});
  EXPECT_EQ(store[9][2], 9.0);
}

TEST(VertexStore, AMissingTemporaryDirectoryIsAnIoError) {
  VertexStore store(0, tempPath("no-such-dir/deeper"));
  try {
    store.push({0, 0, 0});
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_NE(std::string(e.what()).find("cannot create a temporary vertex file"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace svodag
