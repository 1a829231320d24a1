#pragma once
// Dense correspondence between the template hand and a watertight genus-zero scan through
// their spherical parameterisations (register/spherical_parameterization.h), after Lee &
// Kazhdan 2019:
//  1. both meshes mapped to the unit sphere (conformal flow, Moebius centring, authalic
//     evolution) with heat kernel signatures as signals;
//  2. the rotation of SO(3) that maximises the correlation of the template's signals with
//     the scan's: a super-Fibonacci grid of rotations (Alexa 2022) scored on a few hundred
//     sphere samples, the best local maxima refined by a pattern search on the full sample
//     set (no spherical harmonics, so no FFTW);
//  3. an optical flow on the sphere (register/spherical_flow.h) moves the rotated template
//     points to align the signals, coarse to fine;
//  4. every template vertex's sphere point, rotated and moved, located in the scan's sphere mesh
//     (closest point on the polyhedral sphere, AABB tree) and carried to the scan's surface
//     with the barycentric coordinates of the face it lies in.
// The scan must be cut where the template is (the wrist plane) and closed there: a forearm
// stub would take its share of the sphere and pull the wrist cap along.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "register/spherical_flow.h"
#include "register/spherical_parameterization.h"

namespace hs::registration {

struct SphericalCorrespondenceOptions {
  SphericalParameterizationOptions parameterization;  // for the scan (and the template when not given)
  int rotation_grid_size = 30000;   // grid rotations, about 8 degrees apart
  int grid_samples = 400;           // sphere samples that score the grid
  int refine_samples = 3000;        // sphere samples that score the refinement
  int refine_candidates = 6;        // distinct grid maxima refined
  double refine_final_step_degrees = 0.05;
  int raster_height = 128;          // latitude rows of the scan's signal raster (longitude: twice that)
  bool refine_by_flow = true;       // optical-flow refinement on the sphere after the rotation
  SphericalFlowOptions flow;        // on the heat kernel signatures
  void Check() const;
};

struct SphericalCorrespondenceResult {
  Vertices vertices;           // #template V x 3: where each template vertex lies on the scan (scan frame, mm)
  Eigen::VectorXd confidence;  // #template V in [0, 1]: signal agreement times local stretch (see .cpp)
  Eigen::Matrix3d scan_sphere_from_template_sphere = Eigen::Matrix3d::Identity();
  double correlation = 0;             // of the signals at that rotation, about -1..1
  double runner_up_correlation = 0;   // best refined maximum at least 30 degrees away from it
  SphericalParameterization scan_parameterization;
  AreaDistortion template_distortion;
  int template_flipped_faces = 0;
  double template_seconds = 0;  // parameterising the template (0 when it was given)
  double scan_seconds = 0;      // parameterising the scan (stages in scan_parameterization)
  SphericalFlowResult flow;             // empty sphere when refine_by_flow is off
  double rotation_seconds = 0, flow_seconds = 0, mapping_seconds = 0, total_seconds = 0;
  std::vector<std::string> warnings;
};

// The template's parameterisation is computed once and reused: the scan's is computed here.
// Both meshes must pass CheckSphericalInput (InputError naming "template" or "scan" otherwise),
// and the template's parameterisation must have signals at the same times as `options`.
SphericalCorrespondenceResult ComputeSphericalCorrespondence(const TriangleMesh& template_mesh,
                                                             const SphericalParameterization& template_sphere,
                                                             const TriangleMesh& scan,
                                                             const SphericalCorrespondenceOptions& options = {});
// One-shot form: parameterises the template too.
SphericalCorrespondenceResult ComputeSphericalCorrespondence(const TriangleMesh& template_mesh,
                                                             const TriangleMesh& scan,
                                                             const SphericalCorrespondenceOptions& options = {});

// Unit quaternions (w, x, y, z) of the super-Fibonacci spiral: n rotations spread evenly over SO(3).
std::vector<Eigen::Quaterniond> SuperFibonacciRotations(int n);

}  // namespace hs::registration
