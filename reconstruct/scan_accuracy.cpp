#include "reconstruct/scan_accuracy.h"

#include "core/error.h"
#include "core/mesh_measures.h"

namespace hs::reconstruct {

nlohmann::json ScanAccuracy::ToJson() const {
  return {{"scan_to_reference_mm", hs::ToJson(scan_to_reference)},
          {"reference_to_scan_mm", hs::ToJson(reference_to_scan)},
          {"completeness", completeness},
          {"scan_vertices_excluded", scan_vertices_excluded}};
}

ScanAccuracy EvaluateScan(const TriangleMesh& scan, const TriangleMesh& reference, const ScanAccuracyOptions& options) {
  if (scan.F.rows() == 0 || reference.F.rows() == 0) throw InputError("scan accuracy: both meshes need faces");
  ScanAccuracy result;
  std::vector<int> keep;
  for (Eigen::Index i = 0; i < scan.V.rows(); ++i) {
    if (options.exclude && options.exclude->normal.dot(scan.V.row(i).transpose()) > options.exclude->offset) {
      ++result.scan_vertices_excluded;
      continue;
    }
    keep.push_back(static_cast<int>(i));
  }
  Vertices hand(static_cast<Eigen::Index>(keep.size()), 3);
  for (size_t k = 0; k < keep.size(); ++k) hand.row(k) = scan.V.row(keep[k]);
  result.scan_to_reference = Summarize(SurfaceQuery(reference).Distances(hand));

  // Completeness by area: each reference face counts with its area when all its corners are covered.
  const Eigen::VectorXd d = SurfaceQuery(scan).Distances(reference.V);
  result.reference_to_scan = Summarize(d);
  const Eigen::VectorXd areas = FaceAreas(reference);
  double covered = 0, total = 0;
  for (Eigen::Index f = 0; f < reference.F.rows(); ++f) {
    total += areas[f];
    double c = 0;
    for (int k = 0; k < 3; ++k) c += d[reference.F(f, k)] <= options.completeness_mm;
    covered += areas[f] * c / 3;
  }
  result.completeness = total > 0 ? covered / total : 0;
  return result;
}

}  // namespace hs::reconstruct
