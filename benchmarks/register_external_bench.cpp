// Registration of hands the simulator did not make (../shared/external-hands/, or any folder
// laid out alike): per hand and variant the digits found on the scan, the registration's
// self-check verdict, the tip and hand-only surface figures of tests/register/external_hands.h,
// the time, and with --model the SSM fit RMSE of the posture-corrected registration.
//   build/benchmarks/register_external_bench [--prior none|population|both] [--variant all|as-given|mirrored|turned|remeshed-1mm|remeshed-3mm]
//       [--only NAME] [--model M.hsm] [--json OUT.json]
// --prior both registers every case with and without the prior, side by side.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <optional>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "core/timing.h"
#include "model/bbw.h"
#include "model/model_file.h"
#include "model/posture_correction.h"
#include "model/ssm_fit.h"
#include "core/surface_distance.h"
#include "register/registration.h"
#include "sim/subject_generator.h"
#include "sim/template_builder.h"
#include "tests/register/external_hands.h"

namespace {

using namespace hs;
using reg::testing::ExternalFigures;
using reg::testing::ExternalHand;
using reg::testing::Variant;

struct Row {
  std::string name;
  bool prior = false;
  std::string outcome;  // "registered", or the error
  reg::RegistrationResult result;
  ExternalFigures figures;
  double fit_rmse_mm = -1;
  double seconds = 0;
};

void Print(const Row& r) {
  if (r.outcome != "registered") {
    std::printf("%-40s prior %d  FAILED: %s\n", r.name.c_str(), r.prior, r.outcome.c_str());
    return;
  }
  const ExternalFigures& f = r.figures;
  std::printf("%-40s prior %d  %-5s tips %5.1f %5.1f %5.1f %5.1f %5.1f | scan->reg %.3f/%.3f reg->scan %.3f/%.3f | "
              "(with cap %.3f/%.3f) | fit %.2f | %s | %.1f s\n",
              r.name.c_str(), r.prior, reg::ChiralityName(r.result.chirality), f.tip_mm[0], f.tip_mm[1], f.tip_mm[2],
              f.tip_mm[3], f.tip_mm[4], f.scan_to_registered.mean, f.scan_to_registered.p95, f.registered_to_scan.mean,
              f.registered_to_scan.p95, f.registered_to_scan_with_cap.mean, f.registered_to_scan_with_cap.p95, r.fit_rmse_mm, r.result.check.VerdictName(), r.seconds);
  const reg::RegistrationTimings& t = r.result.seconds;
  std::printf("      seconds: digits %.2f align %.2f (other tries included) pose %.2f nicp %.2f report %.2f; wrist ring %.1f mm distal of the cut%s\n", t.digits,
              t.align, t.pose, t.nicp, t.report, r.result.wrist_offset_mm, r.result.wrist_pulled_to_cut ? ", pulled" : "");
  for (const std::string& w : r.result.warnings)
    if (w.find("tries") != std::string::npos) std::printf("      %s\n", w.c_str());
  for (const std::string& reason : r.result.check.reasons) std::printf("      check: %s\n", reason.c_str());
  if (!r.result.scan_digits.found) std::printf("      digits: %s\n", r.result.scan_digits.reason.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"registration of externally made hands"};
  std::string hands_dir = reg::testing::ExternalHandsFolder().string(), prior_mode = "both", variant_name = "as-given",
              only, model_path, json_out;
  app.add_option("--hands", hands_dir, "folder with index.json, *.obj and *.joints.json")->capture_default_str();
  app.add_option("--prior", prior_mode, "none | population | both")->capture_default_str();
  app.add_option("--variant", variant_name, "all | as-given | mirrored | turned | remeshed-1mm | remeshed-3mm")
      ->capture_default_str();
  app.add_option("--only", only, "only the person of this name");
  app.add_option("--model", model_path, "shape model (.hsm) for the fit RMSE");
  app.add_option("--json", json_out, "write every row here");
  std::vector<int> sim_seeds;
  app.add_option("--sim-seeds", sim_seeds, "instead: simulated scan-like meshes of these seeds (standard preset), "
                                          "with their correspondence error");
  std::vector<double> sim_cuts;
  app.add_option("--sim-cut", sim_cuts, "with --sim-seeds: also each scan cut open this many mm proximal of the "
                                       "wrist (0: at the wrist; the simulated forearm is 15 to 60 mm long)");
  double wrist_cut_reach_mm = reg::RegistrationOptions{}.wrist_cut_reach_mm;
  app.add_option("--wrist-cut-reach", wrist_cut_reach_mm, "RegistrationOptions::wrist_cut_reach_mm (0: no pull)")
      ->capture_default_str();
  bool no_digits = false;
  app.add_flag("--no-digits", no_digits, "align by the principal axes, not by the digits found on the scan");
  std::string save_dir;
  app.add_option("--save", save_dir, "write each registration here as NAME_priorP.ply (template topology)");
  CLI11_PARSE(app, argc, argv);
  try {
    std::vector<Variant> variants;
    for (Variant v : {Variant::kAsGiven, Variant::kMirrored, Variant::kTurned, Variant::kRemeshed,
                      Variant::kRemeshedCoarse})
      if (variant_name == "all" || variant_name == reg::testing::VariantName(v)) variants.push_back(v);
    if (variants.empty()) throw InputError(Concat("--variant ", variant_name, " is not known"));
    std::vector<bool> priors;
    if (prior_mode == "none" || prior_mode == "both") priors.push_back(false);
    if (prior_mode == "population" || prior_mode == "both") priors.push_back(true);
    if (priors.empty()) throw InputError(Concat("--prior ", prior_mode, " is not one of none, population, both"));

    const model::HandTemplate t = sim::BuildTemplate();
    const model::SkinningWeights weights = model::ComputeSkinningWeights(t);
    const reg::ShapePrior prior = reg::ShapePriorFromModel(sim::PopulationShapeModel(t, 60, 7000), t);
    std::optional<model::ModelFile> model;
    std::optional<model::PostureCorrector> corrector;
    if (!model_path.empty()) {
      model = model::ReadModelFile(model_path, t.id);
      corrector.emplace(t, weights);
    }
    nlohmann::json rows = nlohmann::json::array();
    for (const int seed : sim_seeds) {
      const sim::Subject subject = sim::SubjectGenerator(t, sim::SubjectOptions{}).Generate(seed, 0);
      const reg::testing::Plane wrist_plane = reg::testing::WristCapPlane(subject.posed, reg::WristCapVertices(t));
      std::vector<std::optional<double>> cuts = {std::nullopt};
      for (const double c : sim_cuts) cuts.emplace_back(c);
      for (const std::optional<double>& cut : cuts)
      for (const bool with_prior : priors) {
        reg::RegistrationOptions o;
        if (with_prior) o.shape_prior = &prior;
        o.alignment.use_digits = !no_digits;
        o.wrist_cut_reach_mm = wrist_cut_reach_mm;
        const TriangleMesh scan = cut ? reg::testing::CutOpen(subject.scan, wrist_plane.point - *cut * wrist_plane.normal,
                                                              wrist_plane.normal)
                                      : subject.scan;
        const reg::RegistrationResult r = reg::RegisterScan(t, weights, scan, o);
        const DistanceStats e = Summarize(VertexErrors(r.registered.V, subject.posed.V));
        std::printf("sim %d%s prior %d: corr mean %.3f p95 %.3f | %s | wrist ring %.1f mm distal of the cut%s | %.1f s\n",
                    seed, cut ? Concat(" cut ", *cut, " mm").c_str() : "", with_prior, e.mean, e.p95,
                    r.check.VerdictName(), r.wrist_offset_mm, r.wrist_pulled_to_cut ? ", pulled" : "",
                    r.seconds.total);
        std::fflush(stdout);
        for (const std::string& w : r.warnings)
          if (w.find("tries") != std::string::npos) std::printf("      %s\n", w.c_str());
        for (const std::string& reason : r.check.reasons) std::printf("      check: %s\n", reason.c_str());
        for (const std::string& note : r.check.notes) std::printf("      note: %s\n", note.c_str());
      }
    }
    for (const ExternalHand& hand : reg::testing::LoadExternalHands(hands_dir)) {
      if (!sim_seeds.empty()) break;
      if (!only.empty() && hand.name != only) continue;
      for (const Variant v : variants) {
        const ExternalHand h = reg::testing::MakeVariant(hand, v);
        for (const bool with_prior : priors) {
          Row row;
          row.name = h.name;
          row.prior = with_prior;
          reg::RegistrationOptions o;
          if (with_prior) o.shape_prior = &prior;
          o.alignment.use_digits = !no_digits;
          o.wrist_cut_reach_mm = wrist_cut_reach_mm;
        o.wrist_cut_reach_mm = wrist_cut_reach_mm;
          const auto start = std::chrono::steady_clock::now();
          try {
            row.result = reg::RegisterScan(t, weights, h.mesh, o);
            row.outcome = "registered";
          } catch (const std::exception& e) {
            row.outcome = e.what();
          }
          row.seconds = SecondsSince(start);
          if (row.outcome == "registered") {
            row.figures = reg::testing::MeasureExternal(row.result.registered, t.mesh.labels, reg::WristCapVertices(t), h);
            if (!save_dir.empty()) {
              std::filesystem::create_directories(save_dir);
              std::string file = row.name;
              std::replace(file.begin(), file.end(), '/', '_');
              WriteMesh(std::filesystem::path(save_dir) / Concat(file, "_prior", with_prior, ".ply"),
                        row.result.registered);
            }
            if (model) {
              Vertices V = row.result.registered.V;
              if (row.result.chirality == reg::Chirality::kLeft) V.col(0) *= -1;
              const model::PostureCorrectionResult c = corrector->Correct(V);
              row.fit_rmse_mm = model::SsmFitter(model->model).Fit(c.V).rmse_mm;
            }
          }
          Print(row);
          std::fflush(stdout);
          const ExternalFigures& f = row.figures;
          rows.push_back({{"hand", row.name},
                          {"prior", row.prior},
                          {"outcome", row.outcome},
                          {"chirality", reg::ChiralityName(row.result.chirality)},
                          {"tip_mm", f.tip_mm},
                          {"worst_tip_mm", f.worst_tip_mm},
                          {"scan_to_registered_mm", ToJson(f.scan_to_registered)},
                          {"registered_to_scan_mm", ToJson(f.registered_to_scan)},
                          {"registered_to_scan_with_cap_mm", ToJson(f.registered_to_scan_with_cap)},
                          {"fit_rmse_mm", row.fit_rmse_mm},
                          {"check", row.result.check.ToJson()},
                          {"digits", row.result.scan_digits.ToJson()},
                          {"seconds", row.seconds}});
        }
      }
    }
    if (!json_out.empty()) WriteJson(json_out, rows);
  } catch (const std::exception& e) {
    std::cerr << "register_external_bench: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
