#pragma once
// Temporary files and folders left by work that was killed (or failed) part way.
// `handstation serve` calls RemoveLeftovers when it starts, after
// Catalogue::MarkInterruptedWork(), before any job runs.
//
// Removed (paths relative to the data folder):
//   models/tmp_job<id>/                      unless job <id> is a rebuild still queued or running
//   captures/session_<id>.partial/,          unless a job of session <id> is still queued or running
//   captures/session_<id>/<stage>.partial/
//   exports/*.partial/, imports/*.partial/   built within one request: never resumed
//   *.tmp-<digits> anywhere                  a WriteFileAtomically temporary
// An interrupted job's folders go too: its resume starts the stage over and removes them
// first anyway, so a job that is never resumed no longer leaves them for ever.
// Kept whatever its name: anything a scan or model row points at, or that lies inside
// (or holds) such a folder: their files are checksummed and served as they are. ".failed"
// stage folders (kept for inspection) and anything else are never touched.
#include <ostream>
#include <string>
#include <vector>

#include "catalogue/catalogue.h"

namespace hs::web {

struct LeftoverReport {
  std::vector<std::string> removed;  // relative paths
  std::vector<std::string> kept;     // candidates kept, each "<path>: <why>"
};

// Logs one line per removal (and per kept candidate) to `log`. A path that cannot be
// removed is logged and left; the function does not throw for it.
LeftoverReport RemoveLeftovers(catalogue::Catalogue& catalogue, std::ostream& log);

}  // namespace hs::web
