#pragma once
// Writing meshes. OBJ keeps polygons as they are (quads stay quads) with
// per-corner `vt`. Draco holds triangles only, so polygons are fanned into
// triangles; when every face is a quad, quad k becomes triangles 2k = (a,b,c)
// and 2k+1 = (a,c,d), the file is encoded with Draco's sequential method (which
// keeps face order) and the geometry metadata entry "qmap_quads" = 1 tells a
// reader to pair them back (read_mesh does). Without quantization (the
// default) positions survive as 32-bit floats.

#include <string>

#include "qmap/io/read_mesh.h"
#include "qmap/mesh.h"

namespace qmap {

struct WriteOptions {
  // Draco position/uv quantization bits; 0 = lossless (float32 values).
  int draco_position_bits = 0;
  int draco_uv_bits = 0;
  bool binary = true;  // PLY and STL: binary (little-endian) or ASCII
};

// Throws IoError when the file cannot be written, FormatError for an unknown
// extension. Writes to a temporary file and renames it, so a reader never sees
// a partial file.
void write_mesh_file(const PolyMesh& mesh, const std::string& path,
                     const WriteOptions& options = {});
std::string write_mesh_bytes(const PolyMesh& mesh, MeshFormat format,
                             const WriteOptions& options = {});

}  // namespace qmap
