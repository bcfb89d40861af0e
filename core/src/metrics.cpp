#include "qmap/metrics.h"

#include <algorithm>

#include "qmap/errors.h"
#include "qmap/polygon_triangulate.h"
#include "qmap/progress.h"
#include "qmap/surface_distance.h"

namespace qmap {

RemeshMetrics compute_metrics(const PolyMesh& original, const PolyMesh& remesh,
                              const MetricsOptions& options, const std::atomic<bool>* cancel) {
  RemeshMetrics m;
  m.quality = mesh_quality(remesh);
  m.original_topology = analyze_topology(original);
  m.remesh_topology = analyze_topology(remesh);
  m.diagonal = bounding_box(original).diagonal();
  if (!(m.diagonal > 0))
    throw InvalidMeshError("zero_area", "the original mesh has a zero-size bounding box");
  check_cancel(cancel);

  SurfaceDistanceOptions d;
  d.samples_per_surface = options.samples;
  d.seed = options.seed;
  d.threads = options.threads;
  // The original's surface with its non-convex polygons cut into triangles:
  // a fan over an L- or U-shaped face covers ground outside it (a U's notch)
  // and would count the remesh as missing it.
  const SurfaceDistance dist =
      surface_distance(triangulate_nonconvex_polygons(original), remesh, d, cancel);
  m.hausdorff = dist.hausdorff;
  m.mean_distance = dist.mean;
  m.hausdorff_over_diag = dist.hausdorff / m.diagonal;
  m.mean_distance_over_diag = dist.mean / m.diagonal;
  m.original_to_remesh_over_diag = dist.a_to_b_max / m.diagonal;
  m.remesh_to_original_over_diag = dist.b_to_a_max / m.diagonal;
  m.original_farthest = dist.a_to_b_witness.sample;
  m.remesh_farthest = dist.b_to_a_witness.sample;
  m.samples_per_surface = std::max(dist.samples_a, dist.samples_b);
  return m;
}

}  // namespace qmap
