#include "adaptive_mvs/synthetic/camera_paths.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/synthetic/scene.h"

namespace adaptive_mvs {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

void Require(bool ok, const std::string& source, const std::string& what) {
  if (!ok) throw InputError(source, what);
}

double SmoothStep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3 - 2 * x);
}

double WrapAngle(double a) {
  while (a > M_PI) a -= 2 * M_PI;
  while (a < -M_PI) a += 2 * M_PI;
  return a;
}

// A smooth random signal in about [-1, 1]: three incommensurate sinusoids. Smooth so that the
// motion between consecutive 30 Hz frames stays small, like a real hand or a rolling robot.
struct Wobble {
  double amplitude[3], frequency[3], phase[3];
  Wobble(Rng& rng, double min_hz, double max_hz) {
    double total = 0;
    for (int i = 0; i < 3; ++i) {
      amplitude[i] = rng.Uniform(0.5, 1.0);
      total += amplitude[i];
      frequency[i] = rng.Uniform(min_hz, max_hz);
      phase[i] = rng.Uniform(0, 2 * M_PI);
    }
    for (double& a : amplitude) a /= total;
  }
  double operator()(double t) const {
    double s = 0;
    for (int i = 0; i < 3; ++i)
      s += amplitude[i] * std::sin(2 * M_PI * frequency[i] * t + phase[i]);
    return s;
  }
};

Eigen::Vector3d CatmullRom(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                           const Eigen::Vector3d& p2, const Eigen::Vector3d& p3, double t) {
  const double t2 = t * t, t3 = t2 * t;
  return 0.5 * ((2 * p1) + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t2 +
                (-p0 + 3 * p1 - 3 * p2 + p3) * t3);
}

// Reflects p back into [lo, hi] per axis (a random walk that bounces off the walls).
Eigen::Vector3d Reflect(Eigen::Vector3d p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  for (int a = 0; a < 3; ++a) {
    if (hi[a] <= lo[a]) {
      p[a] = 0.5 * (lo[a] + hi[a]);
      continue;
    }
    if (p[a] > hi[a]) p[a] = 2 * hi[a] - p[a];
    if (p[a] < lo[a]) p[a] = 2 * lo[a] - p[a];
    p[a] = std::clamp(p[a], lo[a], hi[a]);
  }
  return p;
}

// Densely sampled spline with cumulative arc length, for constant-speed travel.
class ArcLengthSpline {
 public:
  explicit ArcLengthSpline(const std::vector<Eigen::Vector3d>& control) {
    constexpr int kSamplesPerSegment = 64;
    for (size_t i = 1; i + 2 < control.size(); ++i) {
      for (int k = 0; k < kSamplesPerSegment; ++k) {
        const double t = static_cast<double>(k) / kSamplesPerSegment;
        Add(CatmullRom(control[i - 1], control[i], control[i + 1], control[i + 2], t));
      }
    }
    if (control.size() >= 3) Add(control[control.size() - 2]);
  }
  double length() const { return lengths_.empty() ? 0 : lengths_.back(); }
  Eigen::Vector3d At(double s) const {
    if (points_.size() == 1 || s <= 0) return points_.front();
    if (s >= length()) return points_.back();
    const size_t j = std::upper_bound(lengths_.begin(), lengths_.end(), s) - lengths_.begin();
    const double seg = lengths_[j] - lengths_[j - 1];
    const double f = seg > 0 ? (s - lengths_[j - 1]) / seg : 0;
    return points_[j - 1] + f * (points_[j] - points_[j - 1]);
  }

 private:
  void Add(const Eigen::Vector3d& p) {
    lengths_.push_back(points_.empty() ? 0 : lengths_.back() + (p - points_.back()).norm());
    points_.push_back(p);
  }
  std::vector<Eigen::Vector3d> points_;
  std::vector<double> lengths_;
};

// The walk of a handheld camera: control points of a bouncing random walk, mostly horizontal,
// added until the spline through them is at least `needed` long.
ArcLengthSpline RandomWalkSpline(const HandheldPathConfig& c, double needed, Rng& rng) {
  std::vector<Eigen::Vector3d> control;
  Eigen::Vector3d p;
  for (int a = 0; a < 3; ++a) p[a] = rng.Uniform(c.region_min[a], c.region_max[a]);
  double heading = rng.Uniform(0, 2 * M_PI);
  control.push_back(p);
  auto add_control = [&]() {
    heading += rng.Normal() * 0.8;
    const Eigen::Vector3d step(std::cos(heading), std::sin(heading), 0.25 * rng.Normal());
    p = Reflect(p + c.control_step * step, c.region_min, c.region_max);
    control.push_back(p);
  };
  for (int i = 0; i < 3; ++i) add_control();
  ArcLengthSpline spline(control);
  for (int guard = 0; spline.length() < needed + 1e-9 && guard < 100000; ++guard) {
    for (int i = 0; i < 4; ++i) add_control();
    spline = ArcLengthSpline(control);
  }
  return spline;
}

// Moving time: the clock of the walk, which stands still in the gaze windows with a stop
// (each window after the first stops with probability stop_share).
class MovingClock {
 public:
  MovingClock(const HandheldPathConfig& c, int num_windows, Rng& stop_rng)
      : c_(c), moved_before_(num_windows + 1, 0.0), stopped_(num_windows, false) {
    for (int k = 0; k < num_windows; ++k) {
      stopped_[k] = c.stop_share > 0 && k > 0 && stop_rng.Bernoulli(c.stop_share);
      moved_before_[k + 1] = moved_before_[k] + (stopped_[k] ? 0.0 : c.gaze_hold_s);
    }
  }
  double operator()(double t) const {
    if (c_.stop_share <= 0) return t;
    const int num_windows = static_cast<int>(stopped_.size());
    const int k = std::clamp(static_cast<int>(std::floor(t / c_.gaze_hold_s)), 0, num_windows - 1);
    return moved_before_[k] + (stopped_[k] ? 0.0 : t - k * c_.gaze_hold_s);
  }

 private:
  const HandheldPathConfig& c_;
  std::vector<double> moved_before_;  // moving time at each window start
  std::vector<bool> stopped_;
};

// Gaze targets, one per window start, redrawn while they come too close to the camera during
// their active window or would need a whip-pan from the previous target.
std::vector<Eigen::Vector3d> GazeTargets(const HandheldPathConfig& c, int num_targets,
                                         const std::function<Eigen::Vector3d(double)>& position_at,
                                         Rng& gaze_rng) {
  const double max_turn = c.max_gaze_turn_deg * kDegToRad;
  std::vector<Eigen::Vector3d> targets;
  for (int k = 0; k < num_targets; ++k) {
    const Eigen::Vector3d eye = position_at(k * c.gaze_hold_s);
    Eigen::Vector3d best = c.gaze_max;
    double best_rank = -1e300;
    for (int attempt = 0; attempt < 64; ++attempt) {
      Eigen::Vector3d g;
      for (int a = 0; a < 3; ++a) g[a] = gaze_rng.Uniform(c.gaze_min[a], c.gaze_max[a]);
      double clearance = 1e300;
      for (double t = (k - 1) * c.gaze_hold_s; t <= (k + 1) * c.gaze_hold_s; t += 0.1) {
        clearance = std::min(clearance, (g - position_at(std::max(0.0, t))).norm());
      }
      double turn = 0;
      if (!targets.empty()) {
        const Eigen::Vector3d a = targets.back() - eye, b = g - eye;
        turn = std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0));
      }
      const bool turn_ok = turn <= max_turn;
      if (clearance >= c.min_gaze_distance && turn_ok) {
        best = g;
        break;
      }
      // Fallback ranking: a gentle turn first, then clearance.
      const double rank = (turn_ok ? 1e6 : -turn * 1e3) + clearance;
      if (rank > best_rank) best = g, best_rank = rank;
    }
    targets.push_back(best);
  }
  return targets;
}

// The shake of the hand at time t: a small rotation (shake[3..5]) and translation
// (shake[0..2]) of the camera in the frame that looks at the gaze target.
Eigen::Isometry3d HandShake(const HandheldPathConfig& c, const Wobble (&shake)[6], double t) {
  Eigen::Isometry3d T_look_cam = Eigen::Isometry3d::Identity();
  const double r = c.shake_rotation_deg * kDegToRad;
  T_look_cam.linear() = (Eigen::AngleAxisd(r * shake[3](t), Eigen::Vector3d::UnitX()) *
                         Eigen::AngleAxisd(r * shake[4](t), Eigen::Vector3d::UnitY()) *
                         Eigen::AngleAxisd(r * shake[5](t), Eigen::Vector3d::UnitZ()))
                            .toRotationMatrix();
  T_look_cam.translation() =
      c.shake_translation * Eigen::Vector3d(shake[0](t), shake[1](t), shake[2](t));
  return T_look_cam;
}

}  // namespace

std::vector<Eigen::Isometry3d> OrbitPath(const OrbitPathConfig& c) {
  const std::string src = "orbit path";
  Require(c.num_views >= 1, src, "num_views must be at least 1");
  Require(c.radius > 0 && std::isfinite(c.radius), src, "radius must be positive");
  Require(!c.elevations_deg.empty(), src, "give at least one elevation");
  Require(c.up.norm() > 0, src, "up must be non-zero");
  for (double e : c.elevations_deg) {
    Require(std::abs(e) < 89, src, "elevations must lie strictly between -89 and 89 degrees");
  }
  const Eigen::Vector3d up = c.up.normalized();
  // Two horizontal axes orthogonal to `up` for the azimuth.
  Eigen::Vector3d e1 = up.cross(Eigen::Vector3d::UnitY());
  if (e1.norm() < 1e-6) e1 = up.cross(Eigen::Vector3d::UnitX());
  e1 = up.cross(e1).normalized();
  const Eigen::Vector3d e2 = up.cross(e1);

  const int rings = std::min<int>(c.elevations_deg.size(), c.num_views);
  std::vector<double> weight(rings);
  double total = 0;
  for (int r = 0; r < rings; ++r) total += weight[r] = std::cos(c.elevations_deg[r] * kDegToRad);
  // Largest-remainder apportionment, at least one view per ring.
  std::vector<int> count(rings, 1);
  int left = c.num_views - rings;
  std::vector<double> share(rings);
  for (int r = 0; r < rings; ++r) {
    share[r] = left * weight[r] / total;
    count[r] += static_cast<int>(std::floor(share[r]));
  }
  int assigned = 0;
  for (int n : count) assigned += n;
  std::vector<int> order(rings);
  for (int r = 0; r < rings; ++r) order[r] = r;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return share[a] - std::floor(share[a]) > share[b] - std::floor(share[b]);
  });
  for (int k = 0; assigned < c.num_views; ++k, ++assigned) ++count[order[k % rings]];

  const bool full = c.azimuth_span_deg >= 360;
  std::vector<Eigen::Isometry3d> poses;
  for (int r = 0; r < rings; ++r) {
    const double el = c.elevations_deg[r] * kDegToRad;
    for (int k = 0; k < count[r]; ++k) {
      const int i = (r % 2 == 0) ? k : count[r] - 1 - k;
      double f;
      if (full) {
        f = static_cast<double>(i) / count[r];
      } else {
        f = count[r] == 1 ? 0.5 : static_cast<double>(i) / (count[r] - 1);
      }
      const double az = (c.azimuth_start_deg + f * std::min(c.azimuth_span_deg, 360.0)) * kDegToRad;
      const Eigen::Vector3d dir =
          std::cos(el) * (std::cos(az) * e1 + std::sin(az) * e2) + std::sin(el) * up;
      poses.push_back(LookAt(c.center + c.radius * dir, c.center, up));
    }
  }
  return poses;
}

std::vector<Eigen::Isometry3d> HandheldPath(const HandheldPathConfig& c) {
  const std::string src = "handheld path";
  Require(c.num_frames >= 1, src, "num_frames must be at least 1");
  Require(c.frame_rate > 0 && c.speed >= 0 && c.control_step > 0 && c.gaze_hold_s > 0, src,
          "frame_rate, control_step and gaze_hold_s must be positive, speed non-negative");
  Require(
      (c.region_max - c.region_min).minCoeff() >= 0 && (c.gaze_max - c.gaze_min).minCoeff() >= 0,
      src, "region and gaze boxes need min <= max");
  // Separate streams, so that a longer path starts with exactly the frames of a shorter one.
  Rng rng(HashSeed(c.seed, 0x4A4E));
  Rng gaze_rng(HashSeed(c.seed, 0x4A4F));
  Rng shake_rng(HashSeed(c.seed, 0x4A50));
  Rng stop_rng(HashSeed(c.seed, 0x4A51));
  Require(c.stop_share >= 0 && c.stop_share <= 1, src, "stop_share must be in [0, 1]");
  const double duration = (c.num_frames - 1) / c.frame_rate;
  const double path_length = duration * c.speed;

  // Long enough for the gaze windows beyond the last frame too: then nothing drawn for the
  // early frames depends on num_frames.
  const ArcLengthSpline spline =
      RandomWalkSpline(c, path_length + c.speed * 2.5 * c.gaze_hold_s, rng);
  const MovingClock moving_time(c, static_cast<int>(std::ceil(duration / c.gaze_hold_s)) + 4,
                                stop_rng);
  auto position_at = [&](double t) {
    return spline.At(std::min(moving_time(t) * c.speed, spline.length()));
  };
  const std::vector<Eigen::Vector3d> targets = GazeTargets(
      c, static_cast<int>(std::ceil(duration / c.gaze_hold_s)) + 2, position_at, gaze_rng);

  Wobble shake[6] = {Wobble(shake_rng, 0.6, 3.0), Wobble(shake_rng, 0.6, 3.0),
                     Wobble(shake_rng, 0.6, 3.0), Wobble(shake_rng, 0.4, 2.0),
                     Wobble(shake_rng, 0.4, 2.0), Wobble(shake_rng, 0.4, 2.0)};
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  std::vector<Eigen::Isometry3d> poses;
  poses.reserve(c.num_frames);
  for (int i = 0; i < c.num_frames; ++i) {
    const double t = i / c.frame_rate;
    const Eigen::Vector3d eye = position_at(t);
    const int k = static_cast<int>(std::floor(t / c.gaze_hold_s));
    const double f = t / c.gaze_hold_s - k;
    // Hold the gaze for the first half of the window, then turn to the next target.
    const double w = SmoothStep((f - 0.5) / 0.5);
    const Eigen::Isometry3d look =
        InterpolatePose(LookAt(eye, targets[k], up), LookAt(eye, targets[k + 1], up), w);
    poses.push_back(look * HandShake(c, shake, t));
  }
  return poses;
}

std::vector<Eigen::Isometry3d> RobotPath(const RobotPathConfig& c) {
  const std::string src = "robot path";
  Require(!c.waypoints.empty(), src, "give at least one waypoint");
  Require(c.num_frames >= 1, src, "num_frames must be at least 1");
  Require(c.frame_rate > 0 && c.speed > 0 && c.max_yaw_rate_deg > 0 && c.waypoint_radius > 0, src,
          "frame_rate, speed, max_yaw_rate_deg and waypoint_radius must be positive");
  Require(c.spin_share >= 0 && c.spin_share <= 1, src, "spin_share must be in [0, 1]");
  Rng rng(HashSeed(c.seed, 0x524F));
  Rng spin_rng(HashSeed(c.seed, 0x5250));
  const Wobble pitch_wobble(rng, 0.8, 3.0), yaw_wobble(rng, 0.3, 1.5);
  double spin_left = 0;  // radians still to turn on the spot, signed
  const double dt = 1.0 / c.frame_rate;
  const double max_rate = c.max_yaw_rate_deg * kDegToRad;
  Eigen::Vector2d pos = c.start;
  double yaw = c.start_yaw_deg * kDegToRad;
  int target = 0, direction = 1, frames_on_target = 0;
  const int n = static_cast<int>(c.waypoints.size());
  auto next_target = [&]() {
    frames_on_target = 0;
    if (n == 1) return;
    if (target + direction < 0 || target + direction >= n) direction = -direction;
    target += direction;
  };

  std::vector<Eigen::Isometry3d> poses;
  poses.reserve(c.num_frames);
  for (int i = 0; i < c.num_frames; ++i) {
    const double t = i * dt;
    const double pitch = (c.pitch_deg + c.pitch_wobble_deg * pitch_wobble(t)) * kDegToRad;
    const double cam_yaw = yaw + c.yaw_wobble_deg * kDegToRad * yaw_wobble(t);
    const Eigen::Vector3d eye(pos.x(), pos.y(), c.camera_height);
    const Eigen::Vector3d forward(std::cos(cam_yaw) * std::cos(pitch),
                                  std::sin(cam_yaw) * std::cos(pitch), -std::sin(pitch));
    poses.push_back(LookAt(eye, eye + forward, Eigen::Vector3d::UnitZ()));

    // Steer towards the current waypoint; skip one that cannot be reached in reasonable time
    // (e.g. inside the turning circle).
    if (spin_left != 0) {
      const double step = std::clamp(spin_left, -max_rate * dt, max_rate * dt);
      yaw = WrapAngle(yaw + step);
      spin_left = std::abs(spin_left - step) < 1e-9 ? 0 : spin_left - step;
      continue;
    }
    Eigen::Vector2d to_target = c.waypoints[target] - pos;
    if (to_target.norm() < c.waypoint_radius ||
        frames_on_target * dt > 30.0 + 3.0 * to_target.norm() / c.speed) {
      const bool reached = to_target.norm() < c.waypoint_radius;
      next_target();
      to_target = c.waypoints[target] - pos;
      if (reached && c.spin_share > 0 && spin_rng.Bernoulli(c.spin_share)) {
        spin_left = (spin_rng.Bernoulli(0.5) ? 1 : -1) * spin_rng.Uniform(60, 180) * kDegToRad;
        continue;
      }
    }
    ++frames_on_target;
    const double error =
        to_target.norm() > 1e-9 ? WrapAngle(std::atan2(to_target.y(), to_target.x()) - yaw) : 0;
    yaw = WrapAngle(yaw + std::clamp(1.5 * error, -max_rate, max_rate) * dt);
    const double v = c.speed * std::clamp(std::cos(error), 0.2, 1.0);
    pos += v * dt * Eigen::Vector2d(std::cos(yaw), std::sin(yaw));
  }
  return poses;
}

}  // namespace adaptive_mvs
