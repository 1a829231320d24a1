// Figures for docs/REGISTRATION_SPHERICAL.md:
//   spherical_tool [standard|wide] [subjects] [authalic_iterations] [noflow] [nicp]
//     variants: [time=T] (authalic flow time) [norecentre]
//     [hks=t1,t2,..] [fine|coarse] (flow levels) [lambda=F] (step smoothing F x t) [iters=N]
// Parameterises the template, then for each simulated subject builds a watertight genus-0
// scan-like mesh (spherical_test_meshes.h) and reports the correspondence error against the
// subject's ground truth and the time per stage: of the rotation alone, and after the optical
// flow on the sphere (unless `noflow`). With `nicp`, the spherical map seeds the registration
// (reg::RegisterScan, method spherical: NICP from the initial map), and the standard
// registration (align + pose + NICP, no shape prior) runs on the same mesh for comparison.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <numeric>
#include <string>

#include "core/surface_distance.h"
#include "model/bbw.h"
#include "model/skeleton.h"
#include "register/registration.h"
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

// The map of the rotation alone: each rotated template sphere point carried to the scan.
Vertices RotationOnlyMap(const registration::SphericalParameterization& tsp, const TriangleMesh& scan,
                         const registration::SphericalCorrespondenceResult& r) {
  const SurfaceQuery q(TriangleMesh{r.scan_parameterization.sphere, scan.F, {}, {}, {}});
  Vertices out(tsp.sphere.rows(), 3);
#pragma omp parallel for
  for (int i = 0; i < static_cast<int>(tsp.sphere.rows()); ++i) {
    const SurfaceQuery::Hit h = q.Closest(r.scan_sphere_from_template_sphere * tsp.sphere.row(i).transpose());
    Eigen::RowVector3d p = Eigen::RowVector3d::Zero();
    for (int k = 0; k < 3; ++k) p += h.barycentric(k) * scan.V.row(scan.F(h.face, k));
    out.row(i) = p;
  }
  return out;
}

struct Sums {
  double mean = 0, p95 = 0, joints = 0, seconds = 0;
  int n = 0;
  void Add(double m, double p, double j, double s) { mean += m, p95 += p, joints += j, seconds += s, ++n; }
  void Print(const char* what) const {
    if (n) printf("  %-28s mean %.2f mm, p95 %.2f mm, joints %.2f mm, %.1f s (means over %d subjects)\n", what, mean / n,
                  p95 / n, joints / n, seconds / n, n);
  }
};
}  // namespace

int main(int argc, char** argv) {
  const std::string preset = argc > 1 ? argv[1] : "standard";
  const int subjects = argc > 2 ? std::atoi(argv[2]) : 3;
  registration::SphericalCorrespondenceOptions options;
  bool nicp = false;
  for (int a = 3; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "noflow") options.refine_by_flow = false;
    else if (arg == "nicp") nicp = true;
    else if (arg == "norecentre") options.parameterization.authalic_recentre = false;
    else if (arg == "fine") options.flow.smoothing_times = {0.01, 0.003, 0.001, 0.0003}, options.flow.iterations_per_level = 8;
    else if (arg == "coarse") options.flow.smoothing_times = {0.03, 0.01, 0.003, 0.001};
    else if (arg.rfind("hks=", 0) == 0) {
      options.parameterization.hks_times.clear();
      for (size_t pos = 4; pos < arg.size();) {
        const size_t end = std::min(arg.find(',', pos), arg.size());
        options.parameterization.hks_times.push_back(std::atof(arg.substr(pos, end - pos).c_str()));
        pos = end + 1;
      }
    } else if (arg.rfind("lambda=", 0) == 0) {
      options.flow.step_smoothing.clear();
      for (double t : options.flow.smoothing_times) options.flow.step_smoothing.push_back(std::atof(arg.c_str() + 7) * t);
    } else if (arg.rfind("iters=", 0) == 0) options.flow.iterations_per_level = std::atoi(arg.c_str() + 6);
    else if (arg.rfind("time=", 0) == 0) options.parameterization.authalic_time = std::atof(arg.c_str() + 5);
    else options.parameterization.authalic_iterations = std::atoi(argv[a]);
  }
  const model::HandTemplate tpl = sim::BuildTemplate();
  const registration::SphericalParameterization tsp =
      registration::ComputeSphericalParameterization(tpl.mesh, options.parameterization, "template");
  printf("template %d vertices\n", tpl.mesh.NumVertices());
  Print("template", tsp);
  model::SkinningWeights weights;
  if (nicp) weights = model::ComputeSkinningWeights(tpl);
  sim::SubjectOptions so = registration::testing::ScanlessSubjectOptions();
  so.preset = sim::ParsePosturePreset(preset);
  const sim::SubjectGenerator generator(tpl, so);
  Sums rotation, flow, spherical_nicp, plain_nicp;
  for (int s = 0; s < subjects; ++s) {
    const sim::Subject subject = generator.Generate(7, s);
    const TriangleMesh scan = registration::testing::ScanLikeMesh(subject);
    const registration::SphericalCorrespondenceResult r =
        registration::ComputeSphericalCorrespondence(tpl.mesh, tsp, scan, options);
    const Eigen::VectorXd err = VertexErrors(r.vertices, subject.posed.V);
    const DistanceStats e = Summarize(err);
    const Vertices rotation_map = RotationOnlyMap(tsp, scan, r);
    const DistanceStats e0 = Summarize(VertexErrors(rotation_map, subject.posed.V));
    const double j0 = (model::EstimateKeyPoints(tpl, rotation_map) - subject.joints).rowwise().norm().mean();
    const double j1 = (model::EstimateKeyPoints(tpl, r.vertices) - subject.joints).rowwise().norm().mean();
    // Confidence against error: mean error of the most and least confident halves.
    std::vector<int> order(r.confidence.size());
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) { return r.confidence(a) > r.confidence(b); });
    double top = 0, bottom = 0;
    const size_t half = order.size() / 2;
    for (size_t i = 0; i < order.size(); ++i) (i < half ? top : bottom) += err(order[i]);
    const double before_flow = r.total_seconds - r.flow_seconds - r.mapping_seconds;
    printf("subject %d (%s): scan %d V | rotation only: mean %.2f mm p95 %.2f max %.2f joints %.2f | final: mean %.2f "
           "mm p95 %.2f max %.2f joints %.2f | confident half %.2f, other half %.2f | correlation %.3f (runner-up "
           "%.3f) | scan %.2f s rotation %.2f s flow %.2f s (%d it, misfit %.4f -> %.4f; "
           "flips %d -> %d) mapping "
           "%.2f s total %.2f s\n",
           s, preset.c_str(), scan.NumVertices(), e0.mean, e0.p95, e0.max, j0, e.mean, e.p95, e.max, j1, top / half,
           bottom / (order.size() - half), r.correlation, r.runner_up_correlation, r.scan_seconds, r.rotation_seconds,
           r.flow_seconds, r.flow.iterations, r.flow.initial_misfit, r.flow.final_misfit, r.flow.flipped_faces_before,
           r.flow.flipped_faces, r.mapping_seconds, r.total_seconds);
    Print("  scan", r.scan_parameterization);
    for (const auto& w : r.warnings) printf("  warning: %s\n", w.c_str());
    rotation.Add(e0.mean, e0.p95, j0, before_flow);
    flow.Add(e.mean, e.p95, j1, r.total_seconds);
    if (nicp) {
      reg::RegistrationOptions ro = reg::RegistrationOptionsForPreset(preset);
      ro.method = reg::RegistrationMethod::kSpherical;
      reg::InitialCorrespondence initial;
      initial.V = r.vertices;
      try {
        const reg::RegistrationResult g = reg::RegisterScan(tpl, weights, scan, ro, &initial);
        const DistanceStats c = Summarize(VertexErrors(g.registered.V, subject.posed.V));
        const double j = (g.joints - subject.joints).rowwise().norm().mean();
        printf("  spherical + NICP: mean %.2f mm p95 %.2f max %.2f joints %.2f | surface matched %.3f mm | NICP %.2f s "
               "total %.2f s (+ spherical %.2f s)\n",
               c.mean, c.p95, c.max, j, g.residual_matched.mean, g.seconds.nicp, g.seconds.total, r.total_seconds);
        spherical_nicp.Add(c.mean, c.p95, j, g.seconds.total + r.total_seconds);
      } catch (const std::exception& ex) {
        printf("  spherical + NICP failed: %s\n", ex.what());
      }
      ro.method = reg::RegistrationMethod::kNicp;
      try {
        const reg::RegistrationResult g = reg::RegisterScan(tpl, weights, scan, ro);
        const DistanceStats c = Summarize(VertexErrors(g.registered.V, subject.posed.V));
        const double j = (g.joints - subject.joints).rowwise().norm().mean();
        printf("  NICP alone (align + pose + NICP): mean %.2f mm p95 %.2f max %.2f joints %.2f | total %.2f s\n", c.mean,
               c.p95, c.max, j, g.seconds.total);
        plain_nicp.Add(c.mean, c.p95, j, g.seconds.total);
      } catch (const std::exception& ex) {
        printf("  NICP alone failed: %s\n", ex.what());
      }
    }
    fflush(stdout);
  }
  printf("%s over %d subjects:\n", preset.c_str(), subjects);
  rotation.Print("rotation only:");
  if (options.refine_by_flow) flow.Print("rotation + flow:");
  spherical_nicp.Print("spherical + NICP:");
  plain_nicp.Print("NICP alone:");
  return 0;
}
