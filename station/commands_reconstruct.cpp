// handstation reconstruct scan | evaluate: capture set + rig calibration -> the
// scan mesh (COLMAP sparse, CPU dense stereo, PCL meshing), and its accuracy
// against the simulator's ground truth.
#include <iomanip>
#include <iostream>
#include <memory>

#include "capture/calibration/calibration_file.h"
#include "capture/capture_set.h"
#include "capture/rig.h"
#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_io.h"
#include "reconstruct/reconstruction.h"
#include "reconstruct/scan_accuracy.h"
#include "sim/rig_truth.h"
#include "station/commands.h"
#include "station/sim_evaluation.h"
#include "station/stage_outputs.h"

namespace hs::station {
namespace fs = std::filesystem;
namespace {

struct ReconstructScanArgs {
  std::string set, rig, calibration, out, truth, workspace;
  bool no_colmap = false, no_wrist_cut = false;
  double cell = reconstruct::SurfaceMeshingOptions{}.poisson_cell_mm, edge = 1.0, scale = 0.5;
  int min_cameras = 20;
};

nlohmann::json Evaluate(const TriangleMesh& scan, const sim::RigTruth& truth, reconstruct::ScanAccuracy* out) {
  const reconstruct::ScanAccuracy accuracy = EvaluateScanAgainstTruth(scan, truth);
  if (out) *out = accuracy;
  return accuracy.ToJson();
}

void PrintAccuracy(const reconstruct::ScanAccuracy& a) {
  std::cout << std::fixed << std::setprecision(3) << "accuracy vs truth: scan -> hand mean " << a.scan_to_reference.mean
            << " mm, p95 " << a.scan_to_reference.p95 << " mm; hand -> scan mean " << a.reference_to_scan.mean
            << " mm, p95 " << a.reference_to_scan.p95 << " mm; completeness (1 mm) " << std::setprecision(1)
            << 100 * a.completeness << " %\n";
}

void Scan(const ReconstructScanArgs& a) {
  const capture::CaptureSet set = capture::ReadCaptureSet(a.set);
  std::vector<CalibratedCamera> cameras;
  std::string rig_id, calibration_id = "nominal";
  if (!a.calibration.empty()) {
    const capture::RigCalibration calibration = capture::ReadCalibration(a.calibration);
    cameras = reconstruct::CamerasForCaptureSet(set, calibration.cameras, a.calibration);
    rig_id = calibration.rig_id;
    calibration_id = calibration.id;
    if (calibration.rig_id != set.rig_id)
      std::cerr << "warning: " << a.calibration << " calibrates rig '" << calibration.rig_id << "', the set was taken with '"
                << set.rig_id << "'\n";
    if (!set.calibration_id.empty() && set.calibration_id != calibration.id)
      std::cerr << "warning: the set was taken for calibration '" << set.calibration_id << "', " << a.calibration << " is '"
                << calibration.id << "' (the per-camera drift check in the report says whether the rig still fits it)\n";
  } else {
    const capture::RigConfig rig = capture::LoadRigConfig(a.rig);
    cameras = capture::NominalCameras(rig);
    rig_id = rig.id;
  }
  reconstruct::ReconstructionOptions options;
  options.run_colmap = !a.no_colmap;
  options.cut_wrist = !a.no_wrist_cut;
  options.meshing.poisson_cell_mm = a.cell;
  options.meshing.target_edge_length = a.edge;
  options.dense.scale = a.scale;
  options.min_cameras = a.min_cameras;
  EnsureDirectory(a.out);
  const fs::path workspace = a.workspace.empty() ? fs::path(a.out) / "work" : fs::path(a.workspace);
  reconstruct::ReconstructionResult result = reconstruct::ReconstructCaptureSet(set, cameras, workspace, options);
  nlohmann::json extra = {{"rig", rig_id}, {"calibration", calibration_id}};
  if (!a.truth.empty()) {
    reconstruct::ScanAccuracy accuracy;
    extra["accuracy"] = Evaluate(result.mesh, sim::ReadRigTruth(a.truth), &accuracy);
    PrintAccuracy(accuracy);
  }
  const nlohmann::json report = WriteReconstructionOutputs(a.out, result, extra);
  std::cout << std::fixed << std::setprecision(2) << "scan " << (fs::path(a.out) / "scan.ply").string() << ": "
            << result.mesh.NumVertices() << " vertices, watertight " << report["meshing"]["watertight"]
            << ", genus " << report["meshing"]["genus"] << "; " << report["cameras_used"] << " cameras, "
            << result.points.NumPoints() << " dense points; " << report["seconds"]["total"].get<double>() << " s\n";
  for (const auto& [stage, s] : result.report.seconds) std::cout << "  " << stage << ": " << s << " s\n";
  for (const auto& w : result.report.warnings) std::cout << "warning: " << w << "\n";
  std::cout << "report " << (fs::path(a.out) / "report.json").string() << "\n";
}

}  // namespace

void RegisterReconstructCommands(CLI::App& app) {
  CLI::App* group = app.add_subcommand("reconstruct", "capture set -> watertight hand scan (COLMAP, dense stereo, PCL)");
  group->require_subcommand(1);

  auto a = std::make_shared<ReconstructScanArgs>();
  CLI::App* scan = group->add_subcommand("scan", "reconstruct the scan mesh of one capture set");
  scan->add_option("--set", a->set, "capture set folder")->required();
  CLI::Option* rig = scan->add_option("--rig", a->rig, "rig file whose cameras (nominal calibration) the set was taken with");
  scan->add_option("--calibration", a->calibration, "calibration file (capture calibrate) instead of the rig's nominal cameras")
      ->excludes(rig);
  scan->add_option("--out", a->out, "output folder: scan.ply, dense_points.ply, report.json")->required();
  scan->add_option("--truth", a->truth, "simulator truth folder (<set>.truth): adds the accuracy to the report");
  scan->add_option("--workspace", a->workspace, "COLMAP workspace (default <out>/work)");
  scan->add_flag("--no-colmap", a->no_colmap, "skip COLMAP (no drift check; default working volume)");
  scan->add_flag("--no-wrist-cut", a->no_wrist_cut, "keep the forearm as reconstructed");
  scan->add_option("--poisson-cell", a->cell, "finest Poisson cell, mm")->capture_default_str()->check(CLI::Range(0.1, 5.0));
  scan->add_option("--edge", a->edge, "target edge length of the scan mesh, mm")->capture_default_str()->check(CLI::Range(0.2, 5.0));
  scan->add_option("--stereo-scale", a->scale, "image scale for dense matching")->capture_default_str()->check(CLI::Range(0.2, 1.0));
  scan->add_option("--min-cameras", a->min_cameras, "refuse below this many usable cameras")->capture_default_str()->check(CLI::Range(2, 1000));
  scan->callback([a] {
    if (a->rig.empty() && a->calibration.empty()) throw InputError("reconstruct scan: --rig or --calibration is needed");
    Scan(*a);
  });

  auto e = std::make_shared<std::pair<std::string, std::string>>();
  CLI::App* evaluate = group->add_subcommand("evaluate", "accuracy and completeness of a scan against the simulator's truth");
  evaluate->add_option("scan", e->first, "scan mesh")->required();
  evaluate->add_option("--truth", e->second, "truth folder (<set>.truth)")->required();
  evaluate->callback([e] {
    reconstruct::ScanAccuracy accuracy;
    const nlohmann::json j = Evaluate(ReadMesh(e->first), sim::ReadRigTruth(e->second), &accuracy);
    PrintAccuracy(accuracy);
    std::cout << j.dump(2) << "\n";
  });
}

}  // namespace hs::station
