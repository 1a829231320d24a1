#include "station/template_hand.h"

#include "core/error.h"
#include "core/mesh_io.h"

namespace hs::station {

namespace {

Faces Flipped(Faces F) {
  F.col(1).swap(F.col(2));
  return F;
}

}  // namespace

TemplateTopologyHand AsRightHand(const TriangleMesh& mesh, const Faces& faces, const std::string& id,
                                 const std::string& source) {
  const int nv = faces.size() > 0 ? faces.maxCoeff() + 1 : 0;
  if (mesh.NumVertices() != nv)
    throw InputError(Concat(source, ": ", mesh.NumVertices(), " vertices, but template ", id, " has ", nv,
                            ": not in the template's topology (a scan? register it first: handstation model register)"));
  TemplateTopologyHand hand;
  hand.V = mesh.V;
  if (mesh.NumFaces() == 0 || mesh.F == faces) return hand;
  if (mesh.F == Flipped(faces)) {
    hand.V.col(0) *= -1;
    hand.mirrored = true;
    return hand;
  }
  throw InputError(Concat(source, ": ", mesh.NumVertices(), " vertices like template ", id,
                          ", but other faces: not a mesh of this template (another template of the same size?)"));
}

TemplateTopologyHand AsRightHand(const TriangleMesh& mesh, const model::HandTemplate& t, const std::string& source) {
  return AsRightHand(mesh, t.mesh.F, t.id, source);
}

TemplateTopologyHand ReadTemplateTopologyHand(const std::filesystem::path& path, const model::HandTemplate& t) {
  return AsRightHand(ReadMesh(path), t, path.string());
}

TriangleMesh OnInputSide(const Faces& faces, const Vertices& V, bool mirrored) {
  TriangleMesh m;
  m.V = V;
  m.F = mirrored ? Flipped(faces) : faces;
  if (mirrored) m.V.col(0) *= -1;
  return m;
}

TriangleMesh OnInputSide(const model::HandTemplate& t, const Vertices& V, bool mirrored) {
  TriangleMesh m = OnInputSide(t.mesh.F, V, mirrored);
  m.labels = t.mesh.labels;
  return m;
}

}  // namespace hs::station
