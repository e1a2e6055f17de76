// drumsim token create: a new bearer token for drumsimd --tokens
// (docs/security.md, "Issuing tokens").
//
// stdout, two lines: (1) the token, `dst_` + 43 base64url characters (32 bytes
// from /dev/urandom), to hand to the user once; (2) the line for the daemon's
// tokens file, `NAME ROLE sha256hex`, which holds only the token's SHA-256.
// The server side (parsing, constant-time lookup) is server/guard/auth.h.
#include <openssl/sha.h>

#include <cctype>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include "client/service_cli.h"

namespace drum::client {

namespace {

constexpr size_t kTokenBytes = 32;

StatusOr<std::string> NewToken() {
  std::ifstream urandom("/dev/urandom", std::ios::binary);
  unsigned char bytes[kTokenBytes];
  if (!urandom.read(reinterpret_cast<char*>(bytes), sizeof(bytes))) {
    return Status::Unavailable("cannot read /dev/urandom");
  }
  static constexpr char kB64Url[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  std::string out = "dst_";
  uint32_t acc = 0;
  int bits = 0;
  for (unsigned char b : bytes) {
    acc = (acc << 8) | b;
    bits += 8;
    while (bits >= 6) {
      bits -= 6;
      out += kB64Url[(acc >> bits) & 0x3f];
    }
  }
  if (bits > 0) out += kB64Url[(acc << (6 - bits)) & 0x3f];
  return out;
}

std::string Sha256Hex(const std::string& data) {
  unsigned char h[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(data.data()), data.size(), h);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (unsigned char b : h) {
    out += kHex[b >> 4];
    out += kHex[b & 0xf];
  }
  return out;
}

// Same rule as the daemon's tokens file (server/guard/auth.cc).
bool ValidName(const std::string& name) {
  if (name.empty() || name.size() > 64) return false;
  for (char c : name) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '@' ||
          c == '-')) {
      return false;
    }
  }
  return true;
}

}  // namespace

void AddTokenCommands(CLI::App& app, int* exit_code) {
  auto* token = app.add_subcommand("token", "bearer tokens for drumsimd --tokens");
  token->require_subcommand(1);
  auto* create = token->add_subcommand(
      "create",
      "print a new token (line 1, give it to the user) and its tokens-file line (line 2, "
      "append it to the daemon's --tokens file)");
  struct Args {
    std::string user, role;
  };
  auto args = std::make_shared<Args>();
  create->add_option("--user", args->user, "user name: 1-64 of A-Z a-z 0-9 . _ @ -")->required();
  create->add_option("--role", args->role, "reader, user or admin")
      ->required()
      ->check(CLI::IsMember({"reader", "user", "admin"}));
  create->callback([args, exit_code] {
    if (!ValidName(args->user)) {
      *exit_code = Fail(Status::InvalidArgument(
          "--user " + args->user + ": must be 1-64 characters of A-Z a-z 0-9 . _ @ -"));
      return;
    }
    StatusOr<std::string> t = NewToken();
    if (!t.ok()) {
      *exit_code = Fail(t.status());
      return;
    }
    std::printf("%s\n%s %s %s\n", t->c_str(), args->user.c_str(), args->role.c_str(),
                Sha256Hex(*t).c_str());
    std::fflush(stdout);
    *exit_code = kExitOk;
  });
}

}  // namespace drum::client
