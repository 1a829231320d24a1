#pragma once
// TriangleMesh <-> CGAL::Surface_mesh, for the translation units that run CGAL
// Polygon Mesh Processing (they link CGAL themselves; nothing public includes this).
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>

#include <array>
#include <vector>

#include "core/error.h"
#include "core/mesh.h"

namespace hs::cgal {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;

// V and F as a polygon soup (CGAL's points and index triples).
inline void ToPolygonSoup(const TriangleMesh& mesh, std::vector<Kernel::Point_3>& points,
                          std::vector<std::vector<std::size_t>>& polygons) {
  points.resize(mesh.V.rows());
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) points[i] = {mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2)};
  polygons.resize(mesh.F.rows());
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    polygons[f] = {std::size_t(mesh.F(f, 0)), std::size_t(mesh.F(f, 1)), std::size_t(mesh.F(f, 2))};
}

// Garbage-collects `mesh` and returns its vertices and triangles (vertex order kept).
inline TriangleMesh FromSurfaceMesh(SurfaceMesh& mesh) {
  mesh.collect_garbage();
  TriangleMesh out;
  out.V.resize(mesh.number_of_vertices(), 3);
  for (auto v : mesh.vertices()) {
    const auto& p = mesh.point(v);
    out.V.row(v.idx()) << p.x(), p.y(), p.z();
  }
  out.F.resize(mesh.number_of_faces(), 3);
  for (auto f : mesh.faces()) {
    int k = 0;
    for (auto v : vertices_around_face(mesh.halfedge(f), mesh)) {
      HS_CHECK(k < 3, "face ", f.idx(), " is not a triangle");
      out.F(f.idx(), k++) = static_cast<int>(v.idx());
    }
  }
  return out;
}

}  // namespace hs::cgal
