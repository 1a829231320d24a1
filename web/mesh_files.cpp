#include "web/mesh_files.h"

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_decimate.h"
#include "core/mesh_io.h"
#include "core/mesh_measures.h"

namespace hs::web {
namespace fs = std::filesystem;

DecimatedFile DecimateCached(const fs::path& original, const std::string& name, const fs::path& cache_dir, int faces) {
  std::error_code size_error, time_error, ec;
  const auto bytes = fs::file_size(original, size_error);
  const auto mtime = fs::last_write_time(original, time_error).time_since_epoch().count();
  if (size_error || time_error) throw InputError(Concat(name, ": cannot be read"));
  const std::string prefix = name + ".f";
  const std::string source = Concat(".s", bytes, ".t", mtime, ".");
  const fs::path cached = cache_dir / Concat(prefix, faces, source, original.extension().string().substr(1));
  const fs::path counts_file = cache_dir / Concat(prefix, faces, source, "json");
  if (fs::is_regular_file(cached) && fs::is_regular_file(counts_file)) {
    const nlohmann::json counts = ReadJson(counts_file);
    return {cached, counts.at("faces").get<int>(), counts.at("original_faces").get<int>(), true};
  }
  TriangleMesh mesh;
  try {
    mesh = ReadMesh(original);
  } catch (const InputError& e) {
    throw InputError(Concat(name, ": not a readable mesh: ", e.what()));
  }
  const DecimateResult d = DecimateMesh(mesh, {.target_faces = faces});
  if (!d.decimated) return {original, d.original_faces, d.original_faces, false};
  EnsureDirectory(cache_dir);
  for (const auto& e : fs::directory_iterator(cache_dir, ec)) {  // entries of an earlier original of `name`
    const std::string entry = e.path().filename().string();
    if (entry.rfind(prefix, 0) == 0 && entry.find(source) == std::string::npos) fs::remove(e.path(), ec);
  }
  WriteMesh(cached, d.mesh);
  WriteJson(counts_file, {{"faces", d.mesh.NumFaces()}, {"original_faces", d.original_faces}});
  return {cached, d.mesh.NumFaces(), d.original_faces, false};
}

fs::path PartColouredCached(const fs::path& registered, const std::string& name, const fs::path& cache_dir) {
  std::error_code size_error, time_error, ec;
  const auto bytes = fs::file_size(registered, size_error);
  const auto mtime = fs::last_write_time(registered, time_error).time_since_epoch().count();
  if (size_error || time_error) throw InputError(Concat(name, ": cannot be read"));
  const std::string prefix = name + ".s", source = Concat(bytes, ".t", mtime, ".ply");
  const fs::path cached = cache_dir / (prefix + source);
  if (fs::is_regular_file(cached)) return cached;
  TriangleMesh mesh;
  try {
    mesh = ReadMesh(registered);
  } catch (const InputError& e) {
    throw InputError(Concat(name, ": not a readable mesh: ", e.what()));
  }
  if (!mesh.HasLabels()) throw InputError(Concat(name, ": no part labels (not a registered template mesh)"));
  mesh.colors.resize(mesh.NumVertices(), 3);
  for (int i = 0; i < mesh.NumVertices(); ++i) {
    const int label = mesh.labels[i];
    if (label < 0 || label >= kNumPartLabels)
      throw InputError(Concat(name, ": vertex ", i, " has part label ", label, " (expected 0 to ", kNumPartLabels - 1, ")"));
    for (int k = 0; k < 3; ++k) mesh.colors(i, k) = kPartColours[label][k];
  }
  mesh.labels.clear();
  EnsureDirectory(cache_dir);
  for (const auto& e : fs::directory_iterator(cache_dir, ec)) {  // the entry of an earlier original of `name`
    const std::string entry = e.path().filename().string();
    if (entry.rfind(prefix, 0) == 0 && entry != cached.filename().string()) fs::remove(e.path(), ec);
  }
  WriteMesh(cached, mesh);
  return cached;
}

MeshSummary CheckMeshUpload(std::string_view bytes, const std::string& extension, const std::string& source) {
  MeshFormat format;
  try {
    format = FormatFromPath(fs::path("upload" + extension));  // reads either PLY encoding
  } catch (const InputError&) {
    throw InputError(Concat(source, ": the file name must end in .ply, .obj or .stl"));
  }
  if (bytes.empty()) throw InputError(Concat(source, ": the file is empty"));
  const TriangleMesh mesh = ParseMesh(bytes, format, source);
  if (mesh.NumFaces() == 0) throw InputError(Concat(source, ": no triangles (a point cloud is not a scan mesh)"));
  const std::string name = format == MeshFormat::kObj ? "obj" : format == MeshFormat::kStl ? "stl" : "ply";
  return {name, mesh.NumVertices(), mesh.NumFaces(), mesh.HasColors()};
}

double MeshFileDiagonal(const fs::path& path) { return BoundingBox(ReadMesh(path).V).diagonal().norm(); }

void CopyMeshScaled(const fs::path& from, const fs::path& to, double scale) {
  if (scale == 1.0) {
    fs::copy_file(from, to, fs::copy_options::overwrite_existing);
    return;
  }
  TriangleMesh mesh = ReadMesh(from);
  mesh.V *= scale;
  WriteMesh(to, mesh);
}

}  // namespace hs::web
