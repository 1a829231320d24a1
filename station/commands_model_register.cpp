// handstation model register: dense registration of the template to a scan.
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <optional>

#include "core/error.h"
#include "core/mesh_io.h"
#include "model/bbw.h"
#include "model/hand_template.h"
#include "model/model_file.h"
#include "register/registration.h"
#include "station/commands.h"
#include "station/data_paths.h"
#include "station/stage_outputs.h"

namespace hs::station {

namespace {

struct RegisterArgs {
  std::string scan, template_dir, weights, out, method = "nicp", preset = "standard", initial, shape_model;
  int shape_components = 0;
  double scale = 1.0;
  bool allow_low_confidence = false;
};

reg::RegistrationOptions OptionsFor(const RegisterArgs& a) {
  reg::RegistrationOptions o = reg::RegistrationOptionsForPreset(a.preset);
  o.method = reg::ParseMethod(a.method);
  if (!(a.scale > 0)) throw InputError(Concat("--scale ", a.scale, " must be positive"));
  o.preparation.scale = a.scale;
  o.allow_low_confidence = a.allow_low_confidence;
  return o;
}

void RunRegister(const RegisterArgs& a) {
  reg::RegistrationOptions options = OptionsFor(a);
  const model::HandTemplate t = LoadTemplateOrBuild(a.template_dir);
  std::optional<reg::ShapePrior> prior;
  if (!a.shape_model.empty()) {
    // Any template id: a model built on this template's topology (checked by vertex count).
    const model::ModelFile file = model::ReadModelFile(a.shape_model);
    if (file.faces != t.mesh.F)
      throw InputError(Concat(a.shape_model, ": the model's faces differ from the template's (another topology)"));
    try {
      prior = reg::ShapePriorFromModel(file.model, t, a.shape_components);
    } catch (const InputError& e) {
      throw InputError(Concat(a.shape_model, ": ", e.what()));
    }
    options.shape_prior = &*prior;
  }
  model::SkinningWeights weights;
  if (!a.weights.empty()) {
    weights = model::ReadSkinningWeights(a.weights);
    if (weights.template_id != t.id)
      throw InputError(Concat(a.weights, ": weights were computed for template ", weights.template_id, ", not ", t.id));
  } else {
    weights = model::ComputeSkinningWeights(t);
  }
  const TriangleMesh scan = ReadMesh(a.scan);
  std::optional<reg::InitialCorrespondence> initial;
  if (!a.initial.empty()) {
    initial.emplace();
    initial->V = ReadMesh(a.initial).V;
    initial->method = a.method == "nicp" ? "initial" : "spherical";
  }
  const reg::RegistrationResult r = reg::RegisterScan(t, weights, scan, options, initial ? &*initial : nullptr);

  WriteRegistrationOutputs(a.out, r,
                           {{"command", "model register"}, {"scan", a.scan}, {"template_id", t.id}, {"preset", a.preset},
                            {"shape_model", a.shape_model.empty() ? nlohmann::json(nullptr) : nlohmann::json(a.shape_model)}});
  std::cout << "registered " << a.scan << " (" << reg::ChiralityName(r.chirality) << " hand): residual mean "
            << r.residual_matched.mean << " mm over matched vertices, " << r.seconds.total << " s, "
            << r.warnings.size() << " warnings -> " << a.out << "\n";
  for (const std::string& w : r.warnings) std::cout << "  warning: " << w << "\n";
  std::cout << "check: " << r.check.VerdictName() << "\n";
  for (const std::string& reason : r.check.reasons) std::cout << "  " << reason << "\n";
}

}  // namespace

void RegisterModelRegisterCommands(CLI::App& model_group) {
  auto args = std::make_shared<RegisterArgs>();
  CLI::App* cmd = model_group.add_subcommand(
      "register", "register the template to a scan (own topology): template-topology mesh, residuals, joints");
  cmd->add_option("--scan", args->scan, "scan mesh (PLY/OBJ/STL, mm)")->required();
  cmd->add_option("--template", args->template_dir, "template folder (default: the built-in template)");
  cmd->add_option("--weights", args->weights, "skinning weights of the template (.bbw; default: computed, 0.3 s)");
  cmd->add_option("--out", args->out, "output folder: registered.ply, residuals.csv, joints.json, report.json")
      ->required();
  cmd->add_option("--method", args->method, "nicp | spherical | auto (spherical needs --initial)")->capture_default_str();
  cmd->add_option("--initial", args->initial,
                  "template-topology vertices on the scan from another method (e.g. the spherical map), refined by NICP");
  cmd->add_option("--preset", args->preset, "standard | wide (flexed fingers)")->capture_default_str();
  cmd->add_option("--shape-model", args->shape_model,
                  "population shape prior (.hsm, a PCA in template topology, e.g. the previous hand model) "
                  "fitted before NICP");
  cmd->add_option("--shape-components", args->shape_components,
                  "use the prior's first n components (0: all)")->capture_default_str();
  cmd->add_option("--scale", args->scale, "multiply scan coordinates first (1000 for a scan in metres)")
      ->capture_default_str();
  cmd->add_flag("--allow-low-confidence", args->allow_low_confidence,
                "register a scan that does not look like a hand anyway (the report says low_confidence)");
  cmd->callback([args] { RunRegister(*args); });
}

}  // namespace hs::station
