// The value parsers behind every config table, YAML file, flag and ROS parameter.
#include "adaptive_mvs/common/text_values.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "error_of.h"

namespace adaptive_mvs {
namespace {

using test::ErrorOf;

TEST(TextValuesTest, TrimsSpacesAndTabsOnly) {
  EXPECT_EQ(TrimSpaces("  a b\t"), "a b");
  EXPECT_EQ(TrimSpaces(" \t "), "");
  EXPECT_EQ(TrimSpaces(""), "");
  EXPECT_EQ(TrimSpaces("x\n"), "x\n");  // a newline is content
}

TEST(TextValuesTest, NumbersAreWholeAndFinite) {
  EXPECT_DOUBLE_EQ(ParseDoubleValue(" 1.5e-3 ", "lr"), 1.5e-3);
  EXPECT_DOUBLE_EQ(ParseDoubleValue("-2", "x"), -2.0);
  for (const char* bad : {"", "abc", "1.5x", "1 2", "nan", "inf", "-inf", "1e999", "1e-400"}) {
    const std::string e = ErrorOf([&] { ParseDoubleValue(bad, "lr"); });
    EXPECT_NE(e.find("lr"), std::string::npos) << bad << ": " << e;
    EXPECT_NE(e.find("expected a number"), std::string::npos) << bad << ": " << e;
  }
  EXPECT_EQ(ParseIntValue("42", "n"), 42);
  EXPECT_EQ(ParseIntValue("1e3", "n"), 1000);  // a whole number written as a float
  EXPECT_EQ(ParseIntValue("-7", "n"), -7);
  for (const char* bad : {"2.5", "1e16", "-1e300"}) {
    EXPECT_NE(ErrorOf([&] { ParseIntValue(bad, "n"); }).find("whole number"), std::string::npos)
        << bad;
  }
}

TEST(TextValuesTest, BoolsInTheirYamlSpellings) {
  for (const char* t : {"true", "True", "1", "yes", "on", " on "}) {
    EXPECT_TRUE(ParseBoolValue(t, "b")) << t;
  }
  for (const char* f : {"false", "False", "0", "no", "off"}) EXPECT_FALSE(ParseBoolValue(f, "b"));
  for (const char* bad : {"TRUE", "y", "2", ""}) {
    EXPECT_NE(ErrorOf([&] { ParseBoolValue(bad, "guard"); }).find("expected true or false"),
              std::string::npos)
        << bad;
  }
}

TEST(TextValuesTest, ListsWithOrWithoutBrackets) {
  EXPECT_EQ(ParseDoubleListValue("[0.05, 0.1]", "t"), (std::vector<double>{0.05, 0.1}));
  EXPECT_EQ(ParseDoubleListValue("1,2,,3", "t"), (std::vector<double>{1, 2, 3}));
  EXPECT_TRUE(ParseDoubleListValue("[]", "t").empty());
  EXPECT_NE(ErrorOf([] { ParseDoubleListValue("[1, x]", "thresholds"); }).find("thresholds"),
            std::string::npos);
}

TEST(TextValuesTest, FormattedDoublesReadBackExactly) {
  for (double v : {0.1, 1.0 / 3.0, 1e-7, 123456789.125, -2.5, 0.0,
                   std::numeric_limits<double>::denorm_min(), std::numeric_limits<double>::max()}) {
    const std::string t = FormatDoubleValue(v);
    EXPECT_EQ(ParseDoubleValue(t, "v"), v) << t;
  }
  EXPECT_EQ(FormatDoubleValue(0.1), "0.1");  // the shortest text, not 0.1000000000000000055
  EXPECT_EQ(FormatDoubleValue(1e-5), "1e-05");
}

}  // namespace
}  // namespace adaptive_mvs
