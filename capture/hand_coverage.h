#pragma once
// Hand coverage for the capture quality gate (QualityGateOptions::hand_coverage):
// the fraction of the region where the hand is expected in a camera's image (the
// rig's working volume projected with the calibration) that is foreground: bright
// enough against the dark rig interior and textured (the projected speckle).
//
//   options.hand_coverage = MakeHandCoverage(cameras);   // then CheckCaptureSet(set, options)
#include <Eigen/Geometry>
#include <functional>
#include <opencv2/core.hpp>
#include <vector>

#include "capture/capture_set.h"
#include "core/camera_model.h"

namespace hs::capture {

struct HandCoverageOptions {
  // Where a hand is expected, rig frame, mm (sim-50: the hand centred at the origin).
  Eigen::AlignedBox3d working_volume = Eigen::AlignedBox3d(Eigen::Vector3d(-60, -100, -45), Eigen::Vector3d(60, 100, 45));
  double min_level = 40;       // 8-bit grey level above the rig interior
  double min_local_sd = 3.0;   // grey-level standard deviation in a 7x7 window: textured
  void Check() const;          // InputError naming the field
};

// Fraction 0..1; 0 when the working volume is not in view. `image`: any frame format.
double HandCoverage(const CalibratedCamera& camera, const cv::Mat& image, const HandCoverageOptions& options = {});

// The gate's hook: finds the camera by id (InputError naming an uncalibrated one).
std::function<double(const CaptureSetCamera&, const cv::Mat&)> MakeHandCoverage(
    std::vector<CalibratedCamera> cameras, HandCoverageOptions options = {});

}  // namespace hs::capture
