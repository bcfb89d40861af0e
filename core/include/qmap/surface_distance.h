#pragma once
// Distances between two surfaces from dense samples: the two-sided Hausdorff
// distance and the mean distance, as the paper's error measure (Table 1: the
// Hausdorff distance between R^M and the input, reported over the input's
// bounding-box diagonal d_B, which the caller divides by). See the README,
// section "Metrics".
//
// Every sample's distance is the exact point-to-triangle distance to the other
// surface (TriangleBvh point queries, double precision), not a distance to the
// nearest vertex. Polygons are fan-triangulated from corner 0 on both sides.
//
// The result is deterministic for a given seed, whatever the thread count:
// samples come from a counter-based generator, queries run in fixed chunks and
// the per-chunk results are reduced in chunk order.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "qmap/mesh.h"

namespace qmap {

struct SurfaceSamples {
  // points[0, num_area_samples) are area-uniform samples; the rest are the
  // positions of every vertex used by a face (in vertex order), which make the
  // maximum exact where it is attained at a vertex (typically a corner).
  std::vector<Vec3> points;
  std::vector<Index> faces;  // the face each point lies on (a vertex: its first face)
  std::size_t num_area_samples = 0;
  double area = 0;  // total area of the fan triangles

  std::size_t size() const { return points.size(); }
  std::size_t num_vertex_samples() const { return points.size() - num_area_samples; }
  bool is_vertex_sample(std::size_t i) const { return i >= num_area_samples; }
};

// `count` area-uniform samples plus one sample per used vertex. Stratified by
// triangle (systematic sampling along the fan triangles with one random
// offset): triangle t receives floor or ceil of count * area_t / area samples,
// each uniform inside it; so every point of the surface has the same sampling
// density, the samples cover the surface without the gaps of independent
// draws, and they come out in triangle order (spatially coherent). Same mesh,
// count and seed give the same samples on every platform.
// Throws InvalidMeshError: "no_faces" (no face with 3 or more corners),
// "zero_area" (count > 0 and every triangle degenerate), "bad_index".
SurfaceSamples sample_surface(const PolyMesh& mesh, std::size_t count, std::uint64_t seed);

struct SurfaceDistanceOptions {
  // Area samples on each surface; 0 means max(200000, 2 * triangles of that
  // surface), at most 2,000,000. An explicit value above 50,000,000 is an
  // OptionError.
  std::size_t samples_per_surface = 0;
  std::uint64_t seed = 0x5eed5eed2024ull;
  unsigned threads = 0;  // 0: std::thread::hardware_concurrency()
};

// Where a one-sided maximum is attained: the sample and its closest point on
// the other surface.
struct DistanceWitness {
  Vec3 sample;
  Vec3 closest;
  Index sample_face = kInvalidIndex;   // face of the sampled surface
  Index closest_face = kInvalidIndex;  // face of the other surface
  bool vertex_sample = false;          // the sample is a vertex position
};

struct SurfaceDistance {
  double hausdorff = 0;   // max(a_to_b_max, b_to_a_max)
  double a_to_b_max = 0;  // max over the samples of A of the distance to B
  double b_to_a_max = 0;
  double mean_a_to_b = 0;  // area-weighted mean over A (area samples only)
  double mean_b_to_a = 0;
  double mean = 0;        // (mean_a_to_b + mean_b_to_a) / 2
  double rms_a_to_b = 0;  // root mean square, area-weighted
  double rms_b_to_a = 0;
  double rms = 0;             // sqrt of the average of the two mean squares
  std::size_t samples_a = 0;  // area samples on A
  std::size_t samples_b = 0;
  std::size_t vertex_samples_a = 0;
  std::size_t vertex_samples_b = 0;
  DistanceWitness a_to_b_witness;
  DistanceWitness b_to_a_witness;
};

// Throws InvalidMeshError "no_faces" when either mesh has no face (with 3 or
// more corners), other InvalidMeshErrors of TriangleBvh / sample_surface,
// OptionError for bad options, CancelledError when `cancel` is set (checked
// every 4096 queries).
SurfaceDistance surface_distance(const PolyMesh& a, const PolyMesh& b,
                                 const SurfaceDistanceOptions& options = {},
                                 const std::atomic<bool>* cancel = nullptr);

}  // namespace qmap
