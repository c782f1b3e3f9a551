// config/adaptive_mvs.rviz: rviz restores its docks from the Qt state in "QMainWindow State",
// keyed by each dock's object name, which is the panel's or the image display's name. A panel
// or image display renamed without laying the window out again (scripts/rviz_layout.py) would
// fall back to rviz's own placement, the one that left the 3D view a strip at the window's edge.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

namespace {

std::vector<unsigned char> FromHex(const std::string& hex) {
  std::vector<unsigned char> out;
  for (size_t i = 0; i + 1 < hex.size(); i += 2) {
    out.push_back(static_cast<unsigned char>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  }
  return out;
}

// A QString in a QDataStream: its length in bytes (32-bit big-endian), then UTF-16BE.
std::vector<unsigned char> QtString(const std::string& ascii) {
  const uint32_t n = static_cast<uint32_t>(2 * ascii.size());
  std::vector<unsigned char> out = {
      static_cast<unsigned char>(n >> 24), static_cast<unsigned char>(n >> 16),
      static_cast<unsigned char>(n >> 8), static_cast<unsigned char>(n)};
  for (char c : ascii) {
    out.push_back(0);
    out.push_back(static_cast<unsigned char>(c));
  }
  return out;
}

bool Contains(const std::vector<unsigned char>& haystack,
              const std::vector<unsigned char>& needle) {
  return std::search(haystack.begin(), haystack.end(), needle.begin(), needle.end()) !=
         haystack.end();
}

TEST(RvizConfigTest, EveryDockIsInTheSavedWindowLayout) {
  const YAML::Node config =
      YAML::LoadFile(std::string(AMVS_SOURCE_DIR) + "/config/adaptive_mvs.rviz");
  const YAML::Node geometry = config["Window Geometry"];
  ASSERT_TRUE(geometry && geometry["QMainWindow State"]) << "no saved window layout";
  const std::vector<unsigned char> state = FromHex(geometry["QMainWindow State"].as<std::string>());
  ASSERT_GT(state.size(), 16u);
  std::vector<std::string> docks;
  for (const YAML::Node& panel : config["Panels"]) docks.push_back(panel["Name"].as<std::string>());
  for (const YAML::Node& display : config["Visualization Manager"]["Displays"]) {
    if (display["Class"].as<std::string>() == "rviz/Image") {
      docks.push_back(display["Name"].as<std::string>());
    }
  }
  ASSERT_GE(docks.size(), 5u) << "Displays, Views, Time and the depth and confidence images";
  for (const std::string& name : docks) {
    EXPECT_TRUE(Contains(state, QtString(name)))
        << "dock '" << name << "' is not in the saved layout: run scripts/rviz_layout.py";
    EXPECT_TRUE(geometry[name]) << "no collapsed state for dock '" << name << "'";
  }
  // Laid out for a laptop screen and up.
  EXPECT_GE(geometry["Width"].as<int>(), 1366);
  EXPECT_GE(geometry["Height"].as<int>(), 768);
}

}  // namespace
