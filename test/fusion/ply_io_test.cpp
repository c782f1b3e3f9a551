#include "adaptive_mvs/fusion/ply_io.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "adaptive_mvs/common/error.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {
namespace fs = std::filesystem;

class PlyIoTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test::TestScratchDir("ply"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Write(const std::string& name, const std::string& content) {
    const std::string p = (dir_ / name).string();
    std::ofstream(p, std::ios::binary) << content;
    return p;
  }
  // The message of the InputError ReadPly throws (fails the test when there is none).
  std::string ErrorOf(const std::string& path) {
    try {
      ReadPly(path);
    } catch (const InputError& e) {
      EXPECT_EQ(e.source(), path);
      return e.what();
    }
    ADD_FAILURE() << "no InputError for " << path;
    return "";
  }
  fs::path dir_;
};

TEST_F(PlyIoTest, BinaryRoundTripKeepsEveryAttribute) {
  PointCloud c;
  for (int i = 0; i < 1000; ++i) {
    c.points.emplace_back(i * 0.5f, -i * 0.25f, 1e-3f * i);
    c.colors.push_back({static_cast<uint8_t>(i % 256), 7, 255});
    c.confidence.push_back(i / 1000.f);
    c.num_views.push_back(i % 11);
  }
  const std::string p = (dir_ / "a.ply").string();
  WritePly(p, c);
  const PointCloud r = ReadPly(p);
  ASSERT_EQ(r.size(), c.size());
  EXPECT_EQ(r.points, c.points);
  EXPECT_EQ(r.colors, c.colors);
  EXPECT_EQ(r.confidence, c.confidence);
  EXPECT_EQ(r.num_views, c.num_views);
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos);
  }
  // Header as documented.
  std::ifstream in(p, std::ios::binary);
  std::string header((std::istreambuf_iterator<char>(in)), {});
  header = header.substr(0, header.find("end_header"));
  EXPECT_NE(header.find("format binary_little_endian 1.0"), std::string::npos);
  EXPECT_NE(header.find("property uchar red"), std::string::npos);
  EXPECT_NE(header.find("property float confidence"), std::string::npos);
  EXPECT_NE(header.find("property int num_views"), std::string::npos);
}

TEST_F(PlyIoTest, ReadsAsciiWithDoublesFacesAndExtraProperties) {
  const std::string p = Write("m.ply",
                              "ply\r\nformat ascii 1.0\ncomment hi\n"
                              "element vertex 3\nproperty double x\nproperty double y\n"
                              "property double z\nproperty float nx\nproperty uchar red\n"
                              "property uchar green\nproperty uchar blue\n"
                              "element face 1\nproperty list uchar int vertex_indices\n"
                              "end_header\n"
                              "0 0 0 1 10 20 30\n1 0 0 1 40 50 60\n0 1 0.5 1 70 80 90\n"
                              "3 0 1 2\n");
  const PointCloud c = ReadPly(p);
  ASSERT_EQ(c.size(), 3u);
  EXPECT_FLOAT_EQ(c.points[2].z(), 0.5f);
  ASSERT_TRUE(c.has_colors());
  EXPECT_EQ(c.colors[1], (Rgb8{40, 50, 60}));
  EXPECT_FALSE(c.has_confidence());
}

TEST_F(PlyIoTest, ReadsBigEndianAfterAFaceElement) {
  std::string body;
  auto be32 = [&](const void* v) {
    char b[4];
    std::memcpy(b, v, 4);
    std::reverse(b, b + 4);
    body.append(b, 4);
  };
  // A face element first (lists must be skipped), then two float vertices.
  body.push_back(2);
  const int32_t i0 = 0, i1 = 1;
  be32(&i0);
  be32(&i1);
  for (float v : {1.f, 2.f, 3.f, -4.f, 5.5f, 6.f}) be32(&v);
  const std::string p = Write("be.ply",
                              "ply\nformat binary_big_endian 1.0\n"
                              "element face 1\nproperty list uchar int vertex_indices\n"
                              "element vertex 2\nproperty float x\nproperty float y\n"
                              "property float z\nend_header\n" +
                                  body);
  const PointCloud c = ReadPly(p);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.points[1], Eigen::Vector3f(-4.f, 5.5f, 6.f));
}

TEST_F(PlyIoTest, MalformedFilesGiveClearErrors) {
  EXPECT_NE(ErrorOf((dir_ / "none.ply").string()).find("cannot open"), std::string::npos);
  EXPECT_NE(ErrorOf(Write("magic.ply", "plx\nformat ascii 1.0\nend_header\n")).find("'ply'"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf(Write("noend.ply", "ply\nformat ascii 1.0\nelement vertex 1\n")).find("end_header"),
      std::string::npos);
  EXPECT_NE(ErrorOf(Write("fmt.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n"))
                .find("unknown format"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Write("type.ply",
                          "ply\nformat ascii 1.0\nelement vertex 1\n"
                          "property float128 x\nend_header\n"))
                .find("unknown property type"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Write("noxyz.ply",
                          "ply\nformat ascii 1.0\nelement vertex 1\n"
                          "property float x\nproperty float y\nend_header\n1 2\n"))
                .find("no x, y and z"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Write("novertex.ply",
                          "ply\nformat ascii 1.0\nelement face 0\n"
                          "end_header\n"))
                .find("no 'vertex' element"),
            std::string::npos);
  const std::string xyz =
      "element vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n";
  EXPECT_NE(ErrorOf(Write("short.ply",
                          "ply\nformat binary_little_endian 1.0\n" + xyz + std::string(20, '\0')))
                .find("truncated binary body"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Write("ascii_short.ply", "ply\nformat ascii 1.0\n" + xyz + "1 2 3\n4 5\n"))
                .find("truncated ASCII body"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf(Write("ascii_nan.ply", "ply\nformat ascii 1.0\n" + xyz + "1 2 3\n4 five 6\n7 8 9\n"))
          .find("non-numeric token 'five'"),
      std::string::npos);
  // Values a float or a count cannot hold (found by fuzz_ply: converting them was undefined).
  const std::string views =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\nproperty double y\n"
      "property double z\nproperty float views\nend_header\n";
  EXPECT_NE(ErrorOf(Write("views.ply", views + "1 2 3 -1e37\n")).find("vertex 0: num_views"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Write("huge.ply", views + "1 1e300 3 2\n")).find("beyond the float range"),
            std::string::npos);
}

TEST_F(PlyIoTest, InconsistentCloudIsNotWritten) {
  PointCloud c;
  c.points.resize(3, Eigen::Vector3f::Zero());
  c.confidence.resize(2);
  EXPECT_THROW(WritePly((dir_ / "bad.ply").string(), c), InputError);
  EXPECT_FALSE(fs::exists(dir_ / "bad.ply"));
}

TEST(PointCloudTest, AppendFillsMissingAttributesAndThinningKeepsSpacing) {
  PointCloud a, b;
  a.points = {Eigen::Vector3f(0, 0, 0)};
  a.colors = {Rgb8{1, 2, 3}};
  b.points = {Eigen::Vector3f(1, 0, 0), Eigen::Vector3f(2, 0, 0)};
  b.confidence = {0.5f, 0.25f};
  a.Append(b);
  ASSERT_EQ(a.size(), 3u);
  EXPECT_EQ(a.colors.size(), 3u);
  EXPECT_EQ(a.confidence, (std::vector<float>{1.f, 0.5f, 0.25f}));
  EXPECT_NO_THROW(a.CheckConsistent());

  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 100; ++i) pts.emplace_back(0.01f * i, 0, 0);  // spacing 0.01
  const auto kept = ThinToMinSpacing(pts, 0.025);
  ASSERT_EQ(kept.size(), 34u);  // 0, 3, 6, ... 99
  for (size_t i = 1; i < kept.size(); ++i) EXPECT_EQ(kept[i] - kept[i - 1], 3u);
  EXPECT_EQ(ThinToMinSpacing(pts, 0).size(), 100u);
}

}  // namespace
}  // namespace adaptive_mvs
