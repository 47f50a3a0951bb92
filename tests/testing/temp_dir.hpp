// A per-test temporary directory, removed with its contents at the end of the test.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <system_error>
#include <unistd.h>

namespace hamilton::testing {

struct TempDir {
  std::filesystem::path path;
  /// A fresh, empty directory named after the tag, the process and the running test.
  explicit TempDir(const std::string& tag) {
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path = std::filesystem::temp_directory_path() /
           ("hamilton_" + tag + "_" + std::to_string(::getpid()) + "_" + (info ? info->name() : "suite"));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
};

}  // namespace hamilton::testing
