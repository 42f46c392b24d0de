// Output files of the native executable: each is written under a temporary name in
// its own directory and renamed onto its name once complete, so a run that fails, is
// killed (SIGINT, SIGTERM, SIGHUP) or hits a file-size limit leaves no truncated or
// empty file behind, and no temporary either.
#pragma once

#include <functional>
#include <string>

namespace surfalign::cli {

// Once, at start-up: on SIGINT, SIGTERM or SIGHUP the temporary being written is
// removed and the program dies of the signal as before; SIGXFSZ is ignored, so a write
// beyond the file-size limit fails (EFBIG) and is reported like any other write error.
void install_output_cleanup();

// Calls write(temporary) and renames the temporary onto path. If write throws or the
// rename fails, the temporary is removed and a std::runtime_error naming path is
// thrown (path itself is left as it was). One such write at a time.
void write_atomically(const std::string& path, const std::function<void(const std::string&)>& write);

}  // namespace surfalign::cli
