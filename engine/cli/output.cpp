#include "output.hpp"

#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <system_error>

#include <unistd.h>

namespace surfalign::cli {

namespace {

// The temporary being written, for the signal handler: a fixed buffer, as only
// async-signal-safe calls (unlink, signal, raise) may be made there.
char g_temp[4096];
volatile std::sig_atomic_t g_have_temp = 0;

extern "C" void remove_temp_and_die(int sig) {
  if (g_have_temp) unlink(g_temp);
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

// "dir/name.ply" -> "dir/name.ply.tmp-PID": in the same directory, so the rename is
// atomic, and visible, should a SIGKILL leave it.
std::string temp_name(const std::string& path) {
  return path + ".tmp-" + std::to_string(static_cast<long>(getpid()));
}

}  // namespace

void install_output_cleanup() {
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) std::signal(sig, remove_temp_and_die);
  std::signal(SIGXFSZ, SIG_IGN);
}

void write_atomically(const std::string& path, const std::function<void(const std::string&)>& write) {
  const std::string temp = temp_name(path);
  if (temp.size() >= sizeof g_temp) throw std::runtime_error("cannot write '" + path + "': path too long");
  std::memcpy(g_temp, temp.c_str(), temp.size() + 1);
  g_have_temp = 1;
  auto discard = [&] {
    std::remove(temp.c_str());
    g_have_temp = 0;
  };
  try {
    write(temp);
  } catch (const std::exception& e) {
    discard();
    std::string why = e.what();
    // The writer names the temporary; the user knows the file by its own name.
    for (size_t at; (at = why.find(temp)) != std::string::npos;) why.replace(at, temp.size(), path);
    throw std::runtime_error(why);
  }
  std::error_code ec;
  std::filesystem::rename(temp, path, ec);
  if (ec) {
    discard();
    throw std::runtime_error("cannot write '" + path + "': " + ec.message());
  }
  g_have_temp = 0;
}

}  // namespace surfalign::cli
