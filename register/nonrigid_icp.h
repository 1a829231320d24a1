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
#include "register/triangle_tree.h"

namespace hs::reg {

struct NicpLandmark {
  int vertex = -1;            // template vertex
  Eigen::Vector3d point;      // its target position (scan frame of the call), mm
};

struct NicpOptions {
  // Stiffness schedule (dimensionless, see above), from stiff to soft. The softer stages
  // 5, 2, 1 (Amberg's schedule went on to them) fit the surface no closer here (the fine
  // stage does that) but let vertices slide along it: with the shape prior they cost 0.03 mm
  // of correspondence on the 10-subject population (0.764 -> 0.734 mm, docs/REGISTRATION.md).
  std::vector<double> stiffness = {50, 20, 10};
  int max_iterations_per_stiffness = 2;
  // Stop an alpha's iterations when no vertex moved more than this (mm).
  double convergence_mm = 0.05;
  double gamma = 1.0;                   // weight of the translation column in the stiffness term
  // Coarse to fine. > 0: the affine maps live on a deformation graph of nodes about this
  // far apart (template vertices picked by Poisson-disk sampling; a vertex blends the maps
  // of its nearest node along the surface and that node's graph neighbours), which makes
  // the 4#nodes system small. 0: one map per template vertex (Amberg's original).
  double node_spacing_mm = 3.5;
  // Fine stage after the schedule: per-vertex displacements d_i (no affine maps) with a
  // membrane term fine_stiffness^2 sum_edges |d_i - d_j|^2, for this many iterations.
  int fine_iterations = 2;
  double fine_stiffness = 1.0;
  double max_distance_mm = 5.0;         // matches farther than this get no weight
  double max_normal_angle_deg = 60.0;
  bool reject_boundary = true;          // matches on scan boundary edges get no weight
  // Scan -> template matches (every scan vertex distal of the template's wrist plane pulls
  // the nearest template vertex), weight per scan vertex relative to a template match.
  // They cover what template -> scan matches miss: a scan finger longer than the
  // template's, whose tip no template vertex is near.
  double reverse_weight = 0.5;
  int reverse_samples = 15000;          // at most about this many scan vertices (every k-th)
  double landmark_weight = 1.0;         // beta, relative to a data match
  void Check() const;
};

// What NICP needs to know about the template besides its mesh.
struct NicpTemplateRegions {
  std::vector<bool> excluded;   // empty or #V: vertices that never get a data match (the wrist cap)
  // Wrist plane for the scan -> template matches: the centroid of wrist_ring on the
  // current template, normal towards the centroid of palm_centre. Empty: no plane (every
  // scan vertex may match).
  std::vector<int> wrist_ring, palm_centre;
};

struct NicpResult {
  Vertices V;                      // #V x 3, the deformed template
  std::vector<bool> matched;       // #V: had a data match in the last iteration
  Eigen::VectorXd residual;        // #V: distance to the scan surface (mm)
  int iterations = 0;              // solves in all
  int num_nodes = 0;               // of the deformation graph (#V when node_spacing_mm == 0)
  double fitness = 0.0;            // fraction of vertices matched in the last iteration
  double inlier_rmse = 0.0;        // mm, over matched vertices
  double seconds = 0.0;
  double solve_seconds = 0.0;      // factorisations and solves
  nlohmann::json ToJson() const;
};

// Deforms the template mesh (V0 #V x 3, F #F x 3) onto the scan. scan: outward faces
// (`scan_query`, its closest-point tree, is built on it).
NicpResult NonRigidIcp(const Vertices& V0, const Faces& F, const TriangleMesh& scan, const TriangleTree& scan_query,
                       const NicpOptions& options = {}, const NicpTemplateRegions& regions = {},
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
