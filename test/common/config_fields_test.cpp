// The field tables that drive every config's YAML, flags and ROS parameters.
#include "adaptive_mvs/common/config_fields.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "error_of.h"
#include "test_support.h"

namespace adaptive_mvs {
namespace {

struct Inner {
  double rate = 0.5;
  std::string mode = "a";
};

struct Outer {
  bool on = false;
  int count = 3;
  uint64_t seed = 7;
  std::vector<double> levels = {1, 2};
  Inner inner;
};

std::vector<ConfigField<Outer>> Fields() {
  std::vector<ConfigField<Outer>> f;
  f.push_back(MakeConfigField("on", "switch", &Outer::on));
  f.push_back(MakeConfigField("count", "how many", &Outer::count));
  f.push_back(MakeConfigField("seed", "random seed", &Outer::seed));
  f.push_back(MakeConfigField("levels", "a list", &Outer::levels));
  std::vector<ConfigField<Inner>> inner;
  inner.push_back(MakeConfigField("rate", "inner rate", &Inner::rate));
  inner.push_back(MakeConfigField("mode", "inner mode", &Inner::mode));
  AppendNestedConfigFields(inner, &Outer::inner, &f);
  return f;
}

using test::ErrorOf;

TEST(ConfigFieldsTest, SetAndGetRoundTripEveryType) {
  const auto fields = Fields();
  Outer c;
  ApplyConfigValues({{"on", "true"},
                     {"count", "12"},
                     {"seed", "99"},
                     {"levels", "[0.5, 4]"},
                     {"rate", "0.25"},
                     {"mode", "  b  "}},
                    fields, "test.yaml", &c);
  EXPECT_TRUE(c.on);
  EXPECT_EQ(c.count, 12);
  EXPECT_EQ(c.seed, 99u);
  EXPECT_EQ(c.levels, (std::vector<double>{0.5, 4}));
  EXPECT_DOUBLE_EQ(c.inner.rate, 0.25);
  EXPECT_EQ(c.inner.mode, "b");
  EXPECT_EQ(FindConfigField(fields, "levels")->get(c), "[0.5, 4]");
  EXPECT_EQ(FindConfigField(fields, "rate")->get(c), "0.25");
  EXPECT_EQ(FindConfigField(fields, "nope"), nullptr);
  // What ConfigToYamlText writes reads back into the same values.
  const std::string yaml = ConfigToYamlText(fields, c);
  EXPECT_NE(yaml.find("count: 12  # how many"), std::string::npos) << yaml;
  const std::filesystem::path dir = test::MakeScratchDir("amvs_config_fields");
  const std::filesystem::path file = dir / "c.yaml";
  std::ofstream(file) << yaml;
  Outer back;
  ApplyConfigValues(ReadYamlKeyValues(file.string()), fields, file.string(), &back);
  EXPECT_EQ(ConfigToYamlText(fields, back), yaml);
  std::filesystem::remove_all(dir);
}

TEST(ConfigFieldsTest, BadValuesAndKeysAreNamed) {
  const auto fields = Fields();
  Outer c;
  std::string e = ErrorOf([&] { ApplyConfigValues({{"count", "1.5"}}, fields, "f.yaml", &c); });
  EXPECT_NE(e.find("f.yaml"), std::string::npos) << e;
  EXPECT_NE(e.find("count"), std::string::npos) << e;
  e = ErrorOf([&] { ApplyConfigValues({{"count", "3000000000"}}, fields, "f.yaml", &c); });
  EXPECT_NE(e.find("out of range"), std::string::npos) << e;
  e = ErrorOf([&] { ApplyConfigValues({{"seed", "-1"}}, fields, "f.yaml", &c); });
  EXPECT_NE(e.find("must not be negative"), std::string::npos) << e;
  e = ErrorOf([&] { ApplyConfigValues({{"cuont", "1"}}, fields, "f.yaml", &c); });
  EXPECT_NE(e.find("unknown key 'cuont'"), std::string::npos) << e;
  EXPECT_NE(e.find(" count"), std::string::npos) << e;  // the valid keys are listed
  EXPECT_EQ(c.count, 3);                                // nothing half-applied from a bad value
}

TEST(ConfigFieldsTest, TheNamerNamesMembersByTheirFields) {
  const auto fields = Fields();
  Outer c;
  ConfigFieldNamer name(fields, c);
  EXPECT_EQ(name(c.count), "count");
  EXPECT_EQ(name(c.inner.rate), "rate");
  // Names added first win: a tool's own flag name over the table's.
  ConfigFieldNamer flags;
  flags.AddName(c.count, "--count").Add(fields, c);
  EXPECT_EQ(flags(c.count), "--count");
  EXPECT_EQ(flags(c.seed), "seed");
  int stray = 0;
  EXPECT_THROW(name(stray), std::logic_error);
  EXPECT_EQ(ConfigFieldNames(fields),
            (std::vector<std::string>{"on", "count", "seed", "levels", "rate", "mode"}));
  EXPECT_NE(ErrorOf([] { RequireField(false, "lr", "must be > 0"); }).find("lr"),
            std::string::npos);
  EXPECT_NO_THROW(RequireField(true, "lr", "must be > 0"));
}

}  // namespace
}  // namespace adaptive_mvs
