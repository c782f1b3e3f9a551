#include "adaptive_mvs/data/pfm.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <string>

#include "adaptive_mvs/common/error.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class PfmTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = adaptive_mvs::test::MakeScratchDir("amvs_pfm_test"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return dir_ + "/" + name; }
  void WriteRaw(const std::string& name, const std::string& bytes) const {
    std::ofstream(Path(name), std::ios::binary) << bytes;
  }
  // Expects ReadPfm to throw an InputError whose message names the file and contains `what`.
  void ExpectError(const std::string& name, const std::string& what) const {
    try {
      ReadPfm(Path(name));
      FAIL() << "no error for " << name;
    } catch (const InputError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(Path(name)), std::string::npos) << msg;
      EXPECT_NE(msg.find(what), std::string::npos) << msg;
    }
  }
  std::string dir_;
};

cv::Mat Ramp(int rows, int cols, int channels) {
  cv::Mat m(rows, cols, CV_32FC(channels));
  float* p = m.ptr<float>();
  for (size_t i = 0; i < m.total() * channels; ++i) p[i] = 0.25f * i - 3.5f;
  return m;
}

float MaxAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  return static_cast<float>(cv::norm(a, b, cv::NORM_INF));
}

TEST_F(PfmTest, RoundTripBothEndiannessesAndChannelCounts) {
  for (int channels : {1, 3}) {
    for (bool little : {true, false}) {
      const cv::Mat image = Ramp(5, 7, channels);
      const std::string path =
          Path("c" + std::to_string(channels) + (little ? "le" : "be") + ".pfm");
      WritePfm(path, image, little);
      std::ifstream in(path, std::ios::binary);
      std::string magic, w, h, scale;
      in >> magic >> w >> h >> scale;
      EXPECT_EQ(magic, channels == 1 ? "Pf" : "PF");
      EXPECT_EQ(w, "7");
      EXPECT_EQ(h, "5");
      EXPECT_EQ(scale[0] == '-', little);
      const cv::Mat back = ReadPfm(path);
      ASSERT_EQ(back.type(), image.type());
      ASSERT_EQ(back.size(), image.size());
      EXPECT_EQ(MaxAbsDiff(back, image), 0.f);
    }
  }
}

// A file written by hand: big-endian, 2x2, rows bottom-up.
TEST_F(PfmTest, HandWrittenFileIsBottomUpAndBigEndian) {
  auto be = [](float f) {
    uint32_t u;
    std::memcpy(&u, &f, 4);
    std::string s(4, '\0');
    for (int i = 0; i < 4; ++i) s[i] = static_cast<char>((u >> (24 - 8 * i)) & 0xff);
    return s;
  };
  // Stored first row = bottom image row (values 1, 2); second stored row = top (3, 4).
  WriteRaw("hand.pfm", "Pf\n2 2\n1.0\n" + be(1) + be(2) + be(3) + be(4));
  const cv::Mat m = ReadPfm(Path("hand.pfm"));
  ASSERT_EQ(m.type(), CV_32FC1);
  EXPECT_EQ(m.at<float>(0, 0), 3.f);
  EXPECT_EQ(m.at<float>(0, 1), 4.f);
  EXPECT_EQ(m.at<float>(1, 0), 1.f);
  EXPECT_EQ(m.at<float>(1, 1), 2.f);
}

TEST_F(PfmTest, MissingFile) { ExpectError("nope.pfm", "cannot open"); }

TEST_F(PfmTest, WrongMagic) {
  WriteRaw("magic.pfm", "P6\n2 2\n255\n");
  ExpectError("magic.pfm", "not a PFM file");
}

TEST_F(PfmTest, MalformedHeader) {
  WriteRaw("header.pfm", "Pf\ntwo 2\n-1.0\n");
  ExpectError("header.pfm", "malformed PFM header");
  WriteRaw("zero_scale.pfm", "Pf\n2 2\n0\n");
  ExpectError("zero_scale.pfm", "scale");
  WriteRaw("size.pfm", "Pf\n0 2\n-1.0\n");
  ExpectError("size.pfm", "implausible PFM size");
}

TEST_F(PfmTest, TruncatedHeaderAndData) {
  WriteRaw("short_header.pfm", "Pf\n2 2\n");
  ExpectError("short_header.pfm", "truncated PFM header");
  WriteRaw("short_data.pfm", "Pf\n2 2\n-1.0\n" + std::string(12, '\0'));
  ExpectError("short_data.pfm", "truncated PFM data");
  // A header claiming a huge image must fail on the size check, not on allocation.
  WriteRaw("huge.pfm", "PF\n60000 60000\n-1.0\n" + std::string(64, '\0'));
  ExpectError("huge.pfm", "truncated PFM data");
}

TEST_F(PfmTest, WriteRejectsOtherTypes) {
  EXPECT_THROW(WritePfm(Path("u8.pfm"), cv::Mat(2, 2, CV_8UC1, cv::Scalar(1))), InputError);
  EXPECT_THROW(WritePfm(Path("no_dir/x.pfm"), Ramp(2, 2, 1)), InputError);
}

}  // namespace
}  // namespace adaptive_mvs
