// surfalign-engine: the native command line over the engine library, for PQR and XYZR
// input (radii and charges from the file, so no chemistry toolkit is needed). It mirrors
// the subcommands of the Python `surfalign` and writes the same JSON records. One file
// per subcommand (surface.cpp, points.cpp, align.cpp) plus what they share
// (command.hpp); this file only dispatches.
#include "command.hpp"

#include <iostream>
#include <map>
#include <string>
#include <vector>

namespace {

using namespace surfalign::cli;

const char* const kUsageText =
    "usage: surfalign-engine [--version] [--help] COMMAND [ARGS]\n"
    "\n"
    "Native surfalign engine for PQR and XYZR files (radii taken from the file).\n"
    "Same subcommands and JSON records as the Python command `surfalign`.\n"
    "\n"
    "commands:\n"
    "  surface   solvent-excluded surface mesh: area, volume, manifold check, PLY\n"
    "  points    uniform points on the surface (Baum & Hege 2006, section 2.1)\n"
    "  align     align probe molecules onto a reference by their surface points\n"
    "\n"
    "`surfalign-engine COMMAND --help` shows the options of one command.\n";


int run(int argc, char** argv) {
  const std::vector<std::string> all(argv + 1, argv + argc);
  if (all.empty()) {
    std::cerr << kUsageText;
    return kUsage;
  }
  const std::string& command = all[0];
  const std::vector<std::string> rest(all.begin() + 1, all.end());
  if (command == "--version" || command == "-V") {
    std::cout << kProgram << " " << SURFALIGN_VERSION << "\n";
    return kOk;
  }
  if (command == "--help" || command == "-h" || command == "help") {
    std::cout << kUsageText;
    return kOk;
  }
  using Command = int (*)(const std::vector<std::string>&);
  static const std::map<std::string, Command> commands = {
      {"surface", cmd_surface},
      {"points", cmd_points},
      {"align", cmd_align},
  };
  auto it = commands.find(command);
  if (it == commands.end()) {
    std::cerr << kProgram << ": unknown command '" << command << "'\n\n" << kUsageText;
    return kUsage;
  }
  try {
    return it->second(rest);
  } catch (const UsageError& e) {
    std::cerr << kProgram << " " << command << ": " << e.what() << "\n";
    return kUsage;
  }
}
}  // namespace

int main(int argc, char** argv) {
  // Nothing may escape as a crash: an unexpected failure is still one line and a status.
  surfalign::cli::install_output_cleanup();
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << kProgram << ": " << e.what() << "\n";
  } catch (...) {
    std::cerr << kProgram << ": unknown error\n";
  }
  return kUsage;
}
