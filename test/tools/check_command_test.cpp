// `amvs check`: complete files pass with what they hold, files cut off by a crash or a full
// disk fail with the reason, and the exit code says whether any failed.
#include <torch/torch.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "adaptive_mvs/data/pfm.h"
#include "adaptive_mvs/fusion/ply_io.h"
#include "adaptive_mvs/model/checkpoint.h"
#include "tools/amvs_command_test.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class CheckCommandTest : public AmvsCommandTest {
 protected:
  CheckCommandTest() : AmvsCommandTest("check_cmd") {}
  // The first `bytes` bytes of `from` as `to` (a write cut off by a crash).
  void Truncate(const fs::path& from, const fs::path& to, uintmax_t bytes) {
    std::ifstream in(from, std::ios::binary);
    std::string data(std::istreambuf_iterator<char>(in), {});
    ASSERT_GT(data.size(), bytes);
    std::ofstream(to, std::ios::binary) << data.substr(0, bytes);
  }
  void Write(const fs::path& path, const std::string& text) { std::ofstream(path) << text; }
};

TEST_F(CheckCommandTest, CompleteFilesPassAndCutOffOnesAreNamed) {
  const fs::path weights = dir_ / "weights.pt";
  ASSERT_EQ(Run("init-weights " + weights.string() + " --num-depths 16 --seed 1"), 0) << Log();
  PointCloud cloud;
  for (int i = 0; i < 50; ++i) cloud.points.emplace_back(0.1f * i, 0.2f, 1.5f);
  const fs::path ply = dir_ / "map.ply";
  WritePly(ply.string(), cloud);
  Write(dir_ / "log.csv", "step,loss\n1,0.5\n2,0.4\n");
  Write(dir_ / "summary.json", "{\"steps\": 2, \"loss\": [0.5, 0.4]}\n");
  Write(dir_ / "config.yaml", "lr: 0.001\niterations: 2\n");

  const std::string good = weights.string() + " " + ply.string() + " " +
                           (dir_ / "log.csv").string() + " " + (dir_ / "summary.json").string() +
                           " " + (dir_ / "config.yaml").string();
  ASSERT_EQ(Run("check " + good), 0) << Log();
  EXPECT_NE(Log().find("checkpoint: D=16"), std::string::npos) << Log();
  EXPECT_NE(Log().find("point cloud of 50 points"), std::string::npos) << Log();
  EXPECT_NE(Log().find("CSV of 2 rows x 2 columns"), std::string::npos) << Log();
  EXPECT_NE(Log().find("YAML of 2 keys"), std::string::npos) << Log();

  // The same files cut off part-way.
  Truncate(weights, dir_ / "cut.pt", fs::file_size(weights) / 2);
  Truncate(ply, dir_ / "cut.ply", fs::file_size(ply) - 7);
  Write(dir_ / "cut.csv", "step,loss\n1,0.5\n2\n");
  Write(dir_ / "cut.json", "{\"steps\": 2, \"loss\": [0.5, 0.");
  const std::string cut = (dir_ / "cut.pt").string() + " " + (dir_ / "cut.ply").string() + " " +
                          (dir_ / "cut.csv").string() + " " + (dir_ / "cut.json").string();
  EXPECT_EQ(Run("check " + good + " " + cut), 2) << Log();
  const std::string log = Log();
  for (const char* name : {"cut.pt", "cut.ply", "cut.csv", "cut.json"}) {
    EXPECT_NE(log.find("BAD  " + (dir_ / name).string()), std::string::npos) << name << "\n" << log;
  }
  EXPECT_NE(log.find("line 3 has 1 columns, the header 2"), std::string::npos) << log;
  EXPECT_NE(log.find("4 of 9 file(s) failed"), std::string::npos) << log;
  // --quiet prints only the failures.
  EXPECT_EQ(Run("check -q " + good + " " + (dir_ / "cut.csv").string()), 2);
  EXPECT_EQ(Log().find("ok   "), std::string::npos) << Log();
  // A missing file and an unknown kind are failures too, not silently passed.
  EXPECT_EQ(Run("check " + (dir_ / "none.pt").string() + " " + (dir_ / "notes.txt").string()), 2);
  EXPECT_NE(Log().find("no such file"), std::string::npos) << Log();
}

// Files that read cleanly but hold wrong values: a tensor damaged after the save (its checksum),
// weights that compute NaN (scaled by 1e30: finite, but every activation overflows), and a
// depth map of NaN. Each fails with what is wrong.
TEST_F(CheckCommandTest, DamagedTensorsNaNWeightsAndNaNMapsFail) {
  const fs::path weights = dir_ / "weights.pt";
  ASSERT_EQ(Run("init-weights " + weights.string() + " --num-depths 16 --seed 1"), 0) << Log();
  ASSERT_EQ(Run("check " + weights.string()), 0) << Log();
  EXPECT_NE(Log().find("tensor checksums verified"), std::string::npos) << Log();
  // --add-checksums leaves a file that has them as it is.
  const auto before = fs::last_write_time(weights);
  ASSERT_EQ(Run("check --add-checksums " + weights.string()), 0) << Log();
  EXPECT_EQ(Log().find("saved again"), std::string::npos) << Log();
  EXPECT_EQ(fs::last_write_time(weights), before);

  std::string bytes;
  {
    std::ifstream in(weights, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  for (size_t i = bytes.size() / 2; i < bytes.size() / 2 + 2000; ++i) bytes[i] ^= 0x5a;
  std::ofstream(dir_ / "damaged.pt", std::ios::binary) << bytes;

  CheckpointInfo info;
  AdaptiveMvsNet net = LoadCheckpoint(weights.string(), torch::kCPU, &info);
  {
    torch::NoGradGuard no_grad;
    for (auto& p : net->parameters()) p.mul_(1e30);
  }
  SaveCheckpoint((dir_ / "scaled.pt").string(), *net, info);
  cv::Mat nan_map(8, 8, CV_32FC1, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  WritePfm((dir_ / "nan.pfm").string(), nan_map);
  cv::Mat some_nan(8, 8, CV_32FC1, cv::Scalar(1.0f));
  some_nan.at<float>(0, 0) = std::numeric_limits<float>::quiet_NaN();
  WritePfm((dir_ / "some_nan.pfm").string(), some_nan);

  EXPECT_EQ(Run("check " + (dir_ / "damaged.pt").string() + " " + (dir_ / "scaled.pt").string() +
                " " + (dir_ / "nan.pfm").string() + " " + (dir_ / "some_nan.pfm").string()),
            2)
      << Log();
  const std::string log = Log();
  EXPECT_NE(log.find("BAD  " + (dir_ / "damaged.pt").string()), std::string::npos) << log;
  EXPECT_NE(log.find("checksum"), std::string::npos) << log;
  EXPECT_NE(log.find("BAD  " + (dir_ / "scaled.pt").string()), std::string::npos) << log;
  EXPECT_NE(log.find("compute NaN or Inf depth"), std::string::npos) << log;
  EXPECT_NE(log.find("BAD  " + (dir_ / "nan.pfm").string()), std::string::npos) << log;
  EXPECT_NE(log.find("64 of 64 values are NaN or Inf"), std::string::npos) << log;
  EXPECT_NE(log.find("ok   " + (dir_ / "some_nan.pfm").string()), std::string::npos) << log;
  EXPECT_NE(log.find("(1 NaN or Inf values)"), std::string::npos) << log;
  EXPECT_NE(log.find("3 of 4 file(s) failed"), std::string::npos) << log;
}

}  // namespace
}  // namespace adaptive_mvs
