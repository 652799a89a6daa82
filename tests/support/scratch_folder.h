#pragma once
// A fresh, empty folder of the test's own (named by the process and the
// test), removed when the test ends: tests run in parallel under ctest.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace svodag::testing {

class ScratchFolder : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = (std::filesystem::temp_directory_path() /
           ("svodag-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name()))
              .string();
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
  }
  void TearDown() override { std::filesystem::remove_all(dir); }

  std::string dir;
};

}  // namespace svodag::testing
