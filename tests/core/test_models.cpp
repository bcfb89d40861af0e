// Every shipped model loads, repairs and splits with the topology its
// tests/data/README.md lists.
#include <catch2/catch.hpp>
#include <string>

#include "qmap/io/read_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/quad_split.h"
#include "qmap/topology.h"

using namespace qmap;

namespace {
struct Expected {
  const char* file;
  std::size_t faces;
  long genus;
  std::size_t boundary_loops;
  std::size_t components;
};
}  // namespace

TEST_CASE("models: topology after repair matches the data README", "[models]") {
  const Expected models[] = {
      {"stanford-bunny.obj", 69451, 0, 5, 1},
      {"fertility.off", 9000, 4, 0, 1},
      {"3holes.off", 7200, 3, 0, 1},
      {"fandisk.obj", 12946, 0, 0, 1},
      {"camelhead.off", 22704, 0, 1, 1},
      {"cow.obj", 5804, 0, 0, 1},
      {"spot.obj", 5856, 0, 0, 1},
      {"horse_quad.obj", 2398, 0, 0, 1},
      {"suzanne.obj", 500, 0, 4, 3},
      {"decimated-knight.off", 1000, 0, 0, 1},
  };
  for (const Expected& e : models) {
    INFO(e.file);
    PolyMesh m = read_mesh_file(std::string(QMAP_TEST_DATA_DIR) + "/" + e.file).mesh;
    const RepairReport rep = repair_mesh(m);
    CHECK(rep.zero_area_faces + rep.repeated_index_faces + rep.duplicate_faces == 0);
    const TopologyReport t = analyze_topology(m);
    CHECK(t.faces == e.faces);
    CHECK(t.genus == e.genus);
    CHECK(t.boundary_loops == e.boundary_loops);
    CHECK(t.components == e.components);
    CHECK(t.manifold());
    CHECK(t.consistently_oriented());
    // The quad split keeps all of it.
    const PolyMesh s = catmull_clark_split(m);
    const TopologyReport ts = analyze_topology(s);
    CHECK(s.is_quad_only());
    CHECK(ts.genus == e.genus);
    CHECK(ts.boundary_loops == e.boundary_loops);
    CHECK(ts.components == e.components);
    CHECK(ts.manifold());
  }
}

TEST_CASE("models: cow's non-manifold vertex is split and reported", "[models]") {
  PolyMesh m = read_mesh_file(std::string(QMAP_TEST_DATA_DIR) + "/cow.obj").mesh;
  CHECK(analyze_topology(m).non_manifold_vertices == 1);
  const RepairReport rep = repair_mesh(m);
  CHECK(rep.split_vertices == 1);
  CHECK(analyze_topology(m).genus == 0);
}

TEST_CASE("models: a real asset's non-manifold edges are cut apart", "[models]") {
  // beetle.obj (a car body from Blender, alecjacobson/common-3d-test-models):
  // fenders and trim stand on the body along 47 edges of three faces.
  PolyMesh m = read_mesh_file(std::string(QMAP_TEST_DATA_DIR) + "/assets/beetle.obj").mesh;
  const TopologyReport before = analyze_topology(m);
  CHECK(before.non_manifold_edges == 47);
  const RepairReport rep = repair_mesh(m);
  CHECK(rep.cut_edges == 47);
  // Seven faces each meet the rest at both ends of such an edge and are
  // dropped; the other sheets come loose along it.
  CHECK(rep.bridging_faces == 7);
  const TopologyReport t = analyze_topology(m);
  CHECK(t.manifold());
  CHECK(t.consistently_oriented());
  CHECK(t.faces == 2053 - 7);
  CHECK(t.components == 7);
  const PolyMesh s = catmull_clark_split(m);
  CHECK(s.is_quad_only());
  CHECK(analyze_topology(s).manifold());
}
