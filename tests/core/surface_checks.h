#pragma once
// Checks shared by the tests of the passes that must leave the input's
// surface as it is (edge_refine.h, sliver_collapse.h).
#include <catch2/catch.hpp>

#include "qmap/mesh.h"
#include "qmap/topology.h"

namespace qmap::test {

inline double total_area(const PolyMesh& m) {
  double a = 0;
  for (std::size_t f = 0; f < m.num_faces(); ++f) a += norm(face_vector_area(m, f));
  return a;
}

// The same topology, orientation and area.
inline void check_same_topology_and_area(const PolyMesh& before, const PolyMesh& after) {
  const TopologyReport a = analyze_topology(before), b = analyze_topology(after);
  CHECK(b.manifold());
  CHECK(b.consistently_oriented());
  CHECK(b.genus == a.genus);
  CHECK(b.components == a.components);
  CHECK(b.boundary_loops == a.boundary_loops);
  CHECK(total_area(after) == Approx(total_area(before)).epsilon(1e-9));
}

}  // namespace qmap::test
