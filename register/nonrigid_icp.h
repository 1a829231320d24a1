#pragma once
// Optimal-step non-rigid ICP (Amberg, Romdhani and Vetter, CVPR 2007).
//
// Every template vertex v_i gets an affine map X_i (4 x 3, acting on [v_i^T 1]).
// For each stiffness alpha of a decreasing schedule, until the maps settle:
//   E(X) = sum_i w_i |[v_i 1] X_i - u_i|^2                    (data: u_i closest scan point)
//        + alpha^2 sum_{edges ij} |G (X_i - X_j)|^2_F          (stiffness, G = diag(1,1,1,gamma))
//        + beta^2 sum_l |[v_l 1] X_l - p_l|^2                  (optional landmarks)
// minimised exactly by one sparse SPD solve (normal equations of size 4#V). The
// sparsity pattern does not change, so it is analysed once (CHOLMOD supernodal LLT)
// and only refactorised. Coordinates are centred and divided by the template's RMS
// radius first, so alpha is independent of the hand's size (Amberg's meshes were of
// unit scale too).
//
// Robust weights: w_i = 0 where the closest point is farther than the threshold, where
// the template and scan normals disagree by more than the angle, where the closest point
// lies on a boundary edge of the scan (the vertex is over a hole, or beyond the scan's
// open end) and for vertices the caller excludes (the template's wrist cap).
#include <nlohmann/json.hpp>
#include <vector>

#include "core/mesh.h"
#include "core/surface_distance.h"

namespace hs::reg {

struct NicpLandmark {
  int vertex = -1;            // template vertex
  Eigen::Vector3d point;      // its target position (scan frame of the call), mm
};

struct NicpOptions {
  // Stiffness schedule (dimensionless, see above), from stiff to soft.
  std::vector<double> stiffness = {50, 20, 10, 5, 2, 1, 0.5};
  int max_iterations_per_stiffness = 3;
  // Stop an alpha's iterations when no vertex moved more than this (mm).
  double convergence_mm = 0.02;
  double gamma = 1.0;                   // weight of the translation column in the stiffness term
  double max_distance_mm = 5.0;         // matches farther than this get no weight
  double max_normal_angle_deg = 60.0;
  bool reject_boundary = true;          // matches on scan boundary edges get no weight
  double landmark_weight = 1.0;         // beta, relative to a data match
  void Check() const;
};

struct NicpResult {
  Vertices V;                      // #V x 3, the deformed template
  std::vector<bool> matched;       // #V: had a data match in the last iteration
  Eigen::VectorXd residual;        // #V: distance to the scan surface (mm)
  int iterations = 0;              // solves in all
  double fitness = 0.0;            // fraction of vertices matched in the last iteration
  double inlier_rmse = 0.0;        // mm, over matched vertices
  double seconds = 0.0;
  double solve_seconds = 0.0;      // factorisations and solves
  nlohmann::json ToJson() const;
};

// Deforms the template mesh (V0 #V x 3, F #F x 3) onto the scan. scan: outward faces
// (the scan's SurfaceQuery `scan_query` is built on it). excluded: empty or #V flags of
// vertices that never get a data match.
NicpResult NonRigidIcp(const Vertices& V0, const Faces& F, const TriangleMesh& scan, const SurfaceQuery& scan_query,
                       const NicpOptions& options = {}, const std::vector<bool>& excluded = {},
                       const std::vector<NicpLandmark>& landmarks = {});

// Per face: is the closest-point position (face, barycentric) on a boundary edge or
// boundary vertex of the mesh? Built once per scan.
class BoundaryTest {
 public:
  explicit BoundaryTest(const TriangleMesh& mesh);
  bool OnBoundary(int face, const Eigen::Vector3d& barycentric) const;
  int num_boundary_edges() const { return num_boundary_edges_; }

 private:
  std::vector<unsigned char> face_edge_mask_;  // bit k: edge opposite corner k is a boundary edge
  std::vector<unsigned char> face_vertex_mask_;  // bit k: corner k is a boundary vertex
  int num_boundary_edges_ = 0;
};

}  // namespace hs::reg
