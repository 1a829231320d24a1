// handstation model skinning-weights | correct-posture | restore-posture
#include <CLI/CLI.hpp>
#include <chrono>
#include <iostream>
#include <memory>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "model/bbw.h"
#include "model/hand_template.h"
#include "model/posture_correction.h"
#include "station/commands.h"
#include "station/template_hand.h"

namespace hs::station {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct WeightsArgs {
  std::string template_dir, out, report;
  model::BbwOptions options;
  bool articulated_palm = false;
};

struct CorrectArgs {
  std::string template_dir, weights, in, out, report;
  bool align_root = false;
  std::vector<double> thumb_cmc;
};

struct RestoreArgs {
  std::string template_dir, weights, in, out, report, posture, posed;
  std::vector<double> thumb_cmc;
};

model::PostureCorrectionOptions CorrectionOptions(const std::vector<double>& thumb_cmc, bool align_root) {
  model::PostureCorrectionOptions options;
  options.align_root = align_root;
  if (!thumb_cmc.empty()) {
    if (thumb_cmc.size() != 3) throw InputError("--thumb-cmc takes three numbers X Y Z (mm, template coordinates)");
    options.template_thumb_cmc = Eigen::Vector3d(thumb_cmc[0], thumb_cmc[1], thumb_cmc[2]);
  }
  return options;
}

model::SkinningWeights ReadWeightsFor(const fs::path& path, const model::HandTemplate& t) {
  model::SkinningWeights w = model::ReadSkinningWeights(path);
  if (w.template_id != t.id)
    throw InputError(Concat(path, ": weights were computed for template ", w.template_id, ", not ", t.id));
  return w;
}

void RunSkinningWeights(const WeightsArgs& a) {
  const model::HandTemplate t = model::ReadHandTemplate(a.template_dir);
  model::BbwOptions options = a.options;
  options.rigid_palm = !a.articulated_palm;
  if (!(options.handle_margin_mm >= 0.0)) throw InputError("--handle-margin must be >= 0");
  model::BbwReport report;
  const model::SkinningWeights w = model::ComputeSkinningWeights(t, options, &report);
  model::WriteSkinningWeights(a.out, w);
  json r = {{"command", "model skinning-weights"}, {"template", a.template_dir}, {"template_id", t.id},
            {"weights", a.out}, {"parameters", options.ToJson()}, {"report", report.ToJson()}};
  if (!a.report.empty()) WriteJson(a.report, r);
  std::cout << "skinning weights: " << t.mesh.NumVertices() << " vertices, " << report.num_components
            << " free components, " << report.seconds << " s -> " << a.out << "\n";
}

void RunCorrectPosture(const CorrectArgs& a) {
  const model::HandTemplate t = model::ReadHandTemplate(a.template_dir);
  const model::PostureCorrector corrector(t, ReadWeightsFor(a.weights, t), CorrectionOptions(a.thumb_cmc, a.align_root));
  // The model is of right hands: a left-hand registration is corrected mirrored, written as
  // the right hand it became (as the scan session does), and restore-posture mirrors it back.
  const TemplateTopologyHand hand = ReadTemplateTopologyHand(a.in, t);
  const model::PostureCorrectionResult r = corrector.Correct(hand.V);
  WriteMesh(a.out, OnInputSide(t, r.V, false));
  json report = r.ReportJson();
  report["mirrored"] = hand.mirrored;
  report["command"] = "model correct-posture";
  report["input"] = a.in;
  report["output"] = a.out;
  report["template_id"] = t.id;
  report["align_root"] = a.align_root;
  report["corrected_from_posed"] = model::BoneTransformsToJson(r.corrected_from_posed);
  if (!a.report.empty()) WriteJson(a.report, report);
  std::cout << "posture corrected" << (hand.mirrored ? " (a left hand, mirrored into a right one)" : "")
            << ": largest bone correction " << r.max_correction_deg << " deg, residual " << r.residual_max_deg
            << " deg -> " << a.out << "\n";
  // No joint of a hand turns this far from the template's posture: the registration is wrong.
  constexpr double kImplausibleCorrectionDeg = 120.0;
  if (r.max_correction_deg > kImplausibleCorrectionDeg)
    std::cout << "  warning: a bone turned by " << r.max_correction_deg
              << " deg is no hand's posture: check the registration (its report's verdict)\n";
}

void RunRestorePosture(const RestoreArgs& a) {
  const model::HandTemplate t = model::ReadHandTemplate(a.template_dir);
  const model::PostureCorrector corrector(t, ReadWeightsFor(a.weights, t), CorrectionOptions(a.thumb_cmc, false));
  std::vector<Rigid3d> transforms;
  std::string source;
  bool mirrored = false;
  if (!a.posture.empty()) {
    const json j = ReadJson(a.posture);
    if (!j.contains("corrected_from_posed"))
      throw InputError(Concat(a.posture, ": no 'corrected_from_posed' (write it with model correct-posture --report)"));
    if (j.value("template_id", t.id) != t.id)
      throw InputError(Concat(a.posture, ": posture was measured with template ", j.value("template_id", ""), ", not ", t.id));
    transforms = model::BoneTransformsFromJson(j.at("corrected_from_posed"), a.posture);
    source = a.posture;
    mirrored = j.value("mirrored", false);
  } else {
    const TemplateTopologyHand posed = ReadTemplateTopologyHand(a.posed, t);
    transforms = corrector.Correct(posed.V).corrected_from_posed;
    source = a.posed;
    mirrored = posed.mirrored;
  }
  const TemplateTopologyHand standard = ReadTemplateTopologyHand(a.in, t);
  const auto start = std::chrono::steady_clock::now();
  int fallback = 0;
  const Vertices V = model::InverseLinearBlendSkinning(corrector.weights().W, transforms, standard.V, &fallback);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  WriteMesh(a.out, OnInputSide(t, V, mirrored));  // a left hand's posture: back to a left hand
  if (!a.report.empty())
    WriteJson(a.report, {{"command", "model restore-posture"}, {"input", a.in}, {"posture_from", source},
                         {"output", a.out}, {"template_id", t.id}, {"mirrored", mirrored}, {"num_fallback_vertices", fallback},
                         {"seconds", seconds}});
  std::cout << "posture restored from " << source << " -> " << a.out << "\n";
}

}  // namespace

void RegisterModelPostureCommands(CLI::App& model_group) {
  {
    auto args = std::make_shared<WeightsArgs>();
    CLI::App* cmd = model_group.add_subcommand("skinning-weights",
                                               "compute and store bounded biharmonic skinning weights of a template");
    cmd->add_option("--template", args->template_dir, "template folder (template.ply + template.json)")->required();
    cmd->add_option("--out", args->out, "weights file to write (.bbw)")->required();
    cmd->add_option("--report", args->report, "JSON report to write");
    cmd->add_option("--handle-margin", args->options.handle_margin_mm,
                    "mm from a part boundary where a part's handle begins")
        ->capture_default_str();
    cmd->add_flag("--articulated-palm", args->articulated_palm,
                  "split the palm between the five palm bones instead of one rigid palm handle");
    cmd->callback([args] { RunSkinningWeights(*args); });
  }
  {
    auto args = std::make_shared<CorrectArgs>();
    CLI::App* cmd = model_group.add_subcommand("correct-posture",
                                               "bring a mesh in template topology into the template posture");
    cmd->add_option("--template", args->template_dir, "template folder")->required();
    cmd->add_option("--weights", args->weights, "skinning weights of the template (.bbw)")->required();
    cmd->add_option("--in", args->in, "input mesh (template topology, any posture)")->required();
    cmd->add_option("--out", args->out, "output mesh in the template posture")->required();
    cmd->add_option("--report", args->report, "JSON report (includes the per-bone transforms for restore-posture)");
    cmd->add_flag("--align-root", args->align_root, "also move the root (palm) onto the template's root frame");
    cmd->add_option("--thumb-cmc", args->thumb_cmc, "the thumb CMC joint X Y Z (mm); default: the one the template records")
        ->expected(3);
    cmd->callback([args] { RunCorrectPosture(*args); });
  }
  {
    auto args = std::make_shared<RestoreArgs>();
    CLI::App* cmd = model_group.add_subcommand("restore-posture",
                                               "put a standard-posture mesh back into a measured posture (Fig. 14)");
    cmd->add_option("--template", args->template_dir, "template folder")->required();
    cmd->add_option("--weights", args->weights, "skinning weights of the template (.bbw)")->required();
    cmd->add_option("--in", args->in, "mesh in the template posture (template topology)")->required();
    cmd->add_option("--out", args->out, "output mesh in the restored posture")->required();
    auto* posture = cmd->add_option("--posture", args->posture, "report JSON of correct-posture (its transforms)");
    auto* posed = cmd->add_option("--posed", args->posed, "or: the posed mesh whose posture to restore");
    posture->excludes(posed);
    cmd->add_option("--thumb-cmc", args->thumb_cmc, "with --posed: the thumb CMC joint X Y Z (mm); default: the one the template records")
        ->expected(3);
    cmd->add_option("--report", args->report, "JSON report to write");
    cmd->callback([args] {
      if (args->posture.empty() == args->posed.empty()) throw InputError("restore-posture needs --posture or --posed");
      RunRestorePosture(*args);
    });
  }
}

}  // namespace hs::station
