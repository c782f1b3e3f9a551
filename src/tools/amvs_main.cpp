// amvs: the command-line tools of adaptive_mvs.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <csignal>
#include <exception>
#include <iostream>

#include "adaptive_mvs/common/error.h"
#include "commands.h"

namespace adaptive_mvs::tools {
namespace {
std::vector<std::pair<int, CommandAdder>>& Registry() {
  static std::vector<std::pair<int, CommandAdder>> registry;
  return registry;
}
}  // namespace

CommandRegistration::CommandRegistration(int order, CommandAdder adder) {
  Registry().emplace_back(order, std::move(adder));
}

std::vector<CommandAdder> RegisteredCommands() {
  auto entries = Registry();
  std::stable_sort(entries.begin(), entries.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<CommandAdder> adders;
  for (auto& e : entries) adders.push_back(e.second);
  return adders;
}

}  // namespace adaptive_mvs::tools

int main(int argc, char** argv) {
  CLI::App app{
      "adaptive_mvs command-line tools for the self-adapting multi-view-stereo network. "
      "Run `amvs <subcommand> --help` for what each one reads and writes."};
  app.require_subcommand(1);
  // Over a file-size limit (ulimit -f) a write fails with EFBIG instead of killing the program:
  // the writers then report it like a full disk and remove their temporary files (rc 2).
  std::signal(SIGXFSZ, SIG_IGN);
  app.set_version_flag("--version", "adaptive_mvs 0.1.0");
  for (const auto& add : adaptive_mvs::tools::RegisteredCommands()) add(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const adaptive_mvs::InputError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
