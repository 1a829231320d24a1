#pragma once
// Watertight genus-0 scan-like meshes of simulated subjects for the spherical tests and tool.
#include <random>

#include "core/mesh_measures.h"
#include "core/mesh_remesh.h"
#include "sim/subject_generator.h"

namespace hs::registration::testing {

// Subjects without scans: the scan-like mesh is made from the posed hand (below).
inline sim::SubjectOptions ScanlessSubjectOptions() {
  sim::SubjectOptions o;
  o.write_scan = false;
  return o;
}

// The subject's posed hand (ground truth, cut at the wrist plane like the template and closed
// there) remeshed isotropically to its own topology (1.6 mm edges instead of the template's
// 1.37) with Gaussian noise along the normals: watertight, genus 0, no vertex shared with the
// template. The simulator's scan (sim/scan_artefacts.h) has a forearm stub, holes and possibly
// fused fingers and about 160k vertices, so it would need the reconstruction's wrist cut, hole
// filling and remeshing first.
inline TriangleMesh ScanLikeMesh(const sim::Subject& subject, double noise_sd = 0.08, std::uint64_t seed = 1) {
  RemeshOptions remesh;
  remesh.target_edge_length = 1.6;
  TriangleMesh scan = RemeshIsotropic(subject.posed, remesh);
  const Vertices normals = VertexNormals(scan);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0, noise_sd);
  for (int v = 0; v < scan.NumVertices(); ++v) scan.V.row(v) += noise(rng) * normals.row(v);
  return scan;
}

}  // namespace hs::registration::testing
