#pragma once
// The digits of a hand found on the scan itself, before any template is fitted, so that
// the alignment and the articulated pose start from identified digits and the
// registration's self-check can tell whether every scan digit got its own template digit.
//
// Method (docs/REGISTRATION.md, "Digits on the scan"):
//   graph    the scan's vertices merged per connected 1.5 mm cell (a 500k-vertex scan costs
//            what a 30k one does); edges as the mesh's
//   wrist    the longest open boundary loop when it is a cut (the wrist), else the thickest
//            of the shape's extremities (persistent maxima of the geodesic distance from
//            one of them): 20 to 26 mm from its end a digit is a phalanx, a forearm or a
//            wrist cap is a forearm's breadth
//   digits   geodesic distance d from the wrist; the merge tree of its superlevel sets
//            {d > l}: every digit is a branch born at its tip and dying at its web, where it
//            joins a longer digit; branches that live longer than min_persistence are digits,
//            and a digit's region is its branch just above its web
//   thumb    the digit whose web is nearest the wrist (the thumb leaves the palm far
//            proximal of the finger webs), checked against its girth
//   order    index, middle, ring, little along the line through their webs, from the thumb's side
// Geodesic distances are shortest paths along the graph's edges (a few percent longer than
// true geodesics, the same on every digit).
#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace hs::reg {

struct ScanDigitOptions {
  double cell_mm = 1.5;                // vertices of one connected cell of this size are one graph node
  // A branch of the distance's merge tree is a digit when it lives this long (mm) between
  // its tip and its web: the larger of the two. Digits live 30 to 80 mm; scan noise, nails
  // and knuckles a few mm.
  double min_persistence_mm = 10.0;
  double min_persistence_fraction = 0.05;  // ... of the scan's bounding-box diagonal
  double min_wrist_loop_mm = 60.0;     // an open boundary loop at least this long is a wrist cut
  void Check() const;
};

struct ScanDigit {
  int tip_vertex = -1;                 // scan vertex at the digit's geodesic extremity
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();   // mm
  Eigen::Vector3d base = Eigen::Vector3d::Zero();  // centroid of the region's proximal band (its web level)
  double web_distance_mm = 0.0;        // geodesic distance of the web from the wrist
  double length_mm = 0.0;              // geodesic, web to tip (the branch's persistence)
  double radius_mm = 0.0;              // half-thickness 10 to 20 mm proximal of the tip
};

struct ScanDigits {
  bool found = false;                  // five digits and a wrist identified
  std::string reason;                  // why not, when not found
  std::array<ScanDigit, 5> digits;     // thumb, index, middle, ring, little (when found)
  std::vector<int> digit_of_vertex;    // #V(scan): 0..4 on a digit beyond its web, -1 elsewhere
  Eigen::Vector3d wrist = Eigen::Vector3d::Zero();  // the wrist cut's centroid, or the forearm's end
  bool wrist_is_cut = false;           // the scan ends in an open wrist loop
  std::vector<int> wrist_loop;         // that loop's scan vertices, in order (empty when not a cut)
  int num_branches = 0;                // persistent branches found (5 expected)
  // Web-distance gap between the thumb and the next digit nearest the wrist, mm, and
  // whether the thumb is also the thickest digit: how sure the thumb is.
  double thumb_margin_mm = 0.0;
  bool thumb_thickest = false;
  double seconds = 0.0;
  nlohmann::json ToJson() const;
};

// scan: one connected component (PrepareScan), mm, any orientation, either chirality.
ScanDigits FindScanDigits(const TriangleMesh& scan, const ScanDigitOptions& options = {});

}  // namespace hs::reg
