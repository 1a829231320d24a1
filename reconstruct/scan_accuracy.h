#pragma once
// How good a reconstructed scan is against a known surface (the simulator's
// hand): the surface error of the scan over the hand and the completeness of
// the hand in the scan.
#include <nlohmann/json.hpp>
#include <optional>

#include "core/mesh.h"
#include "core/surface_distance.h"
#include "reconstruct/surface_meshing.h"

namespace hs::reconstruct {

struct ScanAccuracyOptions {
  std::optional<CutPlane> exclude;   // scan vertices on the plane's positive side are not the hand (forearm)
  double completeness_mm = 1.0;      // a reference point counts as covered when the scan is this close
};

struct ScanAccuracy {
  DistanceStats scan_to_reference;   // scan vertices (hand part) to the reference surface
  DistanceStats reference_to_scan;   // reference vertices to the scan surface
  double completeness = 0;           // fraction of the reference's area within completeness_mm of the scan
  int scan_vertices_excluded = 0;
  nlohmann::json ToJson() const;
};

ScanAccuracy EvaluateScan(const TriangleMesh& scan, const TriangleMesh& reference, const ScanAccuracyOptions& options = {});

}  // namespace hs::reconstruct
