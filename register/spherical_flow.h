#pragma once
// Refinement of a rotationally aligned spherical map by an optical flow on the sphere (after
// Lee & Kazhdan 2019, section 5): the template's sphere points move along a tangent field that
// aligns the template's signals with the scan's, coarse to fine.
//
// Per level (signals smoothed by heat diffusion on both sphere meshes, large times first):
// Gauss-Newton ("demons") steps: at each template point q_i, located in the scan's sphere mesh,
// the residual r_i = s_scan(q_i) - s_template(i) (channels) and the tangent gradient J_i of the
// scan's smoothed signals give the per-point step -(J_i^T J_i + alpha I)^-1 J_i^T r_i; the
// steps are smoothed by (M + lambda K) d' = M d on the template's sphere mesh (the Laplacian
// smoothness term) and applied along the sphere; the few triangles a step inverts are
// untangled locally (UntangleSphereMap). A step is halved while it raises the misfit or leaves
// new inverted triangles, so the map stays as bijective as it started.
#include <Eigen/Core>
#include <vector>

#include "core/mesh.h"

namespace hs::registration {

struct SphericalFlowOptions {
  // Heat diffusion times of the signals per level, on the unit sphere (a time t smooths over
  // about sqrt(4 t) radians); one level each, coarse to fine.
  std::vector<double> smoothing_times = {0.01, 0.003, 0.001};
  // Smoothness of the steps per level: lambda of (M + lambda K), in the same units; empty or
  // shorter than smoothing_times: lambda = 2 x the level's smoothing time.
  std::vector<double> step_smoothing;
  int iterations_per_level = 6;
  double max_step = 0.05;  // largest move of a point in one iteration, radians
  // Gauss-Newton damping, as a fraction of the mean |J|^2 of the level.
  double damping = 0.1;
  // Per channel, after both signal sets are standardised with the template's mean and sd per
  // channel (one affine map for both); missing entries are 1.
  std::vector<double> channel_weights;
  void Check() const;
};

struct SphericalFlowResult {
  Vertices sphere;  // #template V x 3: the refined points on the scan's sphere (unit vectors)
  double initial_misfit = 0;  // mean squared signal difference (finest level's smoothing), before
  double final_misfit = 0;    // and after
  int iterations = 0;         // accepted steps over all levels
  int flipped_faces_before = 0, flipped_faces = 0;  // inverted template sphere triangles
  double seconds = 0;
};

// template_sphere: #V x 3 unit points of the template's sphere map, already rotated onto the
// scan's sphere; template_signals: #V x C; scan_sphere / scan_signals: the scan's (#V_scan x 3,
// #V_scan x C). Both sphere meshes must be free of degenerate faces in the sense of
// CountFlippedFaces (a few inverted faces are tolerated and never added to).
SphericalFlowResult RefineBySphericalFlow(const Vertices& template_sphere, const Faces& template_faces,
                                          const Eigen::MatrixXd& template_signals, const Vertices& scan_sphere,
                                          const Faces& scan_faces, const Eigen::MatrixXd& scan_signals,
                                          const SphericalFlowOptions& options = {});

}  // namespace hs::registration
