#include "runtime_options.h"

#include <ATen/Parallel.h>
#include <torch/cuda.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs::tools {

void AddRuntimeOptions(CLI::App* cmd, RuntimeOptions& o) {
  cmd->add_option("--device", o.device, "auto | cpu | cuda | cuda:N")->capture_default_str();
  cmd->add_option("--threads", o.threads, "CPU threads for LibTorch (0: one per core)")
      ->capture_default_str();
  cmd->add_flag("--half", o.half, "fp16 weights and images (CUDA only; geometry stays fp32)");
}

torch::Device ApplyRuntimeOptions(const RuntimeOptions& o) {
  if (o.threads < 0) throw InputError("--threads", "must be >= 0");
  const int threads = o.threads > 0
                          ? o.threads
                          : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  at::set_num_threads(threads);
  torch::Device device(torch::kCPU);
  if (o.device == "auto") {
    if (torch::cuda::is_available()) device = torch::Device(torch::kCUDA);
  } else {
    try {
      device = torch::Device(o.device);
    } catch (const c10::Error&) {
      throw InputError("--device", "unknown device '" + o.device + "' (use auto, cpu or cuda)");
    }
  }
  if (device.is_cuda() && !torch::cuda::is_available()) {
    throw InputError("--device",
                     "CUDA requested but this LibTorch build or machine has no CUDA "
                     "device; use --device cpu or build against a CUDA LibTorch");
  }
  if (o.half && !device.is_cuda()) {
    throw InputError("--half", "half precision runs on CUDA only; drop --half on the CPU");
  }
  return device;
}

std::string DefaultModelPath() {
  if (const char* env = std::getenv("AMVS_MODEL"); env && *env) {
    if (!std::filesystem::is_regular_file(env)) {
      throw InputError("AMVS_MODEL", std::string("'") + env + "' is not a file");
    }
    return env;
  }
  std::string looked;
  std::stringstream dirs(AMVS_MODEL_DIRS);
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const std::string path = dir + "/adaptive_mvs_default.pt";
    if (std::filesystem::is_regular_file(path)) return path;
    looked += "\n  " + path;
  }
  throw InputError("--checkpoint",
                   "no checkpoint given and no default weights found; looked "
                   "at:" +
                       looked + "\ngive --checkpoint FILE or set AMVS_MODEL");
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
