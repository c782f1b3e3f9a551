// Pairing camera frames with their poses, free of ROS: the mapping node's input rules, with
// stamps as integer nanoseconds and waiting times as seconds of a steady clock.
//
// - PoseHistory: poses from a pose or odometry topic, looked up as the nearest in time within a
//   tolerance; a pose older than the newest means time jumped back (a bag restarted or looped)
//   and starts the history over.
// - PoseWaitQueue: frames waiting for their pose (bounded: the oldest goes first), each sent
//   once its pose is known, in stamp order (a frame not newer than the last one sent is out of
//   order), or dropped once it can never be found or waited too long. A clock that went back
//   behind the last frame sent starts the order over.
//
// Not thread-safe: the caller serialises the calls (the node holds one mutex around them).
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <deque>
#include <functional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "adaptive_mvs/common/stamp.h"

namespace adaptive_mvs {

// What a pose lookup found for a frame.
struct PoseLookup {
  enum class Status { kFound, kNotYet, kNever };
  Status status = Status::kNotYet;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  std::string why;  // kNotYet, kNever: what is missing

  static PoseLookup Found(const Eigen::Isometry3d& T) {
    PoseLookup p;
    p.status = Status::kFound;
    p.T_world_cam = T;
    return p;
  }
  static PoseLookup Missing(std::string why, bool never) {
    PoseLookup p;
    p.status = never ? Status::kNever : Status::kNotYet;
    p.why = std::move(why);
    return p;
  }
};

class PoseHistory {
 public:
  // tolerance: the largest |pose stamp - frame stamp| accepted; capacity: poses kept (oldest
  // dropped first), far more than any frame waits for.
  explicit PoseHistory(double tolerance_seconds, size_t capacity = 2000)
      : tolerance_ns_(static_cast<StampNs>(std::llround(tolerance_seconds * 1e9))),
        capacity_(capacity) {}

  void Add(StampNs stamp, const Eigen::Isometry3d& T_world_cam) {
    if (!poses_.empty() && stamp < poses_.back().first) poses_.clear();  // time jumped back
    poses_.emplace_back(stamp, T_world_cam);
    while (poses_.size() > capacity_) poses_.pop_front();
  }

  // The pose nearest to `stamp`. Not found: kNotYet while a closer pose may still come, kNever
  // once the newest pose is past the tolerance window (poses arrive in time order). `source`
  // (the topic) names where the poses come from in `why`.
  PoseLookup Nearest(StampNs stamp, const std::string& source) const {
    if (poses_.empty()) return PoseLookup::Missing("no message on " + source + " yet", false);
    auto best = poses_.end();
    StampNs best_dt = 0;
    for (auto it = poses_.begin(); it != poses_.end(); ++it) {
      const StampNs dt = std::llabs(it->first - stamp);
      if (best == poses_.end() || dt < best_dt) {
        best = it;
        best_dt = dt;
      }
    }
    if (best_dt <= tolerance_ns_) return PoseLookup::Found(best->second);
    std::ostringstream s;
    s << "nearest pose on " << source << " is " << StampSeconds(best_dt)
      << " s away (~pose_tolerance " << StampSeconds(tolerance_ns_) << " s)";
    return PoseLookup::Missing(s.str(), poses_.back().first - stamp > tolerance_ns_);
  }

  size_t size() const { return poses_.size(); }

 private:
  StampNs tolerance_ns_;
  size_t capacity_;
  std::deque<std::pair<StampNs, Eigen::Isometry3d>> poses_;
};

template <typename Frame>
class PoseWaitQueue {
 public:
  // capacity: frames that may wait (>= 1); wait_timeout: seconds a frame may wait for its pose.
  PoseWaitQueue(size_t capacity, double wait_timeout_seconds)
      : capacity_(capacity < 1 ? 1 : capacity), wait_timeout_(wait_timeout_seconds) {}

  // What happened to the frames of one call, in the order it happened.
  struct Handlers {
    std::function<void(const Frame&, const Eigen::Isometry3d& T_world_cam)> send;
    // Its pose came after a newer frame had been sent.
    std::function<void(const Frame&)> out_of_order;
    // No pose: why (the lookup's reason, or "waiting queue full").
    std::function<void(const Frame&, const std::string& why)> dropped;
    // The clock (clock_now) is behind the last frame sent: the order starts over.
    std::function<void(StampNs last_sent, StampNs clock_now)> clock_jumped_back;
  };
  using Lookup = std::function<PoseLookup(const Frame&, StampNs stamp)>;

  // Queues `frame` (stamped `stamp`, arrived at `arrival` seconds of the steady clock); frames
  // beyond the capacity are dropped, oldest first, through handlers.dropped.
  void Push(Frame frame, StampNs stamp, double arrival, const Handlers& handlers) {
    pending_.push_back({std::move(frame), stamp, arrival});
    while (pending_.size() > capacity_) {
      const Pending oldest = std::move(pending_.front());
      pending_.pop_front();
      if (handlers.dropped) handlers.dropped(oldest.frame, "waiting queue full");
    }
  }

  // Looks up every waiting frame's pose, oldest first: sends those found (or reports them out
  // of order), drops those that can never be found or have waited wait_timeout seconds by
  // `now` (steady clock). `clock_now` is the clock the stamps come from (ROS time).
  void Process(double now, StampNs clock_now, const Lookup& lookup, const Handlers& handlers) {
    for (auto it = pending_.begin(); it != pending_.end();) {
      const PoseLookup pose = lookup(it->frame, it->stamp);
      if (pose.status == PoseLookup::Status::kFound) {
        if (last_sent_ != 0 && it->stamp <= last_sent_ && clock_now < last_sent_) {
          if (handlers.clock_jumped_back) handlers.clock_jumped_back(last_sent_, clock_now);
          last_sent_ = 0;
        }
        if (last_sent_ != 0 && it->stamp <= last_sent_) {
          if (handlers.out_of_order) handlers.out_of_order(it->frame);
        } else {
          if (handlers.send) handlers.send(it->frame, pose.T_world_cam);
          last_sent_ = it->stamp;
        }
        it = pending_.erase(it);
        continue;
      }
      if (pose.status == PoseLookup::Status::kNever || now - it->arrival >= wait_timeout_) {
        if (handlers.dropped) handlers.dropped(it->frame, pose.why);
        it = pending_.erase(it);
        continue;
      }
      ++it;
    }
  }

  size_t size() const { return pending_.size(); }
  bool empty() const { return pending_.empty(); }

 private:
  struct Pending {
    Frame frame;
    StampNs stamp;
    double arrival;
  };
  size_t capacity_;
  double wait_timeout_;
  std::deque<Pending> pending_;
  StampNs last_sent_ = 0;  // 0: nothing sent yet (or since the clock went back)
};

// The frames dropped without a pose, named in warnings of their own: one warning per period at
// most, naming the frames dropped since the last one (the first of them, then "...") and the
// last reason among them.
class DroppedFramesReport {
 public:
  explicit DroppedFramesReport(double period_seconds, size_t max_names_text = 300)
      : period_(period_seconds), max_names_text_(max_names_text) {}

  void Add(const std::string& name, const std::string& why) {
    if (names_.size() < max_names_text_) {
      names_ += " " + name;
    } else if (names_.compare(names_.size() - 4, 4, " ...") != 0) {
      names_ += " ...";
    }
    if (!why.empty()) why_ = why;
  }
  bool empty() const { return names_.empty(); }

  // When a warning is due at `now` (seconds of a steady clock) and there is something to say:
  // true, with the names (" a@1.0 b@2.0 ...") and the last reason; then starts over.
  bool Due(double now, std::string* names, std::string* why) {
    if (names_.empty() || (warned_ && now - last_warned_ < period_)) return false;
    *names = std::move(names_);
    *why = std::move(why_);
    names_.clear();
    why_.clear();
    warned_ = true;
    last_warned_ = now;
    return true;
  }

 private:
  double period_;
  size_t max_names_text_;
  std::string names_, why_;
  bool warned_ = false;
  double last_warned_ = 0;
};

}  // namespace adaptive_mvs
