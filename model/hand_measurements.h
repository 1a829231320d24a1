#pragma once
// Hand measurements for the clinic and the splint designer, on any mesh in template
// topology (the fitted model, a registered scan), best in the standard posture:
//
//   HandMeasurements m = MeasureHand(hand_template, fitted.V);
//   WriteJson(out / "measurements.json", m.ToJson());
//
// Definitions (key points are the template's joint vertex-set centroids, model/skeleton.h):
//  - hand length: wrist centre to the middle fingertip along the middle digit's bones
//    (wrist -> MCP -> PIP -> DIP -> tip); equal to the straight distance of a flat hand
//    and unchanged when the finger is flexed;
//  - hand breadth (metacarpal breadth): extent of the palm across the hand at the level of
//    the index and little MCP joints, along the little -> index MCP direction;
//  - digit length: MCP joint to fingertip along the bones (thumb: MCP -> IP -> tip);
//  - digit circumference: at the middle of the proximal phalanx, in the plane normal to
//    the bone; wrist circumference: the palm's section `wrist_offset_mm` distal of the
//    wrist ring, normal to the wrist -> middle MCP axis. A circumference is the perimeter
//    of the convex hull of the section (what a tape measure reads, bridging concavities).
#include <array>
#include <nlohmann/json.hpp>
#include <string>

#include "core/mesh.h"
#include "model/hand_template.h"
#include "model/hand_topology.h"

namespace hs::model {

struct HandMeasurementOptions {
  double wrist_offset_mm = 3.0;  // distal of the wrist ring (the template ends at the wrist plane)
  double mcp_band_mm = 4.0;      // palm vertices within this of the MCP level count for the breadth
  void Check() const;            // InputError naming the field
};

struct HandMeasurements {
  double hand_length_mm = 0;
  double hand_breadth_mm = 0;
  double wrist_circumference_mm = 0;
  std::array<double, kNumDigits> digit_length_mm{};         // thumb, index, middle, ring, little
  std::array<double, kNumDigits> digit_circumference_mm{};  // proximal phalanx, mid-length
  nlohmann::json ToJson() const;
};

// V: #V x 3 in template topology (mm). InputError for another vertex count, or when a
// section finds no surface (a broken mesh).
HandMeasurements MeasureHand(const HandTemplate& hand_template, const Vertices& V,
                             const HandMeasurementOptions& options = {});

// Perimeter of the convex hull of the section of `mesh` by the plane through `point` with
// normal `normal`, over faces whose three vertices all carry a label in `parts` (all faces
// when mesh.labels is empty or `parts` is empty) and over section points within
// `max_radius_mm` of `point`. 0 when the plane misses. Exposed for tests.
double SectionCircumference(const TriangleMesh& mesh, const Eigen::Vector3d& point, const Eigen::Vector3d& normal,
                            const std::vector<int>& parts, double max_radius_mm);

}  // namespace hs::model
