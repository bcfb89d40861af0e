#pragma once
// The topology of a mesh as the pipeline sees it: counts, components, boundary
// loops, Euler characteristic and genus, per component and in total. The
// pipeline must keep genus, boundary loops and components through every stage
// (README, "qmap simplify"), so these are the numbers its tests compare.

#include <cstddef>
#include <map>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

struct ComponentTopology {
  std::size_t vertices = 0;
  std::size_t edges = 0;
  std::size_t faces = 0;
  std::size_t boundary_loops = 0;
  long euler_characteristic = 0;  // V - E + F
  long genus = 0;                 // (2 - chi - b) / 2 for an orientable surface
};

struct TopologyReport {
  std::size_t vertices = 0;  // referenced by at least one face
  std::size_t isolated_vertices = 0;
  std::size_t edges = 0;
  std::size_t faces = 0;
  std::map<Index, std::size_t> faces_by_size;  // polygon size -> count
  std::size_t components = 0;                  // connected through shared edges
  std::size_t boundary_loops = 0;
  std::size_t boundary_edges = 0;
  long euler_characteristic = 0;                 // over referenced vertices
  long genus = 0;                                // sum over components
  std::vector<ComponentTopology> per_component;  // ordered by first face
  std::size_t non_manifold_edges = 0;            // edges with 3 or more faces
  std::size_t non_manifold_vertices = 0;         // vertices whose faces form 2+ fans
  std::size_t inconsistent_edges = 0;            // edges used twice in the same direction
  bool manifold() const { return non_manifold_edges == 0 && non_manifold_vertices == 0; }
  bool consistently_oriented() const { return inconsistent_edges == 0; }
  bool closed() const { return boundary_edges == 0; }
};

// Works on any mesh with indices in range; genus is meaningful only when the
// mesh is manifold and consistently oriented (repair_mesh makes it so).
TopologyReport analyze_topology(const PolyMesh& mesh);

// Number of distinct edges at each vertex, and whether it lies on a boundary.
struct VertexValences {
  std::vector<Index> valence;
  std::vector<bool> on_boundary;
};
VertexValences vertex_valences(const PolyMesh& mesh);

}  // namespace qmap
