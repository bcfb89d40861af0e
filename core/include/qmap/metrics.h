#pragma once
// The quality figures of the paper's Table 1 (section 4) for a remesh against
// its original, as defined in the README (section "Metrics"): element quality of the remesh,
// topology of both meshes, and the two-sided Hausdorff and mean distances
// relative to the original's bounding-box diagonal d_B, from dense
// area-uniform samples on both surfaces with exact point-to-triangle
// distances.

#include <atomic>
#include <cstddef>
#include <cstdint>

#include "qmap/mesh.h"
#include "qmap/quad_quality.h"
#include "qmap/topology.h"

namespace qmap {

struct MetricsOptions {
  std::size_t samples = 0;  // per surface; 0 = automatic (see surface_distance.h)
  std::uint64_t seed = 1;
  unsigned threads = 0;  // 0 = all cores
};

struct RemeshMetrics {
  MeshQuality quality;  // of the remesh
  TopologyReport original_topology;
  TopologyReport remesh_topology;
  double diagonal = 0;  // d_B, of the original
  double hausdorff = 0;
  double mean_distance = 0;
  double hausdorff_over_diag = 0;
  double mean_distance_over_diag = 0;
  // Each side of the Hausdorff distance over d_B, and where it is attained:
  // the point of the original farthest from the remesh (a tip the remesh
  // cuts off) and the point of the remesh farthest from the original (a
  // quad spanning a gap), in the meshes' coordinates.
  double original_to_remesh_over_diag = 0;
  double remesh_to_original_over_diag = 0;
  Vec3 original_farthest;
  Vec3 remesh_farthest;
  std::size_t samples_per_surface = 0;
};

// Preconditions: both meshes have faces and indices in range (repair_mesh
// output). Throws CancelledError when `cancel` is set.
RemeshMetrics compute_metrics(const PolyMesh& original, const PolyMesh& remesh,
                              const MetricsOptions& options = {},
                              const std::atomic<bool>* cancel = nullptr);

}  // namespace qmap
