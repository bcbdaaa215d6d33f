// The dq binary: git-style subcommands, each defined in its own file in cli/.
#include <string>
#include <vector>

#include "cli/command.h"

int main(int argc, char** argv) {
  std::vector<std::string> args(argv, argv + argc);
  if (!args.empty()) args[0] = "dq";
  return dq::cli::run(args);
}
