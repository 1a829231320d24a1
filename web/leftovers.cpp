#include "web/leftovers.h"

#include <limits>
#include <map>
#include <optional>
#include <set>

#include "core/child_process.h"
#include "core/error.h"

namespace hs::web {

namespace fs = std::filesystem;

namespace {

// `path` is `root` or lies under it (both relative to the data folder, normalised).
bool LeftoverWithin(const fs::path& path, const fs::path& root) {
  auto p = path.begin();
  for (auto r = root.begin(); r != root.end(); ++r, ++p)
    if (p == path.end() || *p != *r) return false;
  return true;
}

// 12 for "tmp_job12" with prefix "tmp_job" (and suffix ""); nullopt unless digits sit between them.
std::optional<int64_t> LeftoverId(const std::string& name, const std::string& prefix, const std::string& suffix) {
  if (name.size() <= prefix.size() + suffix.size() || name.compare(0, prefix.size(), prefix) != 0 ||
      name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
    return std::nullopt;
  const std::string digits = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  if (digits.size() > 18 || digits.find_first_not_of("0123456789") != std::string::npos) return std::nullopt;
  return std::stoll(digits);
}

bool LeftoverIsTempFile(const std::string& name) {  // "<name>.tmp-<digits>", as WriteFileAtomically names them
  const size_t at = name.rfind(".tmp-");
  return at != std::string::npos && at + 5 < name.size() &&
         name.find_first_not_of("0123456789", at + 5) == std::string::npos;
}

// Only a job that may still run can use its temporary folder. An interrupted or failed job's
// resume starts its stage over and first removes what the killed attempt left (the rebuild its
// tmp_job<id>, a scan session its <stage>.partial, the capture stage its set's .partial), so
// those folders are of no use to it. At a server's start, after MarkInterruptedWork, no job is
// queued or running; the check keeps this safe should it be called at another time.
bool LeftoverJobMayRun(const std::string& job_state) { return job_state == "queued" || job_state == "running"; }

}  // namespace

LeftoverReport RemoveLeftovers(catalogue::Catalogue& catalogue, std::ostream& log) {
  const fs::path data = catalogue.data_dir();
  std::vector<fs::path> rows;  // what the catalogue points at
  for (const catalogue::Scan& s : catalogue.ListScans()) {
    rows.push_back(fs::path(s.path).lexically_normal());
    if (!s.mesh_path.empty()) rows.push_back(fs::path(s.mesh_path).lexically_normal());
  }
  for (const catalogue::Model& m : catalogue.ListModels()) rows.push_back(fs::path(m.path).lexically_normal());
  std::map<int64_t, catalogue::Job> jobs;
  std::map<int64_t, const catalogue::Job*> live_session_jobs;  // session -> a job that may still run
  for (catalogue::Job& j : catalogue.ListJobs(0, std::numeric_limits<int>::max())) jobs[j.id] = std::move(j);
  for (const auto& [id, j] : jobs)
    if (j.session_id > 0 && LeftoverJobMayRun(j.state)) live_session_jobs[j.session_id] = &j;

  auto row_overlap = [&](const fs::path& rel) {
    for (const fs::path& row : rows)
      if (LeftoverWithin(rel, row) || LeftoverWithin(row, rel)) return true;
    return false;
  };
  LeftoverReport report;
  std::set<fs::path> seen;  // candidates, removed or kept: the walk for temporary files skips them
  // Removes `rel` unless `keep` (the reason) is set or a row points into it.
  auto handle = [&](const fs::path& rel, std::string keep, const std::string& what) {
    seen.insert(rel);
    if (keep.empty() && row_overlap(rel)) keep = "the catalogue points at it";
    if (!keep.empty()) {
      report.kept.push_back(Concat(rel.string(), ": ", keep));
      log << "handstation serve: kept " << rel.string() << " (" << keep << ")\n";
      return;
    }
    std::error_code ec;
    try {
      KillStaleChildren(data / rel);  // a COLMAP the killed station left (core/child_process.h)
    } catch (const InputError& e) {
      log << "handstation serve: kept leftover " << rel.string() << ": " << e.what() << "\n";
      return;
    }
    fs::remove_all(data / rel, ec);
    if (ec) {
      log << "handstation serve: cannot remove leftover " << rel.string() << ": " << ec.message() << "\n";
      return;
    }
    report.removed.push_back(rel.string());
    log << "handstation serve: removed leftover " << rel.string() << " (" << what << ")\n";
  };
  // The folders among the entries of `rel_dir` (a link to a folder counts: it is removed as a link).
  auto folders = [&](const fs::path& rel_dir) {
    std::vector<std::string> out;
    std::error_code ec;
    for (fs::directory_iterator it(data / rel_dir, ec), end; !ec && it != end; it.increment(ec)) {
      std::error_code type_ec;
      if (it->is_directory(type_ec)) out.push_back(it->path().filename().string());
    }
    return out;
  };
  auto session_keep = [&](int64_t session_id) -> std::string {
    const auto it = live_session_jobs.find(session_id);
    if (it == live_session_jobs.end()) return "";
    return Concat("job ", it->second->id, " of session ", session_id, ": ", it->second->state);
  };

  for (const std::string& name : folders("models")) {
    const std::optional<int64_t> id = LeftoverId(name, "tmp_job", "");
    if (!id) continue;
    const auto job = jobs.find(*id);
    std::string keep, what = Concat("job ", *id, " is unknown to the catalogue");
    if (job != jobs.end()) {
      what = Concat(job->second.kind, " job ", *id, ": ", job->second.state);
      if (job->second.kind == "rebuild" && LeftoverJobMayRun(job->second.state))
        keep = Concat("rebuild job ", *id, ": ", job->second.state);
    }
    handle(fs::path("models") / name, keep, what);
  }
  for (const std::string& name : folders("captures")) {
    const fs::path rel = fs::path("captures") / name;
    if (const std::optional<int64_t> id = LeftoverId(name, "session_", ".partial")) {
      handle(rel, session_keep(*id), Concat("an unfinished capture set of session ", *id));
    } else if (const std::optional<int64_t> sid = LeftoverId(name, "session_", "")) {
      for (const std::string& stage : folders(rel))
        if (stage.size() > 8 && stage.ends_with(".partial"))
          handle(rel / stage, session_keep(*sid), Concat("an unfinished stage of session ", *sid));
    }
  }
  for (const char* dir : {"exports", "imports"})
    for (const std::string& name : folders(dir))
      if (name.ends_with(".partial")) handle(fs::path(dir) / name, "", "unfinished; nothing resumes it");

  // WriteFileAtomically's temporaries, outside the rows' folders and the candidates above.
  std::vector<fs::path> temp_files;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(data, ec), end; !ec && it != end; it.increment(ec)) {
    const fs::path rel = it->path().lexically_relative(data);
    std::error_code type_ec;
    if (it->is_directory(type_ec) && !it->is_symlink(type_ec)) {
      bool skip = seen.count(rel) > 0;
      for (const fs::path& row : rows) skip = skip || LeftoverWithin(rel, row);
      if (skip) it.disable_recursion_pending();
    } else if (it->is_regular_file(type_ec) && LeftoverIsTempFile(rel.filename().string()) && !row_overlap(rel)) {
      temp_files.push_back(rel);
    }
  }
  if (ec) log << "handstation serve: cannot look through " << data.string() << " for leftovers: " << ec.message() << "\n";
  for (const fs::path& rel : temp_files) handle(rel, "", "a temporary file of an interrupted write");
  return report;
}

}  // namespace hs::web
