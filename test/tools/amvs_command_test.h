// Fixture for tests that run the `amvs` program as a user does: its path comes from ctest
// (AMVS_BINARY), each test gets a scratch folder, and the combined output of the last command
// is kept for assertions and failure messages.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "test_support.h"

namespace adaptive_mvs {

class AmvsCommandTest : public ::testing::Test {
 protected:
  explicit AmvsCommandTest(std::string prefix) : prefix_(std::move(prefix)) {}
  void SetUp() override {
    const char* amvs = std::getenv("AMVS_BINARY");
    if (!amvs || !std::filesystem::exists(amvs)) {
      GTEST_SKIP() << "AMVS_BINARY not set (run through ctest)";
    }
    amvs_ = amvs;
    dir_ = test::MakeScratchDir("amvs_" + prefix_);
  }
  void TearDown() override {
    if (!dir_.empty()) std::filesystem::remove_all(dir_);
  }
  // Runs `amvs ARGS`; returns its exit code (-1 if it did not exit normally).
  int Run(const std::string& args) {
    const std::string cmd = amvs_ + " " + args + " >" + (dir_ / "log.txt").string() + " 2>&1";
    const int status = std::system(cmd.c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  // What the last command printed (stdout and stderr).
  std::string Log() const {
    std::ifstream in(dir_ / "log.txt");
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  std::string prefix_;
  std::string amvs_;
  std::filesystem::path dir_;
};

}  // namespace adaptive_mvs
