// handstation mesh info | compare | decimate: topology and distance reports for any mesh files,
// and the viewer's quadric edge collapse (core/mesh_decimate.h) by hand.
#include <chrono>
#include <iostream>
#include <memory>

#include "core/error.h"
#include "core/file_util.h"
#include "core/mesh_decimate.h"
#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "core/transform.h"
#include "station/commands.h"

namespace hs::station {

namespace {

nlohmann::json TopologyJson(const MeshTopologyReport& t) {
  return {{"vertices", t.num_vertices},           {"faces", t.num_faces},
          {"edges", t.num_edges},                 {"boundary_edges", t.num_boundary_edges},
          {"boundary_loops", t.num_boundary_loops}, {"nonmanifold_edges", t.num_nonmanifold_edges},
          {"nonmanifold_vertices", t.num_nonmanifold_vertices}, {"degenerate_faces", t.num_degenerate_faces},
          {"components", t.num_components},       {"watertight", t.watertight},
          {"genus", t.genus}};
}

struct DecimateArgs {
  std::string in, out;
  DecimateOptions options;
};

struct CompareArgs {
  std::string a, b, label, json;
  bool align = false;
};

}  // namespace

void RegisterMeshCommands(CLI::App& app) {
  CLI::App* mesh = app.add_subcommand("mesh", "inspect and compare mesh files");
  mesh->require_subcommand(1);

  auto info_path = std::make_shared<std::string>();
  CLI::App* info = mesh->add_subcommand("info", "topology, area and volume of a mesh (JSON on stdout)");
  info->add_option("mesh", *info_path, "PLY/OBJ/STL file")->required();
  info->callback([info_path] {
    const TriangleMesh m = ReadMesh(*info_path);
    nlohmann::json j = TopologyJson(AnalyzeTopology(m));
    j["file"] = *info_path;
    j["area_mm2"] = SurfaceArea(m);
    j["volume_mm3"] = SignedVolume(m);
    std::cout << j.dump(2) << "\n";
  });

  auto args = std::make_shared<CompareArgs>();
  CLI::App* compare = mesh->add_subcommand(
      "compare", "distances between two meshes: per-vertex errors when they share a topology, and surface distances");
  compare->add_option("a", args->a, "first mesh")->required();
  compare->add_option("b", args->b, "second mesh (the reference)")->required();
  compare->add_option("--label", args->label, "what is compared, copied into the report");
  compare->add_option("--json", args->json, "also write the report to this file");
  compare->add_flag("--align", args->align,
                    "first align a rigidly onto b (least squares over corresponding vertices; same topology only)");
  compare->callback([args] {
    TriangleMesh a = ReadMesh(args->a);
    const TriangleMesh b = ReadMesh(args->b);
    const bool same_topology = a.NumVertices() == b.NumVertices() && a.F == b.F;
    if (args->align && !same_topology)
      throw InputError(Concat("--align needs meshes of the same topology: ", args->a, " and ", args->b, " differ"));
    if (args->align) a.V = Transform(FitRigid(a.V, b.V), a.V);
    nlohmann::json j;
    j["a"] = args->a;
    j["b"] = args->b;
    if (!args->label.empty()) j["label"] = args->label;
    j["aligned"] = args->align;
    if (same_topology) {
      const Eigen::VectorXd e = VertexErrors(a.V, b.V);
      j["vertex_error_mm"] = ToJson(Summarize(e));
      j["vertex_rmse_mm"] = std::sqrt(e.squaredNorm() / std::max<Eigen::Index>(1, e.size()));
    }
    j["surface_distance_mm"] = ToJson(CompareSurfaces(a, b));
    if (!args->json.empty()) WriteJson(args->json, j);
    std::cout << j.dump(2) << "\n";
  });

  auto dec = std::make_shared<DecimateArgs>();
  CLI::App* decimate = mesh->add_subcommand(
      "decimate", "quadric edge collapse to a face count, keeping vertex colours (what the 3D viewer loads first)");
  decimate->add_option("in", dec->in, "PLY/OBJ/STL file")->required();
  decimate->add_option("out", dec->out, "output mesh (format from the extension)")->required();
  decimate->add_option("--faces", dec->options.target_faces, "at most this many triangles")->capture_default_str();
  decimate->add_option("--colour-weight", dec->options.colour_weight,
                       "cost of an edge across a colour change (0: geometry alone)")->capture_default_str();
  decimate->callback([dec] {
    const TriangleMesh in = ReadMesh(dec->in);
    const auto t0 = std::chrono::steady_clock::now();
    const DecimateResult r = DecimateMesh(in, dec->options);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    WriteMesh(dec->out, r.mesh);
    nlohmann::json j = {{"in", dec->in}, {"out", dec->out}, {"faces", r.mesh.NumFaces()},
                        {"original_faces", r.original_faces}, {"vertices", r.mesh.NumVertices()},
                        {"colors", r.mesh.HasColors()}, {"decimate_ms", ms},
                        {"surface_distance_mm", ToJson(CompareSurfaces(r.mesh, in))}};
    if (r.mesh.HasColors() && in.HasColors()) {
      // How far the colour the viewer shows (interpolated across the decimated triangles)
      // is from the original's at each original vertex: largest channel difference, 0..255.
      const SurfaceQuery decimated(r.mesh);
      Eigen::VectorXd error(in.NumVertices());
      for (int v = 0; v < in.NumVertices(); ++v) {
        const SurfaceQuery::Hit hit = decimated.Closest(in.V.row(v).transpose());
        Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
        for (int k = 0; k < 3; ++k) rgb += hit.barycentric[k] * r.mesh.colors.row(r.mesh.F(hit.face, k)).cast<double>().transpose();
        error(v) = (rgb - in.colors.row(v).cast<double>().transpose()).cwiseAbs().maxCoeff();
      }
      const DistanceStats e = Summarize(error);
      j["colour_error_levels"] = {{"mean", e.mean}, {"p95", e.p95}, {"max", e.max}};
    }
    std::cout << j.dump(2) << "\n";
  });
}

}  // namespace hs::station
