#include "sim/rig_truth.h"

#include <system_error>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "sim/rig_renderer.h"

namespace hs::sim {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json PoseToJson(const Rigid3d& t) {
  const Eigen::Quaterniond& q = t.rotation;
  return {{"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}},
          {"translation_mm", {t.translation.x(), t.translation.y(), t.translation.z()}}};
}

// Field access with errors naming the file and the field.
const json& Field(const json& j, const std::string& key, const std::string& what) {
  if (!j.is_object() || !j.contains(key)) throw InputError(Concat(what, ": missing field '", key, "'"));
  return j.at(key);
}

double Number(const json& j, const std::string& key, const std::string& what) {
  const json& v = Field(j, key, what);
  if (!v.is_number()) throw InputError(Concat(what, ": field '", key, "' is not a number"));
  return v.get<double>();
}

std::vector<double> Numbers(const json& j, const std::string& key, const std::string& what, size_t n) {
  const json& v = Field(j, key, what);
  if (!v.is_array() || (n > 0 && v.size() != n))
    throw InputError(Concat(what, ": field '", key, "' must be a list of ", n, " numbers"));
  std::vector<double> out;
  for (const json& x : v) {
    if (!x.is_number()) throw InputError(Concat(what, ": field '", key, "' holds a non-number"));
    out.push_back(x.get<double>());
  }
  return out;
}

Rigid3d PoseFromJson(const json& j, const std::string& what) {
  const auto q = Numbers(j, "quaternion_wxyz", what, 4);
  const auto t = Numbers(j, "translation_mm", what, 3);
  const Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
  if (std::abs(quat.norm() - 1) > 1e-6) throw InputError(Concat(what, ": quaternion_wxyz is not unit length"));
  return Rigid3d(quat, Eigen::Vector3d(t[0], t[1], t[2]));
}

std::string String(const json& j, const std::string& key, const std::string& what) {
  const json& v = Field(j, key, what);
  if (!v.is_string()) throw InputError(Concat(what, ": field '", key, "' is not a string"));
  return v.get<std::string>();
}

}  // namespace

const ExposureTruth* RigTruth::FindExposure(const std::string& camera_id) const {
  for (const auto& e : exposures)
    if (e.camera_id == camera_id) return &e;
  return nullptr;
}

RigTruth MakeRigTruth(const RigRenderer& renderer, const std::vector<std::pair<std::string, double>>& exposures) {
  const RigScene& scene = renderer.scene();
  RigTruth t;
  t.subject_id = scene.subject_id;
  t.subject_seed = scene.subject_seed;
  t.left = scene.left;
  t.world_from_hand = scene.world_from_hand;
  t.cameras = renderer.cameras();
  for (const auto& [id, time] : exposures) {
    ExposureTruth e;
    e.camera_id = id;
    e.time_s = time;
    const Rigid3d motion = scene.tremor.WorldFromRest(time);
    e.world_from_hand = motion * scene.world_from_hand;
    e.centre_offset_mm = motion * scene.centre - scene.centre;
    t.exposures.push_back(e);
  }
  t.tremor = scene.tremor.options().ToJson();
  t.scene_options = scene.options.ToJson();
  t.render_options = renderer.options().ToJson();
  t.scene.V = scene.mesh.V;
  t.scene.F = scene.mesh.F;
  t.hand.V = scene.hand.V;
  t.hand.F = scene.hand.F;
  if (scene.rest.Present()) t.hand_rest = scene.rest.ToJson();
  return t;
}

void WriteRigTruth(const fs::path& folder, const RigTruth& t) {
  if (fs::exists(folder)) throw InputError(Concat("truth folder ", folder, " exists already"));
  fs::path partial = folder;
  partial += ".partial";
  std::error_code ec;
  fs::remove_all(partial, ec);
  EnsureDirectory(partial);
  WriteMesh(partial / "scene.ply", t.scene);
  WriteMesh(partial / "hand.ply", t.hand);
  json cams = json::array();
  for (const auto& c : t.cameras) cams.push_back(CameraToJson(c));
  json exps = json::array();
  for (const auto& e : t.exposures)
    exps.push_back({{"camera_id", e.camera_id},
                    {"time_s", e.time_s},
                    {"world_from_hand", PoseToJson(e.world_from_hand)},
                    {"centre_offset_mm", {e.centre_offset_mm.x(), e.centre_offset_mm.y(), e.centre_offset_mm.z()}}});
  json j = {{"format", "handstation.rig_truth/1"},
            {"units", "mm"},
            {"subject", {{"id", t.subject_id},
                         {"generator_seed", t.generator_seed},
                         {"index", t.subject_index},
                         {"subject_seed", t.subject_seed},
                         {"preset", t.preset},
                         {"side", t.left ? "left" : "right"}}},
            {"world_from_hand", PoseToJson(t.world_from_hand)},
            {"cameras", cams},
            {"exposures", exps},
            {"tremor", t.tremor},
            {"scene_options", t.scene_options},
            {"render_options", t.render_options},
            {"hand_rest", t.hand_rest},
            {"files", {{"scene", "scene.ply"}, {"hand", "hand.ply"}}},
            {"notes", {{"world", "rig frame = world frame of the cameras, mm"},
                       {"world_from_hand", "hand frame: wrist origin, x radial, y distal, z palmar; a left hand is "
                                           "this transform followed by x -> -x"},
                       {"scene", "closed hand + forearm as rendered, world frame, hand at rest"},
                       {"hand", "faces of scene.ply distal of the wrist plane, open at the wrist"},
                       {"hand_rest", "the static forearm rest (null: none): a box with rounded edges, axis-aligned "
                                     "in the world frame; not in scene.ply"},
                       {"exposures", "world_from_hand at each camera's exposure: rest pose moved by the tremor"}}}};
  WriteJson(partial / "truth.json", j);
  fs::rename(partial, folder, ec);
  if (ec) throw InputError(Concat("cannot rename ", partial, " to ", folder, ": ", ec.message()));
}

RigTruth ReadRigTruth(const fs::path& folder) {
  const fs::path file = folder / "truth.json";
  if (!fs::is_regular_file(file)) throw InputError(Concat("truth folder ", folder, ": no truth.json"));
  const json j = ReadJson(file);
  const std::string what = file.string();
  if (!j.is_object() || j.value("format", "") != "handstation.rig_truth/1")
    throw InputError(Concat(what, ": not a rig truth file (format must be handstation.rig_truth/1)"));
  RigTruth t;
  const json& s = Field(j, "subject", what);
  const std::string sw = what + ": subject";
  t.subject_id = String(s, "id", sw);
  t.generator_seed = static_cast<std::uint64_t>(Field(s, "generator_seed", sw).get<std::uint64_t>());
  t.subject_index = static_cast<int>(Number(s, "index", sw));
  t.subject_seed = Field(s, "subject_seed", sw).get<std::uint64_t>();
  t.preset = String(s, "preset", sw);
  t.left = String(s, "side", sw) == "left";
  t.world_from_hand = PoseFromJson(Field(j, "world_from_hand", what), what + ": world_from_hand");
  const json& cams = Field(j, "cameras", what);
  if (!cams.is_array() || cams.empty()) throw InputError(Concat(what, ": cameras must be a non-empty list"));
  for (const json& c : cams) t.cameras.push_back(CameraFromJson(c, what + ": cameras"));
  const json& exps = Field(j, "exposures", what);
  if (!exps.is_array()) throw InputError(Concat(what, ": exposures must be a list"));
  for (const json& e : exps) {
    ExposureTruth x;
    x.camera_id = String(e, "camera_id", what + ": exposure");
    const std::string ew = what + ": exposure of " + x.camera_id;
    x.time_s = Number(e, "time_s", ew);
    x.world_from_hand = PoseFromJson(Field(e, "world_from_hand", ew), ew + ": world_from_hand");
    const auto o = Numbers(e, "centre_offset_mm", ew, 3);
    x.centre_offset_mm = Eigen::Vector3d(o[0], o[1], o[2]);
    t.exposures.push_back(x);
  }
  t.tremor = j.value("tremor", json::object());
  t.scene_options = j.value("scene_options", json::object());
  t.render_options = j.value("render_options", json::object());
  t.hand_rest = j.value("hand_rest", json());  // absent in truth files written before the rest
  const json& files = Field(j, "files", what);
  t.scene = ReadMesh(folder / String(files, "scene", what + ": files"));
  t.hand = ReadMesh(folder / String(files, "hand", what + ": files"));
  return t;
}

}  // namespace hs::sim
