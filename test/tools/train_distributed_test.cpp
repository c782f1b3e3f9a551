// `amvs train` as two processes on 127.0.0.1 (c10d Gloo), run as a user runs it: the weights
// they reach against one process with the same global batch, a killed process, a taken port.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "adaptive_mvs/model/checkpoint.h"
#include "adaptive_mvs/synthetic/synthetic_domains.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"
#include "amvs_command_test.h"
#include "free_port.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class TrainDistributedTest : public AmvsCommandTest {
 protected:
  TrainDistributedTest() : AmvsCommandTest("train_dist") {}
  void SetUp() override {
#ifndef AMVS_HAVE_DISTRIBUTED
    GTEST_SKIP() << "built with -DAMVS_DISTRIBUTED=OFF";
#endif
    AmvsCommandTest::SetUp();
    if (IsSkipped()) return;
    // Two scenes: two meta-learning tasks, and samples to share out.
    for (int seed : {3, 4}) {
      test::SmallScan scan{"object-turntable", 8, 96, 64};
      scan.seed = seed;
      scans_.push_back(
          test::ExportSmallScan(scan, (dir_ / ("data" + std::to_string(seed))).string()));
    }
  }

  std::string Args(const std::string& mode, int iterations, const fs::path& out) const {
    std::string a = "train --mode " + mode;
    for (const std::string& s : scans_) a += " --train " + s;
    return a + " --val " + scans_[0] +
           " --width 96 --height 64 --num-depths 16 --depth-sampling uniform_depth --threads 1 "
           "--val-samples 3 --log-every 1 --val-every 0 --checkpoint-every 0 "
           "--dist-timeout 60 --iterations " +
           std::to_string(iterations) + " --out " + out.string();
  }

  // Starts `amvs ARGS` as process `rank` of `world` in the background; its output goes to
  // log_<rank>.txt.
  pid_t Start(const std::string& args, int rank, int world, int port) {
    const std::string cmd = "exec " + amvs_ + " " + args + " >" + LogPath(rank).string() + " 2>&1";
    const pid_t pid = fork();
    if (pid == 0) {
      ::setenv("RANK", std::to_string(rank).c_str(), 1);
      ::setenv("WORLD_SIZE", std::to_string(world).c_str(), 1);
      ::setenv("MASTER_ADDR", "127.0.0.1", 1);
      ::setenv("MASTER_PORT", std::to_string(port).c_str(), 1);
      execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    return pid;
  }
  fs::path LogPath(int rank) const { return dir_ / ("log_" + std::to_string(rank) + ".txt"); }
  std::string LogOf(int rank) const {
    std::ifstream in(LogPath(rank));
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  // Exit code of `pid` (-1: killed by a signal, -2: still running after `seconds`, then killed).
  static int Wait(pid_t pid, double seconds) {
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
    int status = 0;
    while (::waitpid(pid, &status, WNOHANG) == 0) {
      if (std::chrono::steady_clock::now() > deadline) {
        ::kill(pid, SIGKILL);
        ::waitpid(pid, &status, 0);
        return -2;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  // Runs `args` as two processes to the end; both must succeed.
  void RunTwo(const std::string& args) {
    const int port = test::FreePort();
    ASSERT_GT(port, 0);
    const pid_t a = Start(args, 0, 2, port), b = Start(args, 1, 2, port);
    const int rc_a = Wait(a, 300), rc_b = Wait(b, 300);
    ASSERT_EQ(rc_a, 0) << LogOf(0) << "\n---\n" << LogOf(1);
    ASSERT_EQ(rc_b, 0) << LogOf(1) << "\n---\n" << LogOf(0);
  }

  static std::map<std::string, torch::Tensor> Weights(const fs::path& checkpoint) {
    std::map<std::string, torch::Tensor> out;
    AdaptiveMvsNet net = LoadCheckpoint(checkpoint.string(), torch::kCPU);
    for (const auto& p : net->named_parameters(true)) out[p.key()] = p.value().detach().clone();
    return out;
  }
  // The largest difference between two runs' weights, and how far the weights moved from
  // `start` (so that "equal" cannot pass by both runs not training at all).
  static void ExpectSameWeights(const fs::path& one, const fs::path& two, const fs::path& start) {
    const auto a = Weights(one), b = Weights(two), s = Weights(start);
    double max_diff = 0, moved = 0;
    for (const auto& [name, t] : a) {
      ASSERT_TRUE(b.count(name)) << name;
      max_diff = std::max(max_diff, (t - b.at(name)).abs().max().item<double>());
      moved = std::max(moved, (t - s.at(name)).abs().max().item<double>());
    }
    EXPECT_LT(max_diff, 1e-5) << "one process vs two: weights differ by up to " << max_diff;
    EXPECT_GT(moved, 100 * max_diff) << "the weights moved by " << moved << " only";
    EXPECT_GT(moved, 1e-5);
  }
  // Column `name` of a run's train.csv, one value per step.
  static std::vector<double> Column(const fs::path& run, const std::string& name) {
    std::ifstream in(run / "train.csv");
    std::string header, line;
    std::getline(in, header);
    int index = -1, i = 0;
    size_t start = 0;
    for (size_t end = 0; end != std::string::npos; start = end + 1, ++i) {
      end = header.find(',', start);
      if (header.substr(start, end - start) == name) index = i;
    }
    std::vector<double> out;
    while (std::getline(in, line)) {
      size_t from = 0;
      for (int k = 0; k < index; ++k) from = line.find(',', from) + 1;
      out.push_back(std::atof(line.c_str() + from));
    }
    return out;
  }

  std::vector<std::string> scans_;
};

TEST_F(TrainDistributedTest, TwoProcessesReachTheWeightsOfOneWithTheSameGlobalBatch) {
  // Random crops and range jitter: every draw's own seed must reach the process that runs it.
  const std::string extra = " --crop-width 64 --crop-height 32 --range-jitter 1.5";
  ASSERT_EQ(Run(Args("sup", 0, dir_ / "start")), 0) << Log();  // the initial weights alone
  ASSERT_EQ(Run(Args("sup", 5, dir_ / "one") + extra + " --accumulate 2"), 0) << Log();
  RunTwo(Args("sup", 5, dir_ / "two") + extra);
  ExpectSameWeights(dir_ / "one" / "model_last.pt", dir_ / "two" / "model_last.pt",
                    dir_ / "start" / "model_last.pt");
  // The same steps, the same losses: rank 0 logged the mean over both processes.
  const auto loss_one = Column(dir_ / "one", "loss"), loss_two = Column(dir_ / "two", "loss");
  ASSERT_EQ(loss_one.size(), 5u);
  ASSERT_EQ(loss_two.size(), 5u);
  for (size_t i = 0; i < loss_one.size(); ++i) EXPECT_NEAR(loss_one[i], loss_two[i], 1e-4) << i;
  EXPECT_EQ(Column(dir_ / "two", "comm_seconds").size(), 5u);
  EXPECT_NE(LogOf(0).find("process 0 of 2"), std::string::npos) << LogOf(0);
  EXPECT_NE(LogOf(1).find("done at step 5"), std::string::npos) << LogOf(1);
  // Rank 0 alone prints the summary.
  EXPECT_NE(LogOf(0).find("amvs train summary"), std::string::npos);
  EXPECT_EQ(LogOf(1).find("amvs train summary"), std::string::npos);
}

TEST_F(TrainDistributedTest, TwoMetaProcessesReachTheWeightsOfOneWithTheSameMetaBatch) {
  const std::string extra = " --meta-k 2 --meta-outer-every 2 --crop-width 64 --crop-height 32";
  ASSERT_EQ(Run(Args("meta", 0, dir_ / "start")), 0) << Log();
  ASSERT_EQ(Run(Args("meta", 4, dir_ / "one") + extra + " --meta-batch 2"), 0) << Log();
  RunTwo(Args("meta", 4, dir_ / "two") + extra);
  ExpectSameWeights(dir_ / "one" / "model_last.pt", dir_ / "two" / "model_last.pt",
                    dir_ / "start" / "model_last.pt");
  const auto sup_one = Column(dir_ / "one", "sup"), sup_two = Column(dir_ / "two", "sup");
  ASSERT_EQ(sup_one.size(), 4u);
  ASSERT_EQ(sup_two.size(), 4u);
  for (size_t i = 0; i < sup_one.size(); ++i) EXPECT_NEAR(sup_one[i], sup_two[i], 1e-4) << i;
}

TEST_F(TrainDistributedTest, AKilledProcessEndsTheOtherWithAClearErrorAndTheCheckpointStays) {
  const int port = test::FreePort();
  ASSERT_GT(port, 0);
  const fs::path out = dir_ / "killed";
  const std::string args = Args("sup", 100000, out) + " --checkpoint-every 2";
  const pid_t a = Start(args, 0, 2, port), b = Start(args, 1, 2, port);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (!fs::exists(out / "train_state.pt") && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(fs::exists(out / "train_state.pt")) << LogOf(0) << "\n---\n" << LogOf(1);
  ::kill(b, SIGKILL);
  const auto killed_at = std::chrono::steady_clock::now();
  EXPECT_EQ(Wait(b, 10), -1);
  const int rc = Wait(a, 90);  // well inside the 60 s timeout, usually at once
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed_at).count();
  ASSERT_EQ(rc, 1) << LogOf(0);
  const std::string log = LogOf(0);
  EXPECT_NE(log.find("rank 0 of 2"), std::string::npos) << log;
  EXPECT_NE(log.find("Another rank has most likely stopped"), std::string::npos) << log;
  EXPECT_LT(seconds, 70) << log;
  // The last completed step's state is there and loads.
  const CheckpointInfo info = ReadCheckpointInfo((out / "model_last.pt").string());
  EXPECT_GE(info.step, 2);
  Weights(out / "model_last.pt");

  // Both start again with --resume and finish from there.
  const int64_t target = info.step + 2;
  RunTwo(Args("sup", static_cast<int>(target), out) + " --checkpoint-every 2 --resume");
  EXPECT_NE(LogOf(0).find("resumed at step " + std::to_string(info.step)), std::string::npos)
      << LogOf(0);
  EXPECT_NE(LogOf(1).find("resumed at step " + std::to_string(info.step)), std::string::npos)
      << LogOf(1);
  EXPECT_EQ(ReadCheckpointInfo((out / "model_last.pt").string()).step, target);
}

TEST_F(TrainDistributedTest, AResumeThatOneProcessCannotDoStopsAll) {
  // Rank 1 is pointed at a folder without a training state: neither may start training.
  const int port = test::FreePort();
  ASSERT_GT(port, 0);
  ASSERT_EQ(Run(Args("sup", 2, dir_ / "run")), 0) << Log();
  const pid_t a = Start(Args("sup", 4, dir_ / "run") + " --resume", 0, 2, port);
  const pid_t b = Start(Args("sup", 4, dir_ / "elsewhere") + " --resume", 1, 2, port);
  EXPECT_EQ(Wait(b, 120), 2) << LogOf(1);
  EXPECT_EQ(Wait(a, 120), 2) << LogOf(0);
  EXPECT_NE(LogOf(1).find("no training state to resume from"), std::string::npos) << LogOf(1);
  EXPECT_NE(LogOf(0).find("another process could not resume"), std::string::npos) << LogOf(0);
  EXPECT_EQ(ReadCheckpointInfo((dir_ / "run" / "model_last.pt").string()).step, 2);
}

TEST_F(TrainDistributedTest, APortInUseOrABadRankIsAClearError) {
  // Something else listens on the port: rank 0 cannot serve the rendezvous there.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_ANY);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  ASSERT_EQ(::listen(fd, 4), 0);
  ASSERT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  const int port = ntohs(addr.sin_port);
  const pid_t a = Start(Args("sup", 2, dir_ / "taken"), 0, 2, port);
  EXPECT_EQ(Wait(a, 60), 1) << LogOf(0);
  ::close(fd);
  EXPECT_NE(LogOf(0).find("the port is in use"), std::string::npos) << LogOf(0);
  EXPECT_NE(LogOf(0).find("MASTER_PORT"), std::string::npos) << LogOf(0);
  EXPECT_FALSE(fs::exists(dir_ / "taken" / "train_state.pt"));

  EXPECT_EQ(Run(Args("sup", 2, dir_ / "bad") + " --dist-world-size 2 --dist-rank 2"), 2);
  EXPECT_NE(Log().find("rank 2 must be 0..1"), std::string::npos) << Log();
  ::setenv("WORLD_SIZE", "two", 1);
  EXPECT_EQ(Run(Args("sup", 2, dir_ / "bad")), 2);
  ::unsetenv("WORLD_SIZE");
  EXPECT_NE(Log().find("WORLD_SIZE='two'"), std::string::npos) << Log();
}

}  // namespace
}  // namespace adaptive_mvs
