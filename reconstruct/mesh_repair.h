#pragma once
// Mesh repairs the reconstruction needs where PCL has no tool (CGAL Polygon
// Mesh Processing): hole filling, cutting with a plane and capping the cut,
// and a spike filter.
#include <Eigen/Core>

#include "core/mesh.h"

namespace hs::reconstruct {

// The connected component with the largest area (faces sharing a vertex are connected).
TriangleMesh LargestComponent(const TriangleMesh& mesh);

// Fills every boundary loop (triangulated, refined and faired so the patch
// continues the surrounding curvature). Returns the number of holes filled;
// a hole CGAL cannot fill stays open (the caller checks watertightness).
int FillHoles(TriangleMesh& mesh);

// Removes the part of a closed mesh on the positive side of the plane
// n . x = d (n unit) and closes the cut with a flat cap. InputError when the
// mesh is not closed or the plane misses it.
TriangleMesh CutAndCap(const TriangleMesh& mesh, const Eigen::Vector3d& normal, double offset);

// Moves vertices that stick out of their one-ring (distance to the ring's
// centroid above `factor` times the mesh's mean edge length) onto the centroid.
// Returns how many were moved.
int RemoveSpikes(TriangleMesh& mesh, double factor = 2.0);

}  // namespace hs::reconstruct
