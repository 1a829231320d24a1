#include "reconstruct/surface_meshing.h"

#include <pcl/PolygonMesh.h>
#include <pcl/conversions.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/common/common.h>
#include <pcl/point_types.h>
#include <pcl/surface/poisson.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <omp.h>
#include <cmath>

#include "core/error.h"
#include "core/mesh_measures.h"
#include "core/mesh_remesh.h"
#include "reconstruct/mesh_repair.h"

namespace hs::reconstruct {
namespace {

using Clock = std::chrono::steady_clock;
using Cloud = pcl::PointCloud<pcl::PointNormal>;

TriangleMesh FromPcl(const pcl::PolygonMesh& pm) {
  pcl::PointCloud<pcl::PointXYZ> vertices;
  pcl::fromPCLPointCloud2(pm.cloud, vertices);
  TriangleMesh mesh;
  mesh.V.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) mesh.V.row(i) << vertices[i].x, vertices[i].y, vertices[i].z;
  std::vector<Eigen::Vector3i> faces;
  for (const auto& poly : pm.polygons) {
    // Poisson gives triangles; fan any larger polygon.
    for (size_t k = 1; k + 1 < poly.vertices.size(); ++k)
      faces.emplace_back(poly.vertices[0], poly.vertices[k], poly.vertices[k + 1]);
  }
  mesh.F.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t i = 0; i < faces.size(); ++i) mesh.F.row(i) = faces[i].transpose();
  return mesh;
}

// Drops faces with a vertex farther than `distance` from every point.
TriangleMesh Trim(const TriangleMesh& mesh, const Cloud::Ptr& cloud, double distance, int* trimmed) {
  pcl::KdTreeFLANN<pcl::PointNormal> tree;
  tree.setInputCloud(cloud);
  std::vector<char> supported(mesh.V.rows());
#pragma omp parallel for
  for (Eigen::Index i = 0; i < mesh.V.rows(); ++i) {
    pcl::PointNormal p;
    p.x = static_cast<float>(mesh.V(i, 0)), p.y = static_cast<float>(mesh.V(i, 1)), p.z = static_cast<float>(mesh.V(i, 2));
    std::vector<int> index(1);
    std::vector<float> d2(1);
    supported[i] = tree.nearestKSearch(p, 1, index, d2) == 1 && d2[0] <= distance * distance;
  }
  TriangleMesh out;
  out.V = mesh.V;
  std::vector<Eigen::Vector3i> faces;
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    if (supported[mesh.F(f, 0)] && supported[mesh.F(f, 1)] && supported[mesh.F(f, 2)]) faces.push_back(mesh.F.row(f).transpose());
  *trimmed = static_cast<int>(mesh.F.rows() - faces.size());
  out.F.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t i = 0; i < faces.size(); ++i) out.F.row(i) = faces[i].transpose();
  return LargestComponent(out);  // also drops the vertices no face uses
}

// Drops the points beyond the cut plane and closes the cut with a flat disc of
// points (normals along the plane's normal) filling the convex hull of the
// section, so Poisson makes the cap itself and the surface stays closed.
Cloud::Ptr CutPoints(const Cloud::Ptr& cloud, const CutPlane& cut, int* cap_points) {
  const Eigen::Vector3f n = cut.normal.cast<float>();
  const float offset = static_cast<float>(cut.offset);
  Cloud::Ptr kept(new Cloud);
  std::vector<cv::Point2f> section;
  const Eigen::Vector3f u = n.unitOrthogonal(), v = n.cross(u);
  double spacing = 0;
  for (const auto& p : *cloud) {
    const float d = n.dot(p.getVector3fMap()) - offset;
    if (d > 0) continue;
    kept->push_back(p);
    if (d > -1.0f) section.emplace_back(u.dot(p.getVector3fMap()), v.dot(p.getVector3fMap()));
  }
  *cap_points = 0;
  if (section.size() < 20) return kept;
  std::vector<cv::Point2f> hull;
  cv::convexHull(section, hull);
  // Cap spacing: the mean nearest spacing of the section points, roughly.
  const double area = cv::contourArea(hull);
  spacing = std::clamp(std::sqrt(area / std::max<size_t>(section.size(), 1)), 0.2, 1.0);
  const cv::Rect2f box = cv::boundingRect(hull);
  for (float a = box.x; a <= box.x + box.width; a += static_cast<float>(spacing)) {
    for (float b = box.y; b <= box.y + box.height; b += static_cast<float>(spacing)) {
      if (cv::pointPolygonTest(hull, cv::Point2f(a, b), true) < spacing) continue;
      pcl::PointNormal q;
      q.getVector3fMap() = offset * n + a * u + b * v;
      q.getNormalVector3fMap() = n;
      kept->push_back(q);
      ++*cap_points;
    }
  }
  return kept;
}

// Statistical outlier removal (a point whose mean distance to its k nearest
// neighbours is above mean + ratio * sd over the cloud goes), then radius
// outlier removal (fewer than n neighbours within r goes): PCL's filters'
// rules, with the neighbour searches spread over the cores.
Cloud::Ptr RemoveOutliers(const Cloud::Ptr& cloud, const SurfaceMeshingOptions& options, SurfaceMeshingReport* report) {
  const int n = static_cast<int>(cloud->size());
  pcl::KdTreeFLANN<pcl::PointNormal> tree;
  tree.setInputCloud(cloud);
  std::vector<double> mean_distance(n, 0);
  const int k = options.statistical_neighbours + 1;  // the point itself comes first
#pragma omp parallel
  {
    std::vector<int> index(k);
    std::vector<float> d2(k);
#pragma omp for schedule(static)
    for (int i = 0; i < n; ++i) {
      const int found = tree.nearestKSearch((*cloud)[i], k, index, d2);
      double sum = 0;
      for (int j = 1; j < found; ++j) sum += std::sqrt(d2[j]);
      mean_distance[i] = found > 1 ? sum / (found - 1) : 0;
    }
  }
  double mean = 0, sq = 0;
  for (double d : mean_distance) mean += d, sq += d * d;
  mean /= n;
  const double sd = std::sqrt(std::max(0.0, sq / n - mean * mean) * n / std::max(1, n - 1));
  const double limit = mean + options.statistical_std_ratio * sd;
  Cloud::Ptr statistical(new Cloud);
  for (int i = 0; i < n; ++i)
    if (mean_distance[i] <= limit) statistical->push_back((*cloud)[i]);
  report->after_statistical = static_cast<int>(statistical->size());

  const int m = static_cast<int>(statistical->size());
  if (m == 0) return statistical;
  tree.setInputCloud(statistical);
  std::vector<char> keep(m, 0);
  const float radius = static_cast<float>(options.radius_mm);
#pragma omp parallel
  {
    std::vector<int> index;
    std::vector<float> d2;
#pragma omp for schedule(static)
    for (int i = 0; i < m; ++i)  // the count includes the point itself
      keep[i] = tree.radiusSearch((*statistical)[i], radius, index, d2, options.radius_min_neighbours + 1) >
                options.radius_min_neighbours;
  }
  Cloud::Ptr clean(new Cloud);
  for (int i = 0; i < m; ++i)
    if (keep[i]) clean->push_back((*statistical)[i]);
  report->after_radius = static_cast<int>(clean->size());
  return clean;
}

}  // namespace

void SurfaceMeshingOptions::Check() const {
  if (statistical_neighbours < 2) throw InputError("meshing: statistical_neighbours must be >= 2");
  if (!(statistical_std_ratio > 0)) throw InputError("meshing: statistical_std_ratio must be > 0");
  if (!(radius_mm > 0) || radius_min_neighbours < 0) throw InputError("meshing: radius_mm > 0 and radius_min_neighbours >= 0");
  if (!(poisson_cell_mm > 0)) throw InputError(Concat("meshing: poisson_cell_mm must be > 0 (got ", poisson_cell_mm, ")"));
  if (max_poisson_depth < 5 || max_poisson_depth > 13)
    throw InputError(Concat("meshing: max_poisson_depth must be in 5..13 (got ", max_poisson_depth, ")"));
  if (!(trim_distance_mm > 0)) throw InputError("meshing: trim_distance_mm must be > 0");
  if (cut && std::abs(cut->normal.norm() - 1) > 1e-6) throw InputError("meshing: the cut plane's normal must be a unit vector");
}

nlohmann::json SurfaceMeshingReport::ToJson() const {
  nlohmann::json j = {{"points_in", points_in},
                      {"after_statistical_outlier_removal", after_statistical},
                      {"after_radius_outlier_removal", after_radius},
                      {"cap_points", cap_points},
                      {"poisson_depth", poisson_depth},
                      {"poisson_vertices", poisson_vertices},
                      {"trimmed_faces", trimmed_faces},
                      {"faces_in_dropped_components", components_dropped_faces},
                      {"holes_filled", holes_filled},
                      {"handle_loops_mm", handle_loops_mm},
                      {"spikes_removed", spikes},
                      {"vertices", vertices},
                      {"faces", faces},
                      {"watertight", watertight},
                      {"genus", genus},
                      {"warnings", warnings}};
  for (const auto& [stage, s] : seconds) j["seconds"][stage] = s;
  return j;
}

TriangleMesh MeshPointCloud(const PointCloud& points, const SurfaceMeshingOptions& options,
                            SurfaceMeshingReport* report_out) {
  options.Check();
  if (points.NumPoints() < 100) throw InputError(Concat("meshing: ", points.NumPoints(), " points; need at least 100"));
  if (!points.HasNormals()) throw InputError("meshing: the points have no normals (Poisson needs oriented points)");
  SurfaceMeshingReport report;
  auto t = Clock::now();
  const auto lap = [&](const char* stage) {
    const auto now = Clock::now();
    report.seconds.emplace_back(stage, std::chrono::duration<double>(now - t).count());
    t = now;
  };

  Cloud::Ptr cloud(new Cloud);
  cloud->resize(points.NumPoints());
  for (int i = 0; i < points.NumPoints(); ++i) {
    auto& p = (*cloud)[i];
    p.x = static_cast<float>(points.positions(i, 0)), p.y = static_cast<float>(points.positions(i, 1)),
    p.z = static_cast<float>(points.positions(i, 2));
    p.normal_x = static_cast<float>(points.normals(i, 0)), p.normal_y = static_cast<float>(points.normals(i, 1)),
    p.normal_z = static_cast<float>(points.normals(i, 2));
  }
  report.points_in = points.NumPoints();

  Cloud::Ptr clean = RemoveOutliers(cloud, options, &report);
  lap("outlier_removal");
  if (clean->size() < 100) throw InputError(Concat("meshing: only ", clean->size(), " points survive outlier removal"));

  if (options.cut) {
    clean = CutPoints(clean, *options.cut, &report.cap_points);
    lap("cut");
    if (clean->size() < 100) throw InputError("meshing: the cut plane leaves fewer than 100 points");
  }

  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(*clean, lo, hi);
  const double extent = (hi - lo).head<3>().maxCoeff() * 1.1;  // PCL's Poisson pads the box by 10 %
  report.poisson_depth = std::clamp(static_cast<int>(std::ceil(std::log2(extent / options.poisson_cell_mm))), 5,
                                    options.max_poisson_depth);
  pcl::Poisson<pcl::PointNormal> poisson;
  poisson.setDepth(report.poisson_depth);
  poisson.setThreads(std::max(1, omp_get_max_threads()));
  poisson.setInputCloud(clean);
  pcl::PolygonMesh poisson_mesh;
  poisson.reconstruct(poisson_mesh);
  TriangleMesh mesh = FromPcl(poisson_mesh);
  report.poisson_vertices = static_cast<int>(mesh.V.rows());
  lap("poisson");
  if (mesh.F.rows() == 0) throw InputError("meshing: Poisson reconstruction produced no surface");

  // Trimming removes surface the points do not support (Poisson closes every
  // gap); the holes it leaves are filled by faired patches. When that does not
  // close the surface (a hole CGAL cannot fill), the untrimmed surface is used.
  const Eigen::Index faces_before = mesh.F.rows();
  TriangleMesh trimmed = Trim(mesh, clean, options.trim_distance_mm, &report.trimmed_faces);
  report.components_dropped_faces = static_cast<int>(faces_before - report.trimmed_faces - trimmed.F.rows());
  lap("trim");
  report.holes_filled = FillHoles(trimmed);
  lap("fill_holes");
  if (IsWatertight(trimmed)) {
    mesh = std::move(trimmed);
  } else {
    report.warnings.push_back("trimming left holes that could not be filled: the untrimmed Poisson surface is used");
    mesh = LargestComponent(mesh);
    report.holes_filled += FillHoles(mesh);
  }
  const auto remove_handles = [&] {
    const HandleRemovalReport handles = RemoveHandles(mesh);
    report.handle_loops_mm.insert(report.handle_loops_mm.end(), handles.loop_lengths_mm.begin(),
                                  handles.loop_lengths_mm.end());
  };
  remove_handles();
  lap("remove_handles");
  report.spikes = RemoveSpikes(mesh, options.spike_factor);
  if (options.target_edge_length > 0) {
    RemeshOptions remesh;
    remesh.target_edge_length = options.target_edge_length;
    remesh.feature_angle_degrees = 170;  // a hand has no creases to keep; the wrist cap edge is smoothed too
    mesh = RemeshIsotropic(mesh, remesh);
    lap("remesh");
  }
  // Hole filling and remeshing can leave a closed sliver apart from the hand (measured:
  // genus -1, i.e. two closed pieces, on one capture); the hand is the largest piece.
  const Eigen::Index faces_now = mesh.F.rows();
  mesh = LargestComponent(mesh);
  report.components_dropped_faces += static_cast<int>(faces_now - mesh.F.rows());
  MeshTopologyReport topology = AnalyzeTopology(mesh);
  if (topology.genus > 0) {  // remeshing can rarely close a new handle
    remove_handles();
    topology = AnalyzeTopology(mesh);
  }
  if (!report.handle_loops_mm.empty()) {
    std::string loops;
    for (double length : report.handle_loops_mm) loops += Concat(loops.empty() ? "" : ", ", std::round(length * 10) / 10, " mm");
    report.warnings.push_back(Concat("cut ", report.handle_loops_mm.size(), " handle(s) to make the surface genus zero (loops of ",
                                     loops, "): skin touching skin, or reconstruction noise"));
  }
  report.vertices = topology.num_vertices;
  report.faces = topology.num_faces;
  report.watertight = topology.watertight;
  report.genus = topology.genus;
  if (!topology.watertight) report.warnings.push_back(Concat("the mesh is not watertight (", topology.num_boundary_loops, " open boundaries, ", topology.num_nonmanifold_edges, " non-manifold edges)"));
  else if (topology.genus != 0) report.warnings.push_back(Concat("the mesh has genus ", topology.genus, " (touching fingers fused?)"));
  if (report_out) *report_out = report;
  return mesh;
}

}  // namespace hs::reconstruct
