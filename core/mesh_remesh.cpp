#include "core/mesh_remesh.h"

#include <CGAL/Polygon_mesh_processing/detect_features.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>

#include <array>
#include <vector>

#include "core/cgal_surface_mesh.h"
#include "core/error.h"

namespace hs {

namespace PMP = CGAL::Polygon_mesh_processing;
using cgal::SurfaceMesh;

void RemeshOptions::Check() const {
  HS_CHECK(target_edge_length > 0, "target_edge_length ", target_edge_length);
  HS_CHECK(iterations >= 1, "iterations ", iterations);
  HS_CHECK(feature_angle_degrees > 0 && feature_angle_degrees < 180, "feature_angle_degrees ", feature_angle_degrees);
}

TriangleMesh RemeshIsotropic(const TriangleMesh& input, const RemeshOptions& options) {
  options.Check();
  std::vector<cgal::Kernel::Point_3> points;
  std::vector<std::vector<std::size_t>> polygons;
  cgal::ToPolygonSoup(input, points, polygons);
  if (!PMP::is_polygon_soup_a_polygon_mesh(polygons))
    throw InputError("remeshing needs an edge-manifold, consistently oriented mesh");
  SurfaceMesh mesh;
  PMP::polygon_soup_to_polygon_mesh(points, polygons, mesh);

  auto constrained = mesh.add_property_map<SurfaceMesh::Edge_index, bool>("e:is_feature", false).first;
  PMP::detect_sharp_edges(mesh, options.feature_angle_degrees, constrained);
  PMP::isotropic_remeshing(faces(mesh), options.target_edge_length, mesh,
                           CGAL::parameters::number_of_iterations(options.iterations)
                               .edge_is_constrained_map(constrained)
                               .protect_constraints(false)
                               .relax_constraints(false));
  return cgal::FromSurfaceMesh(mesh);
}

}  // namespace hs
