#include "client/scene_input.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <utility>

#include "client/cli_errors.h"
#include "engine/bounded_json.h"
#include "engine/scene.h"

namespace drum::client {

std::string DefaultBedCache() {
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x)
    return std::string(x) + "/drumsim/beds";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/drumsim/beds";
  return "/tmp/drumsim-beds";
}

StatusOr<nlohmann::json> LoadSceneJson(const std::string& scene_file,
                                       const std::vector<std::string>& overrides,
                                       const std::string& preset) {
  if (!preset.empty() && preset != "study") {
    return Status::InvalidArgument("--preset: value \"" + engine::EchoText(preset) +
                                   "\" is not allowed; allowed study");
  }
  nlohmann::json j = nlohmann::json::object();
  if (!scene_file.empty()) {
    std::error_code ec;
    if (std::filesystem::is_directory(scene_file, ec)) {
      return FileError("--scene " + scene_file + ": cannot read the file: it is a directory");
    }
    std::ifstream in(scene_file, std::ios::binary);
    if (!in) return FileError("--scene " + scene_file + ": cannot open the file");
    // Read at most the cap + 1 bytes: a larger file (or /dev/zero) is refused.
    std::string text;
    char buf[1 << 16];
    while (in && text.size() <= kMaxSceneFileBytes) {
      in.read(buf, sizeof buf);
      text.append(buf, static_cast<size_t>(in.gcount()));
    }
    if (in.bad()) return FileError("--scene " + scene_file + ": cannot read the file");
    if (text.size() > kMaxSceneFileBytes) {
      return Status::InvalidArgument("--scene " + scene_file + ": the file is larger than " +
                                     std::to_string(kMaxSceneFileBytes >> 20) +
                                     " MiB; allowed at most " + std::to_string(kMaxSceneFileBytes) +
                                     " bytes");
    }
    StatusOr<nlohmann::json> parsed =
        engine::ParseJsonBounded(text, engine::kDefaultMaxJsonDepth, "--scene " + scene_file);
    if (!parsed.ok() && parsed.status().message().find("nesting depth") != std::string::npos) {
      return parsed.status();
    }
    if (!parsed.ok() || !parsed->is_object()) {
      return Status::InvalidArgument("--scene " + scene_file + ": not a JSON object");
    }
    j = std::move(*parsed);
  }
  for (const std::string& o : overrides) {
    DRUM_RETURN_IF_ERROR(engine::ApplySceneOverride(o, &j));
  }
  if (preset == "study") DRUM_RETURN_IF_ERROR(engine::ApplyStudyProtocol(&j));
  return j;
}

}  // namespace drum::client
