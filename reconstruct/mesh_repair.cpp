#include "reconstruct/mesh_repair.h"

#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/repair_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/triangulate_hole.h>

#include <vector>

#include "core/cgal_surface_mesh.h"
#include "core/error.h"
#include "core/mesh_measures.h"

namespace hs::reconstruct {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using cgal::Kernel;
using cgal::SurfaceMesh;
using cgal::FromSurfaceMesh;

SurfaceMesh ToSurfaceMesh(const TriangleMesh& input) {
  std::vector<Kernel::Point_3> points;
  std::vector<std::vector<std::size_t>> polygons;
  cgal::ToPolygonSoup(input, points, polygons);
  PMP::repair_polygon_soup(points, polygons);
  PMP::orient_polygon_soup(points, polygons);
  SurfaceMesh mesh;
  PMP::polygon_soup_to_polygon_mesh(points, polygons, mesh);
  return mesh;
}

}  // namespace

TriangleMesh LargestComponent(const TriangleMesh& mesh) {
  if (mesh.F.rows() == 0) return mesh;
  int count = 0;
  const std::vector<int> component = FaceComponents(mesh, &count);
  if (count <= 1) return mesh;
  const Eigen::VectorXd areas = FaceAreas(mesh);
  std::vector<double> area(count, 0);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) area[component[f]] += areas[f];
  const int best = static_cast<int>(std::max_element(area.begin(), area.end()) - area.begin());
  std::vector<int> remap(mesh.V.rows(), -1);
  TriangleMesh out;
  std::vector<Eigen::Vector3i> faces;
  std::vector<Eigen::Vector3d> vertices;
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    if (component[f] != best) continue;
    Eigen::Vector3i face;
    for (int k = 0; k < 3; ++k) {
      int& r = remap[mesh.F(f, k)];
      if (r < 0) {
        r = static_cast<int>(vertices.size());
        vertices.push_back(mesh.V.row(mesh.F(f, k)).transpose());
      }
      face[k] = r;
    }
    faces.push_back(face);
  }
  out.V.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) out.V.row(i) = vertices[i].transpose();
  out.F.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t i = 0; i < faces.size(); ++i) out.F.row(i) = faces[i].transpose();
  return out;
}

int FillHoles(TriangleMesh& input) {
  SurfaceMesh mesh = ToSurfaceMesh(input);
  std::vector<SurfaceMesh::Halfedge_index> borders;
  for (auto h : mesh.halfedges())
    if (mesh.is_border(h)) borders.push_back(h);
  int filled = 0;
  std::vector<bool> done(mesh.number_of_halfedges(), false);
  for (auto h : borders) {
    if (done[h.idx()] || !mesh.is_border(h)) continue;
    for (auto g : halfedges_around_face(h, mesh)) done[g.idx()] = true;
    std::vector<SurfaceMesh::Face_index> patch_faces;
    std::vector<SurfaceMesh::Vertex_index> patch_vertices;
    const bool ok = std::get<0>(PMP::triangulate_refine_and_fair_hole(
        mesh, h, std::back_inserter(patch_faces), std::back_inserter(patch_vertices)));
    if (ok) ++filled;
  }
  input = FromSurfaceMesh(mesh);
  return filled;
}

int RemoveSpikes(TriangleMesh& mesh, double factor) {
  const int n = static_cast<int>(mesh.V.rows());
  std::vector<std::vector<int>> ring(n);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      ring[mesh.F(f, k)].push_back(mesh.F(f, (k + 1) % 3));
      ring[mesh.F(f, k)].push_back(mesh.F(f, (k + 2) % 3));
    }
  const Eigen::VectorXd lengths = EdgeLengths(mesh);
  const double edge = lengths.size() ? lengths.mean() : 0.0;
  int moved = 0;
  Vertices V = mesh.V;
  for (int i = 0; i < n; ++i) {
    auto& r = ring[i];
    std::sort(r.begin(), r.end());
    r.erase(std::unique(r.begin(), r.end()), r.end());
    if (r.size() < 3) continue;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int j : r) centroid += mesh.V.row(j).transpose();
    centroid /= r.size();
    if ((mesh.V.row(i).transpose() - centroid).norm() > factor * edge) {
      V.row(i) = centroid.transpose();
      ++moved;
    }
  }
  mesh.V = V;
  return moved;
}

}  // namespace hs::reconstruct
