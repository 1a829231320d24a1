#pragma once
// Closest points on a triangle mesh for the registration's iterations: a bounding volume
// hierarchy over the faces that is built once and refitted when the vertices move (the
// posed template changes a little every iteration; core's SurfaceQuery, a CGAL AABB tree,
// has to be rebuilt from scratch, serially), queried with a hint: a face near the answer
// (the face of the same point's closest point in the last iteration), whose distance
// bounds the search from the start, so that a small move costs a few node visits.
//
// The answers are SurfaceQuery's: the closest point, its face, the distance and the
// barycentric weights of F(face, 0..2); a point equally close to two faces (on their
// shared edge or vertex) may name the other one. Queries are const and thread-safe;
// Refit is not (no query may run during it).
#include <array>
#include <limits>
#include <vector>

#include "core/mesh.h"
#include "core/surface_distance.h"

namespace hs::reg {

class TriangleTree {
 public:
  using Hit = SurfaceQuery::Hit;

  TriangleTree() = default;
  // V: #V x 3, F: #F x 3. No faces: InputError (as SurfaceQuery); indices out of range or
  // non-finite coordinates: HS_CHECK failures. Degenerate faces are fine.
  TriangleTree(const Vertices& V, const Faces& F);
  explicit TriangleTree(const TriangleMesh& mesh) : TriangleTree(mesh.V, mesh.F) {}

  // New positions of the same vertices (#V x 3): the boxes are recomputed bottom-up in
  // O(#F); the hierarchy (which faces share a box) is kept, so queries get slower only as
  // the surface moves far from the shape it was built on.
  void Refit(const Vertices& V);

  // hint_face: -1, or a face (0..#F-1) close to the answer. max_distance: the search
  // looks no farther; when the surface is farther from p than that, the hit has face -1,
  // distance +infinity and point p (callers that reject matches beyond a threshold lose
  // nothing, and a point over a hole costs no more than one near the surface).
  Hit Closest(const Eigen::Vector3d& p, int hint_face = -1,
              double max_distance = std::numeric_limits<double>::infinity()) const;
  // Whether some point of the surface is closer to p than r (the same as
  // Closest(p).distance < r, but it stops at the first such face and never looks
  // beyond r).
  bool Within(const Eigen::Vector3d& p, double r) const;

  int NumFaces() const { return static_cast<int>(face_of_slot_.size()); }
  int NumVertices() const { return num_vertices_; }

 private:
  // Boxes in single precision, rounded outwards (they only ever bound the search): a node
  // is 32 bytes, half a cache line, which is most of the traversal's cost.
  struct Box {
    std::array<float, 3> lo, hi;
  };
  struct Node {
    Box box;
    int first = 0;  // leaf: first slot; inner node: index of the second child (the first is the next node)
    int count = 0;  // leaf: number of slots (> 0); inner node: 0
  };
  int Build(int begin, int end, std::vector<Eigen::Vector3d>& centroids);
  void FitLeaf(Node& node) const;
  // Squared distance from p to the triangle in slot s; *point and *bary (of the face's corners) set.
  double SlotDistance2(const Eigen::Vector3d& p, int slot, Eigen::Vector3d* point, Eigen::Vector3d* bary) const;

  std::vector<Node> nodes_;
  std::vector<int> face_of_slot_;            // slot (leaf order) -> face
  std::vector<int> slot_of_face_;            // face -> slot
  std::vector<std::array<int, 3>> corners_;  // per slot, the face's vertex indices
  std::vector<std::array<Eigen::Vector3d, 3>> triangles_;  // per slot, the corners' positions
  std::vector<Box> slot_boxes_;                            // per slot, its triangle's bounding box
  int num_vertices_ = 0;
};

// The indices of the rows of P (or of `rows`, a subset of them) in Morton (Z-curve) order:
// queries made in this order land in the same part of a tree one after the other, so its
// nodes stay in the cache. (The template's vertex order jumps 40 mm from one vertex to the
// next; in that order most node visits of a large scan's tree miss the cache.)
std::vector<int> SpatialOrder(const Vertices& P);
std::vector<int> SpatialOrder(const Vertices& P, const std::vector<int>& rows);
// The samples k = 0 .. count-1 (sample k: row k * stride of P) in spatial order.
std::vector<int> SpatialSampleOrder(const Vertices& P, int count, int stride);

}  // namespace hs::reg
