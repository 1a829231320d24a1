#pragma once
// A mesh in a template's topology as the model stages take it: a right hand. A left-hand
// registration keeps the template's faces flipped (register/registration.h: outward for
// the mirrored hand); it is mirrored x -> -x for posture correction and the fit, and the
// results go back to its side, as the scan session does.
#include <filesystem>
#include <string>

#include "core/mesh.h"
#include "model/hand_template.h"

namespace hs::station {

struct TemplateTopologyHand {
  Vertices V;             // #V x 3, a right hand
  bool mirrored = false;  // the input was a left hand (faces flipped), mirrored into V
};

// InputError naming `source` when the mesh is not of the template's topology: another vertex
// count (a scan: register it first) or the same count with faces that are neither the
// template's nor their flipped copy. A mesh without faces is taken as the template's vertices.
TemplateTopologyHand AsRightHand(const TriangleMesh& mesh, const Faces& template_faces, const std::string& template_id,
                                 const std::string& source);
TemplateTopologyHand AsRightHand(const TriangleMesh& mesh, const model::HandTemplate& hand_template,
                                 const std::string& source);
TemplateTopologyHand ReadTemplateTopologyHand(const std::filesystem::path& path,
                                              const model::HandTemplate& hand_template);

// V (a right hand, template topology) on the input's side: mirrored back with the faces
// flipped when `mirrored`; the template's part labels.
TriangleMesh OnInputSide(const model::HandTemplate& hand_template, const Vertices& V, bool mirrored);
TriangleMesh OnInputSide(const Faces& template_faces, const Vertices& V, bool mirrored);

}  // namespace hs::station
