#pragma once
// Mesh files for the web server: decimated copies of a session's exported meshes for
// the 3D viewer (cached on disk), and the check of an uploaded scan mesh.
//
// Kept out of server.cpp on purpose: httplib.h includes <resolv.h>, whose `_res` macro
// breaks Eigen's headers, so no translation unit includes both (in a unity build this
// file must come before server.cpp). This header includes no Eigen.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace hs::web {

// What the 3D viewer asks for first: the export's deviation.ply at this many triangles
// (VIEWER_FACES in web/static/app.js: keep the two equal). The server makes that cache entry
// when a session's chain has written its export, so the first view is served from the cache.
inline constexpr int kViewerFaces = 16000;
inline constexpr const char* kViewerMesh = "deviation.ply";

struct DecimatedFile {
  std::filesystem::path path;  // the cached copy, or `original` itself when it has no more faces than asked
  int faces = 0, original_faces = 0;
  bool from_cache = false;
};

// `original` decimated to at most `faces` triangles (core/mesh_decimate.h: quadric edge
// collapse, vertex colours carried over), in the original's format. Cached in `cache_dir`
// as "<name>.f<faces>.s<bytes>.t<mtime>.<ext>" with the face counts in a .json beside it:
// a new original (exports are written by rename) never matches an old entry, and the
// entries of an earlier original of `name` are removed when a new one is written. Both
// files are written atomically. Not thread-safe for one cache_dir: callers serialise.
// InputError naming `name` when the original is not a readable mesh.
DecimatedFile DecimateCached(const std::filesystem::path& original, const std::string& name,
                             const std::filesystem::path& cache_dir, int faces);

// The registration view's colours of the template's 16 parts, by part label (the order of
// model/hand_topology.h's Part: palm, then each digit's three segments proximal to distal):
// palm grey, one hue per digit (thumb red, index orange, middle green, ring blue, little
// purple), lighter towards the tip.
inline constexpr int kNumPartLabels = 16;
using Rgb = std::array<std::uint8_t, 3>;
inline constexpr std::array<Rgb, kNumPartLabels> kPartColours = {{
    {170, 170, 170},
    {190, 30, 30}, {225, 85, 85}, {250, 150, 150},
    {210, 110, 10}, {240, 155, 55}, {250, 200, 120},
    {30, 140, 50}, {85, 185, 95}, {150, 220, 150},
    {30, 80, 200}, {85, 125, 230}, {150, 180, 250},
    {130, 50, 175}, {170, 105, 210}, {210, 165, 235}}};
// The legend: the palm and the five digits, each with its proximal segment's colour.
inline constexpr std::array<const char*, 6> kPartGroups = {"palm", "thumb", "index", "middle", "ring", "little"};
inline constexpr int PartGroupOfLabel(int label) { return label == 0 ? 0 : (label - 1) / 3 + 1; }

// A registered template-topology mesh (register/registered.ply, whose vertices carry their part
// label) as a PLY with vertex colours by part (kPartColours), cached in `cache_dir` as
// "<name>.s<bytes>.t<mtime>.ply" (an earlier original's entry is removed when a new one is
// written; written atomically). Not thread-safe for one cache_dir: callers serialise.
// InputError naming `name` when the file is no readable mesh or a label is missing or unknown.
std::filesystem::path PartColouredCached(const std::filesystem::path& registered, const std::string& name,
                                         const std::filesystem::path& cache_dir);

// What an uploaded mesh holds, once the project's reader has parsed it.
struct MeshSummary {
  std::string format;  // "ply", "obj" or "stl"
  int vertices = 0, faces = 0;
  bool colors = false;
};
// The format from `extension` (".ply", ".obj", ".stl", any case; InputError otherwise),
// then the whole content parsed by core/mesh_io.h: InputError naming `source` and what is
// wrong (truncated, bad counts, indices out of range, NaN, no faces, ...).
MeshSummary CheckMeshUpload(std::string_view bytes, const std::string& extension, const std::string& source);

// The bounding-box diagonal of a mesh file in its units (the stand-in registration's scale
// check); InputError naming the file when it is not a readable mesh.
double MeshFileDiagonal(const std::filesystem::path& path);

// `from` with every coordinate times `scale` written to `to` (atomically, the format from its
// extension); with scale 1 the file is copied byte for byte.
void CopyMeshScaled(const std::filesystem::path& from, const std::filesystem::path& to, double scale);

}  // namespace hs::web
