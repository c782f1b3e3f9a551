#include "adaptive_mvs/data/mvsnet_io.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "adaptive_mvs/common/error.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

const char* kCam29 =
    "extrinsic\n"
    "0.970263 0.00747983 0.241939 -191.02\n"
    "-0.0147429 0.999493 0.0282234 3.28832\n"
    "-0.241605 -0.030951 0.969881 22.5401\n"
    "0.0 0.0 0.0 1.0\n"
    "\n"
    "intrinsic\n"
    "361.54 0.0 82.9008\n"
    "0.0 360.394 66.3834\n"
    "0.0 0.0 1.0\n"
    "\n"
    "425.0 2.5\n";

class MvsnetIoTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = adaptive_mvs::test::MakeScratchDir("amvs_mvsnet_io_test"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Write(const std::string& name, const std::string& text) const {
    const std::string path = dir_ + "/" + name;
    std::ofstream(path) << text;
    return path;
  }
  static void ExpectError(const std::function<void()>& f, const std::string& path,
                          const std::string& what) {
    try {
      f();
      FAIL() << "no error for " << path;
    } catch (const InputError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(path), std::string::npos) << msg;
      EXPECT_NE(msg.find(what), std::string::npos) << msg;
    }
  }
  std::string dir_;
};

TEST_F(MvsnetIoTest, CamWith29Tokens) {
  const MvsnetCam cam = ReadMvsnetCam(Write("a_cam.txt", kCam29));
  EXPECT_DOUBLE_EQ(cam.T_cam_world(0, 3), -191.02);
  EXPECT_DOUBLE_EQ(cam.T_cam_world(2, 1), -0.030951);
  EXPECT_DOUBLE_EQ(cam.T_cam_world(3, 3), 1.0);
  EXPECT_DOUBLE_EQ(cam.K(0, 0), 361.54);
  EXPECT_DOUBLE_EQ(cam.K(1, 2), 66.3834);
  EXPECT_DOUBLE_EQ(cam.depth_min, 425.0);
  EXPECT_DOUBLE_EQ(cam.depth_interval, 2.5);
  EXPECT_EQ(cam.depth_num, 0);
  EXPECT_EQ(cam.depth_max, 0);
}

TEST_F(MvsnetIoTest, CamWith30And31Tokens) {
  std::string text = kCam29;
  text.replace(text.find("425.0 2.5"), 9, "425.0 2.5 192");
  const MvsnetCam c30 = ReadMvsnetCam(Write("b_cam.txt", text));
  EXPECT_EQ(c30.depth_num, 192);
  EXPECT_EQ(c30.depth_max, 0);
  text.replace(text.find("425.0 2.5 192"), 13, "425.0 2.5 192 905.0");
  const MvsnetCam c31 = ReadMvsnetCam(Write("c_cam.txt", text));
  EXPECT_EQ(c31.depth_num, 192);
  EXPECT_DOUBLE_EQ(c31.depth_max, 905.0);
}

TEST_F(MvsnetIoTest, CamRoundTrip) {
  MvsnetCam cam;
  cam.T_cam_world(0, 3) = 1.25;
  cam.K << 500, 0, 320, 0, 510, 240, 0, 0, 1;
  cam.depth_min = 0.5;
  cam.depth_interval = 0.01;
  cam.depth_num = 128;
  cam.depth_max = 1.77;
  const std::string path = dir_ + "/rt_cam.txt";
  WriteMvsnetCam(path, cam);
  const MvsnetCam back = ReadMvsnetCam(path);
  EXPECT_TRUE(back.T_cam_world.isApprox(cam.T_cam_world));
  EXPECT_TRUE(back.K.isApprox(cam.K));
  EXPECT_DOUBLE_EQ(back.depth_min, 0.5);
  EXPECT_DOUBLE_EQ(back.depth_interval, 0.01);
  EXPECT_EQ(back.depth_num, 128);
  EXPECT_DOUBLE_EQ(back.depth_max, 1.77);
}

TEST_F(MvsnetIoTest, CamErrors) {
  const std::string missing = dir_ + "/missing_cam.txt";
  ExpectError([&] { ReadMvsnetCam(missing); }, missing, "cannot open");
  const std::string empty = Write("empty_cam.txt", "");
  ExpectError([&] { ReadMvsnetCam(empty); }, empty, "empty");
  std::string t = kCam29;
  const std::string no_kw = Write("nokw_cam.txt", t.substr(t.find('\n') + 1));
  ExpectError([&] { ReadMvsnetCam(no_kw); }, no_kw, "'extrinsic'");
  // Truncated: the depth line is missing.
  const std::string trunc = Write("trunc_cam.txt", t.substr(0, t.find("425.0")));
  ExpectError([&] { ReadMvsnetCam(trunc); }, trunc, "truncated");
  // Truncated in the extrinsic block.
  const std::string trunc2 = Write("trunc2_cam.txt", t.substr(0, t.find("0.0 0.0 0.0 1.0")));
  ExpectError([&] { ReadMvsnetCam(trunc2); }, trunc2, "'intrinsic'");
  std::string bad = t;
  bad.replace(bad.find("361.54"), 6, "36x.54");
  const std::string nonnum = Write("nonnum_cam.txt", bad);
  ExpectError([&] { ReadMvsnetCam(nonnum); }, nonnum, "'36x.54'");
  std::string many = t;
  many.replace(many.find("425.0 2.5"), 9, "425.0 2.5 192 905 7");
  const std::string too_many = Write("many_cam.txt", many);
  ExpectError([&] { ReadMvsnetCam(too_many); }, too_many, "27 to 29");
  std::string frac = t;
  frac.replace(frac.find("425.0 2.5"), 9, "425.0 2.5 19.5");
  const std::string fractional = Write("frac_cam.txt", frac);
  ExpectError([&] { ReadMvsnetCam(fractional); }, fractional, "DEPTH_NUM");
  std::string inverted = t;
  inverted.replace(inverted.find("425.0 2.5"), 9, "425.0 2.5 192 300");
  const std::string inv = Write("inverted_cam.txt", inverted);
  ExpectError([&] { ReadMvsnetCam(inv); }, inv, "DEPTH_MAX 300 is not above DEPTH_MIN");
  // A DEPTH_NUM no memory holds is refused with the estimate, also where an int would wrap
  // and beyond any integer (1e40: found by fuzz_mvsnet_cam, the estimate's cast overflowed).
  for (const char* n : {"1000000000", "5000000000", "1e40"}) {
    std::string huge = t;
    huge.replace(huge.find("425.0 2.5"), 9, std::string("425.0 2.5 ") + n);
    const std::string path = Write(std::string("huge_") + n + "_cam.txt", huge);
    ExpectError([&] { ReadMvsnetCam(path); }, path, "would need about");
  }
}

TEST_F(MvsnetIoTest, PairFileParsesAndRoundTrips) {
  const std::string path = Write("pair.txt", "3\n0\n2 1 10.5 2 3.25\n\n1\n1 0 10.5\n2\n0\n");
  const auto pairs = ReadPairFile(path);
  ASSERT_EQ(pairs.size(), 3u);
  EXPECT_EQ(pairs[0].ref, 0);
  ASSERT_EQ(pairs[0].sources.size(), 2u);
  EXPECT_EQ(pairs[0].sources[1].first, 2);
  EXPECT_DOUBLE_EQ(pairs[0].sources[1].second, 3.25);
  EXPECT_EQ(pairs[1].sources.size(), 1u);
  EXPECT_TRUE(pairs[2].sources.empty());
  const std::string out = dir_ + "/pair_out.txt";
  WritePairFile(out, pairs);
  const auto back = ReadPairFile(out);
  ASSERT_EQ(back.size(), 3u);
  EXPECT_EQ(back[0].sources, pairs[0].sources);
}

TEST_F(MvsnetIoTest, PairFileErrors) {
  const std::string missing = dir_ + "/missing_pair.txt";
  ExpectError([&] { ReadPairFile(missing); }, missing, "cannot open");
  const std::string empty = Write("empty_pair.txt", "\n\n");
  ExpectError([&] { ReadPairFile(empty); }, empty, "empty");
  const std::string trunc = Write("trunc_pair.txt", "3\n0\n1 1 1.0\n1\n1 0 1.0\n");
  ExpectError([&] { ReadPairFile(trunc); }, trunc, "announces 3 views");
  const std::string count = Write("count_pair.txt", "1\n0\n3 1 1.0 2 2.0\n");
  ExpectError([&] { ReadPairFile(count); }, count, "line 3: neighbour count 3");
  const std::string bad = Write("bad_pair.txt", "1\n0\n1 x 1.0\n");
  ExpectError([&] { ReadPairFile(bad); }, bad, "'x'");
  const std::string header = Write("header_pair.txt", "two\n0\n0\n0\n0\n");
  ExpectError([&] { ReadPairFile(header); }, header, "line 1");
  // Line numbers count blank lines too.
  const std::string blank = Write("blank_pair.txt", "1\n\n\n0\n1 1.5 2.0\n");
  ExpectError([&] { ReadPairFile(blank); }, blank, "line 5");
  // A reference listed twice would overwrite its own output and skip a view.
  const std::string twice = Write("twice_pair.txt", "2\n0\n1 1 1.0\n0\n1 2 1.0\n");
  ExpectError([&] { ReadPairFile(twice); }, twice, "line 4: view 0 is listed as a reference again");
  // A neighbour line of only a vertical tab (found by fuzz_mvsnet_pair: it read a token that
  // was not there) counts as blank.
  const std::string vtab = Write("vtab_pair.txt", "1\n00\n\v");
  ExpectError([&] { ReadPairFile(vtab); }, vtab, "announces 1 views");
}

}  // namespace
}  // namespace adaptive_mvs
