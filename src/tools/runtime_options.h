// Device, threads and memory figures shared by the tools that run the network.
#pragma once

#include <torch/types.h>

#include <string>
#include <vector>

namespace CLI {
class App;
}

namespace adaptive_mvs::tools {

struct RuntimeOptions {
  std::string device = "auto";  // auto | cpu | cuda | cuda:N
  int threads = 0;              // intra-op threads; 0 = one per core
  bool half = false;            // fp16 weights and images (CUDA only)
};

void AddRuntimeOptions(CLI::App* cmd, RuntimeOptions& options);

// Applies the thread count (Debian's LibTorch starts with one) and resolves the device; throws
// InputError for "cuda" on a build or machine without CUDA.
torch::Device ApplyRuntimeOptions(const RuntimeOptions& options);

// Peak resident memory of this process in MiB (VmHWM), and a reset of that peak where the
// kernel allows it (so a later reading covers only what ran in between).
double PeakRssMiB();
// The package's data folders (each holding models/ and config/), in search order: the share
// folder of this program's own install prefix, each ROS_PACKAGE_PATH workspace's adaptive_mvs,
// then the source tree, but only for a program its build tree made: an installed amvs never
// reads the build machine's paths.
std::vector<std::string> PackageDataDirs();
// The default weights: $AMVS_MODEL if set, else models/adaptive_mvs_default.pt in the first of
// PackageDataDirs() that has it. Throws InputError saying where it looked.
std::string DefaultModelPath();
void ResetPeakRss();
// MemAvailable of /proc/meminfo in bytes, or less when a cgroup v2 limit leaves less (its usage
// without the inactive page cache); 0 when unknown.
double AvailableMemoryBytes();
// About the bytes one forward pass of the network takes at width x height with D hypotheses
// (the cost volume of 32 channels at a quarter of the size, and the regularisation's volumes
// beside it): a guard against windows that cannot fit, not a precise figure.
double ForwardBytesEstimate(int width, int height, int num_depths);
// About the peak bytes of one training (or adaptation) step on `batch` windows of
// width x height with D hypotheses and N sources: the activations that the backward pass keeps.
// Fitted to the peak resident set of `amvs train` on the CPU (160x128..320x256, D 64..128,
// batch 1..2: within 20 %, high rather than low).
double TrainStepBytesEstimate(int width, int height, int num_depths, int num_sources, int batch);
// Throws InputError(option, ...) with both figures when `bytes` exceeds MemAvailable (a no-op
// when that is unknown). `what` names the pass ("a training step at 640x512 with D = 192").
void RequireMemory(double bytes, const std::string& what, const std::string& option,
                   const std::string& advice);

}  // namespace adaptive_mvs::tools
