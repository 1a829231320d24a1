#include "sim/hand_body.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace hs::sim {

namespace {

constexpr double kDeg = M_PI / 180.0;

// Quadratic smooth minimum: equals min(a, b) when |a - b| >= k, and rounds the
// crease between two bodies within k mm of each other.
double SmoothMin(double a, double b, double k) {
  if (k <= 0) return std::min(a, b);
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

double Lerp(double a, double b, double t) { return a + (b - a) * t; }

Eigen::Matrix3d AxisRotation(const Eigen::Vector3d& axis, double degrees) {
  return Eigen::AngleAxisd(degrees * kDeg, axis.normalized()).toRotationMatrix();
}

// Local joint rotation of a digit frame (columns distal, palmar, lateral):
// abduction towards +lateral (radial), then flexion towards palmar.
Eigen::Matrix3d JointRotation(double flexion, double abduction) {
  const Eigen::Matrix3d abduct = AxisRotation(Eigen::Vector3d::UnitY(), -abduction);
  const Eigen::Matrix3d flex = AxisRotation(Eigen::Vector3d::UnitZ(), flexion);
  return abduct * flex;
}

Eigen::Matrix3d DigitAxes(const Eigen::Vector3d& distal, const Eigen::Vector3d& palmar_hint) {
  const Eigen::Vector3d x = distal.normalized();
  const Eigen::Vector3d y = (palmar_hint - palmar_hint.dot(x) * x).normalized();
  Eigen::Matrix3d axes;
  axes.col(0) = x;
  axes.col(1) = y;
  axes.col(2) = x.cross(y);
  return axes;
}

// Signed distance of (u, v) to a 2D rounded rectangle with half sizes (hu, hv)
// and corner radius r.
double RoundedRect(double u, double v, double hu, double hv, double r) {
  const double qu = std::abs(u) - (hu - r), qv = std::abs(v) - (hv - r);
  const double outside = std::hypot(std::max(qu, 0.0), std::max(qv, 0.0));
  return outside + std::min(std::max(qu, qv), 0.0) - r;
}

// Combines a cross-section distance and an axial distance (both signed) into
// the distance to the extruded solid with its end edges rounded by `round`.
double Extrude(double section, double axial, double round) {
  const double wx = section + round, wy = axial + round;
  return std::min(std::max(wx, wy), 0.0) + std::hypot(std::max(wx, 0.0), std::max(wy, 0.0)) - round;
}

}  // namespace

double HandBody::Capsule::Distance(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = std::clamp((p - a).dot(ab) / len2, 0.0, 1.0);
  Eigen::Vector3d off = p - (a + t * ab);
  // Elliptical cross-section: squeeze the palmar-dorsal direction.
  const double along_palmar = off.dot(palmar);
  off += (1.0 / depth_ratio - 1.0) * along_palmar * palmar;
  return off.norm() - Lerp(r0, r1, t);
}

double HandBody::Slab::Distance(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d q = hand_axes.transpose() * p;
  const double t = SmoothStep((q.y() - y0) / (y_taper - y0));
  const double hw = Lerp(half_width0, half_width1, t);
  const double ht = Lerp(half_thick0, half_thick1, t);
  const double section = RoundedRect(q.x() - Lerp(0.0, x_centre1, t), q.z(), hw, ht, 0.92 * ht);
  const double axial = std::max(y0 - q.y(), q.y() - y1);
  return Extrude(section, axial, 0.8 * ht);
}

double HandBody::Forearm::Distance(const Eigen::Vector3d& p) const {
  const double section = RoundedRect(p.x(), p.z(), half_width, half_thick, 0.9 * half_thick);
  const double axial = std::max(y_min - p.y(), p.y() - y_max);
  return Extrude(section, axial, 2.0);
}

HandBody::HandBody(const HandShape& shape, const HandPosture& posture, BodyOptions options)
    : shape_(shape), posture_(posture), options_(std::move(options)) {
  HS_CHECK(shape.hand_length > 50 && shape.palm_length > 30 && shape.hand_breadth > 30, "implausible hand shape");
  HS_CHECK(options_.forearm_stub >= 0, "forearm_stub ", options_.forearm_stub);
  wrist_ = AxisRotation(Eigen::Vector3d::UnitX(), posture_.wrist_flexion) *
           AxisRotation(Eigen::Vector3d::UnitZ(), -posture_.wrist_deviation);
  BuildSkeleton();
  BuildBodies();
  FindContacts();
}

void HandBody::BuildSkeleton() {
  const HandShape& s = shape_;
  const double P = s.palm_length, B = s.hand_breadth, T = s.hand_thickness;
  const Eigen::Matrix3d& wrist = wrist_;
  const Eigen::Vector3d palmar = wrist.col(2);

  SegmentFrame& palm = segments_[kSegPalm];
  palm.axes.col(0) = wrist.col(1);  // distal
  palm.axes.col(1) = wrist.col(2);  // palmar
  palm.axes.col(2) = wrist.col(0);  // radial
  palm.scale = Eigen::Vector3d(P, T, B);
  palm.length = P;
  SegmentFrame& forearm = segments_[kSegForearm];
  forearm.axes.col(0) = Eigen::Vector3d::UnitY();
  forearm.axes.col(1) = Eigen::Vector3d::UnitZ();
  forearm.axes.col(2) = Eigen::Vector3d::UnitX();
  forearm.scale = Eigen::Vector3d(P, 0.66 * s.wrist_breadth, s.wrist_breadth);

  // Fingers: MCP joints across the metacarpal heads, the middle finger's 16 % of
  // the palm length proximal to its palmar crease.
  const double mcp_y = 0.84 * P;
  const double inner = B - 0.5 * (s.digit_breadth[1] + s.digit_breadth[4]);
  const std::array<double, 5> mcp_x = {0, 0.5 * inner, 0.17 * inner, -0.16 * inner, -0.5 * inner};
  const std::array<double, 5> mcp_dy = {0, -0.03 * P, 0, -0.035 * P, -0.12 * P};
  const std::array<std::array<double, 3>, 5> proportions = {{{0.55, 0.45, 0},
                                                            {0.47, 0.29, 0.24},
                                                            {0.46, 0.30, 0.24},
                                                            {0.46, 0.30, 0.24},
                                                            {0.45, 0.29, 0.26}}};
  for (int d = 1; d <= 4; ++d) {
    const double r = 0.5 * s.digit_breadth[d];
    const double total = s.digit_length[d] + (P - mcp_y);
    Eigen::Vector3d origin = wrist * Eigen::Vector3d(mcp_x[d], mcp_y + mcp_dy[d], 0);
    const Eigen::Vector3d reference =
        wrist * Eigen::Vector3d(std::sin(kSpreadDegrees[d] * kDeg), std::cos(kSpreadDegrees[d] * kDeg), 0);
    Eigen::Matrix3d axes = DigitAxes(reference, palmar);
    const std::array<double, 3> flexion = {posture_.mcp_flexion[d], posture_.pip_flexion[d], posture_.dip_flexion[d]};
    const std::array<double, 3> radii = {1.06 * r, 0.98 * r, 0.88 * r};
    const std::array<double, 3> end_radii = {r, 0.88 * r, 0.78 * r};
    for (int k = 0; k < 3; ++k) {
      axes = axes * JointRotation(flexion[k], k == 0 ? posture_.mcp_abduction[d] : 0.0);
      SegmentFrame& seg = segments_[FingerSegment(d, k)];
      seg.origin = origin;
      seg.axes = axes;
      seg.length = proportions[d][k] * total;
      seg.radius0 = radii[k];
      seg.radius1 = end_radii[k];
      seg.scale = Eigen::Vector3d(seg.length, r, r);
      origin += seg.length * axes.col(0);
    }
  }

  // Thumb: carpometacarpal joint at the radial base of the palm.
  {
    const double r = 0.5 * s.digit_breadth[0];
    const Eigen::Vector3d cmc = wrist * Eigen::Vector3d(0.24 * B + s.thumb_base_offset, 0.2 * P, 0.2 * T);
    const double spread = kSpreadDegrees[0] + s.thumb_base_angle;
    const Eigen::Vector3d reference =
        wrist * Eigen::Vector3d(std::sin(spread * kDeg) * 0.85, std::cos(spread * kDeg) * 0.9, 0.3);
    const Eigen::Vector3d pad_hint = wrist * Eigen::Vector3d(-0.65, 0.0, 0.75);
    Eigen::Matrix3d axes = DigitAxes(reference, pad_hint);
    const double meta = 0.42 * P;
    const double total = s.digit_length[0] + 12.0;
    const std::array<double, 3> lengths = {meta, 0.55 * total, 0.45 * total};
    const std::array<double, 3> flexion = {posture_.thumb_cmc_flexion, posture_.mcp_flexion[0], posture_.pip_flexion[0]};
    const std::array<double, 3> abduction = {posture_.thumb_cmc_abduction, 0, 0};
    const std::array<double, 3> radii = {1.25 * r, 1.05 * r, 0.95 * r};
    const std::array<double, 3> end_radii = {1.1 * r, 0.95 * r, 0.8 * r};
    Eigen::Vector3d origin = cmc;
    for (int k = 0; k < 3; ++k) {
      axes = axes * JointRotation(flexion[k], abduction[k]);
      SegmentFrame& seg = segments_[kSegThumbMetacarpal + k];
      seg.origin = origin;
      seg.axes = axes;
      seg.length = lengths[k];
      seg.radius0 = radii[k];
      seg.radius1 = end_radii[k];
      seg.scale = Eigen::Vector3d(seg.length, r, r);
      origin += seg.length * axes.col(0);
    }
  }
  // Palm centre: halfway between the wrist and the MCP line, mid-thickness.
  const double mean_mcp_x = 0.25 * (mcp_x[1] + mcp_x[2] + mcp_x[3] + mcp_x[4]);
  palm_centre_ = wrist * Eigen::Vector3d(0.5 * mean_mcp_x, 0.45 * mcp_y, 0);
  palm.origin = Eigen::Vector3d::Zero();
}

void HandBody::BuildBodies() {
  const HandShape& s = shape_;
  const double P = s.palm_length, B = s.hand_breadth, T = s.hand_thickness, W = s.wrist_breadth;
  const Eigen::Matrix3d& wrist = wrist_;
  const Eigen::Vector3d palmar = wrist.col(2);
  const Eigen::Vector3d little_mcp_h = wrist.transpose() * segments_[FingerSegment(4, 0)].origin;
  const Eigen::Vector3d index_mcp_h = wrist.transpose() * segments_[FingerSegment(1, 0)].origin;

  slab_.hand_axes = wrist;
  slab_.y0 = -8;
  slab_.y1 = little_mcp_h.y() + 2;
  slab_.y_taper = 0.7 * P;
  slab_.half_width0 = 0.47 * W;
  slab_.half_width1 = 0.5 * (index_mcp_h.x() - little_mcp_h.x()) + 0.3 * s.digit_breadth[4];
  slab_.x_centre1 = 0.5 * (index_mcp_h.x() + little_mcp_h.x());
  slab_.half_thick0 = 0.31 * W;
  slab_.half_thick1 = 0.5 * T;

  // Slightly inside the palm slab where they overlap, so their union does not bulge.
  forearm_.half_width = 0.45 * W;
  forearm_.half_thick = 0.29 * W;
  forearm_.y_min = -std::max(options_.forearm_stub, 1.0) - 5.0;
  forearm_.y_max = 8.0;

  for (int d = 1; d <= 4; ++d) {
    const SegmentFrame& prox = segments_[FingerSegment(d, 0)];
    const Eigen::Vector3d mcp_h = wrist.transpose() * prox.origin;
    Capsule& c = metacarpals_[d - 1];
    c.a = wrist * Eigen::Vector3d(0.45 * mcp_h.x(), 0.3 * P, -0.05 * T);
    c.b = prox.origin - 0.12 * T * palmar;
    c.r0 = 0.34 * T;
    c.r1 = 1.02 * prox.radius0;
    c.depth_ratio = 0.9;
    c.palmar = (palmar - palmar.dot((c.b - c.a).normalized()) * (c.b - c.a).normalized()).normalized();
  }
  const SegmentFrame& thumb_meta = segments_[kSegThumbMetacarpal];
  thenar_.a = thumb_meta.origin + wrist * Eigen::Vector3d(-0.12 * B, -0.05 * P, 0.05 * T);
  thenar_.b = thumb_meta.origin + 0.7 * thumb_meta.length * thumb_meta.axes.col(0) + 0.25 * T * thumb_meta.axes.col(1);
  thenar_.r0 = 0.36 * T;
  thenar_.r1 = 0.33 * T;
  thenar_.depth_ratio = 0.85;
  thenar_.palmar = (palmar - palmar.dot((thenar_.b - thenar_.a).normalized()) * (thenar_.b - thenar_.a).normalized()).normalized();
  hypothenar_.a = wrist * Eigen::Vector3d(little_mcp_h.x() * 0.75, 0.15 * P, 0.12 * T);
  hypothenar_.b = wrist * Eigen::Vector3d(little_mcp_h.x() * 0.85, 0.7 * little_mcp_h.y(), 0.12 * T);
  hypothenar_.r0 = 0.32 * T;
  hypothenar_.r1 = 0.3 * T;
  hypothenar_.depth_ratio = 0.9;
  hypothenar_.palmar = palmar;

  auto digit_capsule = [](const SegmentFrame& seg, double depth_ratio, bool distal) {
    Capsule c;
    c.a = seg.origin;
    // A distal phalanx ends at the apex of its rounded tip.
    c.b = seg.origin + (seg.length - (distal ? seg.radius1 : 0.0)) * seg.axes.col(0);
    c.r0 = seg.radius0;
    c.r1 = seg.radius1;
    c.depth_ratio = depth_ratio;
    c.palmar = seg.axes.col(1);
    return c;
  };
  for (int k = 0; k < 3; ++k) {
    thumb_[k] = digit_capsule(segments_[kSegThumbMetacarpal + k], k == 0 ? 0.9 : 0.82, k == 2);
    for (int d = 1; d <= 4; ++d) fingers_[d - 1][k] = digit_capsule(segments_[FingerSegment(d, k)], 0.86, k == 2);
  }
  for (const Web& web : options_.webs) {
    HS_CHECK(web.digit_a >= 1 && web.digit_a <= 4 && web.digit_b >= 1 && web.digit_b <= 4, "web digits");
    auto point_on = [&](int d) {
      const SegmentFrame& p0 = segments_[FingerSegment(d, 0)];
      const SegmentFrame& p1 = segments_[FingerSegment(d, 1)];
      const double along = web.position * (p0.length + p1.length);
      return along <= p0.length ? Eigen::Vector3d(p0.origin + along * p0.axes.col(0))
                                : Eigen::Vector3d(p1.origin + (along - p0.length) * p1.axes.col(0));
    };
    Capsule c;
    c.a = point_on(web.digit_a);
    c.b = point_on(web.digit_b);
    c.r0 = c.r1 = web.radius;
    c.depth_ratio = 1.0;
    const Eigen::Vector3d dir = (c.b - c.a).normalized();
    c.palmar = (palmar - palmar.dot(dir) * dir).normalized();
    webs_.push_back(c);
  }
}

double HandBody::PalmField(const Eigen::Vector3d& p) const {
  double palm = SmoothMin(slab_.Distance(p), hypothenar_.Distance(p), 6.0);
  for (const Capsule& c : metacarpals_) palm = SmoothMin(palm, c.Distance(p), 6.0);
  return SmoothMin(palm, forearm_.Distance(p), 4.0);
}

double HandBody::Field(const Eigen::Vector3d& p) const {
  double palm = PalmField(p);
  std::array<double, kNumDigitBodies> d;
  for (int i = 0; i < kNumDigitBodies; ++i) d[i] = DigitBody(i).Distance(p);
  // The digits: 0 the thumb with its thenar, 1..4 the fingers.
  std::array<double, 5> digit;
  digit[0] = SmoothMin(SmoothMin(SmoothMin(d[0], d[1], 4.0), d[2], 2.0), d[3], 1.5);
  for (int f = 1; f <= 4; ++f) {
    const double* phalanges = &d[4 + 3 * (f - 1)];
    digit[f] = SmoothMin(SmoothMin(phalanges[0], phalanges[1], 1.5), phalanges[2], 1.2);
  }
  std::array<double, 5> blend = {1, 1, 1, 1, 1};  // scales each digit's blend radius with the rest of the hand
  if (!contacts_.empty()) {
    const std::array<double, 5> free = digit;
    const double free_palm = palm;
    for (const Contact& c : contacts_) {
      // Whole digits are pressed (one contact surface per pair, so no voids where
      // several bodies meet): each ends where the other is deeper, overlapping by kContactOverlap.
      const int a = DigitOfBody(c.a), b = c.b == kPalmBody ? -1 : DigitOfBody(c.b);
      const double x = free[a], y = b < 0 ? free_palm : free[b];
      digit[a] = std::max(digit[a], 0.5 * (x - y) - kContactOverlap);
      double& other = b < 0 ? palm : digit[b];
      other = std::max(other, 0.5 * (y - x) - kContactOverlap);
      // The fillet fades out near the contact of the two bodies.
      const double sum = c.distal_halves ? c.half_a.Distance(p) + c.half_b.Distance(p)
                                         : d[c.a] + (b < 0 ? free_palm : d[c.b]);
      const int later = std::max(a, b);
      blend[later] = std::min(blend[later], SmoothStep(sum / kContactRange));
    }
  }
  double hand = SmoothMin(palm, digit[0], 6.0 * blend[0]);
  for (int f = 1; f <= 4; ++f) hand = SmoothMin(hand, digit[f], 2.5 * blend[f]);
  for (const Capsule& web : webs_) hand = SmoothMin(hand, web.Distance(p), 2.0);
  // The cut through the forearm (the wrist plane for the template topology).
  return std::max(hand, -(p.y() + options_.forearm_stub));
}

Eigen::Vector3d HandBody::Gradient(const Eigen::Vector3d& p, double h) const {
  Eigen::Vector3d g;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e(k) = h;
    g(k) = (Field(p + e) - Field(p - e)) / (2 * h);
  }
  return g;
}

Eigen::Vector3d HandBody::Project(const Eigen::Vector3d& start, int iterations) const {
  Eigen::Vector3d p = start;
  double f = Field(p);
  for (int i = 0; i < iterations && std::abs(f) > 1e-5; ++i) {
    // Forward differences: four field evaluations per Newton step.
    constexpr double h = 1e-4;
    const Eigen::Vector3d g((Field(p + Eigen::Vector3d(h, 0, 0)) - f) / h, (Field(p + Eigen::Vector3d(0, h, 0)) - f) / h,
                            (Field(p + Eigen::Vector3d(0, 0, h)) - f) / h);
    const double g2 = g.squaredNorm();
    if (g2 < 1e-12) break;
    Eigen::Vector3d step = f * g / g2;
    if (step.norm() > 3.0) step *= 3.0 / step.norm();  // stay in the basin of the nearest sheet
    p -= step;
    f = Field(p);
  }
  return p;
}

Eigen::Matrix<double, 21, 3> HandBody::AnatomicalJoints() const {
  using namespace hs::model;
  Eigen::Matrix<double, 21, 3> J;
  J.row(kWrist) = Eigen::RowVector3d::Zero();
  J.row(kPalmCentre) = palm_centre_.transpose();
  J.row(kThumbMcp) = segments_[kSegThumbProximal].origin.transpose();
  J.row(kThumbIp) = segments_[kSegThumbDistal].origin.transpose();
  for (int d = 1; d <= 4; ++d)
    for (int k = 0; k < 3; ++k) J.row(kIndexMcp + 3 * (d - 1) + k) = segments_[FingerSegment(d, k)].origin.transpose();
  auto tip = [](const SegmentFrame& seg) { return (seg.origin + seg.length * seg.axes.col(0)).transpose(); };
  J.row(kNumJoints + 0) = tip(segments_[kSegThumbDistal]);
  for (int d = 1; d <= 4; ++d) J.row(kNumJoints + d) = tip(segments_[FingerSegment(d, 2)]);
  return J;
}

namespace {

// Closest distance between segments [p0, p1] and [q0, q1].
double SegmentDistance(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                       const Eigen::Vector3d& q1) {
  const Eigen::Vector3d d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  const double c = d1.dot(r), b = d1.dot(d2), denom = a * e - b * b;
  double s = denom > 1e-12 ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
  double t = (b * s + f) / e;
  if (t < 0) {
    t = 0;
    s = std::clamp(-c / a, 0.0, 1.0);
  } else if (t > 1) {
    t = 1;
    s = std::clamp((b - c) / a, 0.0, 1.0);
  }
  return ((p0 + s * d1) - (q0 + t * d2)).norm();
}

}  // namespace

double HandBody::DigitContactDepth() const {
  double depth = -1e9;
  auto press = [&](const Capsule& x, const Capsule& y) {
    depth = std::max(depth, std::max(x.r0, x.r1) + std::max(y.r0, y.r1) - SegmentDistance(x.a, x.b, y.a, y.b));
  };
  for (int k = 1; k < 3; ++k)
    for (const auto& finger : fingers_)
      for (const Capsule& c : finger) press(thumb_[k], c);
  for (int d = 0; d + 1 < 4; ++d)
    for (int k = 1; k < 3; ++k) press(fingers_[d][k], fingers_[d + 1][k]);
  // Fingertips curled into the palm.
  for (const auto& finger : fingers_) depth = std::max(depth, -(slab_.Distance(finger[2].b) - finger[2].r1));
  depth = std::max(depth, -(slab_.Distance(thumb_[2].b) - thumb_[2].r1));
  return depth;
}

void HandBody::FindContacts() {
  if (DigitContactDepth() < -0.5) return;  // contact-free: the plain union
  auto radius = [](const Capsule& c) { return std::max(c.r0, c.r1); };
  auto gap = [&](const Capsule& x, const Capsule& y) {
    return SegmentDistance(x.a, x.b, y.a, y.b) - radius(x) - radius(y);
  };
  auto distal_half = [](const Capsule& c) {
    Capsule h = c;
    h.a = 0.5 * (c.a + c.b);
    h.r0 = 0.5 * (c.r0 + c.r1);
    return h;
  };
  auto add = [&](int a, int b) {
    const Capsule &x = DigitBody(a), &y = DigitBody(b);
    Contact c;
    c.a = a;
    c.b = b;
    if (a >= 4 && b >= 4 && (a - 4) % 3 == 0 && (b - 4) % 3 == 0) {
      c.distal_halves = true;
      c.half_a = distal_half(x);
      c.half_b = distal_half(y);
      if (gap(c.half_a, c.half_b) < kContactRange) contacts_.push_back(c);
    } else if (gap(x, y) < kContactRange) {
      contacts_.push_back(c);
    }
  };
  for (int f = 4; f < kNumDigitBodies; ++f) {
    const int finger = DigitOfBody(f), phalanx = (f - 4) % 3;
    // The thumb's phalanges against any finger body, its thenar and metacarpal
    // against curled middle and distal phalanges.
    for (int t = 0; t < 4; ++t)
      if (t >= 2 || phalanx >= 1) add(t, f);
    // Neighbouring fingers, any phalanx pair.
    if (finger < 4)
      for (int k = 0; k < 3; ++k) add(f, 4 + 3 * finger + k);
  }
  // Middle and distal phalanges (and the thumb's distal one) curled onto the palm.
  for (int i = 3; i < kNumDigitBodies; ++i) {
    if (i >= 4 && (i - 4) % 3 == 0) continue;
    const Capsule& x = DigitBody(i);
    double nearest = 1e9;
    for (int s = 0; s <= 8; ++s) {
      const double t = s / 8.0;
      nearest = std::min(nearest, PalmField(x.a + t * (x.b - x.a)) - Lerp(x.r0, x.r1, t));
    }
    if (nearest < kContactRange) {
      Contact c;
      c.a = i;
      c.b = kPalmBody;
      contacts_.push_back(c);
    }
  }
}

double HandBody::ContactPress() const {
  double press = 0;
  for (const Contact& c : contacts_) {
    const Capsule& x = DigitBody(c.a);
    for (int s = 0; s <= 16; ++s) {
      const double t = s / 16.0;
      const Eigen::Vector3d q = x.a + t * (x.b - x.a);
      const double y = c.b == kPalmBody ? PalmField(q) : DigitBody(c.b).Distance(q);
      // Only the outer part of a base overlap counts for neighbouring proximal phalanges.
      if (!c.distal_halves || t >= 0.5) press = std::max(press, Lerp(x.r0, x.r1, t) - y);
    }
  }
  return press;
}

HandPosture ClosePinch(const HandShape& shape, HandPosture posture) {
  // Unknowns (degrees): thumb CMC flexion and abduction, thumb MCP, index MCP and PIP flexion.
  using Vector5d = Eigen::Matrix<double, 5, 1>;
  auto apply = [](HandPosture p, const Vector5d& u) {
    p.thumb_cmc_flexion = u(0);
    p.thumb_cmc_abduction = u(1);
    p.mcp_flexion[0] = u(2);
    p.mcp_flexion[1] = u(3);
    p.pip_flexion[1] = u(4);
    return p;
  };
  auto residual = [&](const Vector5d& u) {
    const HandBody body(shape, apply(posture, u));
    const SegmentFrame& thumb = body.segment(kSegThumbDistal);
    const SegmentFrame& index = body.segment(FingerSegment(1, 2));
    // The centres of the two tips' end spheres, and the index pad's normal.
    const Eigen::Vector3d t = thumb.origin + (thumb.length - thumb.radius1) * thumb.axes.col(0);
    const Eigen::Vector3d i = index.origin + (index.length - index.radius1) * index.axes.col(0);
    // Pads 0.5 mm pressed together, pad to pad (the depth ratios are the digit capsules').
    const double reach = 0.82 * thumb.radius1 + 0.86 * index.radius1 - 0.5;
    return Eigen::Vector3d(t - (i + reach * index.axes.col(1)));
  };
  Vector5d u;
  u << posture.thumb_cmc_flexion, posture.thumb_cmc_abduction, posture.mcp_flexion[0], posture.mcp_flexion[1],
      posture.pip_flexion[1];
  for (int iteration = 0; iteration < 30; ++iteration) {
    const Eigen::Vector3d r = residual(u);
    if (r.norm() < 1e-3) break;
    Eigen::Matrix<double, 3, 5> J;
    for (int k = 0; k < 5; ++k) {
      Vector5d e = Vector5d::Zero();
      e(k) = 1e-3;
      J.col(k) = (residual(u + e) - r) / 1e-3;
    }
    // Damped least-norm Gauss-Newton step, at most 10 degrees per joint.
    Vector5d step = J.transpose() * (J * J.transpose() + 1e-2 * Eigen::Matrix3d::Identity()).ldlt().solve(r);
    if (step.cwiseAbs().maxCoeff() > 10) step *= 10 / step.cwiseAbs().maxCoeff();
    u -= step;
  }
  return apply(posture, u);
}

Eigen::AlignedBox3d HandBody::Bounds() const {
  Eigen::AlignedBox3d box;
  const auto J = AnatomicalJoints();
  for (int i = 0; i < J.rows(); ++i) box.extend(J.row(i).transpose());
  for (const SegmentFrame& seg : segments_) box.extend(seg.origin);
  box.extend(Eigen::Vector3d(0, -options_.forearm_stub, 0));
  box.extend(thenar_.a);
  box.extend(thenar_.b);
  const double margin = std::max(shape_.hand_thickness, 0.6 * shape_.wrist_breadth) + 6.0;
  box.min() -= Eigen::Vector3d::Constant(margin);
  box.max() += Eigen::Vector3d::Constant(margin);
  return box;
}

}  // namespace hs::sim
