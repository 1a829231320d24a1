#pragma once
// Where a scan's forearm widens into the palm. Along the hand's long axis the forearm's
// breadth is steady and, at the wrist, rises into the palm. Closest-point fitting cannot
// tell where along that steady tube the template's wrist plane belongs (the palm's
// proximal end slides along the forearm, docs/REGISTRATION.md), so the shape fit holds the
// template's wrist ring distal of this knee, by an offset that depends on the forearm's
// breadth (ShapePriorOptions, the wrist anchor).
#include <Eigen/Core>
#include <optional>

#include "core/mesh.h"

namespace hs::reg {

struct ForearmKneeOptions {
  double slice_mm = 1.0;
  // The reference breadth: the median over this length of forearm, starting reference_start_mm
  // from the scan's proximal end (the cut's own slices are ragged).
  double reference_start_mm = 1.0;
  double reference_mm = 8.0;
  double rise_mm = 1.0;  // the knee: where the breadth, coming from the palm, falls to the reference + rise_mm
  double search_distal_mm = 20.0;  // the palm side of the search, distal of `origin`
  double forearm_axis_end_mm = 6.0;  // the forearm's axis from the scan up to this far proximal of `origin`
  // No knee when the forearm turns more than this against the hand's axis (measured on 70 wide
  // hands: within 8 degrees of deviation and 20 of flexion the wrist ring's offset from the knee
  // is what 40 standard hands give, to 0.19 to 0.35 mm sd, 1.3 mm at most; beyond, up to 17 mm off).
  double max_deviation_deg = 8.0, max_flexion_deg = 20.0;
  // The forearm's angles against `axis` when the wrist is straight (a template's palm axis
  // need not be its forearm's): deviation and flexion are counted from these.
  double neutral_deviation_deg = 0.0, neutral_flexion_deg = 0.0;
  int extreme_rank = 3;     // a slice's breadth from its 3rd-most radial to 3rd-most ulnar vertex (spikes)
  int min_slice_vertices = 12;
  void Check() const;
};

struct ForearmKnee {
  Eigen::Vector3d axis;         // the forearm's (unit, towards the hand); the hand's axis when the stub is short
  double position = 0;          // along `axis` from `origin`, mm
  double reference_breadth = 0; // the forearm's, mm
  double forearm_length = 0;    // from the scan's proximal end to the knee, mm
  double deviation_deg = 0, flexion_deg = 0;  // the forearm's turn from neutral (breadth, thickness plane)
};

// scan: vertices and their unit normals in any frame; origin, axis (unit, proximal -> distal: the hand's) and
// across (unit, perpendicular to axis: the breadth direction) in that frame. The knee is
// measured along the forearm's own axis where the stub shows it. nullopt when the scan has
// too little forearm (shorter than reference_start + reference + 2 slices before the knee),
// no rise, or a forearm turned beyond max_deviation_deg / max_flexion_deg.
std::optional<ForearmKnee> FindForearmKnee(const Vertices& scan, const Vertices& normals,
                                           const Eigen::Vector3d& origin, const Eigen::Vector3d& axis,
                                           const Eigen::Vector3d& across, const ForearmKneeOptions& options = {});

}  // namespace hs::reg
