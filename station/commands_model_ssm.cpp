// handstation model build | evaluate | fit
//   build     meshes in template topology -> Algorithm 1 mean -> SSM -> model file + JSON report
//   evaluate  compactness, leave-one-out generalisation, specificity of every method:
//             curves.csv, evaluation.json, PNG plots (Figs. 7-10; 12-13 with --compare-in)
//   fit       fit a model to one mesh in template topology -> fitted mesh + JSON report
#include "station/commands.h"
#include "station/template_hand.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "core/timing.h"
#include "model/hand_template.h"
#include "model/mean_shape.h"
#include "model/model_file.h"
#include "model/plot.h"
#include "model/skinning.h"
#include "model/ssm.h"
#include "model/ssm_evaluation.h"
#include "model/ssm_fit.h"

namespace hs::station {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace hs::model;

// The reference the models are built on: a template folder (template.ply + template.json)
// or a single mesh file.
struct Reference {
  TriangleMesh mesh;
  std::string id;
};

Reference LoadReference(const fs::path& path) {
  Reference r;
  if (fs::is_directory(path)) {
    HandTemplate t = ReadHandTemplate(path);
    r.mesh = std::move(t.mesh);
    r.id = t.id;
  } else {
    r.mesh = ReadMesh(path);
    r.id = TemplateId(r.mesh);
  }
  return r;
}

// Every .ply under the given folders (recursively, sorted) or the given files; with a
// non-empty filter only paths containing it.
std::vector<fs::path> CollectMeshes(const std::vector<std::string>& inputs, const std::string& filter) {
  std::vector<fs::path> out;
  for (const std::string& in : inputs) {
    const fs::path p(in);
    if (fs::is_directory(p)) {
      std::vector<fs::path> found;
      for (const auto& e : fs::recursive_directory_iterator(p))
        if (e.is_regular_file() && e.path().extension() == ".ply" &&
            (filter.empty() || e.path().string().find(filter) != std::string::npos))
          found.push_back(e.path());
      std::sort(found.begin(), found.end());
      out.insert(out.end(), found.begin(), found.end());
    } else if (fs::is_regular_file(p)) {
      out.push_back(p);
    } else {
      throw InputError(Concat("input ", p, " is neither a mesh file nor a folder"));
    }
  }
  if (out.empty()) throw InputError("no input meshes found (expected .ply files in template topology)");
  return out;
}

std::string ScanId(const fs::path& p) {
  // subject folder + file stem, e.g. "subject_007/standard"
  return p.has_parent_path() ? (p.parent_path().filename() / p.stem()).string() : p.stem().string();
}

struct Population {
  std::vector<std::string> ids;
  MeanShapeResult mean;
  Eigen::MatrixXd X;  // 3#V x N aligned shapes
};

Population LoadAligned(const std::vector<fs::path>& files, const Reference& ref, const MeanShapeOptions& mo) {
  std::vector<Vertices> shapes;
  Population pop;
  for (const fs::path& f : files) {
    TriangleMesh m = ReadMesh(f);
    if (m.NumVertices() != ref.mesh.NumVertices())
      throw InputError(Concat(f, ": ", m.NumVertices(), " vertices, the template has ", ref.mesh.NumVertices(),
                              ": not in template topology"));
    if (m.F != ref.mesh.F) throw InputError(Concat(f, ": faces differ from the template's: not in template topology"));
    shapes.push_back(std::move(m.V));
    pop.ids.push_back(ScanId(f));
  }
  pop.mean = ComputeMeanShape(shapes, ref.mesh.V, mo);
  pop.X.resize(3 * ref.mesh.NumVertices(), static_cast<Eigen::Index>(shapes.size()));
  for (size_t i = 0; i < shapes.size(); ++i) pop.X.col(static_cast<Eigen::Index>(i)) = FlattenVertices(pop.mean.aligned[i]);
  return pop;
}

json MeanReport(const MeanShapeResult& m) {
  return {{"iterations", m.iterations}, {"converged", m.converged}, {"rmse_per_iteration_mm", m.rmse_per_iteration},
          {"initial_template_rmse_mm", m.initial_template_rmse}};
}

// Shared options of build and evaluate.
struct CommonArgs {
  std::vector<std::string> inputs;
  std::string filter;
  std::string reference;
  double mean_threshold = MeanShapeOptions().threshold_mm;
  int mean_max_iterations = MeanShapeOptions().max_iterations;
  MeanShapeOptions Mean() const {
    MeanShapeOptions o;
    o.threshold_mm = mean_threshold;
    o.max_iterations = mean_max_iterations;
    return o;
  }
};

void AddCommon(CLI::App* cmd, CommonArgs& a) {
  cmd->add_option("--in", a.inputs, "folders (searched recursively for .ply) or mesh files in template topology")
      ->required();
  cmd->add_option("--filter", a.filter, "only meshes whose path contains this text (e.g. 'standard')");
  cmd->add_option("--template", a.reference, "template folder (template.ply + template.json) or a mesh")->required();
  cmd->add_option("--mean-threshold", a.mean_threshold, "Algorithm 1: stop when the mean moves less (mm)");
  cmd->add_option("--mean-max-iterations", a.mean_max_iterations, "Algorithm 1: iteration limit");
}

void AddSsmOptions(CLI::App* cmd, SsmOptions& o, std::string& method, std::string& rbf_mode) {
  cmd->add_option("--method", method, "pca | kpca-rbf | kpca-poly | ica")->capture_default_str();
  cmd->add_option("--max-components", o.max_components, "keep at most this many components (0: all)");
  cmd->add_option("--rbf-gamma", o.rbf_gamma, "RBF gamma (1/mm^2 if absolute, else times 1/median ||x_i-x_j||^2)");
  cmd->add_option("--rbf-gamma-mode", rbf_mode, "relative | absolute")->capture_default_str();
  cmd->add_option("--poly-degree", o.poly_degree, "polynomial kernel degree");
  cmd->add_option("--poly-gamma", o.poly_gamma, "polynomial gamma, times 1/mean ||x_i - m||^2");
  cmd->add_option("--poly-coef0", o.poly_coef0, "polynomial kernel constant");
  cmd->add_option("--ica-components", o.ica_components, "number of ICs (0: all PCA components)");
  cmd->add_option("--ica-seed", o.ica_seed, "FastICA random start");
}

GammaMode ParseMode(const std::string& s) {
  if (s == "relative") return GammaMode::kRelative;
  if (s == "absolute") return GammaMode::kAbsolute;
  throw InputError(Concat("--rbf-gamma-mode must be 'relative' or 'absolute', got '", s, "'"));
}

PlotSeries Line(const std::string& label, const std::vector<double>& y, const std::vector<double>& sd = {}) {
  PlotSeries s;
  s.label = label;
  for (size_t i = 0; i < y.size(); ++i) s.x.push_back(static_cast<double>(i + 1));
  s.y = y;
  s.y_sd = sd;
  return s;
}
std::vector<double> Vec(const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

void WriteMeanConvergence(const fs::path& dir, const MeanShapeResult& m) {
  std::string csv = "iteration,rmse_mm\n";
  for (size_t i = 0; i < m.rmse_per_iteration.size(); ++i) csv += Concat(i + 1, ",", m.rmse_per_iteration[i], "\n");
  WriteTextAtomically(dir / "mean_convergence.csv", csv);
  PlotSpec p = MakePlot("Algorithm 1: RMSE between M_new and M_mean", "iteration", "RMSE [mm]");
  p.series = {Line("RMSE(M_new, M_mean)", m.rmse_per_iteration)};
  WritePlotPng(dir / "mean_convergence.png", p);
}

// The bytes of a file, as a model-file section.
ModelSection FileSection(const std::string& name, const fs::path& path, const json& header) {
  const std::string bytes = ReadTextFile(path);
  return {name, header, std::vector<std::uint8_t>(bytes.begin(), bytes.end())};
}

void RunBuild(const CommonArgs& a, SsmOptions o, const std::string& method, const std::string& rbf_mode,
              const std::string& out, std::string report_path, const std::string& mean_out,
              const std::string& weights_path) {
  const auto start = std::chrono::steady_clock::now();
  o.method = ParseSsmMethod(method);
  o.rbf_gamma_mode = ParseMode(rbf_mode);
  o.Check();
  const Reference ref = LoadReference(a.reference);
  const std::vector<fs::path> files = CollectMeshes(a.inputs, a.filter);
  const Population pop = LoadAligned(files, ref, a.Mean());
  const auto t_fit = std::chrono::steady_clock::now();
  ModelFile file;
  file.model = FitShapeModel(pop.X, o);
  const double fit_seconds = SecondsSince(t_fit);
  file.faces = ref.mesh.F;
  file.template_id = ref.id;
  file.provenance = MakeProvenance(pop.ids, {{"ssm", SsmOptionsToJson(o)},
                                             {"mean_shape", {{"threshold_mm", a.mean_threshold},
                                                             {"max_iterations", a.mean_max_iterations}}},
                                             {"mean_shape_result", MeanReport(pop.mean)},
                                             {"inputs", a.inputs},
                                             {"template", a.reference}});
  // The template (its skeleton definition: labels, joint vertex sets, thumb CMC) and
  // the skinning weights travel with the model, so a model file alone can fit a posed hand.
  if (fs::is_directory(a.reference)) {
    file.sections.push_back(FileSection("template_json", fs::path(a.reference) / "template.json", {{"format", "handstation-template"}}));
    file.sections.push_back(FileSection("template_ply", fs::path(a.reference) / "template.ply", {{"format", "ply"}}));
  }
  if (!weights_path.empty()) {
    const SkinningWeights w = ReadSkinningWeights(weights_path);
    if (w.template_id != ref.id)
      throw InputError(Concat(weights_path, ": skinning weights of template ", w.template_id, ", the model's template is ", ref.id));
    file.sections.push_back(FileSection("skinning_weights", weights_path, {{"format", "handstation-skinning-weights"},
                                                                         {"template_id", w.template_id}}));
  }
  WriteModelFile(out, file);
  if (!mean_out.empty()) {
    TriangleMesh mean_mesh;
    mean_mesh.V = pop.mean.mean;
    mean_mesh.F = ref.mesh.F;
    WriteMesh(mean_out, mean_mesh);
  }
  const Eigen::VectorXd c = Compactness(file.model.sub.eigenvalues);
  json report = {{"command", "model build"},
                 {"model", out},
                 {"method", method},
                 {"template_id", ref.id},
                 {"num_shapes", pop.X.cols()},
                 {"num_vertices", ref.mesh.NumVertices()},
                 {"num_components", file.model.NumComponents()},
                 {"variances_mm2", Vec(file.model.variances())},
                 {"compactness", Vec(c)},
                 {"components_for_80_percent", ComponentsFor(c, 0.8)},
                 {"components_for_90_percent", ComponentsFor(c, 0.9)},
                 {"mean_shape", MeanReport(pop.mean)},
                 {"seconds", {{"model", fit_seconds}, {"total", SecondsSince(start)}}}};
  if (file.model.sub.kernel.type != Kernel::Type::kNone) report["kernel_gamma_per_mm2"] = file.model.sub.kernel.gamma;
  if (o.method == SsmMethod::kIca) report["ica_converged"] = file.model.sub.ica_converged;
  if (report_path.empty()) report_path = out + ".json";
  WriteJson(report_path, report);
  std::cout << report.dump(2) << "\n";
}

void RunEvaluate(const CommonArgs& a, const std::string& out, EvaluationOptions eo, const std::vector<std::string>& compare_in,
                 const std::string& compare_filter) {
  const auto start = std::chrono::steady_clock::now();
  const Reference ref = LoadReference(a.reference);
  const Population pop = LoadAligned(CollectMeshes(a.inputs, a.filter), ref, a.Mean());
  const fs::path dir(out);
  EnsureDirectory(dir);
  WriteMeanConvergence(dir, pop.mean);
  const EvaluationReport report = EvaluateModels(ComputeTrainingSpan(pop.X), PaperMethods(), eo);
  WriteEvaluation(dir, report);
  json summary = {{"command", "model evaluate"}, {"folder", out}, {"template_id", ref.id},
                  {"num_shapes", report.num_shapes}, {"num_vertices", report.num_vertices},
                  {"mean_shape", MeanReport(pop.mean)}, {"methods", json::array()}};
  for (const MethodEvaluation& m : report.methods) {
    json j = {{"name", m.name}, {"components_for_90_percent", m.components_for_90},
              {"components_for_80_percent", m.components_for_80}};
    const int q = std::min<int>(20, static_cast<int>(m.compactness.size()));
    j["compactness_q20"] = m.compactness(q - 1);
    if (m.generalization_mean.size() >= q) {
      j["generalization_q20_mm"] = {m.generalization_mean(q - 1), m.generalization_sd(q - 1)};
    }
    if (m.specificity_mean.size() >= q) j["specificity_q20_mm"] = m.specificity_mean(q - 1);
    summary["methods"].push_back(j);
  }
  if (!compare_in.empty()) {
    // The same population without posture correction (Figs. 12 and 13).
    const Population raw = LoadAligned(CollectMeshes(compare_in, compare_filter), ref, a.Mean());
    EvaluationOptions co = eo;
    co.specificity = false;
    const EvaluationReport both = EvaluateModels(ComputeTrainingSpan(raw.X), {{"pca", {}}}, co);
    const MethodEvaluation& pi = report.methods[0];
    const MethodEvaluation& np = both.methods[0];
    auto per_pc = [](const Eigen::VectorXd& ev) { return Vec(ev / ev.sum()); };
    PlotSpec fig12 = MakePlot("Compactness: posture-invariant SSM vs SSM without posture correction",
                              "principal component", "compactness");
    fig12.y_min = 0.0;
    fig12.y_max = 1.0;
    const int shown = std::min<int>(30, static_cast<int>(std::min(pi.eigenvalues.size(), np.eigenvalues.size())));
    auto head = [&](std::vector<double> v) { v.resize(std::min<size_t>(v.size(), shown)); return v; };
    PlotSeries b1 = Line("per PC, posture invariant", head(per_pc(pi.eigenvalues)));
    PlotSeries b2 = Line("per PC, without posture correction", head(per_pc(np.eigenvalues)));
    b1.bars = b2.bars = true;
    fig12.series = {b1, b2, Line("cumulative, posture invariant", head(Vec(pi.compactness))),
                    Line("cumulative, without posture correction", head(Vec(np.compactness)))};
    fig12.legend_position = "bottom-right";
    WritePlotPng(dir / "compactness_posture_comparison.png", fig12);
    if (pi.generalization_mean.size() && np.generalization_mean.size()) {
      PlotSpec fig13 = MakePlot("Fit error (leave-one-out): posture invariant vs without posture correction",
                                "number of components q", "RMSE [mm], mean +- SD");
      fig13.series = {Line("posture invariant", Vec(pi.generalization_mean), Vec(pi.generalization_sd)),
                      Line("without posture correction", Vec(np.generalization_mean), Vec(np.generalization_sd))};
      WritePlotPng(dir / "generalization_posture_comparison.png", fig13);
    }
    json cmp = {{"components_for_90_percent", {{"posture_invariant", pi.components_for_90},
                                               {"without_posture_correction", np.components_for_90}}}};
    const int q = 20;
    if (pi.generalization_mean.size() >= q && np.generalization_mean.size() >= q)
      cmp["generalization_q20_mm"] = {
          {"posture_invariant", {pi.generalization_mean(q - 1), pi.generalization_sd(q - 1)}},
          {"without_posture_correction", {np.generalization_mean(q - 1), np.generalization_sd(q - 1)}}};
    summary["posture_comparison"] = cmp;
    WriteJson(dir / "posture_comparison.json", both.ToJson());
  }
  summary["seconds"] = SecondsSince(start);
  WriteJson(dir / "summary.json", summary);
  std::cout << summary.dump(2) << "\n";
}

void RunFit(const std::string& model_path, const std::string& in, FitOptions fo, const std::string& out,
            std::string report_path, const std::string& reference, bool model_frame) {
  std::string expected_id;
  if (!reference.empty()) expected_id = LoadReference(reference).id;
  const ModelFile file = ReadModelFile(model_path, expected_id);
  // A left hand (the template's faces flipped) is fitted mirrored and written back as a left hand.
  const TemplateTopologyHand hand = AsRightHand(ReadMesh(in), file.faces, file.template_id, in);
  const auto start = std::chrono::steady_clock::now();
  const FitResult r = FitShapeModelToMesh(file.model, hand.V, fo);
  const double seconds = SecondsSince(start);
  if (!out.empty()) WriteMesh(out, OnInputSide(file.faces, model_frame ? r.fitted : r.fitted_in_input,
                                                        hand.mirrored && !model_frame));
  json report = {{"command", "model fit"},
                 {"model", model_path},
                 {"input", in},
                 {"output", out},
                 {"mirrored", hand.mirrored},
                 {"method", std::string(SsmMethodName(file.model.method()))},
                 {"num_components", static_cast<int>(r.coefficients.size())},
                 {"prior_weight_mm2", fo.prior_weight},
                 {"rmse_mm", r.rmse_mm},
                 {"max_error_mm", r.max_error_mm},
                 {"iterations", r.iterations},
                 {"converged", r.converged},
                 {"coefficients", Vec(r.coefficients)},
                 {"model_from_input", {{"rotation_wxyz", {r.model_from_input.rotation.w(), r.model_from_input.rotation.x(),
                                                          r.model_from_input.rotation.y(), r.model_from_input.rotation.z()}},
                                       {"translation_mm", {r.model_from_input.translation.x(),
                                                           r.model_from_input.translation.y(),
                                                           r.model_from_input.translation.z()}}}},
                 {"seconds", seconds}};
  if (report_path.empty() && !out.empty()) report_path = out + ".json";
  if (!report_path.empty()) {
    WriteJson(report_path, report);
    std::string csv = "vertex,error_mm\n";
    for (Eigen::Index i = 0; i < r.vertex_error_mm.size(); ++i) csv += Concat(i, ",", r.vertex_error_mm(i), "\n");
    WriteTextAtomically(fs::path(report_path).replace_extension(".errors.csv"), csv);
  }
  std::cout << report.dump(2) << "\n";
}

}  // namespace

void RegisterModelSsmCommands(CLI::App& model_group) {
  {
    auto* cmd = model_group.add_subcommand("build", "build a statistical shape model from meshes in template topology");
    auto a = std::make_shared<CommonArgs>();
    auto o = std::make_shared<SsmOptions>();
    auto method = std::make_shared<std::string>("pca");
    auto rbf_mode = std::make_shared<std::string>("relative");
    auto out = std::make_shared<std::string>();
    auto report = std::make_shared<std::string>();
    auto mean_out = std::make_shared<std::string>();
    auto weights = std::make_shared<std::string>();
    AddCommon(cmd, *a);
    AddSsmOptions(cmd, *o, *method, *rbf_mode);
    cmd->add_option("--out", *out, "model file to write (.hsm)")->required();
    cmd->add_option("--report", *report, "JSON report (default: MODEL.json)");
    cmd->add_option("--mean-out", *mean_out, "also write the Algorithm 1 mean mesh");
    cmd->add_option("--weights", *weights,
                    "store these skinning weights (.bbw of the same template) in the model, for fit-posed");
    cmd->callback([=] { RunBuild(*a, *o, *method, *rbf_mode, *out, *report, *mean_out, *weights); });
  }
  {
    auto* cmd = model_group.add_subcommand("evaluate", "compactness, generalisation, specificity of every method");
    auto a = std::make_shared<CommonArgs>();
    auto eo = std::make_shared<EvaluationOptions>();
    auto out = std::make_shared<std::string>();
    auto compare = std::make_shared<std::vector<std::string>>();
    auto compare_filter = std::make_shared<std::string>();
    AddCommon(cmd, *a);
    cmd->add_option("--out", *out, "folder for curves.csv, evaluation.json, summary.json and the PNG plots")->required();
    cmd->add_option("--samples", eo->num_specificity_samples, "N_spe, specificity samples")->capture_default_str();
    cmd->add_option("--max-components", eo->max_components, "evaluate q = 1..this (0: N-1)");
    cmd->add_option("--seed", eo->seed, "specificity sampling seed");
    cmd->add_option("--compare-in", *compare,
                    "the same population without posture correction: adds the Fig. 12/13 comparison");
    cmd->add_option("--compare-filter", *compare_filter, "path filter for --compare-in (e.g. 'posed.ply')");
    cmd->callback([=] { RunEvaluate(*a, *out, *eo, *compare, *compare_filter); });
  }
  {
    auto* cmd = model_group.add_subcommand("fit", "fit a shape model to a mesh in template topology");
    auto model = std::make_shared<std::string>();
    auto in = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    auto report = std::make_shared<std::string>();
    auto reference = std::make_shared<std::string>();
    auto model_frame = std::make_shared<bool>(false);
    auto fo = std::make_shared<FitOptions>();
    cmd->add_option("--model", *model, "model file (.hsm)")->required();
    cmd->add_option("--in", *in, "mesh in template topology, in the model's posture")->required();
    cmd->add_option("--components", fo->num_components, "number of components q (0: all)")->capture_default_str();
    cmd->add_option("--prior-weight", fo->prior_weight, "Gaussian prior weight = noise variance (mm^2); 0: none");
    cmd->add_option("--out", *out, "fitted mesh to write");
    cmd->add_option("--report", *report, "JSON report (default: OUT.json) and per-vertex errors (.errors.csv)");
    cmd->add_option("--template", *reference, "check the model was built on this template (folder or mesh)");
    cmd->add_flag("--model-frame", *model_frame, "write the fit in the model frame instead of the input's");
    cmd->callback([=] { RunFit(*model, *in, *fo, *out, *report, *reference, *model_frame); });
  }
}

}  // namespace hs::station
