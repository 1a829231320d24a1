#include "reconstruct/colmap_model.h"

#include <fstream>
#include <iomanip>
#include <sstream>

#include "core/error.h"
#include "core/file_util.h"

namespace hs::reconstruct {
namespace fs = std::filesystem;

namespace {

// Parameter counts of the COLMAP models we accept (colmap/base/camera_models.h).
int NumParams(const std::string& model) {
  if (model == "SIMPLE_PINHOLE") return 3;
  if (model == "PINHOLE") return 4;
  if (model == "SIMPLE_RADIAL") return 4;
  if (model == "RADIAL") return 5;
  if (model == "OPENCV") return 8;
  if (model == "FULL_OPENCV") return 12;
  return -1;
}

// Lines of a COLMAP text file without comments and blank lines, with their line numbers.
std::vector<std::pair<int, std::string>> DataLines(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw InputError(Concat(file.string(), ": cannot open"));
  std::vector<std::pair<int, std::string>> lines;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') {
      // images.txt has two lines per image; an empty POINTS2D line is significant.
      if (line.empty() && file.filename() == "images.txt") lines.emplace_back(number, line);
      continue;
    }
    lines.emplace_back(number, line);
  }
  return lines;
}

std::string Where(const fs::path& file, int line) { return Concat(file.string(), ":", line); }

template <typename T>
T Read(std::istringstream& in, const fs::path& file, int line, const char* field) {
  T value;
  if (!(in >> value)) throw InputError(Concat(Where(file, line), ": expected ", field));
  return value;
}

}  // namespace

const ColmapImage* ColmapModel::FindImage(const std::string& name) const {
  for (const auto& [id, image] : images)
    if (image.name == name) return &image;
  return nullptr;
}

ColmapCamera ToColmapCamera(const CalibratedCamera& camera, int camera_id) {
  const auto& k = camera.intrinsics;
  const auto d = [&](size_t i) { return i < k.dist.size() ? k.dist[i] : 0.0; };
  ColmapCamera c;
  c.camera_id = camera_id;
  c.width = camera.width;
  c.height = camera.height;
  const bool full = d(4) != 0 || d(5) != 0 || d(6) != 0 || d(7) != 0;
  c.model = full ? "FULL_OPENCV" : "OPENCV";
  c.params = {k.fx, k.fy, k.cx + kColmapPixelCentre, k.cy + kColmapPixelCentre, d(0), d(1), d(2), d(3)};
  if (full)
    for (size_t i = 4; i < 8; ++i) c.params.push_back(d(i));
  return c;
}

CameraIntrinsics FromColmapCamera(const ColmapCamera& c, const std::string& where) {
  const int n = NumParams(c.model);
  if (n < 0) throw InputError(Concat(where, ": camera model '", c.model, "' is not supported"));
  if (static_cast<int>(c.params.size()) != n)
    throw InputError(Concat(where, ": ", c.model, " takes ", n, " parameters, got ", c.params.size()));
  const auto& p = c.params;
  CameraIntrinsics k;
  if (c.model == "SIMPLE_PINHOLE" || c.model == "SIMPLE_RADIAL" || c.model == "RADIAL") {
    k.fx = k.fy = p[0];
    k.cx = p[1] - kColmapPixelCentre;
    k.cy = p[2] - kColmapPixelCentre;
    if (c.model == "SIMPLE_RADIAL") k.dist = {p[3], 0, 0, 0};
    if (c.model == "RADIAL") k.dist = {p[3], p[4], 0, 0};
  } else {
    k.fx = p[0], k.fy = p[1], k.cx = p[2] - kColmapPixelCentre, k.cy = p[3] - kColmapPixelCentre;
    if (c.model == "OPENCV") k.dist = {p[4], p[5], p[6], p[7]};
    if (c.model == "FULL_OPENCV") k.dist = {p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11]};
  }
  k.Check(where);
  return k;
}

ColmapModel ColmapModelFromCameras(const std::vector<CalibratedCamera>& cameras,
                                   const std::vector<std::string>& image_names) {
  HS_CHECK(cameras.size() == image_names.size(), "", cameras.size(), " cameras, ", image_names.size(), " names");
  ColmapModel model;
  for (size_t i = 0; i < cameras.size(); ++i) {
    const int id = static_cast<int>(i) + 1;
    model.cameras[id] = ToColmapCamera(cameras[i], id);
    ColmapImage image;
    image.image_id = id;
    image.camera_id = id;
    image.name = image_names[i];
    image.cam_from_world = cameras[i].cam_from_world;
    model.images[id] = image;
  }
  return model;
}

void WriteColmapModelText(const fs::path& dir, const ColmapModel& model) {
  EnsureDirectory(dir);
  std::ostringstream cams;
  cams << std::setprecision(17);
  cams << "# Camera list with one line of data per camera:\n"
          "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
       << "# Number of cameras: " << model.cameras.size() << "\n";
  for (const auto& [id, c] : model.cameras) {
    cams << id << " " << c.model << " " << c.width << " " << c.height;
    for (double p : c.params) cams << " " << p;
    cams << "\n";
  }
  WriteTextAtomically(dir / "cameras.txt", cams.str());

  std::ostringstream imgs;
  imgs << std::setprecision(17);
  imgs << "# Image list with two lines of data per image:\n"
          "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
          "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
       << "# Number of images: " << model.images.size() << "\n";
  for (const auto& [id, im] : model.images) {
    const auto& q = im.cam_from_world.rotation;
    const auto& t = im.cam_from_world.translation;
    imgs << id << " " << q.w() << " " << q.x() << " " << q.y() << " " << q.z() << " " << t.x() << " " << t.y()
         << " " << t.z() << " " << im.camera_id << " " << im.name << "\n";
    for (size_t j = 0; j < im.points2d.size(); ++j) {
      if (j) imgs << " ";
      imgs << im.points2d[j].xy.x() << " " << im.points2d[j].xy.y() << " " << im.points2d[j].point3d_id;
    }
    imgs << "\n";
  }
  WriteTextAtomically(dir / "images.txt", imgs.str());

  std::ostringstream pts;
  pts << std::setprecision(17);
  pts << "# 3D point list with one line of data per point:\n"
         "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
      << "# Number of points: " << model.points.size() << "\n";
  for (const auto& [id, p] : model.points) {
    pts << id << " " << p.xyz.x() << " " << p.xyz.y() << " " << p.xyz.z() << " " << p.rgb.x() << " " << p.rgb.y()
        << " " << p.rgb.z() << " " << p.error;
    for (const auto& t : p.track) pts << " " << t.image_id << " " << t.point2d_idx;
    pts << "\n";
  }
  WriteTextAtomically(dir / "points3D.txt", pts.str());
}

ColmapModel ReadColmapModelText(const fs::path& dir) {
  ColmapModel model;
  const fs::path cams_file = dir / "cameras.txt";
  for (const auto& [line, text] : DataLines(cams_file)) {
    std::istringstream in(text);
    ColmapCamera c;
    c.camera_id = Read<int>(in, cams_file, line, "CAMERA_ID");
    c.model = Read<std::string>(in, cams_file, line, "MODEL");
    c.width = Read<int>(in, cams_file, line, "WIDTH");
    c.height = Read<int>(in, cams_file, line, "HEIGHT");
    double p;
    while (in >> p) c.params.push_back(p);
    if (!in.eof()) throw InputError(Concat(Where(cams_file, line), ": a parameter is not a number"));
    const int n = NumParams(c.model);
    if (n >= 0 && static_cast<int>(c.params.size()) != n)
      throw InputError(Concat(Where(cams_file, line), ": ", c.model, " takes ", n, " parameters, got ",
                              c.params.size()));
    if (c.width <= 0 || c.height <= 0) throw InputError(Concat(Where(cams_file, line), ": bad image size"));
    if (!model.cameras.emplace(c.camera_id, c).second)
      throw InputError(Concat(Where(cams_file, line), ": duplicate CAMERA_ID ", c.camera_id));
  }

  const fs::path imgs_file = dir / "images.txt";
  const auto lines = DataLines(imgs_file);
  // Skip blank lines that are not a POINTS2D line (e.g. a trailing newline at the end).
  size_t i = 0;
  while (i < lines.size()) {
    if (lines[i].second.empty()) {
      ++i;
      continue;
    }
    const int line = lines[i].first;
    std::istringstream in(lines[i].second);
    ColmapImage im;
    im.image_id = Read<int>(in, imgs_file, line, "IMAGE_ID");
    double q[4], t[3];
    for (double& v : q) v = Read<double>(in, imgs_file, line, "QW QX QY QZ");
    for (double& v : t) v = Read<double>(in, imgs_file, line, "TX TY TZ");
    im.camera_id = Read<int>(in, imgs_file, line, "CAMERA_ID");
    im.name = Read<std::string>(in, imgs_file, line, "NAME");
    const Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
    if (std::abs(quat.norm() - 1.0) > 1e-3)
      throw InputError(Concat(Where(imgs_file, line), ": quaternion norm ", quat.norm(), " is not 1"));
    im.cam_from_world = Rigid3d(quat, Eigen::Vector3d(t[0], t[1], t[2]));
    if (!model.cameras.count(im.camera_id))
      throw InputError(Concat(Where(imgs_file, line), ": CAMERA_ID ", im.camera_id, " is not in cameras.txt"));
    ++i;
    if (i < lines.size()) {
      std::istringstream pts(lines[i].second);
      const int pline = lines[i].first;
      double x, y;
      long id;
      while (pts >> x) {
        if (!(pts >> y >> id)) throw InputError(Concat(Where(imgs_file, pline), ": POINTS2D must be X Y POINT3D_ID triples"));
        im.points2d.push_back({Eigen::Vector2d(x, y), id});
      }
      ++i;
    }
    if (!model.images.emplace(im.image_id, im).second)
      throw InputError(Concat(Where(imgs_file, line), ": duplicate IMAGE_ID ", im.image_id));
  }

  const fs::path pts_file = dir / "points3D.txt";
  for (const auto& [line, text] : DataLines(pts_file)) {
    std::istringstream in(text);
    ColmapPoint p;
    p.point3d_id = Read<long>(in, pts_file, line, "POINT3D_ID");
    for (int k = 0; k < 3; ++k) p.xyz[k] = Read<double>(in, pts_file, line, "X Y Z");
    for (int k = 0; k < 3; ++k) p.rgb[k] = Read<int>(in, pts_file, line, "R G B");
    p.error = Read<double>(in, pts_file, line, "ERROR");
    int image_id, idx;
    while (in >> image_id) {
      if (!(in >> idx)) throw InputError(Concat(Where(pts_file, line), ": TRACK must be IMAGE_ID POINT2D_IDX pairs"));
      if (!model.images.count(image_id))
        throw InputError(Concat(Where(pts_file, line), ": track names IMAGE_ID ", image_id, " not in images.txt"));
      p.track.push_back({image_id, idx});
    }
    model.points[p.point3d_id] = p;
  }
  return model;
}

}  // namespace hs::reconstruct
