#pragma once
// Mesh repairs the reconstruction needs where PCL has no tool (CGAL Polygon
// Mesh Processing): largest component, hole filling, and a spike filter.
#include <Eigen/Core>

#include "core/mesh.h"

namespace hs::reconstruct {

// The connected component with the largest area (faces sharing a vertex are connected).
TriangleMesh LargestComponent(const TriangleMesh& mesh);

// Fills every boundary loop (triangulated, refined and faired so the patch
// continues the surrounding curvature). Returns the number of holes filled;
// a hole CGAL cannot fill stays open (the caller checks watertightness).
int FillHoles(TriangleMesh& mesh);

// Moves vertices that stick out of their one-ring (distance to the ring's
// centroid above `factor` times the mesh's mean edge length) onto the centroid.
// Returns how many were moved.
int RemoveSpikes(TriangleMesh& mesh, double factor = 2.0);

}  // namespace hs::reconstruct
