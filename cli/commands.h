// every `mcil` subcommand: int cmd_<name>(int argc, char** argv), argv[0] being the first flag.
// each is defined in the folder of the part it belongs to and listed in cli/main.cc.
#pragma once

namespace mcil {
int cmd_config(int argc, char** argv);  // cli/: print the resolved config
}  // namespace mcil
