// Subcommands of the `amvs` program. Each subcommand lives in its own *_command.cpp and
// registers itself with a file-scope `CommandRegistration`, so main() needs no list of them
// (and the ROS-only subcommands simply are not linked into a core-only build).
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace CLI {
class App;
}

namespace adaptive_mvs::tools {

using CommandAdder = std::function<void(CLI::App& parent)>;

struct CommandRegistration {
  // `order` sorts the subcommands in --help.
  CommandRegistration(int order, CommandAdder adder);
};

// All registered subcommands, sorted by order.
std::vector<CommandAdder> RegisteredCommands();

}  // namespace adaptive_mvs::tools
