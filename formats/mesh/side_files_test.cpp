// The confinement of side files (side_files.h): the one check, and each
// reader that opens side files (OBJ's mtllib, MTL's map_Kd, glTF's buffers
// and images) going through it.
#include "formats/mesh/side_files.h"

#include <sys/stat.h>

#include "formats/mesh/mesh_test_support.h"

namespace svodag {

using namespace test;

namespace {

namespace fs = std::filesystem;

// A folder of side files `inside/` with one regular file, and a file beside it outside.
struct Folders {
  std::string top = tempPath("side-files");
  std::string inside = top + "/inside";
  Folders() {
    fs::remove_all(top);
    fs::create_directories(inside + "/sub");
    std::ofstream(inside + "/sub/ok.mtl") << "newmtl m\nKd 1 0 0\n";
    std::ofstream(top + "/secret.mtl") << "newmtl m\nKd 0 1 0\n";
  }
  ~Folders() { fs::remove_all(top); }
};

std::string errorOf(std::string_view name, const Folders& f) {
  try {
    resolveSideFile(name, f.inside, f.inside, "m.obj:3: mtllib");
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input);
    return e.what();
  }
  return "";
}

ReadOptions confinedTo(const std::string& folder) {
  ReadOptions options;
  options.colour = true;
  options.sideFilesUnder = folder;
  return options;
}

}  // namespace

TEST(SideFiles, UnconfinedNamesResolveAsWritten) {
  EXPECT_EQ(resolveSideFile("/etc/passwd", "/data", "", "p"), "/etc/passwd");
  EXPECT_EQ(resolveSideFile("../x.mtl", "/data/a", "", "p"), "/data/a/../x.mtl");
}

TEST(SideFiles, AFileUnderTheFolderIsItsPath) {
  Folders f;
  EXPECT_EQ(resolveSideFile("sub/ok.mtl", f.inside, f.inside, "p"), f.inside + "/sub/ok.mtl");
  // A symlink that stays inside is followed.
  fs::create_symlink("sub/ok.mtl", f.inside + "/near.mtl");
  EXPECT_EQ(resolveSideFile("near.mtl", f.inside, f.inside, "p"), f.inside + "/near.mtl");
  // A missing one is the reader's to report.
  EXPECT_EQ(resolveSideFile("gone.mtl", f.inside, f.inside, "p"), f.inside + "/gone.mtl");
}

TEST(SideFiles, RefusesEveryWayOut) {
  Folders f;
  EXPECT_EQ(errorOf("/etc/passwd", f),
            "m.obj:3: mtllib: side file /etc/passwd: absolute (side files are confined to a "
            "folder)");
  EXPECT_EQ(errorOf("../secret.mtl", f),
            "m.obj:3: mtllib: side file ../secret.mtl: names .. (side files are confined to a "
            "folder)");
  EXPECT_NE(errorOf("sub/../sub/ok.mtl", f).find("names .."), std::string::npos);
  fs::create_symlink(f.top + "/secret.mtl", f.inside + "/out.mtl");
  EXPECT_EQ(errorOf("out.mtl", f),
            "m.obj:3: mtllib: side file out.mtl: resolves outside the folder side files are "
            "confined to (a symlink?)");
  fs::create_directory_symlink(f.top, f.inside + "/up");
  EXPECT_NE(errorOf("up/secret.mtl", f).find("resolves outside"), std::string::npos);
  ASSERT_EQ(::mkfifo((f.inside + "/pipe.mtl").c_str(), 0600), 0);
  EXPECT_NE(errorOf("pipe.mtl", f).find("not a regular file (a FIFO)"), std::string::npos);
  EXPECT_NE(errorOf("sub", f).find("not a regular file (a folder)"), std::string::npos);
  // A folder beside `inside` whose name begins with it is not under it.
  fs::create_directories(f.inside + "2");
  std::ofstream(f.inside + "2/x.mtl") << "newmtl m\n";
  fs::create_symlink(f.inside + "2/x.mtl", f.inside + "/prefix.mtl");
  EXPECT_NE(errorOf("prefix.mtl", f).find("resolves outside"), std::string::npos);
  EXPECT_FALSE(isSideFileUnder(f.inside + "/prefix.mtl", f.inside));
  EXPECT_FALSE(isSideFileUnder(f.top + "/secret.mtl", f.inside));
  EXPECT_TRUE(isSideFileUnder(f.inside + "/sub/ok.mtl", f.inside));
}

TEST(SideFiles, ObjAndMtlNameTheirLine) {
  Folders f;
  const std::string obj = f.inside + "/m.obj";
  std::ofstream(obj) << "v 0 0 0\nv 1 0 0\nv 0 1 0\nmtllib ../secret.mtl\nf 1 2 3\n";
  EXPECT_EQ(streamError(obj, confinedTo(f.inside)),
            obj +
                ":4: mtllib: side file ../secret.mtl: names .. (side files are confined to a "
                "folder)");
  // Unconfined, the same OBJ reads (as before confinement).
  EXPECT_EQ(streamError(obj, confinedTo("")), "");
  std::ofstream(f.inside + "/m.mtl") << "newmtl m\nmap_Kd /etc/hostname\n";
  std::ofstream(obj)
      << "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nmtllib m.mtl\nusemtl m\nf 1/1 2/1 3/1\n";
  EXPECT_EQ(streamError(obj, confinedTo(f.inside)),
            f.inside +
                "/m.mtl:2: map_Kd: side file /etc/hostname: absolute (side files are "
                "confined to a folder)");
}

TEST(SideFiles, GltfNamesItsBufferAndImage) {
  Folders f;
  const std::string gltf = f.inside + "/m.gltf";
  std::ofstream(gltf)
      << R"({"asset":{"version":"2.0"},"buffers":[{"byteLength":4,"uri":"data:application/octet-stream;base64,AAAAAA=="},{"byteLength":4,"uri":"%2E%2E/secret.bin"}]})";
  EXPECT_EQ(streamError(gltf, confinedTo(f.inside)),
            gltf +
                ": buffer 1: side file ../secret.bin: names .. (side files are confined to a "
                "folder)");
  std::ofstream(gltf) << R"({"asset":{"version":"2.0"},"images":[{"uri":"/etc/hostname"}]})";
  EXPECT_EQ(streamError(gltf, confinedTo(f.inside)),
            gltf +
                ": image 0: side file /etc/hostname: absolute (side files are confined to a "
                "folder)");
  // Without colour no image is read, listed or checked: the glTF does not need them.
  ReadOptions noColour = confinedTo(f.inside);
  noColour.colour = false;
  EXPECT_EQ(streamError(gltf, noColour), "");
}

// A buffer missing beside the glTF is missing: the current folder (where
// tinygltf looked too) is no place of its side files, confined or not.
TEST(SideFiles, GltfLooksInNoOtherFolder) {
  Folders f;
  const std::string gltf = f.inside + "/m.gltf";
  std::ofstream(gltf)
      << R"({"asset":{"version":"2.0"},"buffers":[{"byteLength":4,"uri":"secret.mtl"}]})";
  const fs::path before = fs::current_path();
  fs::current_path(f.top);  // where secret.mtl is
  const std::string confined = streamError(gltf, confinedTo(f.inside));
  const std::string open = streamError(gltf, confinedTo(""));
  fs::current_path(before);
  EXPECT_EQ(confined, gltf + ": buffer 0: side file " + gltf.substr(0, gltf.size() - 6) +
                          "secret.mtl: No such file or directory");
  EXPECT_EQ(open, confined);
}

}  // namespace svodag
