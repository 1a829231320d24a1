// Registration of simulated scans (own topology, artefacts on): time per scan and the
// accuracy against the simulator's ground truth, averaged over the subjects run.
//   build/benchmarks/register_bench --benchmark_filter='Register/wide:0/left:0'
// Every iteration is a new subject (seed 1000 + iteration); its generation is not timed.
// Counters: correspondence error mean and p95 (registered vertex i vs the true place of
// template vertex i), registered-to-scan distance over matched vertices, joint error,
// all in mm and averaged over subjects; worst_* are the largest per-subject values.
#include <benchmark/benchmark.h>

#include <algorithm>

#include "core/surface_distance.h"
#include "model/bbw.h"
#include "register/registration.h"
#include "sim/subject_generator.h"
#include "sim/template_builder.h"

namespace {

const hs::model::HandTemplate& Template() {
  static const hs::model::HandTemplate t = hs::sim::BuildTemplate();
  return t;
}

const hs::model::SkinningWeights& Weights() {
  static const hs::model::SkinningWeights w = hs::model::ComputeSkinningWeights(Template());
  return w;
}

void BM_Register(benchmark::State& state) {
  hs::sim::SubjectOptions so;
  so.preset = state.range(0) ? hs::sim::PosturePreset::kWide : hs::sim::PosturePreset::kStandard;
  so.left_hand_fraction = state.range(1) ? 1.0 : 0.0;
  const hs::sim::SubjectGenerator generator(Template(), so);
  hs::reg::RegistrationOptions ro;
  if (state.range(0)) {  // the CLI's --preset wide
    ro.pose.sweeps = 12;
    ro.pose.start_distance_mm = 30.0;
  }
  Weights();
  double corr = 0, p95 = 0, surf = 0, surf_all = 0, joints = 0, worst_corr = 0, worst_p95 = 0, worst_joints = 0;
  int n = 0, chirality_ok = 0;
  for (auto _ : state) {
    state.PauseTiming();
    const hs::sim::Subject s = generator.Generate(1000 + n, 0);
    state.ResumeTiming();
    const hs::reg::RegistrationResult r = hs::reg::RegisterScan(Template(), Weights(), s.scan, ro);
    state.PauseTiming();
    const hs::DistanceStats c = hs::Summarize(hs::VertexErrors(r.registered.V, s.posed.V));
    const double j = (r.joints - s.joints).rowwise().norm().mean();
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
}
BENCHMARK(BM_Register)
    ->ArgNames({"wide", "left"})
    ->Args({0, 0})
    ->Args({1, 0})
    ->Args({0, 1})
    ->Iterations(10)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
