#include "model/ssm_evaluation.h"

#include <chrono>
#include <cmath>
#include <random>
#include <sstream>

#include "core/error.h"
#include "core/file_util.h"
#include "core/timing.h"
#include "model/model_file.h"
#include "model/plot.h"

namespace hs::model {
namespace {

void MeanSd(const Eigen::VectorXd& v, double* mean, double* sd) {
  *mean = v.mean();
  *sd = v.size() > 1 ? std::sqrt((v.array() - *mean).square().sum() / static_cast<double>(v.size() - 1)) : 0.0;
}

Eigen::MatrixXd DropColumn(const Eigen::MatrixXd& Y, Eigen::Index i) {
  Eigen::MatrixXd out(Y.rows(), Y.cols() - 1);
  out.leftCols(i) = Y.leftCols(i);
  out.rightCols(Y.cols() - 1 - i) = Y.rightCols(Y.cols() - 1 - i);
  return out;
}

nlohmann::json ToJsonArray(const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

}  // namespace

void EvaluationOptions::Check() const {
  if (max_components < 0) throw InputError(Concat("evaluation: max_components must be >= 0, got ", max_components));
  if (specificity && num_specificity_samples < 1)
    throw InputError(Concat("evaluation: num_specificity_samples must be >= 1, got ", num_specificity_samples));
}

std::vector<MethodSpec> PaperMethods() {
  std::vector<MethodSpec> methods;
  SsmOptions pca;
  methods.push_back({"pca", pca});
  SsmOptions rbf;
  rbf.method = SsmMethod::kKpcaRbf;
  rbf.rbf_gamma_mode = GammaMode::kAbsolute;
  rbf.rbf_gamma = 0.1;
  methods.push_back({"kpca-rbf (gamma 0.1/mm^2)", rbf});
  rbf.rbf_gamma = 1.0;
  methods.push_back({"kpca-rbf (gamma 1/mm^2)", rbf});
  rbf.rbf_gamma_mode = GammaMode::kRelative;
  rbf.rbf_gamma = 1.0;
  methods.push_back({"kpca-rbf (gamma 1/median d^2)", rbf});
  SsmOptions poly;
  poly.method = SsmMethod::kKpcaPoly;
  methods.push_back({"kpca-poly (degree 2)", poly});
  SsmOptions ica;
  ica.method = SsmMethod::kIca;
  methods.push_back({"ica", ica});
  return methods;
}

int ComponentsFor(const Eigen::VectorXd& compactness, double fraction) {
  for (Eigen::Index i = 0; i < compactness.size(); ++i)
    if (compactness(i) >= fraction - 1e-12) return static_cast<int>(i + 1);
  return 0;
}

EvaluationReport EvaluateModels(const TrainingSpan& span, const std::vector<MethodSpec>& methods,
                                const EvaluationOptions& options) {
  options.Check();
  const Eigen::MatrixXd& Y = span.coords;  // r x N
  const int n = static_cast<int>(Y.cols());
  if (n < 3) throw InputError(Concat("evaluation needs at least 3 shapes (leave-one-out), got ", n));
  const double inv_sqrt_v = 1.0 / std::sqrt(static_cast<double>(span.NumVertices()));
  const int q_max = options.max_components > 0 ? std::min(options.max_components, n - 1) : n - 1;
  EvaluationReport report;
  report.num_shapes = n;
  report.num_vertices = span.NumVertices();
  report.num_specificity_samples = options.specificity ? options.num_specificity_samples : 0;
  const Eigen::VectorXd train_sq = Y.colwise().squaredNorm().transpose();

  for (const MethodSpec& spec : methods) {
    spec.options.Check();
    MethodEvaluation ev;
    ev.name = spec.name;
    ev.options = spec.options;
    auto start = std::chrono::steady_clock::now();
    const SubspaceModel full = FitSubspaceModel(Y, spec.options);
    ev.build_seconds = SecondsSince(start);
    ev.kernel = full.kernel;
    ev.eigenvalues = full.eigenvalues;
    ev.compactness = Compactness(full.eigenvalues);
    ev.components_for_80 = ComponentsFor(ev.compactness, 0.8);
    ev.components_for_90 = ComponentsFor(ev.compactness, 0.9);
    ev.ica_converged = full.ica_converged;
    const int q_count = std::min(q_max, full.NumComponents());

    if (options.generalization) {
      start = std::chrono::steady_clock::now();
      Eigen::MatrixXd errors(n, q_count);  // per left-out shape, per q
      bool converged = true;
#pragma omp parallel for schedule(dynamic) reduction(&& : converged)
      for (int i = 0; i < n; ++i) {
        const SubspaceModel loo = FitSubspaceModel(DropColumn(Y, i), spec.options);
        converged = converged && loo.ica_converged;
        const Eigen::VectorXd y = Y.col(i);
        const int k = loo.NumComponents();
        const Eigen::VectorXd all = loo.method == SsmMethod::kIca ? Eigen::VectorXd() : loo.Project(y, k);
        for (int q = 1; q <= q_count; ++q) {
          const int qq = std::min(q, k);
          // PCA and KPCA coefficients do not depend on q; ICA's least squares does.
          const Eigen::VectorXd b = loo.method == SsmMethod::kIca ? loo.Project(y, qq) : Eigen::VectorXd(all.head(qq));
          errors(i, q - 1) = (loo.Reconstruct(b) - y).norm() * inv_sqrt_v;
        }
      }
      ev.ica_converged = ev.ica_converged && converged;
      ev.generalization_mean.resize(q_count);
      ev.generalization_sd.resize(q_count);
      for (int q = 0; q < q_count; ++q) MeanSd(errors.col(q), &ev.generalization_mean(q), &ev.generalization_sd(q));
      ev.generalization_seconds = SecondsSince(start);
    }

    if (options.specificity) {
      start = std::chrono::steady_clock::now();
      const int S = options.num_specificity_samples;
      std::mt19937_64 rng(options.seed);
      std::normal_distribution<double> normal(0.0, 1.0);
      Eigen::MatrixXd E(q_count, S);  // common random numbers across q
      for (Eigen::Index i = 0; i < E.size(); ++i) E.data()[i] = normal(rng);
      ev.specificity_mean.resize(q_count);
      ev.specificity_sd.resize(q_count);
#pragma omp parallel for schedule(dynamic)
      for (int q = 1; q <= q_count; ++q) {
        const Eigen::MatrixXd B = full.variances.head(q).cwiseSqrt().asDiagonal() * E.topRows(q);
        const Eigen::MatrixXd Z = full.ReconstructBatch(B);  // r x S
        const Eigen::MatrixXd cross = Y.transpose() * Z;    // N x S
        const Eigen::RowVectorXd zn = Z.colwise().squaredNorm();
        Eigen::VectorXd rmse(S);
        for (int s = 0; s < S; ++s) {
          const double best = ((train_sq.array() + zn(s)) - 2.0 * cross.col(s).array()).minCoeff();
          rmse(s) = std::sqrt(std::max(0.0, best)) * inv_sqrt_v;
        }
        MeanSd(rmse, &ev.specificity_mean(q - 1), &ev.specificity_sd(q - 1));
      }
      ev.specificity_seconds = SecondsSince(start);
    }
    report.methods.push_back(std::move(ev));
  }
  return report;
}

nlohmann::json EvaluationReport::ToJson() const {
  nlohmann::json out = {{"num_shapes", num_shapes},
                        {"num_vertices", num_vertices},
                        {"num_specificity_samples", num_specificity_samples},
                        {"units", "mm"},
                        {"methods", nlohmann::json::array()}};
  for (const MethodEvaluation& m : methods) {
    nlohmann::json j = {{"name", m.name},
                        {"options", SsmOptionsToJson(m.options)},
                        {"eigenvalues", ToJsonArray(m.eigenvalues)},
                        {"compactness", ToJsonArray(m.compactness)},
                        {"components_for_80_percent", m.components_for_80},
                        {"components_for_90_percent", m.components_for_90},
                        {"generalization_mean_mm", ToJsonArray(m.generalization_mean)},
                        {"generalization_sd_mm", ToJsonArray(m.generalization_sd)},
                        {"specificity_mean_mm", ToJsonArray(m.specificity_mean)},
                        {"specificity_sd_mm", ToJsonArray(m.specificity_sd)},
                        {"seconds", {{"build", m.build_seconds}, {"generalization", m.generalization_seconds},
                                     {"specificity", m.specificity_seconds}}},
                        {"ica_converged", m.ica_converged}};
    if (m.kernel.type != Kernel::Type::kNone)
      j["kernel"] = {{"type", m.kernel.type == Kernel::Type::kRbf ? "rbf" : "poly"}, {"gamma_per_mm2", m.kernel.gamma},
                     {"degree", m.kernel.degree}, {"coef0", m.kernel.coef0}};
    auto at = [](const Eigen::VectorXd& v, int q) { return q <= v.size() ? nlohmann::json(v(q - 1)) : nlohmann::json(); };
    j["at_q"] = nlohmann::json::object();
    for (int q : {5, 10, 15, 20}) {
      j["at_q"][std::to_string(q)] = {{"compactness", at(m.compactness, q)},
                                      {"generalization_mean_mm", at(m.generalization_mean, q)},
                                      {"generalization_sd_mm", at(m.generalization_sd, q)},
                                      {"specificity_mean_mm", at(m.specificity_mean, q)}};
    }
    out["methods"].push_back(j);
  }
  return out;
}

std::string EvaluationReport::ToCsv() const {
  std::ostringstream out;
  out.precision(10);
  out << "method,q,compactness,generalization_mean_mm,generalization_sd_mm,specificity_mean_mm,specificity_sd_mm\n";
  auto cell = [&](const Eigen::VectorXd& v, int i) {
    out << ',';
    if (i < v.size()) out << v(i);
  };
  for (const MethodEvaluation& m : methods) {
    const Eigen::Index rows = std::max({m.compactness.size(), m.generalization_mean.size(), m.specificity_mean.size()});
    for (Eigen::Index i = 0; i < rows; ++i) {
      out << '"' << m.name << "\"," << (i + 1);
      cell(m.compactness, static_cast<int>(i));
      cell(m.generalization_mean, static_cast<int>(i));
      cell(m.generalization_sd, static_cast<int>(i));
      cell(m.specificity_mean, static_cast<int>(i));
      cell(m.specificity_sd, static_cast<int>(i));
      out << '\n';
    }
  }
  return out.str();
}

void WriteEvaluation(const std::filesystem::path& folder, const EvaluationReport& report) {
  EnsureDirectory(folder);
  WriteJson(folder / "evaluation.json", report.ToJson());
  WriteTextAtomically(folder / "curves.csv", report.ToCsv());
  auto series = [](const std::string& label, const Eigen::VectorXd& y, const Eigen::VectorXd& sd) {
    PlotSeries s;
    s.label = label;
    for (Eigen::Index i = 0; i < y.size(); ++i) {
      s.x.push_back(static_cast<double>(i + 1));
      s.y.push_back(y(i));
      if (sd.size() == y.size()) s.y_sd.push_back(sd(i));
    }
    return s;
  };
  const std::string subtitle = Concat(" (N = ", report.num_shapes, ", #V = ", report.num_vertices, ")");
  PlotSpec c = MakePlot("Compactness" + subtitle, "number of components q", "compactness C(q)");
  c.y_min = 0.0;
  c.y_max = 1.0;
  c.legend_position = "bottom-right";
  PlotSpec g = MakePlot("Generalization (leave-one-out)" + subtitle, "number of components q", "RMSE G(q) [mm], mean +- SD");
  g.legend_position = "top-right";
  PlotSpec s = MakePlot(Concat("Specificity, N_spe = ", report.num_specificity_samples) + subtitle,
                        "number of components q", "RMSE to nearest training shape S(q) [mm]");
  for (const MethodEvaluation& m : report.methods) {
    c.series.push_back(series(m.name, m.compactness, {}));
    if (m.generalization_mean.size()) g.series.push_back(series(m.name, m.generalization_mean, m.generalization_sd));
    if (m.specificity_mean.size()) s.series.push_back(series(m.name, m.specificity_mean, m.specificity_sd));
  }
  WritePlotPng(folder / "compactness.png", c);
  if (!g.series.empty()) WritePlotPng(folder / "generalization.png", g);
  if (!s.series.empty()) WritePlotPng(folder / "specificity.png", s);
}

}  // namespace hs::model
