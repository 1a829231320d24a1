#pragma once
// Builds the template hand (model/hand_template.h) reproducibly: the population
// mean hand in the standard posture, extracted from the implicit hand, remeshed
// isotropically, projected back onto the exact surface, segmented into the 16
// parts and given its joint vertex sets. No randomness: the same options give
// the same template, bit for bit.
#include "model/hand_template.h"
#include "sim/hand_body.h"
#include "sim/hand_shape.h"

namespace hs::sim {

struct TemplateOptions {
  // 1.37 mm edges give about 33k vertices, like the paper's template (33270).
  double target_edge_length = 1.37;
  double grid_spacing = 1.0;   // of the first isosurface extraction, mm
  int remesh_iterations = 4;
  // Digit joints (MCP, PIP, DIP, thumb MCP and IP) as affine combinations of the
  // vertices of both adjacent parts within this many radii of the digit (the distal
  // segment's proximal radius) around the simulator's centre of rotation, half the
  // weight on each side; 0: the plain centroid of the boundary ring (the paper's
  // definition, 0.96 mm mean off the centres of rotation on the template).
  double joint_landmark_radii = 2.5;
  PopulationOptions population;
  void Check() const;
};

model::HandTemplate BuildTemplate(const TemplateOptions& options = {});

// The shape the template was built from, recorded in its provenance.
HandShape TemplateShape(const model::HandTemplate& hand_template);

// Vertices and weights (summing to 1) that put the joint between parts `proximal` and
// `distal` of `hand_template` at `centre` (template frame): the minimum-norm affine
// weights over each part's vertices within `radius_mm`, half the weight per part, so
// the point stays at the centre when either side turns rigidly about it. Throws
// InputError when a side has fewer than 4 vertices there or they are coplanar.
void CentreOfRotationWeights(const model::HandTemplate& hand_template, int proximal, int distal,
                             const Eigen::Vector3d& centre, double radius_mm, std::vector<int>* vertices,
                             std::vector<double>* weights);

// Part labels (model::Part) of points on a hand in its standard posture.
std::vector<int> LabelParts(const HandBody& body, const Vertices& V);

}  // namespace hs::sim
