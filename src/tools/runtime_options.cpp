#include "runtime_options.h"

#include <ATen/Parallel.h>
#include <CLI/CLI.hpp>
#include <fstream>
#include <sstream>
#include <thread>
#include <torch/cuda.h>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs::tools {

void AddRuntimeOptions(CLI::App* cmd, RuntimeOptions& o) {
  cmd->add_option("--device", o.device, "auto | cpu | cuda | cuda:N")->capture_default_str();
  cmd->add_option("--threads", o.threads, "CPU threads for LibTorch (0: one per core)")
      ->capture_default_str();
}

torch::Device ApplyRuntimeOptions(const RuntimeOptions& o) {
  if (o.threads < 0) throw InputError("--threads", "must be >= 0");
  const int threads =
      o.threads > 0 ? o.threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  at::set_num_threads(threads);
  if (o.device == "auto") {
    return torch::cuda::is_available() ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
  }
  torch::Device device(torch::kCPU);
  try {
    device = torch::Device(o.device);
  } catch (const c10::Error&) {
    throw InputError("--device", "unknown device '" + o.device + "' (use auto, cpu or cuda)");
  }
  if (device.is_cuda() && !torch::cuda::is_available()) {
    throw InputError("--device", "CUDA requested but this LibTorch build or machine has no CUDA "
                                 "device; use --device cpu or build against a CUDA LibTorch");
  }
  return device;
}

double PeakRssMiB() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) {
      std::istringstream s(line.substr(6));
      double kib = 0;
      s >> kib;
      return kib / 1024.0;
    }
  }
  return 0;
}

void ResetPeakRss() {
  std::ofstream clear("/proc/self/clear_refs");
  if (clear) clear << "5";
}

}  // namespace adaptive_mvs::tools
