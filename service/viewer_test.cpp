#include "service/viewer.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <span>

#include "core/error.h"
#include "formats/svdag.h"
#include "service/catalog.h"
#include "tests/support/held_validation.h"
#include "tests/support/scratch_dir.h"

namespace svodag::service {
namespace {

namespace fs = std::filesystem;

class ViewerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(root);
    fs::create_directories(web);
    testing::writeFullDag(root + "/cube.svdag", 3, "{}");  // one full node over one full brick
    write(root + "/broken.svdag",
          "not a DAG, and long enough to be read as the header of one .....");
    write(web + "/index.html", "<!doctype html>index");
    write(web + "/view.html", "<!doctype html>view");
    write(web + "/view.js", "export {};");
    write(web + "/trace.frag.glsl", "#version 300 es");
  }

  static void write(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary) << text;
  }
  std::string header(const ViewerReply& reply, const std::string& name) {
    for (const auto& [k, v] : reply.headers)
      if (k == name) return v;
    return "";
  }
  FailureKind failureOf(const ViewerReply& reply) {
    EXPECT_TRUE(reply.failure.has_value()) << reply.body.substr(0, 80);
    return reply.failure ? reply.failure->kind : FailureKind::Unavailable;
  }

  testing::ScratchDir scratch{"svodag-viewer"};
  std::string root = scratch.file("root"), web = scratch.file("web");
};

TEST_F(ViewerTest, TheRoutesAreTheViewers) {
  EXPECT_EQ(ViewerFiles::routeOf("/"), "/");
  EXPECT_EQ(ViewerFiles::routeOf("/view/cube"), "/view/{id}");
  EXPECT_EQ(ViewerFiles::routeOf("/web/view.js"), "/web/{name}");
  EXPECT_EQ(ViewerFiles::routeOf("/v1/dags"), std::nullopt);
  EXPECT_EQ(ViewerFiles::routeOf("/viewer"), std::nullopt);
}

TEST_F(ViewerTest, PagesCarryThePolicyAndFilesTheirType) {
  Catalog catalog(root);
  ViewerFiles viewer(web);
  const ViewerReply index = viewer.answer("/", catalog);
  ASSERT_FALSE(index.failure);
  EXPECT_EQ(index.body, "<!doctype html>index");
  EXPECT_EQ(index.contentType, "text/html; charset=utf-8");
  const std::string policy = header(index, "Content-Security-Policy");
  EXPECT_NE(policy.find("default-src 'none'"), std::string::npos);
  EXPECT_NE(policy.find("script-src 'self'"), std::string::npos);
  EXPECT_EQ(policy.find("unsafe"), std::string::npos);
  EXPECT_EQ(header(index, "Referrer-Policy"), "no-referrer");
  catalog.await("cube");  // the server waits so before it asks the viewer
  const ViewerReply view = viewer.answer("/view/cube", catalog);
  ASSERT_FALSE(view.failure);
  EXPECT_EQ(view.body, "<!doctype html>view");
  const ViewerReply script = viewer.answer("/web/view.js", catalog);
  ASSERT_FALSE(script.failure);
  EXPECT_EQ(script.contentType, "text/javascript; charset=utf-8");
  EXPECT_EQ(header(script, "X-Content-Type-Options"), "nosniff");
  EXPECT_EQ(header(script, "Content-Security-Policy"), "");
  EXPECT_EQ(viewer.answer("/web/trace.frag.glsl", catalog).contentType,
            "text/plain; charset=utf-8");
}

TEST_F(ViewerTest, AViewNeedsAValidDag) {
  Catalog catalog(root);
  ViewerFiles viewer(web);
  EXPECT_EQ(failureOf(viewer.answer("/view/absent", catalog)), FailureKind::NotFound);
  catalog.await("broken");
  EXPECT_EQ(failureOf(viewer.answer("/view/broken", catalog)), FailureKind::InvalidFile);
  EXPECT_EQ(failureOf(viewer.answer("/view/.hidden", catalog)), FailureKind::BadName);
  EXPECT_EQ(failureOf(viewer.answer("/view/", catalog)), FailureKind::BadName);
  EXPECT_EQ(failureOf(viewer.answer("/view/a/b", catalog)), FailureKind::BadName);
}

TEST_F(ViewerTest, NoNameLeavesTheFolderOrReadsWhatIsNotAFile) {
  Catalog catalog(root);
  write(scratch.file("secret.js"), "secret");
  fs::create_symlink(scratch.file("secret.js"), web + "/link.js");
  ASSERT_EQ(::mkfifo((web + "/fifo.js").c_str(), 0600), 0);
  fs::create_directories(web + "/folder.js");
  write(web + "/notes.txt", "text");
  write(web + "/big.js", std::string(4 * 1024 * 1024 + 1, ' '));
  write(web + "/limit.js", std::string(4 * 1024 * 1024, ' '));
  ViewerFiles viewer(web);
  for (const char* url :
       {"/web/link.js", "/web/fifo.js", "/web/folder.js", "/web/notes.txt", "/web/big.js",
        "/web/../secret.js", "/web/..", "/web/.", "/web/", "/web/sub/view.js", "/web/View.js",
        "/web/view.js/", "/web/.view.js", "/web/view..js", "/web/%2e%2e/secret.js"}) {
    const ViewerReply reply = viewer.answer(url, catalog);
    EXPECT_EQ(failureOf(reply), FailureKind::NotFound) << url;
    EXPECT_EQ(reply.body, "") << url;
  }
  EXPECT_FALSE(viewer.answer("/web/limit.js", catalog).failure);  // 4 MiB itself is served
}

TEST_F(ViewerTest, WithoutItsFolderTheViewerSaysSo) {
  Catalog catalog(root);
  ViewerFiles none("");
  const ViewerReply reply = none.answer("/", catalog);
  EXPECT_EQ(failureOf(reply), FailureKind::NotFound);
  EXPECT_NE(reply.failure->message.find("not installed"), std::string::npos);
  EXPECT_THROW(ViewerFiles(scratch.file("absent")), Error);
}

}  // namespace
}  // namespace svodag::service
