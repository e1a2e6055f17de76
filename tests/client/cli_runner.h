// Runs a shell command line (the drumsim binary, as a user would) for the
// client tests: stdout and stderr captured apart, the exit code returned.
#ifndef DRUM_TESTS_CLIENT_CLI_RUNNER_H_
#define DRUM_TESTS_CLIENT_CLI_RUNNER_H_

#include <sys/wait.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

namespace drum::cli_test {

// Runs `command 2>err_file`; stdout into *out, stderr into *err. Returns the exit
// code, or -1 if the command could not be started or did not exit normally.
inline int RunCapturing(const std::string& command, const std::string& err_file, std::string* out,
                        std::string* err) {
  FILE* p = popen((command + " 2>" + err_file).c_str(), "r");
  if (p == nullptr) return -1;
  out->clear();
  char buf[4096];
  while (fgets(buf, sizeof buf, p) != nullptr) *out += buf;
  const int status = pclose(p);
  std::ifstream e(err_file);
  std::stringstream ss;
  ss << e.rdbuf();
  *err = ss.str();
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace drum::cli_test

#endif  // DRUM_TESTS_CLIENT_CLI_RUNNER_H_
