// Registration of hands the simulator did not make (../shared/external-hands/, or any folder
// laid out alike): per hand and variant the digits found on the scan, the registration's
// self-check verdict, the tip and hand-only surface figures of tests/register/external_hands.h,
// the time, and with --model the SSM fit RMSE of the posture-corrected registration.
//   build/benchmarks/register_external_bench [--prior none|population|both] [--variant all|as-given|mirrored|turned|remeshed-1mm|remeshed-3mm]
//       [--only NAME] [--model M.hsm] [--json OUT.json]
//   build/benchmarks/register_external_bench --sim-seeds 1000 1001 [--sim-preset NAME] [--sim-hand-length MM]
//       [--sim-left] [--sim-forearm MM] [--digits-only] [--prior ...]
// --prior both registers every case with and without the prior, side by side. --sim-seeds
// registers simulated scan-like meshes instead and measures them against their truth: the
// digits found on the scan against the true fingertips, the correspondence error, the
// registered fingertips, and whether a wrong registration was reported ok.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <cmath>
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
#include "model/hand_topology.h"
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

// The digits found on a simulated scan against the subject's true fingertips (the
// simulator's distal bone ends, world frame): each found tip's distance to its digit's true
// tip, and whether every found digit is nearest its own true tip and within 12 mm of it.
struct SimDigits {
  std::array<double, 5> tip_mm{-1, -1, -1, -1, -1};
  bool right = false;
};

SimDigits MeasureSimDigits(const reg::ScanDigits& d, const sim::Subject& s) {
  SimDigits out;
  if (!d.found) return out;
  out.right = true;
  for (int k = 0; k < 5; ++k) {
    int nearest = 0;
    double best = 1e30;
    for (int j = 0; j < 5; ++j) {
      const double e = (d.digits[k].tip - s.anatomical_joints.row(model::kNumJoints + j).transpose()).norm();
      if (j == k) out.tip_mm[k] = e;
      if (e < best) {
        best = e;
        nearest = j;
      }
    }
    out.right = out.right && nearest == k && out.tip_mm[k] < 12.0;
  }
  return out;
}

const char* kDigitLetters = "TIMRL";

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
  app.add_option("--sim-seeds", sim_seeds, "instead: simulated scan-like meshes of these seeds (subject 0 of each), "
                                          "with their correspondence error");
  std::vector<double> sim_cuts;
  app.add_option("--sim-cut", sim_cuts, "with --sim-seeds: also each scan cut open this many mm proximal of the "
                                       "wrist (0: at the wrist; the simulated forearm is 15 to 60 mm long)");
  double wrist_cut_reach_mm = reg::RegistrationOptions{}.wrist_cut_reach_mm;
  app.add_option("--wrist-cut-reach", wrist_cut_reach_mm, "RegistrationOptions::wrist_cut_reach_mm (0: no pull)")
      ->capture_default_str();
  std::string sim_preset = "standard";
  double sim_hand_length = 0, sim_forearm = -1;
  bool sim_left = false, digits_only = false;
  app.add_option("--sim-preset", sim_preset, "posture preset of the simulated hands (standard, wide, relaxed, adducted, "
                                            "pointing, pinching)")->capture_default_str();
  app.add_option("--sim-hand-length", sim_hand_length, "simulated hands scaled to this hand length, mm (0: as sampled)")
      ->capture_default_str();
  app.add_flag("--sim-left", sim_left, "simulated left hands");
  app.add_option("--sim-forearm", sim_forearm, "forearm stub of the simulated scans, mm (-1: the simulator's 15 to 60)")
      ->capture_default_str();
  app.add_flag("--digits-only", digits_only, "simulated hands: only the digits found on the scan, no registration");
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
    const bool registering = sim_seeds.empty() || !digits_only;
    const model::SkinningWeights weights = registering ? model::ComputeSkinningWeights(t) : model::SkinningWeights{};
    const reg::ShapePrior prior = registering && priors.back()
                                      ? reg::ShapePriorFromModel(sim::PopulationShapeModel(t, 60, 7000), t)
                                      : reg::ShapePrior{};
    std::optional<model::ModelFile> model;
    std::optional<model::PostureCorrector> corrector;
    if (!model_path.empty()) {
      model = model::ReadModelFile(model_path, t.id);
      corrector.emplace(t, weights);
    }
    nlohmann::json rows = nlohmann::json::array();
    sim::SubjectOptions sim_options;
    sim_options.preset = sim::ParsePosturePreset(sim_preset);
    sim_options.hand_length = sim_hand_length;
    sim_options.left_hand_fraction = sim_left ? 1.0 : 0.0;
    if (sim_forearm >= 0) sim_options.artefacts.forearm_min = sim_options.artefacts.forearm_max = sim_forearm;
    sim_options.Check();
    const sim::SubjectGenerator generator(t, sim_options);
    int sim_digits_right = 0, sim_rows = 0, sim_wrong = 0, sim_wrong_ok = 0;
    for (const int seed : sim_seeds) {
      const sim::Subject subject = generator.Generate(seed, 0);
      const std::string name = Concat("sim ", seed, " ", sim_preset, " ", static_cast<int>(subject.shape.hand_length + 0.5),
                                      " mm", subject.left ? " left" : "");
      const reg::ScanDigits digits = reg::FindScanDigits(subject.scan);
      const SimDigits sd = MeasureSimDigits(digits, subject);
      sim_digits_right += sd.right ? 1 : 0;
      std::printf("%-36s digits %s", name.c_str(), digits.found ? (sd.right ? "right" : "WRONG") : "not found");
      if (digits.found)
        std::printf(" tips %5.1f %5.1f %5.1f %5.1f %5.1f, thumb margin %.1f mm%s", sd.tip_mm[0], sd.tip_mm[1],
                    sd.tip_mm[2], sd.tip_mm[3], sd.tip_mm[4], digits.thumb_margin_mm,
                    digits.thumb_thickest ? " thickest" : "");
      else
        std::printf(" (%s)", digits.reason.c_str());
      std::printf(", %d branches, %.2f s\n", digits.num_branches, digits.seconds);
      nlohmann::json row = {{"case", name},
                            {"seed", seed},
                            {"preset", sim_preset},
                            {"hand_length_mm", subject.shape.hand_length},
                            {"left", subject.left},
                            {"digits", digits.ToJson()},
                            {"digits_right", sd.right},
                            {"digit_tip_mm", sd.tip_mm}};
      std::fflush(stdout);
      if (digits_only) {
        rows.push_back(row);
        continue;
      }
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
        const auto start = std::chrono::steady_clock::now();
        std::string outcome = "registered";
        reg::RegistrationResult r;
        try {
          r = reg::RegisterScan(t, weights, scan, o);
        } catch (const std::exception& e) {
          outcome = e.what();
        }
        const double seconds = SecondsSince(start);
        ++sim_rows;
        nlohmann::json reg_row = row;
        if (cut) reg_row["cut_proximal_of_wrist_mm"] = *cut;
        reg_row["prior"] = with_prior;
        reg_row["outcome"] = outcome;
        reg_row["seconds"] = seconds;
        if (outcome != "registered") {
          std::printf("      prior %d: FAILED: %s (%.1f s)\n", with_prior, outcome.c_str(), seconds);
          rows.push_back(reg_row);
          continue;
        }
        // Wrong by the truth: correspondence mean over 2 mm, p95 over 5 mm, or a fingertip
        // (the template's vertex sets on both) over 5 mm off.
        const DistanceStats e = Summarize(VertexErrors(r.registered.V, subject.posed.V));
        std::array<double, 5> tip{};
        double worst_tip = 0;
        for (int k = 0; k < 5; ++k) {
          tip[k] = (r.joints.row(model::kNumJoints + k) - subject.joints.row(model::kNumJoints + k)).norm();
          worst_tip = std::max(worst_tip, tip[k]);
        }
        const bool wrong = e.mean > 2.0 || e.p95 > 5.0 || worst_tip > 5.0;
        const bool wrong_ok = wrong && r.check.verdict == reg::Verdict::kOk;
        sim_wrong += wrong ? 1 : 0;
        sim_wrong_ok += wrong_ok ? 1 : 0;
        std::printf("      prior %d%s: %-5s corr mean %.3f p95 %.3f | tips", with_prior,
                    cut ? Concat(", cut ", *cut, " mm proximal of the wrist").c_str() : "", reg::ChiralityName(r.chirality),
                    e.mean, e.p95);
        for (int k = 0; k < 5; ++k) std::printf(" %c %.1f", kDigitLetters[k], tip[k]);
        std::printf(" | %-6s %-6s | %.1f s%s\n", wrong ? "wrong" : "right", r.check.VerdictName(), seconds,
                    wrong_ok ? "   <-- WRONG BUT OK" : "");
        if (std::isfinite(r.wrist_offset_mm))
          std::printf("        wrist ring %.1f mm distal of the cut%s\n", r.wrist_offset_mm,
                      r.wrist_pulled_to_cut ? ", pulled" : "");
        for (const std::string& w : r.warnings)
          if (w.find("tries") != std::string::npos) std::printf("        %s\n", w.c_str());
        for (const std::string& reason : r.check.reasons) std::printf("        check: %s\n", reason.c_str());
        for (const std::string& note : r.check.notes) std::printf("        note: %s\n", note.c_str());
        std::fflush(stdout);
        reg_row["chirality"] = reg::ChiralityName(r.chirality);
        reg_row["correspondence_mm"] = ToJson(e);
        reg_row["registered_tip_mm"] = tip;
        reg_row["wrong"] = wrong;
        reg_row["check"] = r.check.ToJson();
        rows.push_back(reg_row);
      }
    }
    if (!sim_seeds.empty())
      std::printf("%s, %s mm: digits right on %d of %zu; registrations %d, %d wrong by the truth, %d of them ok\n",
                  sim_preset.c_str(), sim_hand_length > 0 ? Concat(sim_hand_length).c_str() : "sampled",
                  sim_digits_right, sim_seeds.size(), sim_rows, sim_wrong, sim_wrong_ok);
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
