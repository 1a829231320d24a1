#pragma once
// A map of a watertight genus-zero mesh onto the unit sphere, in the style of
// Lee & Kazhdan 2019 ("Dense point-to-point correspondences between genus-zero
// shapes"):
//  1. conformalized mean curvature flow (Kazhdan, Solomon, Ben-Chen 2012): backward
//     Euler steps (M_t + dt K_0) X_{t+1} = M_t X_t with the mass matrix of the current
//     surface and the stiffness of the original one, area renormalised to 4 pi each step;
//     then radial projection onto the unit sphere;
//  2. Moebius centring (Baden, Crane, Kazhdan 2018): the centre of mass of the surface's
//     area, carried to the sphere, moved to the origin by hyperbolic translations;
//  3. authalic evolution: a density-equalising flow on the sphere in log-density space that
//     spreads the regions the conformal map shrinks (fingers on a hand) until every part of
//     the sphere holds about its share of the surface area, then Moebius centring again;
//  4. heat kernel signatures (Sun, Ovsjanikov, Guibas 2009) as signals on the sphere.
#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace hs::registration {

struct SphericalParameterizationOptions {
  // Conformalized mean curvature flow, in units where the surface has area 4 pi.
  double flow_time_step = 0.5;
  int flow_max_steps = 60;
  // Stop when the largest radial deviation |r_i / mean(r) - 1| falls below this.
  double flow_tolerance = 2e-3;

  // Moebius centring: Newton iterations until |centre of mass| is below the tolerance.
  int centring_max_iterations = 100;
  double centring_tolerance = 1e-7;

  // Authalic evolution (log-density flow); 0 iterations keeps the (centred) conformal map.
  int authalic_iterations = 200;
  // Largest time step: 1 would remove the whole log area ratio in one linearised step.
  double authalic_step = 1.0;
  int authalic_refinements = 4;  // mixed-precision refinement steps of each Poisson solve
  // A step that folds at most this many triangles is untangled locally (UntangleSphereMap);
  // more, or an untangling that fails, and the step is halved.
  int authalic_local_folds = 1000;
  // Largest move of any vertex in one step (radians).
  double authalic_max_move = 0.1;
  // Flow time after which it stops: the log area ratios decay about like exp(-time). The same
  // time for the template and the scan keeps their maps comparable (authalic maps are not
  // unique: where the flow stops matters more than how authalic it got).
  double authalic_time = 2.2;
  // Moebius centring again after the evolution (it balances the remaining distortion).
  bool authalic_recentre = true;
  // Stop when the mean |log2 area ratio| falls below this.
  double authalic_tolerance = 0.05;
  // Stop after 3 iterations that each improve the mean |log2| by less than this.
  double authalic_min_improvement = 0.003;

  // Heat kernel signatures at these diffusion times (surface scaled to area 4 pi, so a
  // time t diffuses over about sqrt(4 t) sphere radii); empty: no signals.
  std::vector<double> hks_times = {0.1, 0.3, 1.0};
  int hks_eigenpairs = 60;  // Laplace-Beltrami eigenpairs, the constant one included

  void Check() const;
};

// How unevenly the map spreads the surface's area. Per face, ratio = (share of the sphere's
// area) / (share of the surface's area); 1 everywhere is an authalic (area-preserving) map.
struct AreaDistortion {
  double mean_abs_log2 = 0;       // area-weighted (surface area) mean of |log2 ratio|
  double p95_abs_log2 = 0;        // 95th percentile of |log2 ratio| over the surface's area
  double max_abs_log2 = 0;
  double fraction_within_2x = 0;  // of the surface's area where 1/2 <= ratio <= 2
  double min_ratio = 0;           // the most shrunken face (a fingertip after a conformal map)
};

struct SphericalParameterization {
  Vertices sphere;                  // #V x 3, unit vectors
  Eigen::MatrixXd signals;          // #V x #hks_times, log HKS standardised per column; empty without times
  AreaDistortion conformal_distortion;  // after the flow and Moebius centring
  AreaDistortion distortion;            // of `sphere` (after the authalic evolution)
  int conformal_flipped_faces = 0;  // faces whose sphere triangle is inverted, after centring
  int flipped_faces = 0;            // the same for `sphere`
  // |centre of mass of the surface's area carried to the sphere|, after centring and at the end
  // (the authalic evolution is not re-centred: a Moebius map would undo its area balance).
  double conformal_centroid_norm = 0;
  double centroid_norm = 0;
  int flow_steps = 0;
  double flow_radial_deviation = 0;  // max |r_i / mean(r) - 1| when the flow stopped
  int authalic_iterations = 0;       // iterations taken (stops early when no longer improving)
  // Seconds per stage.
  double flow_seconds = 0, centring_seconds = 0, authalic_seconds = 0, hks_seconds = 0;
  std::vector<std::string> warnings;
};

// `mesh` must be non-empty, one component, watertight and of genus 0, with every vertex used
// and finite coordinates (mm); otherwise InputError naming `name` and the problem.
SphericalParameterization ComputeSphericalParameterization(const TriangleMesh& mesh,
                                                           const SphericalParameterizationOptions& options = {},
                                                           const std::string& name = "mesh");

// Throws InputError naming `name` unless the mesh can be mapped to the sphere (see above).
void CheckSphericalInput(const TriangleMesh& mesh, const std::string& name);

// Area distortion of the map V -> sphere (both #V x 3, same faces F).
AreaDistortion MeasureAreaDistortion(const Vertices& V, const Vertices& sphere, const Faces& F);
// Faces whose triangle on the sphere faces the centre (inverted orientation): per face, and
// their count.
bool FaceInverted(const Vertices& sphere, const Faces& F, Eigen::Index f);
std::vector<char> InvertedFaces(const Vertices& sphere, const Faces& F);
int CountFlippedFaces(const Vertices& sphere, const Faces& F);

// Cotangent stiffness (#V x #V, positive semi-definite) whose degeneracy test is relative to
// the edge lengths, so that the tiny triangles of a conformal sphere map still count.
Eigen::SparseMatrix<double> ScaleFreeCotangentStiffness(const Vertices& V, const Faces& F);

// Untangling of a sphere map after a step: the vertices of inverted faces (those with
// ignore[f] == 0) go to the normalised mean of their neighbours (Laplacian smoothing untangles a
// region whose boundary is star-shaped), the region growing by a ring every 5 rounds. Gives up
// at once when more than max_folds faces are inverted. neighbours: model::VertexNeighbours.
// Returns the inverted faces left (0: done).
int UntangleSphereMap(Vertices& Y, const Faces& F, const std::vector<char>& ignore,
                      const std::vector<std::vector<int>>& neighbours, int max_folds, int rounds = 30);

// Hyperbolic translation of the unit sphere towards c (|c| < 1), applied to unit rows of X.
Vertices MoebiusTranslate(const Vertices& X, const Eigen::Vector3d& c);

}  // namespace hs::registration
