// handstation model fit-posed: a hand in template topology, in any posture, to the
// posture-invariant model and back (the paper's Section 5 and Fig. 14) in one step:
// estimate its skeleton, correct its posture, fit the model, restore the posture.
#include <chrono>
#include <iostream>
#include <memory>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/surface_distance.h"
#include "model/hand_template.h"
#include "model/model_file.h"
#include "model/posture_correction.h"
#include "model/skinning.h"
#include "model/ssm_fit.h"
#include "station/commands.h"
#include "station/template_hand.h"
#include "station/model_bundle.h"

namespace hs::station {

namespace {

struct FitPosedArgs {
  std::string model, template_dir, weights, in, out_standard, out_restored, report;
  int components = 20;
  double prior_weight = 0;
};

void RunFitPosed(const FitPosedArgs& a) {
  const auto start = std::chrono::steady_clock::now();
  ModelBundle bundle = LoadModelBundle(a.model, a.template_dir, a.weights);
  const model::ModelFile& file = bundle.file;
  const model::HandTemplate& t = bundle.hand_template;
  const model::PostureCorrector corrector(t, std::move(bundle.weights));
  // A left-hand registration is corrected and fitted mirrored, and restored as a left hand.
  const TemplateTopologyHand input = ReadTemplateTopologyHand(a.in, t);
  const model::PostureCorrectionResult corrected = corrector.Correct(input.V);
  model::FitOptions fit_options;
  fit_options.num_components = a.components;
  fit_options.prior_weight = a.prior_weight;
  const model::FitResult fit = model::SsmFitter(file.model, fit_options).Fit(corrected.V);
  const Vertices restored = corrector.Restore(fit.fitted_in_input, corrected.corrected_from_posed);
  const Eigen::VectorXd restored_error = VertexErrors(restored, input.V);

  if (!a.out_standard.empty()) WriteMesh(a.out_standard, OnInputSide(t, fit.fitted_in_input, false));
  WriteMesh(a.out_restored, OnInputSide(t, restored, input.mirrored));
  nlohmann::json report = {
      {"command", "model fit-posed"},
      {"input", a.in},
      {"model", a.model},
      {"template_id", t.id},
      {"mirrored", input.mirrored},
      {"posture_correction", corrected.ReportJson()},
      {"fit", {{"components", a.components},
               {"prior_weight_mm2", a.prior_weight},
               {"rmse_mm", fit.rmse_mm},
               {"max_error_mm", fit.max_error_mm},
               {"iterations", fit.iterations},
               {"converged", fit.converged},
               {"note", "fit of the model to the posture-corrected input (standard posture)"}}},
      {"restored", {{"vertex_error_mm", ToJson(Summarize(restored_error))},
                    {"rmse_mm", std::sqrt(restored_error.squaredNorm() / restored_error.size())},
                    {"note", "fitted model put back into the input's posture, against the input"}}},
      {"outputs", {{"standard", a.out_standard}, {"restored", a.out_restored}}},
      {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()}};
  const std::string report_path = a.report.empty() ? a.out_restored + ".json" : a.report;
  WriteJson(report_path, report);
  std::cout << "fit " << a.components << " components: RMSE " << fit.rmse_mm << " mm in the standard posture, "
            << report["restored"]["rmse_mm"].get<double>() << " mm restored to the input posture -> " << report_path
            << "\n";
}

}  // namespace

void RegisterModelChainCommands(CLI::App& model_group) {
  auto a = std::make_shared<FitPosedArgs>();
  CLI::App* cmd = model_group.add_subcommand(
      "fit-posed", "correct the posture of a hand (template topology, any posture), fit the model, restore the posture");
  cmd->add_option("--model", a->model, "posture-invariant model (.hsm)")->required();
  cmd->add_option("--template", a->template_dir, "template folder the model was built on (default: the model's own copy)");
  cmd->add_option("--weights", a->weights, "skinning weights of the template (default: the model's own copy)");
  cmd->add_option("--in", a->in, "the hand, template topology, any posture")->required();
  cmd->add_option("--components", a->components, "number of components q")->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--prior-weight", a->prior_weight, "Gaussian prior weight = noise variance (mm^2); 0: none")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--out-standard", a->out_standard, "the fitted model in the standard posture");
  cmd->add_option("--out", a->out_restored, "the fitted model restored to the input's posture")->required();
  cmd->add_option("--report", a->report, "JSON report (default: OUT.json)");
  cmd->callback([a] { RunFitPosed(*a); });
}

}  // namespace hs::station
