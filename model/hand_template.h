#pragma once
// The template hand: the population mean hand in the standard posture, remeshed
// to uniformly distributed vertices, with its 16-part segmentation and the
// vertex sets that define each joint (Yang et al. 2020, Section 3.3). Built by
// `handstation sim template` (sim/template_builder.h) and stored as a folder:
//   template.ply   the mesh (binary PLY, vertex order is the SSM's order)
//   template.json  labels, joint vertex sets, fingertip vertices, provenance, id
#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/mesh.h"
#include "model/hand_topology.h"

namespace hs::model {

struct HandTemplate {
  TriangleMesh mesh;  // mesh.labels holds the part (0..15) of every vertex
  // Joint j is the centroid of these template vertices on any mesh in template
  // topology: the ring around the limb at the joint's cross-section (the
  // boundary of the wrist plane for the wrist, a transverse ring through the
  // palm centre for the palm joint).
  std::array<std::vector<int>, kNumJoints> joint_vertices;
  // Empty: joint j is the plain centroid above. Otherwise one weight per entry of
  // joint_vertices[j], summing to 1: the joint is that affine combination, chosen so
  // that on the template it is the centre the digit turns about (a skin ring's
  // centroid lies about 1 mm off it), and exact under any affine motion of the set.
  // Then joint_vertices[j] are the vertices of both adjacent parts around the joint.
  std::array<std::vector<double>, kNumJoints> joint_weights;
  // Fingertip key point d is the centroid of these vertices (the tip's apex patch).
  std::array<std::vector<int>, kNumFingertips> fingertip_vertices;
  // The thumb's carpometacarpal joint (template frame, mm), where the thumb
  // metacarpal pivots; it lies inside the thenar, off any part boundary ring, so the
  // template records it (posture correction turns it into a vertex landmark).
  std::optional<Eigen::Vector3d> thumb_cmc;
  std::string id;          // content hash of V and F: models record the template they were built on
  std::string provenance;  // how it was built (generator parameters, code version)
};

// Throws InputError naming the file and field on missing or inconsistent data.
HandTemplate ReadHandTemplate(const std::filesystem::path& folder);
// The same from the two files' contents (e.g. sections of a model file); `source`
// names them in error messages.
HandTemplate ParseHandTemplate(std::string_view json_text, std::string_view ply_bytes, const std::string& source);
void WriteHandTemplate(const std::filesystem::path& folder, const HandTemplate& hand_template);
// A content hash of V (rounded to 1 micrometre) and F.
std::string TemplateId(const TriangleMesh& mesh);

}  // namespace hs::model
