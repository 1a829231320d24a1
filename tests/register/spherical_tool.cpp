// Figures for docs/REGISTRATION_SPHERICAL.md:
//   spherical_tool [standard|wide] [subjects] [authalic_iterations]
// Parameterises the template, then for each simulated subject builds a watertight genus-0
// scan-like mesh (spherical_test_meshes.h) and reports the correspondence error against the
// subject's ground truth and the time per stage.
#include <chrono>
#include <cstdio>
#include <string>
#include <numeric>
#include <algorithm>

#include "core/surface_distance.h"
#include "register/spherical_correspondence.h"
#include "sim/subject_generator.h"
#include "sim/template_builder.h"
#include "spherical_test_meshes.h"

using namespace hs;

namespace {
void Print(const char* what, const registration::SphericalParameterization& p) {
  printf("%s: flow %d steps (radial dev %.1e) %.2f s | centring %.2f s, |centroid| %.1e, flips %d, "
         "distortion mean|log2| %.2f p95 %.2f within2x %.2f | authalic %d it %.2f s: flips %d, mean|log2| %.2f p95 %.2f "
         "within2x %.2f, |centroid| %.1e | hks %.2f s\n",
         what, p.flow_steps, p.flow_radial_deviation, p.flow_seconds, p.centring_seconds, p.conformal_centroid_norm,
         p.conformal_flipped_faces, p.conformal_distortion.mean_abs_log2, p.conformal_distortion.p95_abs_log2,
         p.conformal_distortion.fraction_within_2x, p.authalic_iterations, p.authalic_seconds, p.flipped_faces,
         p.distortion.mean_abs_log2, p.distortion.p95_abs_log2, p.distortion.fraction_within_2x, p.centroid_norm,
         p.hks_seconds);
}
}  // namespace

int main(int argc, char** argv) {
  const std::string preset = argc > 1 ? argv[1] : "standard";
  const int subjects = argc > 2 ? std::atoi(argv[2]) : 3;
  registration::SphericalCorrespondenceOptions options;
  if (argc > 3) options.parameterization.authalic_iterations = std::atoi(argv[3]);
  const model::HandTemplate tpl = sim::BuildTemplate();
  const registration::SphericalParameterization tsp =
      registration::ComputeSphericalParameterization(tpl.mesh, options.parameterization, "template");
  printf("template %d vertices\n", tpl.mesh.NumVertices());
  Print("template", tsp);
  sim::SubjectOptions so = registration::testing::ScanlessSubjectOptions();
  so.preset = sim::ParsePosturePreset(preset);
  const sim::SubjectGenerator generator(tpl, so);
  double sum_mean = 0, sum_p95 = 0;
  for (int s = 0; s < subjects; ++s) {
    const sim::Subject subject = generator.Generate(7, s);
    const TriangleMesh scan = registration::testing::ScanLikeMesh(subject);
    const registration::SphericalCorrespondenceResult r =
        registration::ComputeSphericalCorrespondence(tpl.mesh, tsp, scan, options);
    const DistanceStats e = Summarize(VertexErrors(r.vertices, subject.posed.V));
    // Confidence against error: mean error of the most and least confident halves.
    std::vector<int> order(r.confidence.size());
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) { return r.confidence(a) > r.confidence(b); });
    const Eigen::VectorXd err = VertexErrors(r.vertices, subject.posed.V);
    double top = 0, bottom = 0;
    const size_t half = order.size() / 2;
    for (size_t i = 0; i < order.size(); ++i) (i < half ? top : bottom) += err(order[i]);
    printf("subject %d (%s): scan %d V | error mean %.2f mm p95 %.2f max %.2f | confident half %.2f, other half %.2f | "
           "correlation %.3f (runner-up %.3f) | scan %.2f s rotation %.2f s mapping %.2f s total %.2f s\n",
           s, preset.c_str(), scan.NumVertices(), e.mean, e.p95, e.max, top / half, bottom / (order.size() - half),
           r.correlation, r.runner_up_correlation, r.scan_seconds, r.rotation_seconds, r.mapping_seconds,
           r.total_seconds);
    Print("  scan", r.scan_parameterization);
    for (const auto& w : r.warnings) printf("  warning: %s\n", w.c_str());
    sum_mean += e.mean;
    sum_p95 += e.p95;
  }
  printf("%s over %d subjects: mean error %.2f mm, mean p95 %.2f mm\n", preset.c_str(), subjects, sum_mean / subjects,
         sum_p95 / subjects);
  return 0;
}
