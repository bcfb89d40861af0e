#pragma once
// Validation and repair between reading and the quad split (the pipeline's stage
// "read + validate"). Every change is counted in the report; what cannot be
// repaired into a manifold, orientable surface is an error with a message
// naming the problem.

#include <cstddef>
#include <string>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

struct RepairOptions {
  // Vertices closer than this, relative to the bounding-box diagonal, are
  // welded into one. 0 welds only exactly coincident vertices.
  double weld_tolerance = 1e-7;
  // Faces whose area is below (area_tolerance * diagonal)^2 are dropped.
  double area_tolerance = 1e-9;
  // Closed components with negative signed volume are flipped so that normals
  // point outward.
  bool orient_outward = true;
};

struct RepairReport {
  std::size_t welded_vertices = 0;       // vertices merged into another
  std::size_t repeated_index_faces = 0;  // dropped: fewer than 3 distinct vertices
  std::size_t repeated_corners = 0;      // consecutive repeats removed from kept faces
  std::size_t non_simple_faces = 0;      // dropped: a vertex visited twice
  std::size_t zero_area_faces = 0;       // dropped
  std::size_t duplicate_faces = 0;       // dropped: same vertex set as an earlier face
  // Edges of three or more faces cut apart: the faces paired the way two
  // solids touching along the edge (or a sheet and a fin) would be, each
  // face left over detached there with copies of the edge's vertices.
  std::size_t cut_edges = 0;
  // Faces left over at a cut edge but joined to the rest at both its ends
  // (a face bridging two overlapping sheets): dropped.
  std::size_t bridging_faces = 0;
  std::size_t split_vertices = 0;         // vertices added by splitting non-manifold ones and cuts
  std::size_t flipped_faces = 0;          // faces reversed for consistent orientation
  std::size_t reoriented_components = 0;  // closed components turned outward
  std::size_t unreferenced_vertices = 0;  // removed
  std::size_t dropped_uvs_faces = 0;      // reserved: faces whose uvs were discarded

  std::size_t total() const {
    return welded_vertices + repeated_index_faces + repeated_corners + non_simple_faces +
           zero_area_faces + duplicate_faces + cut_edges + bridging_faces + split_vertices +
           flipped_faces + unreferenced_vertices;
  }
  // Human-readable lines, one per kind of repair that happened.
  std::vector<std::string> describe() const;
};

// Repairs `mesh` in place. Throws InvalidMeshError ("no_faces", "non_finite",
// "index_out_of_range", "face_too_small") for input that no repair makes
// usable, and TopologyError ("non_manifold_edge", "non_orientable") for
// surfaces that are not 2-manifolds once non-manifold edges are cut apart
// (RepairReport::cut_edges): the message gives the count and one example
// with its vertex indices (0-based, in the input) and positions.
RepairReport repair_mesh(PolyMesh& mesh, const RepairOptions& options = {});

}  // namespace qmap
