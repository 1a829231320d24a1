#pragma once
// Atomic file writes and small JSON helpers: every stage writes files, never half of one.
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>

namespace hs {

// Writes through `write` into "<path>.tmp-<random>" in the same folder, flushes and
// fsyncs it, renames it onto `path`, then fsyncs the folder (core/durable.h). On any
// failure the temporary is removed and an InputError names the path; the previous
// contents of `path` stay intact.
void WriteFileAtomically(const std::filesystem::path& path, const std::function<void(std::ostream&)>& write,
                         bool binary = true);
void WriteTextAtomically(const std::filesystem::path& path, const std::string& text);
void WriteJson(const std::filesystem::path& path, const nlohmann::json& value);

std::string ReadTextFile(const std::filesystem::path& path);
nlohmann::json ReadJson(const std::filesystem::path& path);

// The current time as ISO 8601 UTC ("2026-12-13T09:55:00Z"), for file metadata.
std::string UtcTimestamp();

// Creates the folder (and parents); InputError naming it if that fails.
void EnsureDirectory(const std::filesystem::path& dir);

}  // namespace hs
