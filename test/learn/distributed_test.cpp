// learn/distributed.h with two ranks in two threads of this process (c10d Gloo on 127.0.0.1),
// and the trainer's weight-equality check.
#include "adaptive_mvs/learn/distributed.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <thread>

#include "adaptive_mvs/learn/trainer.h"
#include "adaptive_mvs/learn/training_data.h"
#include "adaptive_mvs/synthetic/synthetic_export.h"
#include "free_port.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

// Runs body(rank, group) for ranks 0 and 1 at once; failures inside are reported by gtest.
void RunTwoRanks(const std::function<void(int, Distributed&)>& body) {
  const int port = test::FreePort();
  auto rank = [&](int r) {
    DistributedOptions o;
    o.rank = r;
    o.world_size = 2;
    o.master_port = port;
    o.timeout_seconds = 30;
    std::unique_ptr<Distributed> d = Distributed::Connect(o);
    body(r, *d);
  };
  std::thread other([&] { rank(1); });
  rank(0);
  other.join();
}

class DistributedTest : public ::testing::Test {
 protected:
  void SetUp() override {
#ifndef AMVS_HAVE_DISTRIBUTED
    GTEST_SKIP() << "built with -DAMVS_DISTRIBUTED=OFF";
#endif
    at::set_num_threads(1);
  }
};

TEST_F(DistributedTest, SumMaxAnyAndBroadcastAgreeOnEveryRank) {
  RunTwoRanks([](int rank, Distributed& d) {
    EXPECT_EQ(d.rank(), rank);
    EXPECT_EQ(d.world_size(), 2);
    // Two tensors packed into one all-reduce, shapes kept.
    at::Tensor a = at::full({2, 3}, rank + 1.0), b = at::arange(4, at::kFloat) * (rank + 1);
    d.AllReduceSum({a, b});
    EXPECT_TRUE(at::allclose(a, at::full({2, 3}, 3.0)));
    EXPECT_TRUE(at::allclose(b, at::arange(4, at::kFloat) * 3));
    const std::vector<double> sum = d.AllReduceSum({1.0, rank * 10.0});
    EXPECT_EQ(sum, (std::vector<double>{2.0, 10.0}));
    const std::vector<double> max = d.AllReduceMax({-1.0 * rank, 5.0 * rank});
    EXPECT_EQ(max, (std::vector<double>{0.0, 5.0}));
    EXPECT_TRUE(d.Any(rank == 1));
    EXPECT_FALSE(d.Any(false));
    // Float and integer tensors from rank 0.
    at::Tensor f = at::full({3}, 7.0 + rank), i = at::full({2}, 40 + rank, at::kLong);
    d.Broadcast({f, i}, 0);
    EXPECT_TRUE(at::equal(f, at::full({3}, 7.0)));
    EXPECT_TRUE(at::equal(i, at::full({2}, 40, at::kLong)));
    EXPECT_GT(d.TakeCommunicationSeconds(), 0.0);
    EXPECT_EQ(d.TakeCommunicationSeconds(), 0.0);
    d.Barrier();
  });
}

TEST_F(DistributedTest, ACollectiveWithARankThatLeftFailsWithAClearError) {
  RunTwoRanks([](int rank, Distributed& d) {
    d.Barrier();
    if (rank == 1) return;  // its group is destroyed: its connections close
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    try {
      d.AllReduceSum(std::vector<double>{1.0});
      ADD_FAILURE() << "an all-reduce without the other rank succeeded";
    } catch (const DistributedError& e) {
      EXPECT_NE(std::string(e.what()).find("rank 0 of 2"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("Another rank has most likely stopped"),
                std::string::npos)
          << e.what();
    }
  });
}

TEST_F(DistributedTest, OptionsComeFromTheEnvironmentAndBadOnesAreNamed) {
  ::setenv("RANK", "1", 1);
  ::setenv("WORLD_SIZE", "4", 1);
  ::setenv("MASTER_ADDR", "node0", 1);
  ::setenv("MASTER_PORT", "29411", 1);
  DistributedOptions o = DistributedOptionsFromEnvironment();
  EXPECT_EQ(o.rank, 1);
  EXPECT_EQ(o.world_size, 4);
  EXPECT_EQ(o.master_addr, "node0");
  EXPECT_EQ(o.master_port, 29411);
  EXPECT_TRUE(o.enabled());
  ::unsetenv("RANK");
  ::unsetenv("WORLD_SIZE");
  ::setenv("SLURM_PROCID", "3", 1);  // srun's, where torchrun's are missing
  ::setenv("SLURM_NTASKS", "8", 1);
  o = DistributedOptionsFromEnvironment();
  EXPECT_EQ(o.rank, 3);
  EXPECT_EQ(o.world_size, 8);
  ::unsetenv("SLURM_PROCID");
  ::unsetenv("SLURM_NTASKS");
  ::setenv("MASTER_PORT", "80000", 1);
  try {
    DistributedOptionsFromEnvironment();
    ADD_FAILURE() << "port 80000 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("MASTER_PORT='80000'"), std::string::npos) << e.what();
  }
  ::unsetenv("MASTER_ADDR");
  ::unsetenv("MASTER_PORT");
  o = DistributedOptionsFromEnvironment();
  EXPECT_FALSE(o.enabled());
  o.world_size = 2;
  o.rank = 2;
  EXPECT_THROW(o.Validate(), std::invalid_argument);
}

// A small rendered scan with ground truth for the trainers of these tests, under `root`.
std::string SmallScan(const std::string& root) {
  return test::ExportSmallScan({"object-turntable", 6, 96, 64}, root + "/data");
}

// The trainers' config at the scan's size, and the network it trains.
TrainConfig SmallConfig(TrainMode mode) {
  TrainConfig c;
  c.mode = mode;
  c.width = 96;
  c.height = 64;
  c.num_depths = 16;
  c.threads = 1;
  return c;
}
MvsNetConfig NetFor(const TrainConfig& c) {
  MvsNetConfig net;
  net.num_depths = c.num_depths;
  net.input_width = c.width;
  net.input_height = c.height;
  return net;
}

TEST_F(DistributedTest, TrainersWhoseWeightsDifferAreStoppedUntilRankZerosAreBroadcast) {
  const std::string root = test::MakeScratchDir("amvs_distributed_test");
  const std::string scan = SmallScan(root);
  const TrainConfig c = SmallConfig(TrainMode::kSupervised);
  TrainingData data({scan}, c, torch::kCPU);
  RunTwoRanks([&](int rank, Distributed& d) {
    torch::manual_seed(10 + rank);  // unlike weights, as a process with other data would reach
    Trainer trainer(c, AdaptiveMvsNet(NetFor(c)), &data, nullptr,
                    root + "/run" + std::to_string(rank), "test", &d);
    try {
      trainer.CheckInSync();
      ADD_FAILURE() << "rank " << rank << ": different weights passed the check";
    } catch (const DistributedError& e) {
      EXPECT_NE(std::string(e.what()).find("the processes' weights differ"), std::string::npos)
          << e.what();
    }
    trainer.BroadcastFromRoot();
    EXPECT_NO_THROW(trainer.CheckInSync());
  });
  fs::remove_all(root);
}

// Learned inner rates over two processes of one task each are those of one process with both
// tasks (the same draws: each process takes its share of the global meta-batch), and stay in
// step across the processes.
TEST_F(DistributedTest, LearnedInnerRatesAverageOverTheProcessesLikeOverAMetaBatch) {
  const std::string root = test::MakeScratchDir("amvs_distributed_rates_test");
  const std::string scan = SmallScan(root);
  TrainConfig c = SmallConfig(TrainMode::kMeta);
  c.meta_k = 2;
  c.meta_alpha = 1e-3;
  c.meta_outer_every = 2;
  c.meta_learn_rates = true;
  c.meta_rate_lr = 0.05;
  c.freeze_bn = true;
  c.val_every = 0;
  c.checkpoint_every = 0;
  TrainingData data({scan}, c, torch::kCPU);
  const MvsNetConfig net = NetFor(c);
  TrainConfig one = c;
  one.meta_batch = 2;
  // One set of start weights, copied for every trainer: the ranks' threads share the global
  // generator, so seeding it in each would not give them the same weights.
  torch::manual_seed(10);
  AdaptiveMvsNet start(net);
  auto copy_of_start = [&] {
    AdaptiveMvsNet m(net);
    LoadNamedTensors(NamedTensors(*start), *m, "start");
    return m;
  };
  Trainer single(one, copy_of_start(), &data, nullptr, root + "/single", "test");
  for (int i = 0; i < 2; ++i) ASSERT_FALSE(single.Step().skipped);
  const std::map<std::string, double> expected = single.InnerRates();
  std::map<std::string, double> got[2];
  RunTwoRanks([&](int rank, Distributed& d) {
    Trainer trainer(c, copy_of_start(), &data, nullptr, root + "/run" + std::to_string(rank),
                    "test", &d);
    for (int i = 0; i < 2; ++i) EXPECT_FALSE(trainer.Step().skipped);
    EXPECT_NO_THROW(trainer.CheckInSync());
    got[rank] = trainer.InnerRates();
  });
  EXPECT_EQ(got[0], got[1]);
  ASSERT_EQ(got[0].size(), expected.size());
  int moved = 0;
  for (const auto& [name, rate] : expected) {
    EXPECT_NEAR(std::log(got[0].at(name)), std::log(rate), 1e-3) << name;
    moved += std::abs(std::log(rate / c.meta_alpha)) > 0.5 * c.meta_rate_lr;
  }
  // Two Adam steps whose signs agree move a rate by 2 x meta_rate_lr, opposite ones by ~0.
  EXPECT_GT(moved, static_cast<int>(expected.size()) / 8);
  fs::remove_all(root);
}

}  // namespace
}  // namespace adaptive_mvs
