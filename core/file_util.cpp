#include "core/file_util.h"

#include <chrono>
#include <ctime>

#include <fstream>
#include <random>
#include <sstream>

#include "core/durable.h"
#include "core/error.h"

namespace hs {

namespace fs = std::filesystem;

void EnsureDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw InputError(Concat("cannot create folder ", dir, ": ", ec.message()));
}

void WriteFileAtomically(const fs::path& path, const std::function<void(std::ostream&)>& write, bool binary) {
  if (path.has_parent_path()) EnsureDirectory(path.parent_path());
  std::random_device rd;
  const fs::path tmp = path.string() + ".tmp-" + std::to_string(rd());
  try {
    {
      std::ofstream out(tmp, binary ? std::ios::binary | std::ios::trunc : std::ios::trunc);
      if (!out) throw InputError(Concat("cannot open ", tmp, " for writing"));
      write(out);
      out.flush();
      if (!out) throw InputError(Concat("writing ", path, " failed (disk full?)"));
    }
    // Durable order (core/durable.h): the contents on disk before the new name, the name after.
    SyncFile(tmp);
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) throw InputError(Concat("cannot rename ", tmp, " to ", path, ": ", ec.message()));
    SyncDirectory(path.has_parent_path() ? path.parent_path() : fs::path("."));
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

void WriteTextAtomically(const fs::path& path, const std::string& text) {
  WriteFileAtomically(path, [&](std::ostream& out) { out << text; }, false);
}

void WriteJson(const fs::path& path, const nlohmann::json& value) {
  WriteTextAtomically(path, value.dump(2) + "\n");
}

std::string ReadTextFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(Concat("cannot open ", path));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

nlohmann::json ReadJson(const fs::path& path) {
  const std::string text = ReadTextFile(path);
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(Concat(path, ": not valid JSON: ", e.what()));
  }
}

std::string UtcTimestamp() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace hs
