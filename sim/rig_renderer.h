#pragma once
// The renderer of the simulated rig: images a synthetic hand in every camera of
// a rig, as the sim camera backend's FrameSource, so the real capture path
// (Rig::Capture -> WriteCaptureSet) runs on synthetic hands with known geometry.
//
//   RigScene scene = MakeRigScene(subject, RigSceneOptions{});
//   auto renderer = std::make_shared<RigRenderer>(NominalCameras(rig_config), scene, RigRenderOptions{});
//   SimBackend backend({}, renderer);            // every sim camera now images the hand
//
// What is modelled (docs/SIM_RIG.md has the details and the figures):
//  - geometry: every output sample is the exact ray of the distorted camera
//    (OpenCV model of core/camera_model.h) intersected exactly with the mesh; a
//    z-buffer of triangle ids in an undistorted pinhole only proposes candidates;
//  - texture: speckle from fixed projectors (stays on the projectors' rays,
//    shadowed by a depth map per projector) times a skin albedo that is smooth
//    3D noise attached to the hand; Lambertian shading, dark low-texture background;
//  - optics and sensor: thin-lens depth of field (layered Gaussian blur by the
//    circle of confusion), lens blur, exposure and gain of a linear sensor,
//    shot + read noise (deterministic per camera and sequence), clipping;
//  - motion: an optional tremor (smooth random rigid motion of the hand in time)
//    evaluated at each camera's exposure, optional motion blur.
//
// Frames: world = rig frame, millimetres. "Rest" is the hand's pose without
// tremor; the tremor moves it by world_from_rest(t).
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "capture/sim_camera.h"
#include "core/camera_model.h"
#include "core/mesh.h"
#include "core/transform.h"
#include "sim/hand_body.h"

namespace hs::sim {

struct Subject;

// Physiological tremor as a sum of sinusoids with random frequencies and phases
// per axis (deterministic in `seed`).
struct TremorOptions {
  double amplitude_mm = 0.0;         // RMS displacement of the hand centre over time; 0: a steady hand
  double rotation_radius_mm = 100.0; // RMS rotation angle = amplitude / this (a point this far from the
                                     // centre moves about as much again by rotation); 0: translation only
  double min_frequency_hz = 4.0;     // frequency band of the sinusoids (physiological tremor: 4-12 Hz)
  double max_frequency_hz = 12.0;
  int components = 3;                // sinusoids per axis, >= 1
  std::uint64_t seed = 1;
  void Check() const;  // InputError naming the field
  nlohmann::json ToJson() const;
};

class Tremor {
 public:
  Tremor() = default;  // a steady hand
  Tremor(const TremorOptions& options, const Eigen::Vector3d& pivot);
  // The hand's motion at time t (seconds): p_world = WorldFromRest(t) * p_rest.
  Rigid3d WorldFromRest(double t_seconds) const;
  bool Steady() const { return terms_.empty(); }
  const TremorOptions& options() const { return options_; }

 private:
  struct Term {
    int axis;        // 0..2 translation x, y, z; 3..5 rotation about x, y, z
    double amplitude, omega, phase;
  };
  TremorOptions options_;
  Eigen::Vector3d pivot_ = Eigen::Vector3d::Zero();
  std::vector<Term> terms_;
};

// A padded forearm support, as real rigs have one: a rounded block, matte, with
// its own albedo, fixed in the rig frame (the tremor does not move it), its top
// touching the underside of the forearm a little proximal of the wrist. The
// block is aligned with the rig axes: length along y (the arm), width along x,
// height along z; it lies on the rig's +z side of the forearm ("down" is +z, the
// palmar side of a hand placed palm down). Its height and position follow the
// subject's forearm (the rest is adjusted to the arm), so the rig knows its
// shape and orientation but not where this subject's arm put it.
struct HandRestOptions {
  bool enabled = true;
  double distal_gap_mm = 10;     // from the wrist plane to the rest's distal face, along the forearm
  double length_mm = 50;         // along the arm (y)
  double width_mm = 110;         // across (x): wider than a forearm, so its top is seen beside the arm
  double height_mm = 40;         // z
  double corner_radius_mm = 5;   // rounded edges and corners
  double compression_mm = 1.0;   // the padding gives: the forearm's lowest point sinks this far into the top
  double grid_spacing_mm = 0.7;  // isosurface grid of the rest's mesh (0.2 .. 2)
  double albedo = 0.4;           // matte grey fabric (skin is 0.55)
  void Check() const;            // InputError naming the field ("hand_rest.<field>")
  nlohmann::json ToJson() const;
};

// The rest in the scene: an axis-aligned rounded box in the rig frame.
struct HandRest {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();        // world (rig) frame, mm
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();  // x, y, z, mm (including the rounding)
  double corner_radius = 0;
  double albedo = 0.4;
  TriangleMesh mesh;  // closed, outward-oriented, world frame, with vertex normals; empty: no rest
  bool Present() const { return mesh.NumFaces() > 0; }
  // Signed distance to the rounded box, mm (< 0 inside).
  double SignedDistance(const Eigen::Vector3d& p_world) const;
  nlohmann::json ToJson() const;  // centre_mm, half_extents_mm, corner_radius_mm, albedo
};

struct RigSceneOptions {
  double grid_spacing = 0.5;     // isosurface grid of the hand mesh, mm (0.2 .. 2)
  double forearm_length = 120.0; // forearm beyond the wrist plane, mm: long enough to leave the images
  bool centre_hand = true;       // move the centre of the hand's bounding box (distal of the wrist) to the rig origin
  TremorOptions tremor;
  HandRestOptions hand_rest;     // enabled by default: the real rig has one
  void Check() const;
  nlohmann::json ToJson() const;
};

// The hand surface the rig images, and the static rest it lies on.
struct RigScene {
  std::string subject_id;
  std::uint64_t subject_seed = 0;
  bool left = false;
  // Hand frame (wrist origin, x radial, y distal, z palmar) -> world at rest. For a
  // left hand the world point is this transform's result with x negated (mirrored
  // right hand, as the subject generator makes left hands).
  Rigid3d world_from_hand;
  TriangleMesh mesh;  // closed hand + forearm, world frame at rest, with vertex normals
  TriangleMesh hand;  // the faces of `mesh` distal of the wrist plane (open at the wrist): the reference surface
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // tremor pivot, world
  Tremor tremor;
  HandRest rest;  // static (not moved by the tremor); not part of `mesh` nor of the reference `hand`
  RigSceneOptions options;

  // The hand-frame pose at time t: world_from_rest(t) * world_from_hand.
  Rigid3d WorldFromHandAt(double t_seconds) const { return tremor.WorldFromRest(t_seconds) * world_from_hand; }
};

RigScene MakeRigScene(const HandShape& shape, const HandPosture& posture, const Rigid3d& world_from_hand, bool left,
                      const RigSceneOptions& options = {});
// The subject's hand (shape, posture, placement, side) from the foundation's generator.
RigScene MakeRigScene(const Subject& subject, const RigSceneOptions& options = {});
// Places a rest under the scene's forearm (MakeRigScene does this when
// options.hand_rest.enabled); replaces any rest already there. InputError naming
// the field for bad options, or when the forearm does not reach the rest.
void AddHandRest(RigScene& scene, const HandRestOptions& options);

// A fixed projector of a random speckle pattern.
struct SpeckleProjector {
  Eigen::Vector3d center_mm = Eigen::Vector3d(0, 120, 400);
  Eigen::Vector3d look_at_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d up = Eigen::Vector3d::UnitY();  // any direction not parallel to the view
  double half_fov_degrees = 30.0;  // of the square pattern
  double irradiance = 0.55;        // on a surface facing it at the look-at distance, pattern value 1
};
// Four projectors 420 mm from the centre: palmar, dorsal, radial, ulnar (+-z, +-x), raised towards +y.
std::vector<SpeckleProjector> DefaultProjectors();

struct RigRenderOptions {
  // Sampling: supersampling x supersampling samples at silhouette and occlusion
  // pixels (antialiased edges), one sample elsewhere unless supersample_interior.
  int supersampling = 2;              // 1 .. 4
  bool supersample_interior = false;

  // Illumination (irradiance units: a white surface under irradiance 1 gives white_dn).
  std::vector<SpeckleProjector> projectors = DefaultProjectors();
  double speckle_grain_mm = 0.2;   // sigma of the band-limited speckle at the look-at distance (~4 px blobs at 300 mm)
  double speckle_contrast = 0.9;   // 0..1: pattern values 0.5 +- contrast / 2
  std::uint64_t speckle_seed = 7;
  double ambient = 0.15;           // irradiance from everywhere
  double diffuse_light = 0.25;     // dome of six soft lights, Lambertian, no shadows
  double background = 0.035;       // radiance of the rig's dark interior (low-texture)

  // Skin.
  double skin_albedo = 0.55;       // mean reflectance (grey)
  double albedo_variation = 0.18;  // relative amplitude of the smooth 3D albedo noise
  double albedo_scale_mm = 12.0;   // coarsest noise scale (octaves at 1/3 and 1/9 of it)
  Eigen::Vector3d skin_rgb = Eigen::Vector3d(0.78, 0.57, 0.47);  // linear RGB tint of colour cameras

  // Lens.
  bool depth_of_field = true;
  double f_number = 8.0;
  double focus_distance_mm = 0.0;  // 0: each camera focuses at the distance of the rig origin
  double pixel_pitch_um = 2.24;    // focal length = fx * pitch (1980 px -> 4.4 mm)
  double lens_blur_px = 0.35;      // sigma of the in-focus point spread, px
  double background_distance_mm = 700.0;  // depth given to background pixels for the blur

  // Sensor (reference 10 ms, 0 dB, as TestPatternSource).
  double white_dn = 420.0;           // 8-bit DN of a white surface under irradiance 1 at 10 ms, 0 dB
  bool noise = true;
  double full_well_electrons = 9000; // electrons at 255 DN, 0 dB
  double read_noise_electrons = 4.0;
  std::uint64_t noise_seed = 0;      // mixed with the camera id and the frame sequence

  // Time: t = sequence * sequence_period_s + (exposure start - trigger) of the request.
  double sequence_period_s = 1.0;
  int motion_blur_samples = 1;       // > 1: the hand's motion over the exposure, this many poses

  int max_parallel_renders = 0;      // renders at once (memory); 0: hardware threads
  void Check() const;
  nlohmann::json ToJson() const;
};

// One rendered view with what the tests and tools need besides the image.
struct RenderedView {
  cv::Mat image;     // the camera's output (CvTypeOf(settings.pixel_format))
  cv::Mat radiance;  // CV_32FC1, noise-free linear grey level in DN (8-bit scale), after the lens blur
  cv::Mat depth;     // CV_32FC1, camera z of the surface in mm, 0 where background
  cv::Mat coverage;  // CV_32FC1, fraction of the pixel's samples that hit the hand or the rest, 0..1
  cv::Mat rest_coverage;  // CV_32FC1, fraction of the pixel's samples that hit the rest, 0..1
  double time_s = 0;
  Rigid3d world_from_rest;  // the hand's motion at time_s
};

class RigRenderer : public capture::FrameSource {
 public:
  // cameras: the rig's calibrated cameras (ids as the rig names them).
  RigRenderer(std::vector<CalibratedCamera> cameras, RigScene scene, RigRenderOptions options = {});
  ~RigRenderer() override;

  // Thread-safe. The camera is request.camera_id (else request.name); an
  // InputError names an unknown camera or a size other than the calibration's.
  cv::Mat Render(const capture::FrameRequest& request) override;

  RenderedView RenderView(int camera_index, const capture::CameraSettings& settings, double time_s,
                          std::uint64_t sequence) const;
  // The time a request is rendered at (seconds, see RigRenderOptions).
  double TimeOf(const capture::FrameRequest& request) const;
  double TimeOf(std::uint64_t sequence, std::int64_t trigger_time_ns, std::int64_t exposure_start_ns) const;
  int CameraIndex(const std::string& id) const;  // -1 if unknown
  // Wall time of each Render() so far (after waiting for a render slot), seconds.
  std::vector<double> RenderSeconds() const;

  const std::vector<CalibratedCamera>& cameras() const { return cameras_; }
  const RigScene& scene() const { return scene_; }
  const RigRenderOptions& options() const { return options_; }

  struct Impl;

 private:
  RenderedView RenderInternal(int camera_index, const capture::CameraSettings& settings, double time_s,
                              std::uint64_t sequence, bool maps) const;
  std::vector<CalibratedCamera> cameras_;
  RigScene scene_;
  RigRenderOptions options_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hs::sim
