#pragma once
// Mesh repairs the reconstruction needs where PCL has no tool (CGAL Polygon
// Mesh Processing): largest component, hole filling, a spike filter, and the
// removal of handles (topological noise) so that the scan is genus zero.
#include <Eigen/Core>
#include <vector>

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

// Makes a closed, oriented, single-component mesh genus zero: while its genus
// is above zero, the shortest non-separating loop found is cut open and both
// sides are capped (FillHoles). A handle that noise or touching skin made
// (tissue between fingers, a tunnel through a thin web) is cut across its
// narrowest place, which is what a shortest non-separating loop finds.
//
// The loop: a shortest-path tree from a base vertex and a maximum spanning tree
// of the dual over the remaining edges (loop length as weight) leave 2g edges,
// each closing a non-separating loop (Erickson & Whittlesey 2005, greedy
// homotopy basis); the shortest of them, without its stem, is taken, and the
// search is repeated from that loop's apex to tighten it.
struct HandleRemovalReport {
  int genus_before = -1, genus_after = -1;
  std::vector<double> loop_lengths_mm;  // of the loops cut, in order
  bool ok() const { return genus_after == 0; }
};
// The mesh must be watertight (IsWatertight) with one component; otherwise it
// is left alone and the report says genus -1. At most `max_handles` are cut.
HandleRemovalReport RemoveHandles(TriangleMesh& mesh, int max_handles = 16);

}  // namespace hs::reconstruct
