// Shared helpers of the fusion tests: a small rendered scan in a temporary folder.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include "adaptive_mvs/synthetic/synthetic_domains.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"

namespace adaptive_mvs::testing_util {

inline std::filesystem::path TempDir(const std::string& tag) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("amvs_" + tag + "_" + std::to_string(::getpid()) + "_" + info->name());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

inline SyntheticSequence SmallSequence(int views = 8, int width = 160, int height = 128) {
  SyntheticSequenceRequest r;
  r.domain = "object-turntable";
  r.seed = 3;
  r.num_views = views;
  r.width = width;
  r.height = height;
  r.supersampling = 1;
  return BuildSyntheticSequence(r);
}

inline std::string ViewName(int id) {
  char b[16];
  std::snprintf(b, sizeof(b), "%08d", id);
  return b;
}

}  // namespace adaptive_mvs::testing_util
