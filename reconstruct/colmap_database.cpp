#include "reconstruct/colmap_database.h"

#include <sqlite3.h>

#include <cstdint>
#include <memory>

#include "core/error.h"

namespace hs::reconstruct {
namespace fs = std::filesystem;

namespace {

struct Database {
  sqlite3* db = nullptr;
  fs::path path;
  Database(const fs::path& file, int flags) : path(file) {
    if (!fs::exists(file)) throw InputError(Concat(file.string(), ": no such COLMAP database"));
    if (sqlite3_open_v2(file.c_str(), &db, flags, nullptr) != SQLITE_OK) {
      const std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
      sqlite3_close(db);
      throw InputError(Concat(file.string(), ": cannot open database: ", msg));
    }
    sqlite3_busy_timeout(db, 5000);
  }
  ~Database() { sqlite3_close(db); }
  [[noreturn]] void Fail(const std::string& what) const {
    throw InputError(Concat(path.string(), ": ", what, ": ", sqlite3_errmsg(db)));
  }
};

struct Statement {
  sqlite3_stmt* stmt = nullptr;
  Statement(const Database& d, const char* sql) {
    if (sqlite3_prepare_v2(d.db, sql, -1, &stmt, nullptr) != SQLITE_OK)
      d.Fail(Concat("not a COLMAP database (", sql, ")"));
  }
  ~Statement() { sqlite3_finalize(stmt); }
};

}  // namespace

int ColmapModelId(const std::string& model) {
  static const char* kModels[] = {"SIMPLE_PINHOLE", "PINHOLE",      "SIMPLE_RADIAL", "RADIAL",
                                  "OPENCV",         "OPENCV_FISHEYE", "FULL_OPENCV"};
  for (int i = 0; i < 7; ++i)
    if (model == kModels[i]) return i;
  throw InputError(Concat("COLMAP camera model '", model, "' is not supported"));
}

std::vector<DatabaseImage> ReadDatabaseImages(const fs::path& database) {
  Database d(database, SQLITE_OPEN_READONLY);
  Statement s(d,
              "SELECT images.image_id, images.camera_id, images.name, IFNULL(keypoints.rows, 0) FROM images "
              "LEFT JOIN keypoints ON keypoints.image_id = images.image_id ORDER BY images.image_id");
  std::vector<DatabaseImage> images;
  int rc;
  while ((rc = sqlite3_step(s.stmt)) == SQLITE_ROW) {
    DatabaseImage im;
    im.image_id = sqlite3_column_int(s.stmt, 0);
    im.camera_id = sqlite3_column_int(s.stmt, 1);
    const unsigned char* name = sqlite3_column_text(s.stmt, 2);
    im.name = name ? reinterpret_cast<const char*>(name) : "";
    im.num_keypoints = sqlite3_column_int(s.stmt, 3);
    images.push_back(im);
  }
  if (rc != SQLITE_DONE) d.Fail("reading images");
  return images;
}

std::vector<VerifiedMatches> ReadVerifiedMatches(const fs::path& database) {
  // COLMAP's pair id: image_id1 * 2147483647 + image_id2 with image_id1 < image_id2;
  // the data blob is rows x 2 uint32 keypoint indices.
  constexpr long long kMaxImageId = 2147483647;
  Database d(database, SQLITE_OPEN_READONLY);
  Statement s(d, "SELECT pair_id, rows, cols, data FROM two_view_geometries WHERE rows > 0");
  std::vector<VerifiedMatches> pairs;
  int rc;
  while ((rc = sqlite3_step(s.stmt)) == SQLITE_ROW) {
    const long long pair_id = sqlite3_column_int64(s.stmt, 0);
    const int rows = sqlite3_column_int(s.stmt, 1), cols = sqlite3_column_int(s.stmt, 2);
    const auto* data = static_cast<const uint32_t*>(sqlite3_column_blob(s.stmt, 3));
    const int bytes = sqlite3_column_bytes(s.stmt, 3);
    if (cols != 2 || rows < 0 || bytes != rows * cols * static_cast<int>(sizeof(uint32_t)) || (rows > 0 && !data))
      throw InputError(Concat(database.string(), ": two_view_geometries pair ", pair_id, ": ", rows, "x", cols, " matches in ",
                              bytes, " bytes"));
    VerifiedMatches v;
    v.image_id1 = static_cast<int>(pair_id / kMaxImageId);
    v.image_id2 = static_cast<int>(pair_id % kMaxImageId);
    v.matches.reserve(rows);
    for (int r = 0; r < rows; ++r) v.matches.emplace_back(static_cast<int>(data[2 * r]), static_cast<int>(data[2 * r + 1]));
    pairs.push_back(std::move(v));
  }
  if (rc != SQLITE_DONE) d.Fail("reading two_view_geometries");
  return pairs;
}

void WriteDatabaseCamera(const fs::path& database, const ColmapCamera& camera) {
  Database d(database, SQLITE_OPEN_READWRITE);
  Statement s(d, "UPDATE cameras SET model = ?, width = ?, height = ?, params = ?, prior_focal_length = 1 "
                 "WHERE camera_id = ?");
  sqlite3_bind_int(s.stmt, 1, ColmapModelId(camera.model));
  sqlite3_bind_int(s.stmt, 2, camera.width);
  sqlite3_bind_int(s.stmt, 3, camera.height);
  // COLMAP stores the parameters as a blob of native (little-endian) doubles.
  sqlite3_bind_blob(s.stmt, 4, camera.params.data(), static_cast<int>(camera.params.size() * sizeof(double)),
                    SQLITE_TRANSIENT);
  sqlite3_bind_int(s.stmt, 5, camera.camera_id);
  if (sqlite3_step(s.stmt) != SQLITE_DONE) d.Fail(Concat("updating camera ", camera.camera_id));
  if (sqlite3_changes(d.db) != 1)
    throw InputError(Concat(database.string(), ": no camera with id ", camera.camera_id));
}

}  // namespace hs::reconstruct
