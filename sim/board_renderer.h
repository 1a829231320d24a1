#pragma once
// Renders a calibration board (ChArUco or chessboard) into simulated cameras,
// exactly through their lens model, and generates board poses for a rig.
//
//   BoardRenderer renderer(board);
//   cv::Mat img = renderer.Render(camera, world_from_board, /*frame_key=*/7);
//
// Per output pixel: S x S sub-pixel rays (camera.RayDirection, i.e. the
// inverse of the lens distortion, interpolated from a grid of exact
// undistortions every few pixels) meet the board plane; the board texture
// (DrawBoard, high resolution) is sampled there and the samples averaged (an
// area filter). Then shading (vignetting cos^4 and the incidence of a light
// beside the lens), a mild Gaussian blur and Gaussian sensor noise seeded
// by (seed, camera id, frame_key): the same call gives the same image.
// The board is one-sided: from behind it is a plain grey card.
#include <cstdint>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "capture/calibration/board.h"
#include "capture/sim_camera.h"
#include "core/camera_model.h"

namespace hs::sim {

struct BoardRenderOptions {
  int texture_px_per_mm = 20;   // board texture resolution (>= 2)
  int supersampling = 4;        // S: S x S samples per pixel (>= 1)
  int ray_grid_px = 4;          // exact undistortion every this many pixels, bilinear between (>= 1)
  double margin_mm = 7.5;       // white card around the printed pattern (>= 0)
  double white_dn = 215, black_dn = 20;  // printed white / black, grey levels at full light
  double back_dn = 90;          // the back of the card
  double background_dn = 35;    // what lies behind the board
  double vignetting = 1.0;      // 1: cos^4 falloff towards the image corners, 0: none
  double light_incidence = 0.4; // share of the light that follows cos(incidence) (0..1)
  double blur_sigma_px = 0.5;   // optics blur (0: none)
  double noise_sigma_dn = 1.5;  // sensor noise, grey levels (0: none)
  uint64_t seed = 1;
  void Check() const;
};

class BoardRenderer {
 public:
  explicit BoardRenderer(capture::BoardSpec board, BoardRenderOptions options = {});

  // CV_8UC1, camera.width x camera.height. `gain` scales the light (exposure, sensor gain).
  cv::Mat Render(const CalibratedCamera& camera, const Rigid3d& world_from_board, uint64_t frame_key = 0,
                 double gain = 1.0) const;

  const capture::BoardSpec& board() const { return board_; }
  const BoardRenderOptions& options() const { return options_; }

 private:
  capture::BoardSpec board_;
  BoardRenderOptions options_;
  cv::Mat texture_;  // CV_32F in [0, 1], board x in [0, width_mm) -> columns
};

// Board corners (BoardSpec::CornerPositions) a camera sees at a pose:
// printed face towards it, inside the image by `margin_px`. Corner ids ascending.
std::vector<int> VisibleCorners(const CalibratedCamera& camera, const capture::BoardSpec& board,
                                const Rigid3d& world_from_board, double margin_px = 10.0,
                                double max_view_angle_deg = 70.0);

struct BoardPoseOptions {
  int num_poses = 60;               // (>= 1)
  Eigen::Vector3d volume_center = Eigen::Vector3d::Zero();  // the working volume (mm): board centres lie
  double volume_radius_mm = 35.0;   // within this ball (>= 0)
  double max_tilt_deg = 35.0;       // face direction off the camera it is aimed at (0..89)
  double max_view_angle_deg = 65.0; // a camera counts when it sees the face at most this obliquely
  double min_corner_fraction = 0.6; // ... and at least this share of the corners inside its image
  int min_cameras_per_pose = 3;     // poses seen by fewer cameras are drawn again (>= 1)
  int max_attempts_per_pose = 40;
  uint64_t seed = 1;
  void Check() const;
};

struct BoardPoseSet {
  std::vector<Rigid3d> world_from_board;
  std::vector<std::vector<int>> cameras_of_pose;  // camera indices that see each pose
  std::vector<int> views_per_camera;              // per input camera
  int rejected_draws = 0;                         // draws seen by too few cameras
  int MinViewsPerCamera() const;
};

// Poses aimed in turn at every camera (so a one-sided board faces every
// direction the rig looks from), tilted, spread over the working volume.
// A pose that after max_attempts still reaches too few cameras is kept
// with the best draw.
BoardPoseSet GenerateBoardPoses(const std::vector<CalibratedCamera>& cameras, const capture::BoardSpec& board,
                                const BoardPoseOptions& options = {});

// A "real" rig made from a nominal one: each lens and mount off by a little
// (uniformly within the given ranges), seeded. For calibration tests that
// start from the nominal model.
struct CameraPerturbation {
  double focal_fraction = 0.02;   // fx scaled by 1 +- this
  double aspect_fraction = 0.002; // fy / fx = 1 +- this
  double principal_px = 8.0;      // cx, cy +- this
  std::vector<double> dist_centre = {-0.05, 0.02, 0.0, 0.0, 0.0};  // k1, k2, p1, p2, k3 around these
  std::vector<double> dist_range = {0.03, 0.02, 0.0005, 0.0005, 0.005};
  double centre_mm = 3.0;         // each centre coordinate +- this
  double rotation_deg = 0.5;      // rotated by up to this about a random axis
  uint64_t seed = 1;
};
std::vector<CalibratedCamera> PerturbCameras(const std::vector<CalibratedCamera>& nominal,
                                             const CameraPerturbation& perturbation = {});

// The simulated capture path for calibration: plug into SimBackend, set a
// pose, capture the rig, write the capture set; next pose.
class BoardFrameSource : public capture::FrameSource {
 public:
  BoardFrameSource(std::shared_ptr<const BoardRenderer> renderer, std::vector<CalibratedCamera> truth);
  void SetPose(const Rigid3d& world_from_board, uint64_t pose_key);
  // Mono8 or Mono16; brightness follows exposure (8 ms, 0 dB = gain 1) and gain.
  // Throws InputError for a camera without a truth model or a size mismatch.
  cv::Mat Render(const capture::FrameRequest& request) override;

 private:
  std::shared_ptr<const BoardRenderer> renderer_;
  std::vector<CalibratedCamera> truth_;
  std::mutex mutex_;
  Rigid3d world_from_board_;
  uint64_t pose_key_ = 0;
};

}  // namespace hs::sim
