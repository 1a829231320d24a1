#pragma once
// The implicit (signed-distance-like) synthetic hand, built from a kinematic
// skeleton: tapered elliptical capsules for the phalanges, a tapered slab with
// metacarpal, thenar and hypothenar bodies for the palm, and a forearm stub,
// joined by smooth unions. Posing moves the primitives rigidly and the surface
// is re-extracted, so the skin bulges and creases around joints as the union
// of bodies does, not as linear blend skinning would.
//
// Frames: the hand frame has its origin at the wrist joint, x radial (towards the
// thumb), y distal, z palmar. World = world_from_hand * hand frame.
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <vector>

#include "core/transform.h"
#include "model/hand_topology.h"
#include "sim/hand_posture.h"
#include "sim/hand_shape.h"

namespace hs::sim {

// 0 below t = 0, 1 above t = 1, C1-smooth in between: the blend of the body's tapers.
inline double SmoothStep(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// The rigid bodies of the simulator's skeleton.
enum Segment : int {
  kSegPalm = 0,
  kSegForearm,
  kSegThumbMetacarpal, kSegThumbProximal, kSegThumbDistal,
  kSegFirstFinger,  // finger d (1..4), phalanx k (0..2): kSegFirstFinger + 3 * (d - 1) + k
  kNumSegments = kSegFirstFinger + 12,
};
constexpr int FingerSegment(int digit, int phalanx) { return kSegFirstFinger + 3 * (digit - 1) + phalanx; }

struct SegmentFrame {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();      // proximal joint
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();    // columns: distal, palmar, lateral (radial for fingers)
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();       // characteristic size along each axis, mm
  double length = 0;   // joint to joint (distal phalanges: joint to the surface apex)
  double radius0 = 0;  // width / 2 at the proximal end
  double radius1 = 0;  // width / 2 at the distal end
};

struct Web {  // extra tissue bridging two neighbouring fingers (a scanner artefact)
  int digit_a = 1, digit_b = 2;
  double position = 0.5;  // along the proximal+middle phalanges, 0..1
  double radius = 4;      // mm
};

struct BodyOptions {
  // Where the forearm is cut: the wrist plane for the template topology (0), or a
  // forearm stub of this many mm for scan-like meshes.
  double forearm_stub = 0;
  std::vector<Web> webs;
};

class HandBody {
 public:
  HandBody(const HandShape& shape, const HandPosture& posture, BodyOptions options = {});

  // Negative inside, approximately the signed distance in mm near the surface.
  // p in the hand frame.
  double Field(const Eigen::Vector3d& p) const;
  Eigen::Vector3d Gradient(const Eigen::Vector3d& p, double h = 1e-3) const;
  // Moves p onto the zero level set along the gradient (Newton steps).
  Eigen::Vector3d Project(const Eigen::Vector3d& p, int iterations = 12) const;

  const SegmentFrame& segment(int s) const { return segments_[s]; }
  // The simulator's anatomical joint centres (the model's 16 joints) and the 5
  // fingertip apices, hand frame, (#16 + #5) x 3.
  Eigen::Matrix<double, 21, 3> AnatomicalJoints() const;
  Eigen::AlignedBox3d Bounds() const;  // a box containing the whole surface
  // How deep digits press into each other (mm; negative: the smallest gap),
  // conservatively (capsules at their largest radius). Samplers of the presets
  // without contact (AllowsContact) reject postures where it is -0.5 or more.
  double DigitContactDepth() const;
  // Contacts: where DigitContactDepth() >= -0.5, every pair of digit bodies (or a
  // digit and the palm) closer than kContactRange is pressed together: each body
  // is cut where the other is deeper, so the two meet on a shared contact surface
  // (overlapping by kContactOverlap, so the solid stays closed), and their union
  // loses its fillet near the contact (the blend radius falls to 0 as the two
  // distances' sum does), so a crease stays between touching digits instead of a
  // web. Without contact the field is exactly the plain union.
  static constexpr double kContactRange = 3.0, kContactOverlap = 0.05;  // mm
  int NumContacts() const { return static_cast<int>(contacts_.size()); }
  // The deepest press among the contacts (mm; how far a body's axis-point sphere
  // reaches into its partner), 0 without contact.
  double ContactPress() const;
  const HandShape& shape() const { return shape_; }
  const HandPosture& posture() const { return posture_; }

  // Lateral positions of the MCP joints and the reference spread angles.
  static constexpr std::array<double, 5> kSpreadDegrees = {38, 9, 1, -7, -16};

 private:
  struct Capsule {
    Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();
    double r0 = 0, r1 = 0;
    double depth_ratio = 1;  // palmar-dorsal thickness / width
    Eigen::Vector3d palmar = Eigen::Vector3d::UnitZ();  // unit, orthogonal to b - a
    double Distance(const Eigen::Vector3d& p) const;
  };
  struct Slab {  // the palm: a tapered stadium extruded along the hand's y axis
    Eigen::Matrix3d hand_axes;  // wrist-rotated hand axes
    double y0, y1;
    double half_width0, half_width1, half_thick0, half_thick1, x_centre1, y_taper;
    double Distance(const Eigen::Vector3d& p) const;
  };
  struct Forearm {
    double half_width, half_thick, y_min, y_max;
    double Distance(const Eigen::Vector3d& p) const;
  };

  // Digit bodies by index: 0 thenar, 1..3 thumb phalanges, then the fingers'
  // phalanges (4 + 3 * (finger - 1) + k); kPalmBody stands for the whole palm.
  static constexpr int kNumDigitBodies = 16, kPalmBody = 16;
  static constexpr int DigitOfBody(int i) { return i < 4 ? 0 : 1 + (i - 4) / 3; }
  struct Contact {
    int a = 0, b = 0;  // digit bodies, or b = kPalmBody
    // Neighbouring proximal phalanges overlap at their base in any posture: their
    // blend is kept there, the crease judged on their distal halves.
    bool distal_halves = false;
    Capsule half_a, half_b;
  };

  void BuildSkeleton();
  void BuildBodies();
  void FindContacts();
  const Capsule& DigitBody(int i) const { return i == 0 ? thenar_ : i < 4 ? thumb_[i - 1] : fingers_[(i - 4) / 3][(i - 4) % 3]; }
  double PalmField(const Eigen::Vector3d& p) const;

  HandShape shape_;
  HandPosture posture_;
  BodyOptions options_;
  Eigen::Matrix3d wrist_;  // hand axes after wrist flexion and deviation (forearm frame)
  std::array<SegmentFrame, kNumSegments> segments_;
  Eigen::Vector3d palm_centre_;
  Slab slab_;
  Forearm forearm_;
  std::array<Capsule, 4> metacarpals_;
  Capsule thenar_, hypothenar_;
  std::array<Capsule, 3> thumb_;
  std::array<std::array<Capsule, 3>, 4> fingers_;
  std::vector<Capsule> webs_;
  std::vector<Contact> contacts_;
};

// The posture with the thumb's CMC and MCP joints moved (least squares) so that
// the thumb's pad presses on the index finger's pad; the other joints as given.
HandPosture ClosePinch(const HandShape& shape, HandPosture posture);

}  // namespace hs::sim
