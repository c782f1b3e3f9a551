// The node's input rules without ROS: nearest pose within a tolerance, frames waiting for their
// pose, out-of-order frames, time jumping back.
#include "adaptive_mvs/pipeline/pose_matching.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace adaptive_mvs {
namespace {

constexpr StampNs kSecond = 1000000000;

Eigen::Isometry3d At(double x) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation().x() = x;
  return T;
}

TEST(PoseHistoryTest, NearestWithinTheToleranceAndWhenItCanNeverCome) {
  PoseHistory h(/*tolerance_seconds=*/0.05);
  PoseLookup p = h.Nearest(10 * kSecond, "/pose");
  EXPECT_EQ(p.status, PoseLookup::Status::kNotYet);
  EXPECT_EQ(p.why, "no message on /pose yet");

  h.Add(10 * kSecond, At(1));
  h.Add(10 * kSecond + kSecond / 10, At(2));             // 10.1 s
  p = h.Nearest(10 * kSecond + kSecond / 100, "/pose");  // 10.01 s: 0.01 s from the first
  ASSERT_EQ(p.status, PoseLookup::Status::kFound);
  EXPECT_DOUBLE_EQ(p.T_world_cam.translation().x(), 1);
  p = h.Nearest(10 * kSecond + 8 * kSecond / 100, "/pose");  // 10.08 s: nearer the second
  ASSERT_EQ(p.status, PoseLookup::Status::kFound);
  EXPECT_DOUBLE_EQ(p.T_world_cam.translation().x(), 2);

  // 10.05 s is exactly the tolerance away from both poses: accepted.
  EXPECT_EQ(h.Nearest(10 * kSecond + 5 * kSecond / 100, "/pose").status,
            PoseLookup::Status::kFound);
  // 9.9 s: nothing close, and the poses are already past it: it can never be found.
  p = h.Nearest(9 * kSecond + 9 * kSecond / 10, "/pose");
  EXPECT_EQ(p.status, PoseLookup::Status::kNever);
  EXPECT_NE(p.why.find("nearest pose on /pose is 0.1 s away (~pose_tolerance 0.05 s)"),
            std::string::npos)
      << p.why;
  // 10.3 s: nothing close yet, but a later pose may still come.
  EXPECT_EQ(h.Nearest(10 * kSecond + 3 * kSecond / 10, "/pose").status,
            PoseLookup::Status::kNotYet);
}

TEST(PoseHistoryTest, TimeJumpingBackStartsOverAndTheHistoryIsBounded) {
  PoseHistory h(0.01, /*capacity=*/3);
  for (int i = 0; i < 5; ++i) h.Add((100 + i) * kSecond, At(i));
  EXPECT_EQ(h.size(), 3u);
  EXPECT_EQ(h.Nearest(100 * kSecond, "/p").status, PoseLookup::Status::kNever);  // forgotten
  EXPECT_EQ(h.Nearest(104 * kSecond, "/p").status, PoseLookup::Status::kFound);
  h.Add(5 * kSecond, At(-1));  // a bag restarted
  EXPECT_EQ(h.size(), 1u);
  const PoseLookup p = h.Nearest(5 * kSecond, "/p");
  ASSERT_EQ(p.status, PoseLookup::Status::kFound);
  EXPECT_DOUBLE_EQ(p.T_world_cam.translation().x(), -1);
}

// What the queue did, as text, in order.
struct Recorder {
  std::vector<std::string> events;
  PoseWaitQueue<std::string>::Handlers Handlers() {
    PoseWaitQueue<std::string>::Handlers h;
    h.send = [this](const std::string& f, const Eigen::Isometry3d& T) {
      events.push_back("send " + f + " x=" + std::to_string(static_cast<int>(T.translation().x())));
    };
    h.out_of_order = [this](const std::string& f) { events.push_back("out-of-order " + f); };
    h.dropped = [this](const std::string& f, const std::string& why) {
      events.push_back("drop " + f + " (" + why + ")");
    };
    h.clock_jumped_back = [this](StampNs last, StampNs now) {
      events.push_back("clock back " + std::to_string(last / kSecond) + " -> " +
                       std::to_string(now / kSecond));
    };
    return h;
  }
};

TEST(PoseWaitQueueTest, FramesWaitForTheirPoseAndAreSentInStampOrder) {
  PoseHistory poses(0.01);
  PoseWaitQueue<std::string> q(/*capacity=*/10, /*wait_timeout_seconds=*/1.0);
  Recorder r;
  auto lookup = [&](const std::string&, StampNs stamp) { return poses.Nearest(stamp, "/p"); };
  q.Push("a", 1 * kSecond, /*arrival=*/0.0, r.Handlers());
  q.Push("b", 2 * kSecond, 0.1, r.Handlers());
  q.Process(0.2, 2 * kSecond, lookup, r.Handlers());
  EXPECT_TRUE(r.events.empty());  // no pose yet: both wait
  EXPECT_EQ(q.size(), 2u);

  poses.Add(2 * kSecond, At(2));  // b's pose first: a's (older) can never come now
  q.Process(0.3, 2 * kSecond, lookup, r.Handlers());
  ASSERT_EQ(r.events.size(), 2u);
  EXPECT_EQ(r.events[0].rfind("drop a (nearest pose on /p is 1 s away", 0), 0u) << r.events[0];
  EXPECT_EQ(r.events[1], "send b x=2");
  EXPECT_TRUE(q.empty());

  // A frame whose pose arrives late, after a newer frame was sent: out of order.
  poses.Add(3 * kSecond, At(3));
  q.Push("d", 3 * kSecond, 0.4, r.Handlers());
  q.Process(0.4, 3 * kSecond, lookup, r.Handlers());
  q.Push("c", 2 * kSecond, 0.5, r.Handlers());  // stamped before d, which was sent
  q.Process(0.5, 3 * kSecond, lookup, r.Handlers());
  ASSERT_EQ(r.events.size(), 4u);
  EXPECT_EQ(r.events[2], "send d x=3");
  EXPECT_EQ(r.events[3], "out-of-order c");
}

TEST(PoseWaitQueueTest, FramesThatWaitTooLongOrOverflowTheQueueAreDropped) {
  PoseWaitQueue<std::string> q(/*capacity=*/2, /*wait_timeout_seconds=*/0.5);
  Recorder r;
  auto never_yet = [](const std::string&, StampNs) {
    return PoseLookup::Missing("no transform", false);
  };
  q.Push("a", 1 * kSecond, 0.0, r.Handlers());
  q.Push("b", 2 * kSecond, 0.1, r.Handlers());
  q.Push("c", 3 * kSecond, 0.2, r.Handlers());  // the oldest goes
  ASSERT_EQ(r.events.size(), 1u);
  EXPECT_EQ(r.events[0], "drop a (waiting queue full)");
  q.Process(0.55, 3 * kSecond, never_yet, r.Handlers());  // b has waited 0.45 s: it stays
  EXPECT_EQ(q.size(), 2u);
  q.Process(0.61, 3 * kSecond, never_yet, r.Handlers());  // b 0.51 s: dropped; c 0.41 s: stays
  ASSERT_EQ(r.events.size(), 2u);
  EXPECT_EQ(r.events[1], "drop b (no transform)");
  EXPECT_EQ(q.size(), 1u);
  // A lookup that says "never" drops at once, whatever the wait.
  q.Process(
      0.62, 3 * kSecond,
      [](const std::string&, StampNs) { return PoseLookup::Missing("not a rigid motion", true); },
      r.Handlers());
  ASSERT_EQ(r.events.size(), 3u);
  EXPECT_EQ(r.events[2], "drop c (not a rigid motion)");
}

TEST(PoseWaitQueueTest, AClockThatWentBackStartsTheOrderOver) {
  PoseWaitQueue<std::string> q(10, 1.0);
  Recorder r;
  auto found = [](const std::string&, StampNs stamp) {
    return PoseLookup::Found(At(static_cast<double>(stamp / kSecond)));
  };
  q.Push("late", 50 * kSecond, 0.0, r.Handlers());
  q.Process(0.0, 50 * kSecond, found, r.Handlers());
  // The clock still runs past 50 s: an older frame is out of order.
  q.Push("older", 40 * kSecond, 0.1, r.Handlers());
  q.Process(0.1, 51 * kSecond, found, r.Handlers());
  // The clock went back to 5 s (a bag started again): frames from there on are new.
  q.Push("again", 5 * kSecond, 0.2, r.Handlers());
  q.Process(0.2, 5 * kSecond, found, r.Handlers());
  q.Push("next", 6 * kSecond, 0.3, r.Handlers());
  q.Process(0.3, 6 * kSecond, found, r.Handlers());
  const std::vector<std::string> expected = {"send late x=50", "out-of-order older",
                                             "clock back 50 -> 5", "send again x=5",
                                             "send next x=6"};
  EXPECT_EQ(r.events, expected);
}

// Frames dropped without a pose: one warning per period, naming those dropped since the last.
TEST(DroppedFramesReportTest, OneWarningPerPeriodNamesTheFramesSinceTheLast) {
  DroppedFramesReport report(5.0, /*max_names_text=*/20);
  std::string names, why;
  EXPECT_FALSE(report.Due(0.0, &names, &why)) << "nothing to report";
  report.Add("a@1", "no tf");
  EXPECT_TRUE(report.Due(0.0, &names, &why)) << "the first is reported at once";
  EXPECT_EQ(names, " a@1");
  EXPECT_EQ(why, "no tf");
  EXPECT_TRUE(report.empty());
  report.Add("b@2", "late");
  report.Add("c@3", "");
  EXPECT_FALSE(report.Due(4.9, &names, &why)) << "held back within the period";
  EXPECT_TRUE(report.Due(5.0, &names, &why));
  EXPECT_EQ(names, " b@2 c@3");
  EXPECT_EQ(why, "late") << "the last reason given";
  for (int i = 0; i < 10; ++i) report.Add("frame" + std::to_string(i), "x");
  EXPECT_TRUE(report.Due(20.0, &names, &why));
  EXPECT_EQ(names, " frame0 frame1 frame2 ...");
}

}  // namespace
}  // namespace adaptive_mvs
