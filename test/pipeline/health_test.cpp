// The node's /diagnostics content as a pure function of its counters.
#include "adaptive_mvs/pipeline/health.h"

#include <gtest/gtest.h>

#include <map>
#include <string>

namespace adaptive_mvs {
namespace {

std::map<std::string, HealthEntry> ByPart(const HealthInputs& in) {
  std::map<std::string, HealthEntry> out;
  for (const HealthEntry& e : AssessHealth(in)) out[e.part] = e;
  return out;
}

std::string Value(const HealthEntry& e, const std::string& key) {
  for (const auto& [k, v] : e.values) {
    if (k == key) return v;
  }
  return "<missing " + key + ">";
}

HealthInputs Healthy() {
  HealthInputs in;
  in.image_topic = "/camera/image_raw";
  in.counters.frames_received = 20;
  in.last_counters.frames_received = 10;
  in.stats.inferences = 5;
  in.stats.adaptation.state = "running";
  in.stats.map.voxels = 1234;
  in.map_path = "/tmp/map.ply";
  return in;
}

TEST(HealthTest, AllPartsReportedAndOkWhenFramesFlow) {
  const auto parts = ByPart(Healthy());
  ASSERT_EQ(parts.size(), 5u);
  for (const auto& [part, e] : parts)
    EXPECT_EQ(e.level, HealthLevel::kOk) << part << ": " << e.message;
  EXPECT_EQ(parts.at("input").message, "receiving images");
  EXPECT_EQ(parts.at("inference").message, "5 keyframe(s) inferred");
  EXPECT_EQ(parts.at("map").message, "1234 voxels");
  EXPECT_EQ(Value(parts.at("input"), "frames_received"), "20");
  EXPECT_EQ(parts.at("storage").message, "no failed save");
}

TEST(HealthTest, InputProblemsAreWarnAndErrorWhenNothingGotThrough) {
  HealthInputs in = Healthy();
  in.counters.frames_unsupported = 2;
  in.unsupported_encodings = "32FC1: 2";
  in.counters.frames_without_pose = 1;
  auto input = ByPart(in).at("input");
  EXPECT_EQ(input.level, HealthLevel::kWarn);
  EXPECT_EQ(input.message, "unsupported encoding (32FC1: 2); 1 frame(s) without pose");
  // Every one of the 10 new frames refused: ERROR.
  in.counters.frames_rejected = 3;
  in.stats.frames_rejected = 4;  // the pipeline's refusals count as well
  input = ByPart(in).at("input");
  EXPECT_EQ(input.level, HealthLevel::kError);
  EXPECT_NE(input.message.find("7 frame(s) refused"), std::string::npos) << input.message;
  EXPECT_EQ(Value(input, "frames_rejected"), "7");
  // No image at all since the last report.
  in = Healthy();
  in.last_counters.frames_received = 20;
  input = ByPart(in).at("input");
  EXPECT_EQ(input.level, HealthLevel::kWarn);
  EXPECT_EQ(input.message, "no images on /camera/image_raw");
}

TEST(HealthTest, InferenceDropsErrorsRollbacksRevertsAndFailedSaves) {
  HealthInputs in = Healthy();
  in.stats.keyframes_dropped = 3;
  in.last_stats.keyframes_dropped = 1;
  EXPECT_EQ(ByPart(in).at("inference").level, HealthLevel::kWarn);
  EXPECT_EQ(ByPart(in).at("inference").message.rfind("2 keyframe(s) dropped", 0), 0u);
  in.stats.last_error = "out of memory";
  EXPECT_EQ(ByPart(in).at("inference").level, HealthLevel::kError);
  in.last_stats.last_error = "out of memory";  // reported once: the next report is back to WARN
  EXPECT_EQ(ByPart(in).at("inference").level, HealthLevel::kWarn);

  in.stats.adaptation.rollbacks = 1;
  EXPECT_EQ(ByPart(in).at("adaptation").level, HealthLevel::kWarn);
  in.last_stats.adaptation.rollbacks = 1;  // reported: the next report is OK
  EXPECT_EQ(ByPart(in).at("adaptation").level, HealthLevel::kOk);
  in.stats.adaptation.reverts = 1;  // back to the initial weights since the last report
  EXPECT_EQ(ByPart(in).at("adaptation").level, HealthLevel::kWarn);
  in.last_stats.adaptation.reverts = 1;
  EXPECT_EQ(ByPart(in).at("adaptation").level, HealthLevel::kOk);

  in.counters.saves_failed = 1;
  in.last_save_error = "/tmp/map.ply: no space left on device";
  auto storage = ByPart(in).at("storage");
  EXPECT_EQ(storage.level, HealthLevel::kError);
  EXPECT_EQ(storage.message, in.last_save_error);
  in.last_counters.saves_failed = 1;  // no new failure, but the last save failed
  EXPECT_EQ(ByPart(in).at("storage").level, HealthLevel::kWarn);
  in.last_save_error.clear();  // a save worked since
  storage = ByPart(in).at("storage");
  EXPECT_EQ(storage.level, HealthLevel::kOk);
  EXPECT_EQ(storage.message, "saving works again");
}

}  // namespace
}  // namespace adaptive_mvs
