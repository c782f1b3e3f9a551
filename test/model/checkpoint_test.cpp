#include "adaptive_mvs/model/checkpoint.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "adaptive_mvs/common/error.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test::TestScratchDir("ckpt"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

TEST_F(CheckpointTest, RoundTripIsBitExactAndKeepsInfo) {
  at::manual_seed(3);
  MvsNetConfig config;
  config.num_depths = 64;
  config.depth_sampling = DepthSampling::kUniformInverseDepth;
  config.input_width = 320;
  config.input_height = 256;
  AdaptiveMvsNet net(config);
  {  // non-default BatchNorm statistics must survive too
    at::NoGradGuard no_grad;
    for (auto& b : net->named_buffers()) {
      if (b.value().is_floating_point()) b.value().uniform_(0.5, 1.5);
    }
  }
  CheckpointInfo info;
  info.config = config;
  info.description = "test weights";
  info.step = 1234;
  SaveCheckpoint(Path("w.pt"), *net, info);
  CheckpointInfo read;
  AdaptiveMvsNet loaded = LoadCheckpoint(Path("w.pt"), torch::kCPU, &read);
  EXPECT_EQ(read.config.num_depths, 64);
  EXPECT_EQ(read.config.depth_sampling, DepthSampling::kUniformInverseDepth);
  EXPECT_EQ(read.config.input_width, 320);
  EXPECT_EQ(read.step, 1234);
  EXPECT_EQ(read.description, "test weights");
  EXPECT_FALSE(read.config.per_sample_range);  // no entry: trained at one fixed range
  info.config.per_sample_range = true;
  SaveCheckpoint(Path("p.pt"), *net, info);
  EXPECT_TRUE(ReadCheckpointInfo(Path("p.pt")).config.per_sample_range);
  fs::remove(Path("p.pt"));
  const auto a = NamedTensors(*net), b = NamedTensors(*loaded);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [name, t] : a) {
    ASSERT_TRUE(b.count(name)) << name;
    EXPECT_TRUE(at::equal(t, b.at(name))) << name;
  }
  // No temporary files are left behind.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir_)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

// Every tensor's checksum is written with it: bytes changed inside a tensor after the save
// (a bad copy, a failing disk) are refused at load, naming the tensor; an intact file says how
// many tensors it verified.
TEST_F(CheckpointTest, ATensorDamagedAfterTheSaveIsRefusedByItsChecksum) {
  at::manual_seed(5);
  MvsNetConfig config;
  config.num_depths = 64;
  AdaptiveMvsNet net(config);
  CheckpointInfo info;
  info.config = config;
  SaveCheckpoint(Path("w.pt"), *net, info);
  CheckpointInfo read;
  LoadCheckpoint(Path("w.pt"), torch::kCPU, &read);
  EXPECT_EQ(read.verified_tensors, static_cast<int64_t>(NamedTensors(*net).size()));
  std::string bytes;
  {
    std::ifstream in(Path("w.pt"), std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  // The largest tensor's values sit in the middle of the archive: flip 2,000 bytes there.
  ASSERT_GT(bytes.size(), 100000u);
  for (size_t i = bytes.size() / 2; i < bytes.size() / 2 + 2000; ++i) bytes[i] ^= 0x5a;
  {
    std::ofstream out(Path("damaged.pt"), std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  try {
    LoadCheckpoint(Path("damaged.pt"), torch::kCPU);
    ADD_FAILURE() << "a damaged tensor was loaded";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("checksum"), std::string::npos) << what;
    EXPECT_NE(what.find("damaged.pt"), std::string::npos) << what;
    EXPECT_NE(what.find("another copy"), std::string::npos) << what;
  }
}

TEST_F(CheckpointTest, RefinementRoundTripsAndOldCheckpointsLoadWithout) {
  at::manual_seed(4);
  MvsNetConfig config;
  config.num_depths = 32;
  config.refine = true;
  AdaptiveMvsNet net(config);
  {
    at::NoGradGuard no_grad;
    net->refine->residual->weight.uniform_(-0.1, 0.1);
  }
  CheckpointInfo info;
  info.config = config;
  SaveCheckpoint(Path("refined.pt"), *net, info);
  CheckpointInfo read;
  AdaptiveMvsNet loaded = LoadCheckpoint(Path("refined.pt"), torch::kCPU, &read);
  EXPECT_TRUE(read.config.refine);
  EXPECT_EQ(read.format_version, 2);
  ASSERT_TRUE(loaded->refine);
  EXPECT_TRUE(at::equal(loaded->refine->residual->weight, net->refine->residual->weight));
  EXPECT_EQ(NamedTensors(*loaded).size(), NamedTensors(*net).size());

  // Without the refinement: format 1 as before, and refine = false when read back.
  AdaptiveMvsNet plain;
  SaveCheckpoint(Path("plain.pt"), *plain, CheckpointInfo());
  const CheckpointInfo plain_info = ReadCheckpointInfo(Path("plain.pt"));
  EXPECT_FALSE(plain_info.config.refine);
  EXPECT_EQ(plain_info.format_version, 1);
  EXPECT_FALSE(LoadCheckpoint(Path("plain.pt"), torch::kCPU)->refine);

  // The first default weights (models/adaptive_mvs_v1.pt) predate the refinement (no "refine"
  // entry): they load without one.
  const fs::path shipped = fs::path(AMVS_SOURCE_DIR) / "models" / "adaptive_mvs_v1.pt";
  ASSERT_TRUE(fs::exists(shipped)) << shipped;
  CheckpointInfo shipped_info;
  AdaptiveMvsNet old = LoadCheckpoint(shipped.string(), torch::kCPU, &shipped_info);
  EXPECT_FALSE(shipped_info.config.refine);
  EXPECT_FALSE(old->refine);

  // Old weights into a refined network (amvs train --init old.pt --refine true): the rest is
  // copied, the refinement keeps its zero start, so the refined depth is the upsampled coarse.
  MvsNetConfig with_refine = shipped_info.config;
  with_refine.refine = true;
  AdaptiveMvsNet grown(with_refine);
  LoadNamedTensors(NamedTensors(*old), *grown, shipped.string(), {"refine."});
  EXPECT_TRUE(at::equal(NamedTensors(*grown).at("feature.conv0.conv.weight"),
                        NamedTensors(*old).at("feature.conv0.conv.weight")));
  EXPECT_EQ(grown->refine->residual->weight.abs().max().item<float>(), 0.0f);
  // ... and without the optional prefix the missing refinement is named.
  AdaptiveMvsNet strict(with_refine);
  try {
    LoadNamedTensors(NamedTensors(*old), *strict, "old.pt");
    FAIL() << "a refined network accepted weights without its refinement";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("refine.residual.weight"), std::string::npos) << e.what();
  }
}

TEST_F(CheckpointTest, MissingOrMisshapedTensorsAreNamed) {
  AdaptiveMvsNet net;
  auto tensors = NamedTensors(*net);
  std::map<std::string, torch::Tensor> copy(tensors.begin(), tensors.end());
  copy.erase("cost_regularization.conv7.0.weight");
  copy["feature.conv1.conv.weight"] = at::zeros({8, 8, 5, 5});
  copy["extra.weight"] = at::zeros({1});
  try {
    LoadNamedTensors(copy, *net, "weights.pt");
    FAIL() << "mismatching tensors accepted";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("weights.pt"), std::string::npos) << msg;
    EXPECT_NE(msg.find("missing (1): cost_regularization.conv7.0.weight"), std::string::npos)
        << msg;
    EXPECT_NE(msg.find("feature.conv1.conv.weight (file [8, 8, 5, 5], model [8, 8, 3, 3])"),
              std::string::npos)
        << msg;
    EXPECT_NE(msg.find("unexpected (1): extra.weight"), std::string::npos) << msg;
  }
  // Optional prefixes may be absent; the others are loaded.
  std::map<std::string, torch::Tensor> mvsnet_only;
  for (const auto& [name, t] : tensors) {
    if (name.rfind("confidence.", 0) != 0) mvsnet_only[name] = at::ones_like(t);
  }
  AdaptiveMvsNet other;
  LoadNamedTensors(mvsnet_only, *other, "weights.pt", {"confidence."});
  EXPECT_TRUE(
      at::equal(NamedTensors(*other).at("feature.conv0.conv.weight"), at::ones({8, 3, 3, 3})));
}

TEST_F(CheckpointTest, CorruptAndMissingFilesGiveClearErrors) {
  try {
    LoadCheckpoint(Path("none.pt"), torch::kCPU);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("none.pt"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("missing"), std::string::npos);
  }
  {
    std::ofstream out(Path("garbage.pt"), std::ios::binary);
    out << "this is not a checkpoint at all";
  }
  try {
    LoadCheckpoint(Path("garbage.pt"), torch::kCPU);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("not a readable adaptive_mvs checkpoint"),
              std::string::npos);
  }
  // A truncated checkpoint (an interrupted copy) is refused, not half-loaded.
  AdaptiveMvsNet net;
  SaveCheckpoint(Path("full.pt"), *net, {});
  const auto size = fs::file_size(Path("full.pt"));
  fs::copy_file(Path("full.pt"), Path("cut.pt"));
  fs::resize_file(Path("cut.pt"), size / 2);
  EXPECT_THROW(LoadCheckpoint(Path("cut.pt"), torch::kCPU), InputError);
}

// A full disk (here: a file-size limit, which fails writes the same way) is a clear error; the
// previous checkpoint stays as it was and no temporary file is left.
TEST_F(CheckpointTest, AFullDiskIsAClearErrorAndKeepsThePreviousFile) {
  AdaptiveMvsNet net;
  SaveCheckpoint(Path("w.pt"), *net, {});
  const auto before = fs::file_size(Path("w.pt"));
  AdaptiveMvsNet other;
  {
    at::NoGradGuard no_grad;
    for (auto& p : other->parameters()) p.fill_(0.25);
  }
  struct rlimit old_limit {};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old_limit), 0);
  auto* old_handler = std::signal(SIGXFSZ, SIG_IGN);  // else the write kills the process
  struct rlimit small = old_limit;
  small.rlim_cur = 64 * 1024;  // the checkpoint is about 1.4 MB
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  std::string message;
  try {
    SaveCheckpoint(Path("w.pt"), *other, {});
  } catch (const InputError& e) {
    message = e.what();
  }
  ::setrlimit(RLIMIT_FSIZE, &old_limit);
  std::signal(SIGXFSZ, old_handler);
  EXPECT_NE(message.find("write failed"), std::string::npos) << message;
  EXPECT_NE(message.find("w.pt"), std::string::npos) << message;
  EXPECT_EQ(fs::file_size(Path("w.pt")), before);
  AdaptiveMvsNet loaded = LoadCheckpoint(Path("w.pt"), torch::kCPU);
  EXPECT_TRUE(at::equal(NamedTensors(*loaded).at("feature.conv0.conv.weight"),
                        NamedTensors(*net).at("feature.conv0.conv.weight")));
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir_)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);  // no temporary left
  // A directory where the file should go is named as such.
  fs::create_directories(Path("dir.pt"));
  try {
    SaveCheckpoint(Path("dir.pt"), *net, {});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("is a directory"), std::string::npos) << e.what();
  }
}

// Weights with NaN or Inf are refused (they would publish NaN depth), and so is metadata the
// network cannot be built from, each with the tensor or field named.
TEST_F(CheckpointTest, NonFiniteWeightsAndImpossibleMetadataAreRefused) {
  AdaptiveMvsNet net;
  {
    at::NoGradGuard no_grad;
    NamedTensors(*net).at("feature.conv0.conv.weight")[0][0][0][0] = NAN;
  }
  SaveCheckpoint(Path("nan.pt"), *net, {});
  try {
    LoadCheckpoint(Path("nan.pt"), torch::kCPU);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("feature.conv0.conv.weight"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("NaN or Inf"), std::string::npos) << e.what();
  }
  AdaptiveMvsNet good;
  // Metadata that every loader refuses (the same rules, CheckpointConfigProblem) is not
  // written in the first place: the error names the field, and no file is left.
  auto expect_refused = [&](CheckpointInfo info, const std::string& field) {
    try {
      SaveCheckpoint(Path("meta.pt"), *good, info);
      ADD_FAILURE() << "wrote " << field;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("not written"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(Path("meta.pt"))) << field;
    ASSERT_TRUE(CheckpointConfigProblem(info.config).has_value()) << field;
    EXPECT_NE(CheckpointConfigProblem(info.config)->message.find(field), std::string::npos);
  };
  CheckpointInfo info;
  info.config.confidence_hidden_channels = 0;
  expect_refused(info, "confidence_hidden_channels");
  info = {};
  info.config.num_depths = 30;
  expect_refused(info, "num_depths");
  info = {};
  info.config.input_width = 100;
  expect_refused(info, "input size");
  info = {};
  info.config.depth_min = 5;
  info.config.depth_max = 2;
  expect_refused(info, "depth range");
  // Rates that reading would refuse are not written in the first place.
  for (const double rate : {-1e-4, 0.0, 1.5, double(NAN)}) {
    info = {};
    info.inner_rates = {{"feature.conv0.conv.weight", rate}};
    try {
      SaveCheckpoint(Path("rate.pt"), *good, info);
      FAIL() << "saved an inner rate of " << rate;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("inner rate of 'feature.conv0.conv.weight'"),
                std::string::npos)
          << e.what();
    }
    EXPECT_FALSE(fs::exists(Path("rate.pt")));
  }
}

TEST_F(CheckpointTest, LearnedInnerRatesRoundTripAndOnlyWhenThere) {
  AdaptiveMvsNet net;
  CheckpointInfo info;
  info.inner_rates = {{"feature.conv0.conv.weight", 3.5e-4},
                      {"cost_regularization.prob.weight", 1.25e-6},
                      {"refine.conv0.weight", 0.02}};
  SaveCheckpoint(Path("rates.pt"), *net, info);
  EXPECT_EQ(ReadCheckpointInfo(Path("rates.pt")).inner_rates, info.inner_rates);
  CheckpointInfo loaded;
  LoadCheckpoint(Path("rates.pt"), torch::kCPU, &loaded);
  EXPECT_EQ(loaded.inner_rates, info.inner_rates);
  SaveCheckpoint(Path("plain.pt"), *net, {});
  EXPECT_TRUE(ReadCheckpointInfo(Path("plain.pt")).inner_rates.empty());
}

// The MVSNet_pytorch import, end to end: Python writes an old-format .ckpt with "module."
// names and a refinement branch, the script converts it through `amvs import-weights`.
TEST_F(CheckpointTest, ImportsMvsnetPytorchCheckpoints) {
  if (std::system("/usr/bin/python3 -c 'import torch' >/dev/null 2>&1") != 0) {
    GTEST_SKIP() << "python3-torch is not installed: MVSNet_pytorch import not tested";
  }
  const char* amvs = std::getenv("AMVS_BINARY");
  if (!amvs) GTEST_SKIP() << "AMVS_BINARY not set (run through ctest)";
  AdaptiveMvsNet net;
  std::ofstream spec(Path("names.txt"));
  int index = 0;
  for (const auto& [name, t] : NamedTensors(*net)) {
    if (name.rfind("confidence.", 0) == 0) continue;
    spec << name << " " << (t.is_floating_point() ? "f" : "i");
    for (auto s : t.sizes()) spec << " " << s;
    spec << "\n";
    ++index;
  }
  spec.close();
  const std::string make_ckpt = Path("make_ckpt.py");
  std::ofstream py(make_ckpt);
  py << "import sys, torch\n"
        "sd = {}\n"
        "for i, line in enumerate(open(sys.argv[1])):\n"
        "    name, kind, *shape = line.split()\n"
        "    shape = [int(s) for s in shape]\n"
        "    t = torch.full(shape, i + 0.25) if kind == 'f' else torch.tensor(i)\n"
        "    sd['module.' + name] = t\n"
        "sd['module.refine_network.conv1.conv.weight'] = torch.zeros(32, 4, 3, 3)\n"
        "torch.save({'epoch': 14, 'model': sd, 'optimizer': {'state': {}}}, sys.argv[2],\n"
        "           _use_new_zipfile_serialization=False)\n";
  py.close();
  const std::string script = std::string(AMVS_SOURCE_DIR) + "/scripts/import_mvsnet_pytorch.py";
  ASSERT_EQ(std::system(("/usr/bin/python3 " + make_ckpt + " " + Path("names.txt") + " " +
                         Path("model_000014.ckpt"))
                            .c_str()),
            0);
  const std::string cmd = "/usr/bin/python3 " + script + " " + Path("model_000014.ckpt") + " " +
                          Path("imported.pt") + " --amvs " + amvs + " --num-depths 128";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  CheckpointInfo info;
  AdaptiveMvsNet imported = LoadCheckpoint(Path("imported.pt"), torch::kCPU, &info);
  EXPECT_EQ(info.config.num_depths, 128);
  const auto named = NamedTensors(*imported);
  std::ifstream names(Path("names.txt"));
  std::string line;
  int i = 0;
  while (std::getline(names, line)) {
    const std::string name = line.substr(0, line.find(' '));
    const at::Tensor& t = named.at(name);
    if (t.is_floating_point()) {
      EXPECT_TRUE(at::equal(t, at::full_like(t, i + 0.25))) << name;
    } else {
      EXPECT_EQ(t.item<int64_t>(), i) << name;
    }
    ++i;
  }
  EXPECT_EQ(i, index);
  // The confidence net keeps its initialisation (not all the same value).
  EXPECT_GT(named.at("confidence.conv0.conv.weight").std().item<double>(), 0.0);

  // A zip-format torch.save of a model object (not a state dict) is called what it is.
  ASSERT_EQ(std::system(("/usr/bin/python3 -c \"import torch; torch.save(torch.nn.Linear(2, 2), '" +
                         Path("module.pt") + "')\"")
                            .c_str()),
            0);
  try {
    ReadPythonStateDict(Path("module.pt"));
    FAIL() << "a pickled module read as a state dict";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("a zip-format torch.save file"), std::string::npos)
        << e.what();
  }
  // So is a state dict of one tensor, which LibTorch's unpickler cannot read.
  ASSERT_EQ(std::system(("/usr/bin/python3 -c \"import torch; torch.save({'w': torch.ones(2)}, '" +
                         Path("one.pt") + "')\"")
                            .c_str()),
            0);
  try {
    ReadPythonStateDict(Path("one.pt"));
    FAIL() << "a one-tensor state dict read without a word";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("a dict with a single entry"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace adaptive_mvs
