#pragma once
// Reading meshes: one dispatcher on the detected format, one reader per format
// (OBJ, OFF, PLY ascii/binary, STL ascii/binary, Draco). The format is detected
// from the content; the file name is only a hint for content that could be
// several things.
//
// Readers check what they parse (finite coordinates, indices in range, element
// counts against the bytes actually present, at least 3 vertices per face) and
// throw InvalidMeshError / FormatError with a message naming the line or
// element. They do not repair: that is repair_mesh()'s job, which reports what
// it changed.

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

enum class MeshFormat { Unknown, Obj, Off, Ply, Stl, Draco };

const char* format_name(MeshFormat format);               // "obj", "off", "ply", "stl", "drc"
MeshFormat format_from_extension(std::string_view path);  // by the name only; Unknown if none

struct ReadOptions {
  // Refuse files that declare or contain more vertices, or more faces, than
  // this, before allocating for them.
  std::size_t max_elements = 100'000'000;
  // Draco: pair triangles 2k, 2k+1 back into quads when the file carries the
  // "qmap_quads" = 1 metadata (see write_mesh.h). false = plain triangles.
  bool restore_draco_quads = true;
};

struct ReadResult {
  PolyMesh mesh;
  MeshFormat format = MeshFormat::Unknown;
  std::vector<std::string> warnings;  // things dropped or ignored, for the user
};

// Detects the format from the first bytes (and size, for binary STL). Returns
// the hint's format only when the content is ambiguous; Unknown when neither
// decides.
MeshFormat detect_mesh_format(std::string_view bytes, std::string_view name_hint = {});

// Throws IoError if the file cannot be read, FormatError for an unknown
// format, InvalidMeshError for invalid content.
ReadResult read_mesh_file(const std::string& path, const ReadOptions& options = {});
ReadResult read_mesh_bytes(std::string_view bytes, std::string_view name_hint = {},
                           const ReadOptions& options = {});

}  // namespace qmap
