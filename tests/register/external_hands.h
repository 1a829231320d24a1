#pragma once
// Hands made outside this project (../shared/external-hands/, README there): loading them,
// variants the pipeline was not tuned to (mirrored into a left hand, turned, triangulated
// anew), and the measures that need no correspondence truth:
//   tips     per digit D, the registered template digit's most distal surface point against
//            the scan digit's (the scan digit: the surface within 25 mm, along it, of the
//            vertex nearest the tip landmark joint-r-finger-D-4; "distal" along the landmarks
//            D-3 -> D-4)
//   surface  distances both ways on the hand only: both meshes cut 8 mm distal of the wrist
//            plane (through joint-r-hand, normal towards the finger MCPs' mean), and the
//            registered template's flat wrist cap left out (it closes the template where the
//            scan is open: on an oblique cut part of it lies distal of that plane, facing no
//            scan surface); registered_to_scan_with_cap keeps it
// Shared by the external-hand tests and benchmarks/register_external_bench.
#include <array>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/surface_distance.h"

namespace hs::reg::testing {

struct ExternalHand {
  std::string name;
  TriangleMesh mesh;                              // mm (or the file's unit for scaled files)
  std::map<std::string, Eigen::Vector3d> joints;  // landmark name -> position, the mesh's frame
  Eigen::Vector3d Joint(int digit, int k) const;  // digit 1 (thumb) .. 5, k 1..4
  Eigen::Vector3d Wrist() const;
};

// The folder with the makehuman hands: HS_EXTERNAL_HANDS (set by CTest), else the
// repository's ../shared/external-hands/makehuman (HS_SOURCE_DIR).
std::filesystem::path ExternalHandsFolder();
// Every person of index.json (mesh in mm and its landmarks). InputError naming a missing file.
std::vector<ExternalHand> LoadExternalHands(const std::filesystem::path& folder);

enum class Variant { kAsGiven, kMirrored, kTurned, kRemeshed, kRemeshedCoarse };
const char* VariantName(Variant v);
// The hand as a left hand (x -> -x, faces flipped), turned by a fixed arbitrary rotation,
// or triangulated anew (isotropic, 1.0 mm or 3.0 mm edges); landmarks moved alike.
ExternalHand MakeVariant(const ExternalHand& hand, Variant variant);

// The part of `mesh` on the side of the plane (point, normal) that normal points to: the
// faces with every corner there, left open; unused vertices dropped.
TriangleMesh CutOpen(const TriangleMesh& mesh, const Eigen::Vector3d& point, const Eigen::Vector3d& normal);

// The wrist plane of a template-topology hand (a simulated subject's truth): its wrist cap's
// centroid and its distal normal (the cap faces the forearm). cap: reg::WristCapVertices.
struct Plane {
  Eigen::Vector3d point = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::UnitY();
};
Plane WristCapPlane(const TriangleMesh& hand, const std::vector<bool>& cap);

struct ExternalFigures {
  std::array<double, 5> tip_mm{};     // thumb .. little
  double worst_tip_mm = 0;
  DistanceStats scan_to_registered;   // hand only
  DistanceStats registered_to_scan;   // hand only, the wrist cap left out
  DistanceStats registered_to_scan_with_cap;
};

// registered: template topology with the template's part labels (labels: per vertex) and
// wrist cap (per vertex, reg::WristCapVertices).
ExternalFigures MeasureExternal(const TriangleMesh& registered, const std::vector<int>& labels,
                                const std::vector<bool>& wrist_cap, const ExternalHand& hand);

}  // namespace hs::reg::testing
