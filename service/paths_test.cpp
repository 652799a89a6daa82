#include "service/paths.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <vector>

#include "tests/support/scratch_dir.h"

namespace svodag::service {
namespace {

namespace fs = std::filesystem;

TEST(ServicePaths, Ids) {
  EXPECT_TRUE(isValidId("bunny"));
  EXPECT_TRUE(isValidId("a.b_c-D9"));
  EXPECT_TRUE(isValidId(std::string(128, 'x')));
  EXPECT_FALSE(isValidId(std::string(129, 'x')));
  EXPECT_FALSE(isValidId(""));
  EXPECT_FALSE(isValidId(".hidden"));
  EXPECT_FALSE(isValidId(".."));
  EXPECT_FALSE(isValidId("a/b"));
  EXPECT_FALSE(isValidId("a b"));
  EXPECT_FALSE(isValidId("a%2fb"));
  EXPECT_FALSE(isValidId(std::string("a\0b", 3)));
  EXPECT_FALSE(isValidId("\xc3\xa9"));  // letters, but not ASCII ones
}

TEST(ServicePaths, InputPathsReportTheirKind) {
  testing::ScratchDir scratch("svodag-paths");
  const std::string root = scratch.path().string();
  std::ofstream(root + "/mesh.ply") << "ply";
  fs::create_directory(root + "/sub");
  fs::create_symlink("/etc/passwd", root + "/out");
  fs::create_symlink("mesh.ply", root + "/in");
  EXPECT_EQ(resolveUnder(root, "mesh.ply").path, fs::canonical(root + "/mesh.ply").string());
  EXPECT_EQ(resolveUnder(root, "in").path,
            fs::canonical(root + "/mesh.ply").string());  // a symlink that stays inside
  EXPECT_EQ(resolveUnder(root, "absent.ply").kind, FailureKind::NotFound);
  EXPECT_EQ(resolveUnder(root, "sub").kind, FailureKind::NotFound);  // not a regular file
  EXPECT_EQ(resolveUnder(root, "out").kind, FailureKind::NotFound);  // leads out of the root
  for (const std::string& bad : std::vector<std::string>{
           "../mesh.ply", "/etc/passwd", "sub/../mesh.ply", "./mesh.ply", "sub//x", "a\x01.ply", "",
           std::string(1025, 'a'), std::string(256, 'a')}) {
    const ResolvedPath r = resolveUnder(root, bad);
    EXPECT_EQ(r.kind, FailureKind::BadName) << bad;
    EXPECT_TRUE(r.path.empty()) << bad;
    EXPECT_FALSE(r.error.empty()) << bad;
  }
}

TEST(ServicePaths, OpenBeneathNeverFollowsOrLeaves) {
  testing::ScratchDir scratch("svodag-paths");
  const std::string root = scratch.path().string();
  std::ofstream(root + "/file") << "x";
  fs::create_symlink(root + "/file", root + "/link");
  const int dir = ::open(root.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  ASSERT_GE(dir, 0);
  const int fd = openBeneath(dir, "file", O_RDONLY);
  EXPECT_GE(fd, 0);
  EXPECT_EQ(::fcntl(fd, F_GETFD) & FD_CLOEXEC, FD_CLOEXEC);  // never inherited by a child
  ::close(fd);
  for (const char* name : {"link", "..", "../file", "sub/file", ""})
    EXPECT_LT(openBeneath(dir, name, O_RDONLY), 0) << name;
  ::close(dir);
}

TEST(ServicePaths, MessagesNameFilesRelativeToTheFolder) {
  EXPECT_EQ(relativeTo("/srv/dags/bunny.svdag: bad", "/srv/dags"), "bunny.svdag: bad");
  EXPECT_EQ(relativeTo("/srv/dags/bunny.svdag: bad", "/srv/dags/"), "bunny.svdag: bad");
  EXPECT_EQ(relativeTo("cannot open /srv/dags", "/srv/dags"), "cannot open .");
  EXPECT_EQ(relativeTo("/srv/dagsx/a", "/srv/dags"),
            "/srv/dagsx/a");  // another folder that starts alike
  EXPECT_EQ(relativeTo("/srv/dags/a and /srv/dags/b", "/srv/dags"), "a and b");
  EXPECT_EQ(relativeTo("/a/b", "/"), "/a/b");
  EXPECT_EQ(relativeTo("/a/b", ""), "/a/b");
}

}  // namespace
}  // namespace svodag::service
