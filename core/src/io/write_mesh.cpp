// The write dispatcher and atomic file writing.
#include "qmap/io/write_mesh.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include "io/formats.h"
#include "qmap/errors.h"

namespace qmap {

namespace io {

void check_mesh_for_writing(const PolyMesh& mesh) {
  const std::size_t nv = mesh.num_vertices();
  if (mesh.face_start.empty() || mesh.face_start.front() != 0 ||
      mesh.face_start.back() != mesh.corner_vertex.size())
    throw InvalidMeshError("invalid_mesh", "the mesh's face_start does not match its corners");
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    if (mesh.face_start[f + 1] < mesh.face_start[f] + 3)
      throw InvalidMeshError("face_too_small",
                             "face " + std::to_string(f) + " has fewer than 3 vertices");
  }
  for (std::size_t c = 0; c < mesh.corner_vertex.size(); ++c)
    if (mesh.corner_vertex[c] >= nv)
      throw InvalidMeshError("index_out_of_range", "corner " + std::to_string(c) +
                                                       " references vertex " +
                                                       std::to_string(mesh.corner_vertex[c]) +
                                                       ", the mesh has " + std::to_string(nv));
  if (!mesh.corner_uv.empty()) {
    if (mesh.corner_uv.size() != mesh.corner_vertex.size())
      throw InvalidMeshError("invalid_mesh",
                             "the mesh has " + std::to_string(mesh.corner_uv.size()) +
                                 " corner uvs for " + std::to_string(mesh.corner_vertex.size()) +
                                 " corners");
    for (std::size_t c = 0; c < mesh.corner_uv.size(); ++c)
      if (mesh.corner_uv[c] >= mesh.uvs.size())
        throw InvalidMeshError("index_out_of_range",
                               "corner " + std::to_string(c) + " references uv " +
                                   std::to_string(mesh.corner_uv[c]) + ", the mesh has " +
                                   std::to_string(mesh.uvs.size()));
  }
}

}  // namespace io

std::string write_mesh_bytes(const PolyMesh& mesh, MeshFormat format, const WriteOptions& options) {
  io::check_mesh_for_writing(mesh);
  switch (format) {
    case MeshFormat::Obj:
      return io::write_obj(mesh, options);
    case MeshFormat::Off:
      return io::write_off(mesh, options);
    case MeshFormat::Ply:
      return io::write_ply(mesh, options);
    case MeshFormat::Stl:
      return io::write_stl(mesh, options);
    case MeshFormat::Draco:
      return io::write_draco(mesh, options);
    case MeshFormat::Unknown:
      break;
  }
  throw FormatError("unknown_format",
                    "cannot write an unknown format; qmap writes .obj, .off, .ply, .stl and .drc");
}

void write_mesh_file(const PolyMesh& mesh, const std::string& path, const WriteOptions& options) {
  const MeshFormat format = format_from_extension(path);
  if (format == MeshFormat::Unknown)
    throw FormatError("unknown_format", "cannot tell the format of '" + path +
                                            "' from its extension; qmap writes .obj, .off, .ply, "
                                            ".stl and .drc");
  const std::string bytes = write_mesh_bytes(mesh, format, options);
  const std::string tmp = path + ".tmp";
  std::FILE* file = std::fopen(tmp.c_str(), "wb");
  if (!file) throw IoError("write_error", "cannot create '" + tmp + "': " + std::strerror(errno));
  const bool written = std::fwrite(bytes.data(), 1, bytes.size(), file) == bytes.size();
  int err = errno;
  const bool closed = std::fclose(file) == 0;
  if (written && !closed) err = errno;
  if (!written || !closed) {
    std::remove(tmp.c_str());
    throw IoError("write_error", "cannot write '" + tmp + "': " + std::strerror(err));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    err = errno;
    std::remove(tmp.c_str());
    throw IoError("write_error",
                  "cannot rename '" + tmp + "' to '" + path + "': " + std::strerror(err));
  }
}

}  // namespace qmap
