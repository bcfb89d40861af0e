#include "qmap/surface_distance.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <mutex>
#include <string>
#include <thread>

#include "parallel.h"
#include "qmap/errors.h"
#include "qmap/progress.h"
#include "qmap/raycast/embree_scene.h"

namespace qmap {

namespace {

constexpr std::size_t kMinAutoSamples = 200'000;
constexpr std::size_t kMaxAutoSamples = 2'000'000;
constexpr std::size_t kMaxExplicitSamples = 50'000'000;
constexpr std::size_t kChunk = 4096;  // queries between cancel checks; fixed for determinism

// splitmix64's output function: a bijective mixer whose outputs on the
// counters key + k * gamma form the splitmix64 sequence (good statistical
// quality, and random access by sample index).
inline std::uint64_t mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}
constexpr std::uint64_t kGamma = 0x9e3779b97f4a7c15ull;
inline double unit_double(std::uint64_t x) {
  return static_cast<double>(x >> 11) * 0x1.0p-53;
}

// The samples of one surface, by index, without storing them: sample j < count
// is an area sample, the rest are the used vertices. Any range can be
// generated independently (chunks in parallel) and gives the same points as
// generating everything at once.
class Sampler {
 public:
  Sampler(const std::vector<Vec3>& pos, const FanTriangulation& tris, std::size_t count,
          std::uint64_t seed)
      : pos_(pos), tris_(tris), count_(count) {
    const std::size_t nt = tris.size();
    if (nt == 0) throw InvalidMeshError("no_faces", "the mesh has no face with 3 or more corners");
    // Prefix sums of triangle areas, in triangle order (a fixed summation order).
    cum_.resize(nt + 1);
    cum_[0] = 0;
    for (std::size_t t = 0; t < nt; ++t) {
      const auto& tri = tris.triangles[t];
      const double area = 0.5 * norm(cross(pos[tri[1]] - pos[tri[0]], pos[tri[2]] - pos[tri[0]]));
      cum_[t + 1] = cum_[t] + (std::isfinite(area) ? area : 0.0);
    }
    total_ = cum_[nt];
    if (count > 0 && !(total_ > 0 && std::isfinite(total_)))
      throw InvalidMeshError("zero_area", "the mesh has zero total area: every face is degenerate");

    std::vector<Index> first_face(pos.size(), kInvalidIndex);
    for (std::size_t t = 0; t < nt; ++t)
      for (Index v : tris.triangles[t])
        if (first_face[v] == kInvalidIndex) first_face[v] = tris.face[t];
    for (std::size_t v = 0; v < pos.size(); ++v)
      if (first_face[v] != kInvalidIndex) {
        vertices_.push_back(static_cast<Index>(v));
        vertex_face_.push_back(first_face[v]);
      }

    key_ = mix64(seed ^ 0x243f6a8885a308d3ull);
    offset_ = unit_double(mix64(key_));
  }

  std::size_t size() const { return count_ + vertices_.size(); }
  std::size_t num_area_samples() const { return count_; }
  double area() const { return total_; }

  // Writes samples [begin, end) to points[0, end - begin) (and faces, if not null).
  void generate(std::size_t begin, std::size_t end, Vec3* points, Index* faces) const {
    std::size_t j = begin;
    if (j < count_) {
      const std::size_t area_end = std::min(end, count_);
      // The triangle of sample j: the first t whose samples end after j.
      const std::size_t nt = tris_.size();
      std::size_t lo = 0, hi = nt - 1;
      while (lo < hi) {
        const std::size_t mid = lo + (hi - lo) / 2;
        if (boundary(mid + 1) <= j)
          lo = mid + 1;
        else
          hi = mid;
      }
      for (std::size_t t = lo; t < nt && j < area_end; ++t) {
        const std::size_t tri_end = std::min(area_end, boundary(t + 1));
        if (tri_end <= j) continue;
        const auto& tri = tris_.triangles[t];
        const Vec3 a = pos_[tri[0]];
        const Vec3 ab = pos_[tri[1]] - a;
        const Vec3 ac = pos_[tri[2]] - a;
        for (; j < tri_end; ++j) {
          double s = unit_double(mix64(key_ + (2 * j + 1) * kGamma));
          double r = unit_double(mix64(key_ + (2 * j + 2) * kGamma));
          if (s + r > 1) {  // fold the parallelogram onto the triangle
            s = 1 - s;
            r = 1 - r;
          }
          points[j - begin] = a + ab * s + ac * r;
          if (faces) faces[j - begin] = tris_.face[t];
        }
      }
    }
    for (; j < end; ++j) {
      points[j - begin] = pos_[vertices_[j - count_]];
      if (faces) faces[j - begin] = vertex_face_[j - count_];
    }
  }

 private:
  // Systematic sampling: triangle t gets the samples
  // [boundary(t), boundary(t + 1)), boundary(t) = floor(n * cum[t] / total + offset).
  // Monotone in t (rounding is monotone), boundary(0) = 0, boundary(nt) = count.
  std::size_t boundary(std::size_t t) const {
    if (t + 1 >= cum_.size()) return count_;
    const double x = std::floor(cum_[t] / total_ * static_cast<double>(count_) + offset_);
    return std::min(count_, static_cast<std::size_t>(std::max(0.0, x)));
  }

  const std::vector<Vec3>& pos_;
  const FanTriangulation& tris_;
  std::size_t count_;
  std::vector<double> cum_;
  double total_ = 0;
  std::vector<Index> vertices_;     // used vertices, in index order
  std::vector<Index> vertex_face_;  // the first face of each
  std::uint64_t key_ = 0;
  double offset_ = 0;
};

std::size_t auto_samples(std::size_t triangles) {
  return std::min(kMaxAutoSamples, std::max(kMinAutoSamples, 2 * triangles));
}

struct ChunkResult {
  double sum = 0;     // distances of area samples
  double sum_sq = 0;  // squared distances of area samples
  double max = -1;    // over all samples
  std::size_t argmax = 0;
};

struct Side {
  const Sampler* samples;
  const TriangleBvh* target;
  double slack;  // absolute allowance on the hint bound
  std::size_t first_chunk;
  std::size_t num_chunks;
};

// Queries samples [begin, end) of one side. Consecutive samples are close to
// each other (triangle order), so the distance to the previous answer's
// triangle bounds the next distance, usually tightly, and is passed as
// max_dist: it prunes the traversal without changing the answer
// (closest_point returns the exact minimum for any bound at or above it, and
// we fall back to an unbounded query if the bound failed).
ChunkResult run_chunk(const Side& side, std::size_t begin, std::size_t end, Vec3* buffer) {
  side.samples->generate(begin, end, buffer, nullptr);
  ChunkResult r;
  const TriangleBvh& bvh = *side.target;
  const std::vector<Vec3>& pos = bvh.positions();
  const std::size_t num_area = side.samples->num_area_samples();
  Index hint = kInvalidIndex;  // the previous answer's triangle
  for (std::size_t i = begin; i < end; ++i) {
    const Vec3& p = buffer[i - begin];
    ClosestHit hit;
    if (hint != kInvalidIndex) {
      const auto& tri = bvh.triangle(hint);
      const TrianglePoint tp = closest_point_on_triangle(p, pos[tri[0]], pos[tri[1]], pos[tri[2]]);
      hit = bvh.closest_point(p, std::sqrt(tp.sq_distance) * (1 + 1e-9) + side.slack);
    }
    if (!hit.found()) hit = bvh.closest_point(p);
    if (!hit.found()) continue;  // cannot happen for a non-empty target and finite p
    hint = hit.triangle;
    const double d = std::sqrt(hit.sq_distance);
    if (i < num_area) {
      r.sum += d;
      r.sum_sq += hit.sq_distance;
    }
    if (d > r.max) {
      r.max = d;
      r.argmax = i;
    }
  }
  return r;
}

struct OneSided {
  double max = 0, mean = 0, rms = 0;
  DistanceWitness witness;
};

OneSided reduce(const Side& side, const std::vector<ChunkResult>& chunks) {
  OneSided out;
  double sum = 0, sum_sq = 0, max = -1;
  std::size_t argmax = 0;
  for (std::size_t c = side.first_chunk; c < side.first_chunk + side.num_chunks; ++c) {
    sum += chunks[c].sum;
    sum_sq += chunks[c].sum_sq;
    if (chunks[c].max > max) {
      max = chunks[c].max;
      argmax = chunks[c].argmax;
    }
  }
  const Sampler& s = *side.samples;
  const double n = static_cast<double>(s.num_area_samples());
  if (s.num_area_samples() > 0) {
    out.mean = sum / n;
    out.rms = std::sqrt(sum_sq / n);
  }
  if (max >= 0) {
    out.max = max;
    Vec3 p;
    Index face = kInvalidIndex;
    s.generate(argmax, argmax + 1, &p, &face);
    const ClosestHit hit = side.target->closest_point(p);
    out.witness.sample = p;
    out.witness.closest = hit.point;
    out.witness.sample_face = face;
    out.witness.closest_face = hit.face;
    out.witness.vertex_sample = argmax >= s.num_area_samples();
  }
  return out;
}

double coordinate_scale(const BoundingBox& box) {
  if (box.empty()) return 0;
  return std::max({std::fabs(box.min.x), std::fabs(box.min.y), std::fabs(box.min.z),
                   std::fabs(box.max.x), std::fabs(box.max.y), std::fabs(box.max.z)});
}

}  // namespace

SurfaceSamples sample_surface(const PolyMesh& mesh, std::size_t count, std::uint64_t seed) {
  const FanTriangulation tris = fan_triangulate(mesh);
  const Sampler sampler(mesh.positions, tris, count, seed);
  SurfaceSamples out;
  out.points.resize(sampler.size());
  out.faces.resize(sampler.size());
  out.num_area_samples = sampler.num_area_samples();
  out.area = sampler.area();
  sampler.generate(0, sampler.size(), out.points.data(), out.faces.data());
  return out;
}

SurfaceDistance surface_distance(const PolyMesh& a, const PolyMesh& b,
                                 const SurfaceDistanceOptions& options,
                                 const std::atomic<bool>* cancel) {
  if (options.samples_per_surface > kMaxExplicitSamples)
    throw OptionError("bad_option", "samples_per_surface is " +
                                        std::to_string(options.samples_per_surface) + "; at most " +
                                        std::to_string(kMaxExplicitSamples));
  if (a.num_faces() == 0) throw InvalidMeshError("no_faces", "mesh A has no faces");
  if (b.num_faces() == 0) throw InvalidMeshError("no_faces", "mesh B has no faces");
  check_cancel(cancel);

  const TriangleBvh bvh_a(a);
  if (bvh_a.num_triangles() == 0)
    throw InvalidMeshError("no_faces", "mesh A has no face with 3 or more corners");
  check_cancel(cancel);
  const TriangleBvh bvh_b(b);
  if (bvh_b.num_triangles() == 0)
    throw InvalidMeshError("no_faces", "mesh B has no face with 3 or more corners");
  check_cancel(cancel);

  const std::size_t na = options.samples_per_surface ? options.samples_per_surface
                                                     : auto_samples(bvh_a.num_triangles());
  const std::size_t nb = options.samples_per_surface ? options.samples_per_surface
                                                     : auto_samples(bvh_b.num_triangles());
  // The same sampling as sample_surface(a, na, seed); an independent stream for B.
  const Sampler sa(bvh_a.positions(), bvh_a.triangulation(), na, options.seed);
  const Sampler sb(bvh_b.positions(), bvh_b.triangulation(), nb, mix64(options.seed + kGamma));
  check_cancel(cancel);

  const double scale = std::max(coordinate_scale(bvh_a.bounds()), coordinate_scale(bvh_b.bounds()));
  Side sides[2];
  sides[0] = {&sa, &bvh_b, 1e-9 * scale, 0, (sa.size() + kChunk - 1) / kChunk};
  sides[1] = {&sb, &bvh_a, 1e-9 * scale, sides[0].num_chunks, (sb.size() + kChunk - 1) / kChunk};
  const std::size_t num_chunks = sides[0].num_chunks + sides[1].num_chunks;
  std::vector<ChunkResult> chunks(num_chunks);

  detail::parallel_chunks(num_chunks, 1, options.threads, [&](std::size_t first, std::size_t last) {
    ScopedFlushDenormals ftz;
    std::vector<Vec3> buffer(kChunk);
    for (std::size_t c = first; c < last; ++c) {
      check_cancel(cancel);
      const Side& side = c < sides[1].first_chunk ? sides[0] : sides[1];
      const std::size_t begin = (c - side.first_chunk) * kChunk;
      const std::size_t end = std::min(side.samples->size(), begin + kChunk);
      chunks[c] = run_chunk(side, begin, end, buffer.data());
    }
  });

  const OneSided ab = reduce(sides[0], chunks);
  const OneSided ba = reduce(sides[1], chunks);

  SurfaceDistance r;
  r.a_to_b_max = ab.max;
  r.b_to_a_max = ba.max;
  r.hausdorff = std::max(ab.max, ba.max);
  r.mean_a_to_b = ab.mean;
  r.mean_b_to_a = ba.mean;
  r.mean = 0.5 * (ab.mean + ba.mean);
  r.rms_a_to_b = ab.rms;
  r.rms_b_to_a = ba.rms;
  r.rms = std::sqrt(0.5 * (ab.rms * ab.rms + ba.rms * ba.rms));
  r.samples_a = sa.num_area_samples();
  r.samples_b = sb.num_area_samples();
  r.vertex_samples_a = sa.size() - sa.num_area_samples();
  r.vertex_samples_b = sb.size() - sb.num_area_samples();
  r.a_to_b_witness = ab.witness;
  r.b_to_a_witness = ba.witness;
  return r;
}

}  // namespace qmap
