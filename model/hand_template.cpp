#include "model/hand_template.h"

#include <cmath>
#include <cstdint>
#include <iomanip>
#include <sstream>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"

namespace hs::model {

namespace fs = std::filesystem;
using nlohmann::json;

std::string TemplateId(const TriangleMesh& mesh) {
  // FNV-1a over rounded coordinates and face indices: stable across platforms.
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&h](std::int64_t value) {
    for (int b = 0; b < 8; ++b) {
      h ^= static_cast<std::uint64_t>((value >> (8 * b)) & 0xff);
      h *= 1099511628211ull;
    }
  };
  mix(mesh.NumVertices());
  mix(mesh.NumFaces());
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i)
    for (int k = 0; k < 3; ++k) mix(static_cast<std::int64_t>(std::llround(mesh.V(i, k) * 1000.0)));
  for (Eigen::Index i = 0; i < mesh.F.rows(); ++i)
    for (int k = 0; k < 3; ++k) mix(mesh.F(i, k));
  std::ostringstream out;
  out << std::hex << std::setw(16) << std::setfill('0') << h;
  return out.str();
}

void WriteHandTemplate(const fs::path& folder, const HandTemplate& t) {
  HS_CHECK(t.mesh.HasLabels(), "template has no part labels");
  EnsureDirectory(folder);
  TriangleMesh geometry;
  geometry.V = t.mesh.V;
  geometry.F = t.mesh.F;
  WriteMesh(folder / "template.ply", geometry);
  json j;
  j["format"] = "handstation-template";
  j["version"] = 1;
  j["id"] = t.id.empty() ? TemplateId(t.mesh) : t.id;
  j["num_vertices"] = t.mesh.NumVertices();
  j["num_faces"] = t.mesh.NumFaces();
  j["provenance"] = t.provenance;
  j["part_names"] = std::vector<std::string>(kPartNames.begin(), kPartNames.end());
  j["labels"] = t.mesh.labels;
  json joints = json::object();
  for (int i = 0; i < kNumJoints; ++i) joints[std::string(kJointNames[i])] = t.joint_vertices[i];
  j["joint_vertices"] = joints;
  json joint_weights = json::object();
  for (int i = 0; i < kNumJoints; ++i)
    if (!t.joint_weights[i].empty()) {
      HS_CHECK(t.joint_weights[i].size() == t.joint_vertices[i].size(), "joint ", kJointNames[i], ": ",
               t.joint_weights[i].size(), " weights for ", t.joint_vertices[i].size(), " vertices");
      joint_weights[std::string(kJointNames[i])] = t.joint_weights[i];
    }
  if (!joint_weights.empty()) j["joint_weights"] = joint_weights;
  json tips = json::object();
  for (int i = 0; i < kNumFingertips; ++i) tips[std::string(kFingertipNames[i])] = t.fingertip_vertices[i];
  j["fingertip_vertices"] = tips;
  if (t.thumb_cmc) j["thumb_cmc"] = {t.thumb_cmc->x(), t.thumb_cmc->y(), t.thumb_cmc->z()};
  WriteJson(folder / "template.json", j);
}

namespace {

std::vector<int> ReadIndexList(const json& parent, std::string_view key, const fs::path& file, int num_vertices) {
  const std::string k(key);
  if (!parent.contains(k) || !parent[k].is_array())
    throw InputError(Concat(file, ": missing vertex list '", k, "'"));
  std::vector<int> out;
  for (const auto& v : parent[k]) {
    if (!v.is_number_integer()) throw InputError(Concat(file, ": '", k, "' holds a non-integer"));
    const int i = v.get<int>();
    if (i < 0 || i >= num_vertices)
      throw InputError(Concat(file, ": '", k, "' names vertex ", i, " but the mesh has ", num_vertices));
    out.push_back(i);
  }
  if (out.empty()) throw InputError(Concat(file, ": vertex list '", k, "' is empty"));
  return out;
}

}  // namespace

namespace {

// json_path: how the JSON is named in messages; folder: how the whole template is.
HandTemplate FromParts(const json& j, TriangleMesh mesh, const std::string& json_path, const std::string& folder) {
  if (j.value("format", "") != "handstation-template")
    throw InputError(Concat(json_path, ": not a handstation template (field 'format')"));
  HandTemplate t;
  t.mesh = std::move(mesh);
  const int nv = t.mesh.NumVertices();
  try {
    if (j.at("num_vertices").get<int>() != nv || j.at("num_faces").get<int>() != t.mesh.NumFaces())
      throw InputError(Concat(json_path, ": counts do not match template.ply (", nv, " vertices, ",
                              t.mesh.NumFaces(), " faces)"));
    t.mesh.labels = j.at("labels").get<std::vector<int>>();
    t.id = j.at("id").get<std::string>();
    t.provenance = j.value("provenance", "");
    if (j.contains("thumb_cmc")) {
      const auto p = j.at("thumb_cmc").get<std::vector<double>>();
      if (p.size() != 3 || !std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
        throw InputError(Concat(json_path, ": 'thumb_cmc' must be three finite numbers (mm)"));
      t.thumb_cmc = Eigen::Vector3d(p[0], p[1], p[2]);
    }
  } catch (const json::exception& e) {
    throw InputError(Concat(json_path, ": ", e.what()));
  }
  if (static_cast<int>(t.mesh.labels.size()) != nv)
    throw InputError(Concat(json_path, ": ", t.mesh.labels.size(), " labels for ", nv, " vertices"));
  for (int label : t.mesh.labels)
    if (label < 0 || label >= kNumParts) throw InputError(Concat(json_path, ": part label ", label, " out of range"));
  try {
    for (int i = 0; i < kNumJoints; ++i)
      t.joint_vertices[i] = ReadIndexList(j.at("joint_vertices"), kJointNames[i], json_path, nv);
    for (int i = 0; i < kNumFingertips; ++i)
      t.fingertip_vertices[i] = ReadIndexList(j.at("fingertip_vertices"), kFingertipNames[i], json_path, nv);
  } catch (const json::exception& e) {
    throw InputError(Concat(json_path, ": ", e.what()));
  }
  if (j.contains("joint_weights")) {
    const json& jw = j["joint_weights"];
    if (!jw.is_object()) throw InputError(Concat(json_path, ": 'joint_weights' must be an object of weight lists"));
    for (int i = 0; i < kNumJoints; ++i) {
      const std::string name(kJointNames[i]);
      if (!jw.contains(name)) continue;
      if (!jw[name].is_array()) throw InputError(Concat(json_path, ": 'joint_weights." , name, "' is not a list"));
      std::vector<double> w;
      double sum = 0;
      for (const auto& x : jw[name]) {
        if (!x.is_number() || !std::isfinite(x.get<double>()))
          throw InputError(Concat(json_path, ": 'joint_weights.", name, "' holds a non-number"));
        w.push_back(x.get<double>());
        sum += w.back();
      }
      if (w.size() != t.joint_vertices[i].size())
        throw InputError(Concat(json_path, ": 'joint_weights.", name, "' has ", w.size(), " weights for ",
                                t.joint_vertices[i].size(), " joint vertices"));
      if (std::abs(sum - 1.0) > 1e-6)
        throw InputError(Concat(json_path, ": 'joint_weights.", name, "' sums to ", sum, ", not 1"));
      t.joint_weights[i] = std::move(w);
    }
  }
  const std::string actual = TemplateId(t.mesh);
  if (actual != t.id)
    throw InputError(Concat(folder, ": template.ply does not match template.json (id ", actual, " vs ", t.id, ")"));
  return t;
}

}  // namespace

HandTemplate ReadHandTemplate(const fs::path& folder) {
  const fs::path json_path = folder / "template.json";
  const json j = ReadJson(json_path);
  return FromParts(j, ReadMesh(folder / "template.ply"), json_path.string(), folder.string());
}

HandTemplate ParseHandTemplate(std::string_view json_text, std::string_view ply_bytes, const std::string& source) {
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::parse_error& e) {
    throw InputError(Concat(source, ": template JSON is not valid: ", e.what()));
  }
  return FromParts(j, ParseMesh(ply_bytes, MeshFormat::kPlyBinary, source + " (template mesh)"), source + " (template JSON)",
                   source);
}

}  // namespace hs::model
