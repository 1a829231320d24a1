#include "core/mesh_decimate.h"

#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/repair.h>
#include <CGAL/Polygon_mesh_processing/repair_polygon_soup.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Bounded_normal_change_placement.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/GarlandHeckbert_plane_policies.h>
#include <CGAL/Surface_mesh_simplification/Edge_collapse_visitor_base.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/cgal_surface_mesh.h"
#include "core/error.h"
#include "core/surface_distance.h"

namespace hs {
namespace {

// Stops the collapse once the mesh has at most `target` faces (CGAL 5.5's own
// stop predicates count edges, which for a mesh with borders is not 3/2 of the faces).
struct FaceCountStop {
  std::size_t target;
  template <typename FT, typename Profile>
  bool operator()(const FT&, const Profile& profile, std::size_t, std::size_t) const {
    return profile.surface_mesh().number_of_faces() <= target;
  }
};

// The colour of `mesh` (with colours) at `p`: interpolated at the closest point on its surface. 0..1 per channel.
Eigen::Vector3d ColourAt(const SurfaceQuery& surface, const TriangleMesh& mesh, const Eigen::Vector3d& p) {
  const SurfaceQuery::Hit hit = surface.Closest(p);
  Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) rgb += hit.barycentric[k] * mesh.colors.row(mesh.F(hit.face, k)).cast<double>().transpose();
  return rgb / 255.0;
}

using ColourMap = cgal::SurfaceMesh::Property_map<cgal::SurfaceMesh::Vertex_index, Eigen::Vector3d>;

// The quadric error plus weight * |colour(v0) - colour(v1)|^2 * |v0 v1|^2: an edge across a
// change of the heat map is collapsed late, so triangles stay small where the colour changes
// (a vertex colour is interpolated linearly across a triangle: a big one from red to blue shows purple).
template <typename QuadricCost>
struct ColourPreservingCost {
  const QuadricCost& quadric;
  ColourMap colours;
  double weight;
  // The quadrics are set up before and updated after each collapse through the cost oracle:
  // without these the collapse would find no quadrics and collapse nothing.
  using Update_tag = CGAL::Tag_true;
  template <typename Mesh, typename PointMap, typename Traits>
  void initialize(const Mesh& mesh, const PointMap points, const Traits& traits) const {
    quadric.initialize(mesh, points, traits);
  }
  template <typename Profile, typename Vertex>
  void update_after_collapse(const Profile& profile, const Vertex v_kept) const {
    quadric.update_after_collapse(profile, v_kept);
  }
  template <typename Profile>
  boost::optional<typename Profile::FT> operator()(const Profile& profile,
                                                   const boost::optional<typename Profile::Point>& placement) const {
    boost::optional<typename Profile::FT> cost = quadric(profile, placement);
    if (!cost) return cost;
    const double colour_change = (colours[profile.v0()] - colours[profile.v1()]).squaredNorm();
    return *cost + weight * colour_change * CGAL::squared_distance(profile.p0(), profile.p1());
  }
};

// After each collapse the kept vertex (moved to the quadric's optimum) takes the original's colour at its new place.
struct ResampleColourOnCollapse : CGAL::Surface_mesh_simplification::Edge_collapse_visitor_base<cgal::SurfaceMesh> {
  const SurfaceQuery* original = nullptr;
  const hs::TriangleMesh* input = nullptr;  // the base class has a TriangleMesh of its own
  ColourMap colours;
  const cgal::SurfaceMesh* mesh = nullptr;
  void OnCollapsed(const Profile&, const vertex_descriptor& v) {
    const auto& p = mesh->point(v);
    colours[v] = ColourAt(*original, *input, {p.x(), p.y(), p.z()});
  }
};

}  // namespace

void DecimateOptions::Check() const {
  if (target_faces < 4) throw InputError(Concat("decimation: target_faces must be >= 4 (got ", target_faces, ")"));
  if (!(colour_weight >= 0)) throw InputError(Concat("decimation: colour_weight must be >= 0 (got ", colour_weight, ")"));
}

DecimateResult DecimateMesh(const TriangleMesh& input, const DecimateOptions& options) {
  options.Check();
  if (input.NumFaces() == 0) throw InputError("decimation: the mesh has no faces");
  DecimateResult result;
  result.original_faces = input.NumFaces();
  if (input.NumFaces() <= options.target_faces) {
    result.mesh = input;
    return result;
  }
  namespace pmp = CGAL::Polygon_mesh_processing;
  namespace sms = CGAL::Surface_mesh_simplification;
  std::vector<cgal::Kernel::Point_3> points;
  std::vector<std::vector<std::size_t>> polygons;
  cgal::ToPolygonSoup(input, points, polygons);
  pmp::repair_polygon_soup(points, polygons);
  pmp::orient_polygon_soup(points, polygons);  // duplicates vertices where the surface is not manifold
  cgal::SurfaceMesh mesh;
  pmp::polygon_soup_to_polygon_mesh(points, polygons, mesh);
  pmp::remove_isolated_vertices(mesh);
  if (mesh.number_of_faces() == 0) throw InputError("decimation: no valid triangle left after repairing the mesh");

  using Policies = sms::GarlandHeckbert_plane_policies<cgal::SurfaceMesh, cgal::Kernel>;
  Policies policies(mesh);
  const sms::Bounded_normal_change_placement<Policies::Get_placement> placement(policies.get_placement());
  const FaceCountStop stop{static_cast<std::size_t>(options.target_faces)};
  if (!input.HasColors()) {
    sms::edge_collapse(mesh, stop, CGAL::parameters::get_cost(policies.get_cost()).get_placement(placement));
    result.mesh = cgal::FromSurfaceMesh(mesh);
    result.decimated = true;
    return result;
  }
  const SurfaceQuery original(input);
  ColourMap colours = mesh.add_property_map<cgal::SurfaceMesh::Vertex_index, Eigen::Vector3d>("v:hs_colour", Eigen::Vector3d::Zero()).first;
  for (auto v : mesh.vertices()) {
    const auto& p = mesh.point(v);
    colours[v] = ColourAt(original, input, {p.x(), p.y(), p.z()});
  }
  ResampleColourOnCollapse visitor;
  visitor.original = &original;
  visitor.input = &input;
  visitor.colours = colours;
  visitor.mesh = &mesh;
  const ColourPreservingCost<Policies::Get_cost> cost{policies.get_cost(), colours, options.colour_weight};
  sms::edge_collapse(mesh, stop, CGAL::parameters::get_cost(cost).get_placement(placement).visitor(visitor));
  result.mesh = cgal::FromSurfaceMesh(mesh);  // collects the garbage, which moves the property maps along
  result.decimated = true;
  result.mesh.colors.resize(result.mesh.NumVertices(), 3);
  for (int v = 0; v < result.mesh.NumVertices(); ++v) {
    const Eigen::Vector3d& rgb = colours[cgal::SurfaceMesh::Vertex_index(v)];
    for (int c = 0; c < 3; ++c)
      result.mesh.colors(v, c) = static_cast<std::uint8_t>(std::clamp(std::lround(255.0 * rgb[c]), 0L, 255L));
  }
  return result;
}

}  // namespace hs
