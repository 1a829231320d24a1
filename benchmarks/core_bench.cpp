// Speed of the core mesh routines on a mesh the size of the hand template (the paper's
// template: 33270 vertices / 66536 faces; here an icosphere with 40962 / 81920).
//   ninja -C build core_bench && build/benchmarks/core_bench
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/mesh_decimate.h"
#include "core/mesh_io.h"
#include "core/mesh_measures.h"
#include "core/surface_distance.h"
#include "tests/core/test_meshes.h"

namespace hs {
namespace {

namespace fs = std::filesystem;

const TriangleMesh& HandSizedMesh() {
  static const TriangleMesh mesh = [] {
    TriangleMesh m = test::Icosphere(50.0, 6);
    m.normals = VertexNormals(m);
    return m;
  }();
  return mesh;
}

fs::path BenchFile(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("hs_core_bench_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir / name;
}

void RemoveBenchFile(const fs::path& path) {
  std::error_code ignored;
  fs::remove(path, ignored);
  fs::remove(path.parent_path(), ignored);  // only once empty
}

void BM_WriteMesh(benchmark::State& state, std::string name, bool ascii) {
  const fs::path path = BenchFile(name);
  for (auto _ : state) WriteMesh(path, HandSizedMesh(), {.ply_ascii = ascii});
  state.counters["MB"] = static_cast<double>(fs::file_size(path)) / 1e6;
  RemoveBenchFile(path);
}

void BM_ReadMesh(benchmark::State& state, std::string name, bool ascii) {
  const fs::path path = BenchFile(name);
  WriteMesh(path, HandSizedMesh(), {.ply_ascii = ascii});
  for (auto _ : state) benchmark::DoNotOptimize(ReadMesh(path));
  RemoveBenchFile(path);
}

BENCHMARK_CAPTURE(BM_WriteMesh, ply_binary, "w.ply", false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_WriteMesh, ply_ascii, "wa.ply", true)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_WriteMesh, obj, "w.obj", false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_WriteMesh, stl, "w.stl", false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ReadMesh, ply_binary, "r.ply", false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ReadMesh, ply_ascii, "ra.ply", true)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ReadMesh, obj, "r.obj", false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ReadMesh, stl, "r.stl", false)->Unit(benchmark::kMillisecond);

void BM_AnalyzeTopology(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(AnalyzeTopology(HandSizedMesh()));
}
BENCHMARK(BM_AnalyzeTopology)->Unit(benchmark::kMillisecond);

void BM_AreaVolumeNormals(benchmark::State& state) {
  for (auto _ : state) {
    benchmark::DoNotOptimize(SurfaceArea(HandSizedMesh()));
    benchmark::DoNotOptimize(SignedVolume(HandSizedMesh()));
    benchmark::DoNotOptimize(VertexNormals(HandSizedMesh()));
  }
}
BENCHMARK(BM_AreaVolumeNormals)->Unit(benchmark::kMillisecond);

void BM_SurfaceQueryBuild(benchmark::State& state) {
  for (auto _ : state) SurfaceQuery query(HandSizedMesh());
}
BENCHMARK(BM_SurfaceQueryBuild)->Unit(benchmark::kMillisecond);

// Distances of all vertices of a slightly larger, rotated sphere (a typical scan-vs-model check).
void BM_Distances(benchmark::State& state) {
  const SurfaceQuery query(HandSizedMesh());
  Vertices P = HandSizedMesh().V * 1.01;
  P.col(0).swap(P.col(1));
  for (auto _ : state) benchmark::DoNotOptimize(query.Distances(P));
  state.SetItemsProcessed(state.iterations() * P.rows());
}
BENCHMARK(BM_Distances)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_CompareSurfaces(benchmark::State& state) {
  TriangleMesh other = HandSizedMesh();
  other.V *= 1.01;
  for (auto _ : state) benchmark::DoNotOptimize(CompareSurfaces(HandSizedMesh(), other));
}
BENCHMARK(BM_CompareSurfaces)->Unit(benchmark::kMillisecond)->UseRealTime();

// The viewer's quick mesh: the hand-sized sphere with a deviation-like heat map (red to blue
// along x) decimated to 16 000 faces, as GET ...?faces=16000 does at the first request.
void BM_DecimateMesh(benchmark::State& state, double colour_weight) {
  static const TriangleMesh coloured = [] {
    TriangleMesh m = HandSizedMesh();
    m.colors.resize(m.NumVertices(), 3);
    for (int v = 0; v < m.NumVertices(); ++v) {
      const double t = std::clamp(0.5 + 0.5 * std::sin(m.V(v, 0) / 8.0), 0.0, 1.0);
      m.colors.row(v) << static_cast<std::uint8_t>(255 * t), 0, static_cast<std::uint8_t>(255 * (1 - t));
    }
    return m;
  }();
  int faces = 0;
  for (auto _ : state) faces = DecimateMesh(coloured, {.target_faces = 16000, .colour_weight = colour_weight}).mesh.NumFaces();
  state.counters["faces"] = faces;
}
BENCHMARK_CAPTURE(BM_DecimateMesh, colour_aware, 1.0)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_DecimateMesh, geometry_only, 0.0)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace hs

BENCHMARK_MAIN();
