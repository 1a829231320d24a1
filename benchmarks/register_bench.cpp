// Registration of simulated scans (own topology, artefacts on): time per scan and the
// accuracy against the simulator's ground truth, averaged over the subjects run; and the
// SSM check (registered vs true correspondence into posture correction and PCA).
//   build/benchmarks/register_bench --benchmark_filter='Register/wide:0/left:0/prior:1'
//   build/benchmarks/register_bench --benchmark_filter='RegisteredSsm'
// Every iteration of BM_Register is a new subject (seed 1000 + iteration); its generation
// is not timed. Counters: correspondence error mean and p95 (registered vertex i vs the
// true place of template vertex i), registered-to-scan distance over matched vertices,
// joint error, all in mm and averaged over subjects; worst_* are the largest per-subject
// values. prior:1 registers with the population shape prior: a PCA of 60 simulated hands
// (Generate(7000, i), disjoint from the benchmark's subjects). Per subject the stages' wall
// seconds and the process CPU seconds of the registration are printed too (cpu_seconds:
// their mean), so that a run on a loaded machine still says what a scan costs.
#include <benchmark/benchmark.h>

#include <time.h>

#include <algorithm>
#include <cstdio>

#include "core/surface_distance.h"
#include "model/bbw.h"
#include "model/mean_shape.h"
#include "model/posture_correction.h"
#include "model/ssm_evaluation.h"
#include "register/registration.h"
#include "sim/subject_generator.h"
#include "sim/template_builder.h"

namespace {

double ProcessCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

const hs::model::HandTemplate& Template() {
  static const hs::model::HandTemplate t = hs::sim::BuildTemplate();
  return t;
}

const hs::model::SkinningWeights& Weights() {
  static const hs::model::SkinningWeights w = hs::model::ComputeSkinningWeights(Template());
  return w;
}

const hs::reg::ShapePrior& Prior() {
  static const hs::reg::ShapePrior p =
      hs::reg::ShapePriorFromModel(hs::sim::PopulationShapeModel(Template(), 60, 7000), Template());
  return p;
}

hs::reg::RegistrationOptions Options(bool wide, bool prior) {
  hs::reg::RegistrationOptions ro = hs::reg::RegistrationOptionsForPreset(wide ? "wide" : "standard");
  if (prior) ro.shape_prior = &Prior();
  return ro;
}

void BM_Register(benchmark::State& state) {
  hs::sim::SubjectOptions so;
  so.preset = state.range(0) ? hs::sim::PosturePreset::kWide : hs::sim::PosturePreset::kStandard;
  so.left_hand_fraction = state.range(1) ? 1.0 : 0.0;
  const hs::sim::SubjectGenerator generator(Template(), so);
  const hs::reg::RegistrationOptions ro = Options(state.range(0) != 0, state.range(2) != 0);
  Weights();
  double corr = 0, p95 = 0, surf = 0, surf_all = 0, joints = 0, worst_corr = 0, worst_p95 = 0, worst_joints = 0;
  double cpu = 0, wall = 0;
  int n = 0, chirality_ok = 0;
  for (auto _ : state) {
    state.PauseTiming();
    const hs::sim::Subject s = generator.Generate(1000 + n, 0);
    state.ResumeTiming();
    const double cpu0 = ProcessCpuSeconds();
    const hs::reg::RegistrationResult r = hs::reg::RegisterScan(Template(), Weights(), s.scan, ro);
    const double cpu_scan = ProcessCpuSeconds() - cpu0;
    state.PauseTiming();
    const hs::DistanceStats c = hs::Summarize(hs::VertexErrors(r.registered.V, s.posed.V));
    const double j = (r.joints - s.joints).rowwise().norm().mean();
    std::fprintf(stderr,
                 "  subject %d: corr mean %.3f p95 %.3f joints %.3f surface %.3f | %.2f s (align %.2f pose %.2f nicp %.2f "
                 "report %.2f; prior fit: first pose %.2f match %.2f solve %.2f repose %.2f), cpu %.2f s\n",
                 1000 + n, c.mean, c.p95, j, r.residual_matched.mean, r.seconds.total, r.seconds.align, r.seconds.pose,
                 r.seconds.nicp, r.seconds.report, r.shape_fit.first_pose_seconds, r.shape_fit.match_seconds,
                 r.shape_fit.solve_seconds, r.shape_fit.repose_seconds, cpu_scan);
    cpu += cpu_scan;
    wall += r.seconds.total;
    corr += c.mean;
    p95 += c.p95;
    surf += r.residual_matched.mean;
    surf_all += r.residual_all.mean;
    joints += j;
    worst_corr = std::max(worst_corr, c.mean);
    worst_p95 = std::max(worst_p95, c.p95);
    worst_joints = std::max(worst_joints, j);
    chirality_ok += (r.chirality == hs::reg::Chirality::kLeft) == s.left ? 1 : 0;
    ++n;
    state.ResumeTiming();
  }
  state.counters["corr_mean"] = corr / n;
  state.counters["corr_p95"] = p95 / n;
  state.counters["surface_matched"] = surf / n;
  state.counters["surface_all"] = surf_all / n;
  state.counters["joints"] = joints / n;
  state.counters["worst_corr_mean"] = worst_corr;
  state.counters["worst_corr_p95"] = worst_p95;
  state.counters["worst_joints"] = worst_joints;
  state.counters["chirality_ok"] = static_cast<double>(chirality_ok) / n;
  state.counters["seconds_per_scan"] = wall / n;
  state.counters["cpu_seconds"] = cpu / n;
}
BENCHMARK(BM_Register)
    ->ArgNames({"wide", "left", "prior"})
    ->Args({0, 0, 1})
    ->Args({1, 0, 1})
    ->Args({0, 1, 1})
    ->Args({0, 0, 0})
    ->Args({1, 0, 0})
    ->Iterations(10)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

// LOO generalisation G(q) of a PCA built (posture correction, Algorithm 1 alignment) on
// posed meshes in template topology, q = 1 .. N - 1.
Eigen::VectorXd LooGeneralization(const std::vector<hs::Vertices>& posed) {
  hs::model::PostureCorrectionOptions pco;
  pco.template_thumb_cmc = Template().thumb_cmc;
  const hs::model::PostureCorrector corrector(Template(), Weights(), pco);
  std::vector<hs::Vertices> standard;
  for (const hs::Vertices& V : posed) standard.push_back(corrector.Correct(V).V);
  const hs::model::MeanShapeResult mean = hs::model::ComputeMeanShape(standard, Template().mesh.V);
  Eigen::MatrixXd X(3 * Template().mesh.NumVertices(), static_cast<Eigen::Index>(posed.size()));
  for (size_t i = 0; i < posed.size(); ++i) X.col(static_cast<Eigen::Index>(i)) = hs::FlattenVertices(mean.aligned[i]);
  hs::model::EvaluationOptions eo;
  eo.specificity = false;
  hs::model::MethodSpec pca{"pca", {}};
  return hs::model::EvaluateModels(hs::model::ComputeTrainingSpan(X), {pca}, eo).methods[0].generalization_mean;
}

// The SSM stage fed with registered scans instead of the true correspondence: the
// difference of the LOO generalisation curves (issue 4: < 0.3 mm). 12 subjects
// (seed 2000 + i), standard preset, right hands, one registration each.
void BM_RegisteredSsm(benchmark::State& state) {
  const int count = 12;
  const hs::sim::SubjectGenerator generator(Template(), {});
  const hs::reg::RegistrationOptions ro = Options(false, state.range(0) != 0);
  for (auto _ : state) {
    std::vector<hs::Vertices> truth, registered;
    for (int i = 0; i < count; ++i) {
      const hs::sim::Subject s = generator.Generate(2000 + i, 0);
      truth.push_back(s.posed.V);
      registered.push_back(hs::reg::RegisterScan(Template(), Weights(), s.scan, ro).registered.V);
    }
    const Eigen::VectorXd g_truth = LooGeneralization(truth), g_reg = LooGeneralization(registered);
    double max_diff = 0, mean_diff = 0;
    for (int q = 0; q < g_truth.size(); ++q) {
      const double d = g_reg(q) - g_truth(q);
      std::fprintf(stderr, "  q %2d: G truth %.3f registered %.3f (diff %+.3f mm)\n", q + 1, g_truth(q), g_reg(q), d);
      max_diff = std::max(max_diff, std::abs(d));
      mean_diff += std::abs(d) / g_truth.size();
    }
    state.counters["max_abs_diff_mm"] = max_diff;
    state.counters["mean_abs_diff_mm"] = mean_diff;
    state.counters["g_truth_q1"] = g_truth(0);
    state.counters["g_registered_q1"] = g_reg(0);
  }
}
BENCHMARK(BM_RegisteredSsm)->ArgNames({"prior"})->Arg(1)->Arg(0)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
