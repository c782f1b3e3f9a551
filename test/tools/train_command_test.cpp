// `amvs train` run as a user runs it: outputs, Ctrl-C, --resume, and errors for bad input.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"
#include "amvs_command_test.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class TrainCommandTest : public AmvsCommandTest {
 protected:
  TrainCommandTest() : AmvsCommandTest("train_cmd") {}
  void SetUp() override {
    AmvsCommandTest::SetUp();
    if (IsSkipped()) return;
    test::SmallScan scan{"indoor-room", 8, 96, 64};
    scan.seed = 0;
    scan_ = test::ExportSmallScan(scan, (dir_ / "data").string());
  }
  std::string Args(const std::string& mode, int iterations, const std::string& out) const {
    return "train --mode " + mode + " --train " + scan_ + " --val " + scan_ +
           " --width 96 --height 64 --num-depths 16 --depth-sampling uniform_depth --threads 1 "
           "--val-samples 2 --log-every 1 --checkpoint-every 1 --iterations " +
           std::to_string(iterations) + " --out " + out;
  }
  static int Lines(const fs::path& p) {
    std::ifstream in(p);
    int n = 0;
    for (std::string line; std::getline(in, line);) ++n;
    return n;
  }
  std::string scan_;
};

TEST_F(TrainCommandTest, MetaRunWritesLogsCheckpointsAndConfig) {
  const fs::path out = dir_ / "meta";
  ASSERT_EQ(Run(Args("meta", 2, out.string()) + " --meta-k 2"), 0) << Log();
  EXPECT_NE(Log().find("[meta] 2/2"), std::string::npos) << Log();
  EXPECT_NE(Log().find("ETA"), std::string::npos);
  EXPECT_EQ(Lines(out / "train.csv"), 3);  // header + 2 steps
  EXPECT_EQ(Lines(out / "val.csv"), 3);    // header + before + after
  const CheckpointInfo info = ReadCheckpointInfo((out / "model_last.pt").string());
  EXPECT_EQ(info.step, 2);
  EXPECT_EQ(info.config.num_depths, 16);
  std::ifstream config(out / "config.yaml");
  const std::string text(std::istreambuf_iterator<char>(config), {});
  EXPECT_NE(text.find("meta_k: 2"), std::string::npos) << text;
  // The saved config reproduces the run's settings.
  ASSERT_EQ(Run("train --config " + (out / "config.yaml").string() + " --print-config"), 0);
  EXPECT_NE(Log().find("meta_k: 2"), std::string::npos);
}

TEST_F(TrainCommandTest, InterruptSavesStateAndResumeFinishes) {
  const fs::path out = dir_ / "sup";
  const std::string cmd = "exec " + amvs_ + " " + Args("sup", 400, out.string()) + " >" +
                          (dir_ / "log.txt").string() + " 2>&1";
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  // Wait until a few steps are logged, then press Ctrl-C.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (Lines(out / "train.csv") < 4 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_GE(Lines(out / "train.csv"), 4) << Log();
  kill(pid, SIGINT);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status)) << Log();
  EXPECT_EQ(WEXITSTATUS(status), 130) << Log();
  EXPECT_NE(Log().find("continue with --resume"), std::string::npos) << Log();
  const int64_t stopped_at = ReadCheckpointInfo((out / "model_last.pt").string()).step;
  EXPECT_GE(stopped_at, 3);
  EXPECT_LT(stopped_at, 400);

  // What a kill after the checkpoint leaves in the logs: a step past it, and a cut-off row.
  {
    std::ofstream(out / "train.csv", std::ios::app)
        << stopped_at + 1 << ",0.5,0.5,,,,,,,,1,0.001,0.1,0,0\n"
        << stopped_at + 2 << ",0.4";
  }
  ASSERT_EQ(Run(Args("sup", static_cast<int>(stopped_at) + 2, out.string()) + " --resume"), 0)
      << Log();
  // The logs of the whole run: every step once, in order, each row complete.
  for (const char* log : {"train.csv", "val.csv"}) {
    std::ifstream in(out / log);
    std::string header, line;
    std::getline(in, header);
    const auto columns = std::count(header.begin(), header.end(), ',');
    long previous = -1;
    while (std::getline(in, line)) {
      EXPECT_EQ(std::count(line.begin(), line.end(), ','), columns) << log << ": " << line;
      const long step = std::stol(line);
      EXPECT_GT(step, previous) << log << ": " << line;
      previous = step;
    }
    EXPECT_EQ(previous, stopped_at + 2) << log;
  }
  EXPECT_NE(Log().find("resumed at step " + std::to_string(stopped_at)), std::string::npos)
      << Log();
  EXPECT_EQ(ReadCheckpointInfo((out / "model_last.pt").string()).step, stopped_at + 2);
  // The summary describes the whole run: both segments, the first validation of the first.
  std::ifstream summary_file(out / "summary.json");
  const nlohmann::json summary = nlohmann::json::parse(summary_file);
  EXPECT_EQ(summary["segments"], 2);
  EXPECT_EQ(summary["first_validation"]["step"], 0);
  EXPECT_EQ(summary["steps"], stopped_at + 2);
}

TEST_F(TrainCommandTest, ResumeKeepsTheRunsSettingsAndFreshRunsDoNotMix) {
  const fs::path out = dir_ / "self";
  ASSERT_EQ(Run(Args("self", 1, out.string()) + " --lr 5e-4 --gamma-mask 0.25"), 0) << Log();
  // Without --resume the folder is refused: its logs would be mixed with another run's.
  EXPECT_EQ(Run(Args("self", 2, out.string())), 2);
  EXPECT_NE(Log().find("--resume"), std::string::npos) << Log();
  ASSERT_EQ(Run(Args("self", 2, out.string()) + " --resume"), 0) << Log();
  std::ifstream config(out / "config.yaml");
  const std::string text(std::istreambuf_iterator<char>(config), {});
  EXPECT_NE(text.find("lr: 0.0005"), std::string::npos) << text;
  EXPECT_NE(text.find("gamma_mask: 0.25"), std::string::npos) << text;
  EXPECT_NE(text.find("iterations: 2"), std::string::npos) << text;
  // Fine-tuning from these weights keeps their D and depth sampling.
  const fs::path ft = dir_ / "ft";
  ASSERT_EQ(
      Run("train --mode finetune --train " + scan_ + " --init " + (out / "model_last.pt").string() +
          " --iterations 1 --threads 1 --out " + ft.string()),
      0)
      << Log();
  const CheckpointInfo info = ReadCheckpointInfo((ft / "model_last.pt").string());
  EXPECT_EQ(info.config.num_depths, 16);
  EXPECT_EQ(info.config.depth_sampling, DepthSampling::kUniformDepth);
  EXPECT_EQ(info.config.input_width, 96);
}

TEST_F(TrainCommandTest, InitWithRefineAddsARefinementThatLaterRunsKeep) {
  const fs::path plain = dir_ / "plain", grown = dir_ / "grown", kept = dir_ / "kept";
  ASSERT_EQ(Run(Args("sup", 1, plain.string())), 0) << Log();
  EXPECT_FALSE(ReadCheckpointInfo((plain / "model_last.pt").string()).config.refine);
  ASSERT_EQ(Run(Args("sup", 1, grown.string()) + " --init " + (plain / "model_last.pt").string() +
                " --refine true"),
            0)
      << Log();
  EXPECT_NE(Log().find("adding a zero-initialised refinement"), std::string::npos) << Log();
  EXPECT_TRUE(ReadCheckpointInfo((grown / "model_last.pt").string()).config.refine);
  std::ifstream val(grown / "val.csv");
  std::string header;
  std::getline(val, header);
  EXPECT_NE(header.find("coarse_abs_rel"), std::string::npos) << header;
  // Refined weights stay refined without the flag (self-supervised: the refined grid's L_self).
  ASSERT_EQ(Run(Args("self", 1, kept.string()) + " --init " + (grown / "model_last.pt").string()),
            0)
      << Log();
  EXPECT_TRUE(ReadCheckpointInfo((kept / "model_last.pt").string()).config.refine);
  std::ifstream config(kept / "config.yaml");
  const std::string text(std::istreambuf_iterator<char>(config), {});
  EXPECT_NE(text.find("refine: true"), std::string::npos) << text;
}

TEST_F(TrainCommandTest, BadInputGetsClearErrors) {
  EXPECT_EQ(Run(Args("sup", 1, (dir_ / "a").string()) + " --num-depths 20"), 2);
  EXPECT_NE(Log().find("multiple of 8"), std::string::npos) << Log();
  EXPECT_EQ(Run(Args("finetune", 1, (dir_ / "b").string())), 2);
  EXPECT_NE(Log().find("--init"), std::string::npos) << Log();
  EXPECT_EQ(Run(Args("sup", 1, (dir_ / "c").string()) + " --resume"), 2);
  EXPECT_NE(Log().find("no training state"), std::string::npos) << Log();
  std::ofstream(dir_ / "bad.pt") << "not a checkpoint";
  EXPECT_EQ(Run(Args("self", 1, (dir_ / "d").string()) + " --init " + (dir_ / "bad.pt").string()),
            2);
  EXPECT_NE(Log().find("bad.pt"), std::string::npos) << Log();
  std::ofstream(dir_ / "c.yaml") << "learning_rate: 0.1\n";
  EXPECT_EQ(Run(Args("sup", 1, (dir_ / "e").string()) + " --config " + (dir_ / "c.yaml").string()),
            2);
  EXPECT_NE(Log().find("unknown key 'learning_rate'"), std::string::npos) << Log();
  EXPECT_EQ(Run("train --mode sup --train " + (dir_ / "missing").string() + " --out " +
                (dir_ / "f").string()),
            2);
  EXPECT_NE(Log().find("missing"), std::string::npos) << Log();
}

}  // namespace
}  // namespace adaptive_mvs
