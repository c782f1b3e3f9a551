#include "runtime_options.h"

#include <ATen/Parallel.h>
#include <torch/cuda.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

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

std::vector<std::string> PackageDataDirs() {
  namespace fs = std::filesystem;
  std::vector<std::string> dirs;
  auto add = [&](const fs::path& dir) {
    std::error_code ec;
    if (!fs::is_directory(dir / "models", ec) && !fs::is_directory(dir / "config", ec)) return;
    const std::string d = fs::weakly_canonical(dir, ec).string();
    if (std::find(dirs.begin(), dirs.end(), d) == dirs.end()) dirs.push_back(d);
  };
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  // This program's own install: <prefix>/lib/adaptive_mvs/amvs (catkin) or <prefix>/bin/amvs.
  if (!ec) {
    add(exe.parent_path().parent_path().parent_path() / "share" / "adaptive_mvs");
    add(exe.parent_path().parent_path() / "share" / "adaptive_mvs");
  }
  // The workspaces on ROS_PACKAGE_PATH (an install's setup file puts <prefix>/share there).
  if (const char* env = std::getenv("ROS_PACKAGE_PATH"); env && *env) {
    std::stringstream entries(env);
    for (std::string entry; std::getline(entries, entry, ':');) {
      if (entry.empty()) continue;
      if (fs::path(entry).filename() == "adaptive_mvs") add(entry);
      add(fs::path(entry) / "adaptive_mvs");
    }
  }
  // The source tree, only for the program its own build tree made.
  if (!ec && exe.string().rfind(AMVS_BUILD_DIR, 0) == 0) add(AMVS_SOURCE_TREE);
  return dirs;
}

std::string DefaultModelPath() {
  if (const char* env = std::getenv("AMVS_MODEL"); env && *env) {
    if (!std::filesystem::is_regular_file(env)) {
      throw InputError("AMVS_MODEL", std::string("'") + env + "' is not a file");
    }
    return env;
  }
  std::string looked;
  for (const std::string& dir : PackageDataDirs()) {
    const std::string path = dir + "/models/adaptive_mvs_default.pt";
    if (std::filesystem::is_regular_file(path)) return path;
    looked += "\n  " + path;
  }
  throw InputError("--checkpoint",
                   "no checkpoint given and no default weights found (looked beside this "
                   "program's install, on ROS_PACKAGE_PATH and in its source tree)" +
                       (looked.empty() ? std::string() : ":" + looked) +
                       "\ngive --checkpoint FILE or set AMVS_MODEL");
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

double AvailableMemoryBytes() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  double kib = 0;
  std::string unit;
  double available = 0;
  while (in >> key >> kib >> unit) {
    if (key == "MemAvailable:") {
      available = kib * 1024.0;
      break;
    }
  }
  // A container's own limit (cgroup v2) can be far below the machine's. Its usage counts the
  // page cache, of which the inactive part is given back under pressure: not in use.
  std::ifstream max_in("/sys/fs/cgroup/memory.max"), current_in("/sys/fs/cgroup/memory.current");
  double max = 0, current = 0;
  if (max_in >> max && current_in >> current) {
    std::ifstream stat("/sys/fs/cgroup/memory.stat");
    double bytes = 0;
    while (stat >> key >> bytes) {
      if (key == "inactive_file") {
        current = std::max(current - bytes, 0.0);
        break;
      }
    }
    const double left = std::max(max - current, 0.0);
    available = available > 0 ? std::min(available, left) : left;
  }
  return available;
}

double ForwardBytesEstimate(int width, int height, int num_depths) {
  const double cells = static_cast<double>(num_depths) * (width / 4.0) * (height / 4.0);
  return cells * 4.0 * (32 + 8 + 4);  // float32: the variance volume, then 8 and 4 channels
}

double TrainStepBytesEstimate(int width, int height, int num_depths, int num_sources, int batch) {
  const double cells = static_cast<double>(num_depths) * (width / 4.0) * (height / 4.0);
  const double pixels = static_cast<double>(width) * height;
  // Per cost-volume cell: the 3D network's kept activations and 128 B of warped features per
  // source; per pixel: images, features and the losses' maps. Plus the process's own ~200 MiB.
  return 200.0 * (1 << 20) +
         batch * (cells * (744.0 + 128.0 * std::max(num_sources, 1)) + pixels * 1500.0);
}

void RequireMemory(double bytes, const std::string& what, const std::string& option,
                   const std::string& advice) {
  const double available = AvailableMemoryBytes();
  if (available <= 0 || bytes <= available) return;
  std::ostringstream why;
  why.precision(3);
  why << what << " needs about " << bytes / (1 << 30) << " GiB, and " << available / (1 << 30)
      << " GiB are available; " << advice;
  throw InputError(option, why.str());
}

}  // namespace adaptive_mvs::tools
