// The files a training run writes beside its weights: config.yaml, train.csv, val.csv,
// val_sources.csv, inner_rates.csv and summary.json.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/learn/trainer.h"
#include "trainer_internal.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;
using trainer_internal::Num;
using trainer_internal::ValidationJson;

// A resumed run repeats the steps after its last checkpoint: their rows (and a row a kill cut
// off) are dropped from a CSV log, so that its steps keep increasing. Rewritten atomically.
void TrimLogAfter(const std::string& path, int64_t step) {
  std::ifstream in(path);
  if (!in) return;
  std::string header, line;
  if (!std::getline(in, header)) return;
  const auto columns = [](const std::string& l) { return std::count(l.begin(), l.end(), ','); };
  std::vector<std::string> kept;
  bool changed = false;
  while (std::getline(in, line)) {
    char* end = nullptr;
    const long long row_step = std::strtoll(line.c_str(), &end, 10);
    const bool whole = end != line.c_str() && *end == ',' && columns(line) == columns(header);
    if (whole && row_step <= step) {
      kept.push_back(line);
    } else {
      changed = true;
    }
  }
  in.close();
  if (!changed) return;
  WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out << header << "\n";
        for (const std::string& l : kept) out << l << "\n";
      },
      false);
}

}  // namespace

std::string trainer_internal::Num(double v) {
  if (!std::isfinite(v)) return "";
  std::ostringstream s;
  s << std::setprecision(6) << v;
  return s.str();
}

nlohmann::json trainer_internal::ValidationJson(const ValidationResult& v) {
  nlohmann::json j;
  auto put = [&](const char* k, double x) {
    j[k] = std::isfinite(x) ? nlohmann::json(x) : nullptr;
  };
  j["step"] = v.step;
  j["samples"] = v.samples;
  put("sup", v.sup);
  put("self", v.self);
  put("abs_rel", v.abs_rel);
  put("mae", v.mae);
  put("rmse", v.rmse);
  put("delta_1.25", v.delta_125);
  for (size_t i = 0; i < v.thresholds.size() && i < v.within.size(); ++i) {
    put(("within_" + Num(v.thresholds[i])).c_str(), v.within[i]);
  }
  if (std::isfinite(v.coarse_abs_rel)) {
    put("coarse_abs_rel", v.coarse_abs_rel);
    put("coarse_mae", v.coarse_mae);
  }
  for (const auto& src : v.sources) {
    nlohmann::json one;
    one["samples"] = src.samples;
    one["abs_rel"] = std::isfinite(src.abs_rel) ? nlohmann::json(src.abs_rel) : nullptr;
    one["delta_1.25"] = std::isfinite(src.delta_125) ? nlohmann::json(src.delta_125) : nullptr;
    j["sources"][src.name] = one;
  }
  return j;
}

void Trainer::WriteEffectiveConfig() const {
  if (!is_root()) return;
  WriteFileAtomically((fs::path(out_dir_) / "config.yaml").string(),
                      [&](std::ostream& o) {
                        o << "# amvs train: effective configuration (load it with --config)\n"
                          << TrainConfigToYaml(config_);
                      },
                      false);
}

void Trainer::TrimLogsAfterResume() const {
  if (!is_root()) return;
  TrimLogAfter((fs::path(out_dir_) / "train.csv").string(), step_);
  TrimLogAfter((fs::path(out_dir_) / "inner_rates.csv").string(), step_);
  // The run validates again at the step it resumes from.
  TrimLogAfter((fs::path(out_dir_) / "val.csv").string(), step_ - 1);
  TrimLogAfter((fs::path(out_dir_) / "val_sources.csv").string(), step_ - 1);
}

void Trainer::AppendTrainLog(const StepStats& s) const {
  if (!is_root()) return;
  const std::string path = (fs::path(out_dir_) / "train.csv").string();
  const bool fresh = !fs::exists(path);
  if (log_comm_column_ < 0) {  // a log begun before the column existed keeps its columns
    std::string header;
    if (!fresh) {
      std::ifstream in(path);
      std::getline(in, header);
    }
    log_comm_column_ = fresh || header.find(",comm_seconds") != std::string::npos;
  }
  std::ofstream f(path, std::ios::app);
  if (fresh) {
    f << "step,loss,sup,self,photo,ssim,smooth,mask,confidence,valid,grad_norm,lr,seconds,"
         "skipped,comm_seconds\n";
  }
  const bool has_self = s.self.total.defined();
  f << step_ << "," << Num(s.loss) << "," << Num(s.sup) << ","
    << (has_self ? Num(s.self.total.item<double>()) : "") << ","
    << (has_self ? Num(s.self.photometric) : "") << "," << (has_self ? Num(s.self.ssim) : "") << ","
    << (has_self ? Num(s.self.smoothness) : "") << "," << (has_self ? Num(s.self.mask) : "") << ","
    << (has_self ? Num(s.self.mean_confidence) : "") << ","
    << (has_self ? Num(s.self.valid_fraction) : "") << "," << Num(s.grad_norm) << "," << Num(s.lr)
    << "," << Num(s.seconds) << "," << (s.skipped ? 1 : 0);
  if (log_comm_column_) f << "," << Num(s.comm_seconds);
  f << "\n";
}

void Trainer::AppendValLog(const ValidationResult& v) const {
  if (!is_root()) return;
  const std::string path = (fs::path(out_dir_) / "val.csv").string();
  const bool fresh = !fs::exists(path);
  std::ofstream f(path, std::ios::app);
  if (fresh) {
    f << "step,samples,sup,self,abs_rel,mae,rmse,delta_1.25";
    for (double t : v.thresholds) f << ",within_" << Num(t);
    f << ",coarse_abs_rel,coarse_mae\n";
  }
  f << v.step << "," << v.samples << "," << Num(v.sup) << "," << Num(v.self) << ","
    << Num(v.abs_rel) << "," << Num(v.mae) << "," << Num(v.rmse) << "," << Num(v.delta_125);
  for (double w : v.within) f << "," << Num(w);
  f << "," << Num(v.coarse_abs_rel) << "," << Num(v.coarse_mae) << "\n";
  if (v.sources.empty()) return;
  const std::string sources_path = (fs::path(out_dir_) / "val_sources.csv").string();
  const bool sources_fresh = !fs::exists(sources_path);
  std::ofstream g(sources_path, std::ios::app);
  if (sources_fresh) g << "step,source,samples,abs_rel,mae,delta_1.25\n";
  for (const auto& src : v.sources) {
    g << v.step << "," << src.name << "," << src.samples << "," << Num(src.abs_rel) << ","
      << Num(src.mae) << "," << Num(src.delta_125) << "\n";
  }
}

void Trainer::AppendRateLog() const {
  if (!is_root() || !log_rates_.defined()) return;
  const std::string path = (fs::path(out_dir_) / "inner_rates.csv").string();
  const bool fresh = !fs::exists(path);
  std::ofstream f(path, std::ios::app);
  if (fresh) {
    f << "step";
    for (const std::string& name : rate_names_) f << "," << name;
    f << "\n";
  }
  const torch::Tensor r = log_rates_.detach().exp().contiguous();
  f << step_;
  for (int64_t i = 0; i < r.numel(); ++i) f << "," << Num(r.data_ptr<double>()[i]);
  f << "\n";
}

void Trainer::WriteSummary(const ValidationResult& first, const ValidationResult& last,
                           double seconds) const {
  if (!is_root()) return;
  nlohmann::json j;
  j["processes"] = world_;
  j["mode"] = TrainModeName(config_.mode);
  j["steps"] = step_;
  j["iterations"] = config_.iterations;
  j["seconds"] = seconds;  // all segments of the run (resumes included)
  j["segments"] = segments_;
  j["description"] = description_;
  j["first_validation"] = first_validation_json_.empty()
                              ? ValidationJson(first)
                              : nlohmann::json::parse(first_validation_json_);
  j["last_validation"] = ValidationJson(last);
  j["best_abs_rel"] = std::isfinite(best_abs_rel_) ? nlohmann::json(best_abs_rel_) : nullptr;
  WriteFileAtomically((fs::path(out_dir_) / "summary.json").string(),
                      [&](std::ostream& o) { o << j.dump(2) << "\n"; }, false);
}

}  // namespace adaptive_mvs
