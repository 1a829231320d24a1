#pragma once
// Quadric edge collapse (Garland-Heckbert error quadrics, CGAL Surface_mesh_simplification):
// a mesh with fewer faces that stays close to the original, e.g. for showing a large
// result in a browser before the full file.
#include "core/mesh.h"

namespace hs {

struct DecimateOptions {
  int target_faces = 20000;  // >= 4: collapse edges until at most this many faces are left
  // >= 0, meshes with colours only: an edge's cost is its quadric error (mm^2) plus
  // colour_weight * |colour change|^2 * length^2 (colours 0..1 per channel, length in mm),
  // so that triangles stay small where the colour changes. 0: geometry alone.
  double colour_weight = 1.0;
  void Check() const;        // InputError naming the field
};

struct DecimateResult {
  TriangleMesh mesh;
  int original_faces = 0;
  bool decimated = false;  // false: the input had target_faces or fewer faces and comes back as it was
};

// Collapses the edges of least cost first (placement at the quadric's optimum, refused
// where a face would flip). Per-vertex colours are carried over: each vertex takes the
// colour interpolated at its closest point on the original surface (so a deviation heat
// map stays where it was); normals and labels are dropped. Duplicate or
// degenerate triangles and inconsistent orientation are repaired first; a mesh without
// faces is an InputError.
DecimateResult DecimateMesh(const TriangleMesh& mesh, const DecimateOptions& options);

}  // namespace hs
