#include "qmap/simplify.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <thread>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "ordered_worker.h"
#include "qmap/errors.h"
#include "qmap/polyline_corners.h"
#include "qmap/quad_split.h"
#include "qmap/raycast/embree_scene.h"

namespace qmap {
namespace {

using Quad = std::array<Index, 4>;

// A local change to the mesh, proposed before it is applied so that every
// check runs on the result without an undo log.
struct Proposal {
  std::vector<Index> removed;                   // quads removed
  std::vector<Quad> added;                      // quads added
  std::vector<Index> dead;                      // vertices that disappear
  std::vector<std::pair<Index, Index>> merged;  // (dead vertex, survivor)
  std::vector<Index> moved;                     // vertices given a new position
  std::vector<Vec3> moved_pos, moved_normal;
  void clear() {
    removed.clear();
    added.clear();
    dead.clear();
    merged.clear();
    moved.clear();
    moved_pos.clear();
    moved_normal.clear();
  }
};

// The shape of the quads around one vertex.
struct FanShape {
  bool ok = false;  // a single disk (interior) or half-disk (boundary) fan
  bool boundary = false;
  std::size_t quads = 0;
  Index valence() const { return Index(quads + (boundary ? 1 : 0)); }
};

// `qs` are the quads around v (each contains v once). Checks that every edge
// at v is used at most once in each direction and that the quads form one
// chain: a cycle (interior vertex) or a path (boundary vertex). Small fans
// (nearly all of them) use stack buffers and quadratic scans; a large one
// (the pole of a UV sphere, the centre of a fan-triangulated cap: valence 100
// and more in real assets) sorts instead.
// A buffer of k values on the stack when k is small, on the heap otherwise.
template <class T, std::size_t N>
struct SmallBuffer {
  T small[N];
  std::vector<T> big;
  T* get(std::size_t k) {
    if (k <= N) return small;
    big.resize(k);
    return big.data();
  }
};

FanShape fan_shape(Index v, const std::vector<const Quad*>& qs) {
  FanShape s;
  s.quads = qs.size();
  const std::size_t k = qs.size();
  if (k == 0) return s;
  constexpr std::size_t kSmall = 32;
  SmallBuffer<Index, kSmall> nxt_buf, prv_buf;
  Index* nxt = nxt_buf.get(k);
  Index* prv = prv_buf.get(k);
  for (std::size_t j = 0; j < k; ++j) {
    const Quad& q = *qs[j];
    int at = -1;
    for (int i = 0; i < 4; ++i) {
      if (q[i] == v) {
        if (at >= 0) return s;
        at = i;
      }
    }
    if (at < 0) return s;
    nxt[j] = q[(at + 1) % 4];
    prv[j] = q[(at + 3) % 4];
  }
  // follow[j]: the quad whose incoming edge is j's outgoing one, or k;
  // has_pred[j]: some quad's outgoing edge is j's incoming one.
  SmallBuffer<std::size_t, kSmall> follow_buf;
  SmallBuffer<std::uint8_t, kSmall> has_pred_buf;
  std::size_t* follow = follow_buf.get(k);
  std::uint8_t* has_pred = has_pred_buf.get(k);
  std::fill(follow, follow + k, k);
  std::fill(has_pred, has_pred + k, std::uint8_t(0));
  if (k <= kSmall) {
    for (std::size_t a = 0; a < k; ++a)
      for (std::size_t b = a + 1; b < k; ++b)
        if (nxt[a] == nxt[b] || prv[a] == prv[b]) return s;
    for (std::size_t j = 0; j < k; ++j)
      for (std::size_t i = 0; i < k; ++i)
        if (prv[i] == nxt[j]) {
          follow[j] = i;
          has_pred[i] = 1;
        }
  } else {
    std::vector<std::pair<Index, std::size_t>> by_prv(k), by_nxt(k);
    for (std::size_t j = 0; j < k; ++j) {
      by_prv[j] = {prv[j], j};
      by_nxt[j] = {nxt[j], j};
    }
    std::sort(by_prv.begin(), by_prv.end());
    std::sort(by_nxt.begin(), by_nxt.end());
    for (std::size_t j = 1; j < k; ++j)
      if (by_prv[j].first == by_prv[j - 1].first || by_nxt[j].first == by_nxt[j - 1].first)
        return s;
    for (std::size_t j = 0; j < k; ++j) {
      const auto it =
          std::lower_bound(by_prv.begin(), by_prv.end(), std::pair<Index, std::size_t>{nxt[j], 0});
      if (it != by_prv.end() && it->first == nxt[j]) {
        follow[j] = it->second;
        has_pred[it->second] = 1;
      }
    }
  }
  // Starts: quads whose incoming edge (prv -> v) has no quad on the other side.
  std::size_t starts = 0, start = 0;
  for (std::size_t j = 0; j < k; ++j)
    if (!has_pred[j]) {
      ++starts;
      start = j;
    }
  if (starts > 1) return s;
  s.boundary = starts == 1;
  std::size_t cur = start, visited = 1;
  for (;;) {
    const std::size_t found = follow[cur];
    if (found == k || found == start) break;
    cur = found;
    if (++visited > k) return s;
  }
  s.ok = visited == k;
  return s;
}

// A quad's own unit normal: the cross product of its two mid-edge lines
// (defined for non-planar quads too).
Vec3 quad_normal(const Vec3 (&p)[4]) {
  return normalized(cross((p[1] - p[0]) + (p[2] - p[3]), (p[2] - p[1]) + (p[3] - p[0])));
}

// How strictly an operation's quads are judged; the simplifier relaxes the
// judgement phase by phase when nothing more applies.
enum class Judge {
  kSurfaceCorners,  // every corner against the surface normal, and the quad facing it
  kOwnCorners,      // the quad facing the surface; corners against its own normal
  kShapeOnly,       // corners against its own normal only (see valid_geometry)
};

// Corner quality of a quad against a reference normal: the scaled Jacobian
// with the surface normal in place of the quad's own (so a quad folded over
// the surface scores negative even when it is planar and convex).
double quad_quality(const Vec3 (&p)[4], const Vec3& n, Judge judge = Judge::kSurfaceCorners) {
  // Also against the quad's own normal (Knupp's definition, which the
  // metrics report): a quad must be good in both senses.
  const Vec3 own = quad_normal(p);
  if (judge != Judge::kShapeOnly && dot(own, n) <= 0) return -1.0;
  double worst = 1.0;
  for (int i = 0; i < 4; ++i) {
    const Vec3 in = p[i] - p[(i + 3) % 4];
    const Vec3 out = p[(i + 1) % 4] - p[i];
    const double l = norm(in) * norm(out);
    if (!(l > 0)) return -1.0;
    const Vec3 c = cross(in, out);
    const double knupp = dot(c, own);
    // Knupp's sign test: every corner turns the same way as the quad's own
    // normal. Whatever the surface normals say, no operation may leave a quad
    // that fails it (the metrics would call it inverted).
    if (knupp <= 1e-6 * l) return -1.0;
    worst = std::min({worst, judge == Judge::kSurfaceCorners ? dot(c, n) / l : 1.0, knupp / l});
  }
  return worst;
}

// The last phase's judgement (Judge::kShapeOnly): a convex quad scores its
// scaled Jacobian (> 0); a quad with a reflex corner that is still
// star-shaped from its centroid (the four sub-triangles around it, the
// paper's virtual split that the mapping locates points in, all turn the
// quad's way, none degenerate) scores in (kStarFloor, 0); anything else -1.
constexpr double kStarFloor = -0.5;
double shape_quality(const Vec3 (&p)[4]) {
  const double convex = quad_quality(p, Vec3{}, Judge::kShapeOnly);
  if (convex > 0) return convex;
  const Vec3 own = quad_normal(p);
  const Vec3 c = (p[0] + p[1] + p[2] + p[3]) * 0.25;
  double worst = 1.0;
  for (int i = 0; i < 4; ++i) {
    const Vec3 a = p[i] - c, b = p[(i + 1) % 4] - c;
    const double l = norm(a) * norm(b);
    if (!(l > 0)) return -1.0;
    const double t = dot(cross(a, b), own) / l;
    if (t <= 1e-6) return -1.0;
    worst = std::min(worst, t);
  }
  return kStarFloor * (1.0 - worst);
}

// 16 bytes: the queue holds hundreds of thousands of entries and every pop
// walks a root-to-leaf path through them.
struct HeapEntry {
  double cost;
  Index quad;
  std::uint32_t version_diagonal;  // version << 1 | diagonal (0: corners 0-2, 1: corners 1-3)
  std::uint32_t version() const { return version_diagonal >> 1; }
  std::uint8_t diagonal() const { return std::uint8_t(version_diagonal & 1); }
  // Lower cost first, ties by quad: a total order on the entries that count
  // (a quad has at most one entry with its current version), so the order in
  // which operations are tried does not depend on the heap's layout.
  bool before(const HeapEntry& o) const {
    if (cost != o.cost) return cost < o.cost;
    return quad < o.quad;
  }
};

// A 4-ary min-heap: half the depth of a binary heap, and a node's children
// share a cache line.
class QuadHeap {
 public:
  bool empty() const { return v_.empty(); }
  void clear() { v_.clear(); }
  const HeapEntry& top() const { return v_.front(); }
  void push(const HeapEntry& e) {
    std::size_t i = v_.size();
    v_.push_back(e);
    while (i > 0) {
      const std::size_t parent = (i - 1) / 4;
      if (!e.before(v_[parent])) break;
      v_[i] = v_[parent];
      i = parent;
    }
    v_[i] = e;
  }
  void pop() {
    const HeapEntry last = v_.back();
    v_.pop_back();
    const std::size_t n = v_.size();
    if (n == 0) return;
    std::size_t i = 0;
    for (;;) {
      const std::size_t first = 4 * i + 1;
      if (first >= n) break;
      std::size_t best = first;
      const std::size_t end = std::min(first + 4, n);
      for (std::size_t c = first + 1; c < end; ++c)
        if (v_[c].before(v_[best])) best = c;
      if (!v_[best].before(last)) break;
      v_[i] = v_[best];
      i = best;
    }
    v_[i] = last;
  }

 private:
  std::vector<HeapEntry> v_;
};

// M as the simplifier projects onto it: its triangles (as few as the split
// allows, see split_surface_triangles) in a BVH. Built once and shared,
// read-only, by the two region simplifiers of the split phase (Embree's
// point queries on a committed scene are thread-safe).
struct InputSurface {
  explicit InputSurface(const PolyMesh& m)
      : split(split_surface_triangles(m)), bvh(m.positions, split.triangles) {}
  SplitSurface split;
  TriangleBvh bvh;
};

class Simplifier {
 public:
  // `region` (optional): a label per quad of m; with it, this simplifier
  // works only on the quads labelled `own` (the split phase, see
  // simplify_to_base_domain): every other quad is frozen, and so is every
  // vertex of a frozen quad (it neither moves nor goes).
  Simplifier(const PolyMesh& m, const SimplifyOptions& opt, const std::atomic<bool>* cancel,
             std::shared_ptr<const InputSurface> input,
             const std::vector<std::uint8_t>* region = nullptr, std::uint8_t own = 0)
      : opt_(opt), cancel_(cancel), input_(std::move(input)) {
    pos_ = m.positions;
    nrm_.resize(pos_.size());
    vq_.resize(pos_.size());
    valive_.assign(pos_.size(), 1);
    vstamp_.assign(pos_.size(), 0);
    quads_.reserve(m.num_faces() * 3);
    for (std::size_t f = 0; f < m.num_faces(); ++f) {
      const Index* v = m.face_vertices(f);
      add_quad({v[0], v[1], v[2], v[3]});
    }
    // Vertex normals: area-weighted quad normals (the surface normal of M).
    for (std::size_t q = 0; q < quads_.size(); ++q) {
      const Quad& Q = quads_[q];
      const Vec3 n = cross(pos_[Q[2]] - pos_[Q[0]], pos_[Q[3]] - pos_[Q[1]]);
      for (Index v : Q) nrm_[v] += n;
    }
    for (Vec3& n : nrm_) n = normalized(n);
    // The surface's normal field: M's vertex normals, interpolated
    // barycentrically at projected points (smooth across edges and corners,
    // where a triangle normal would be an arbitrary pick).
    surface_normals_ = nrm_;
    boundary_.assign(pos_.size(), 0);
    irregular_.assign(pos_.size(), 0);
    for (std::size_t v = 0; v < pos_.size(); ++v) {
      if (vq_[v].empty()) {
        valive_[v] = 0;
        continue;
      }
      const FanShape s = shape(Index(v));
      boundary_[v] = s.boundary;
      irregular_[v] = is_irregular(s);
      extraordinary_ += irregular_[v];
    }
    diag_ = bounding_box(m).diagonal();
    input_quads_ = std::max<std::size_t>(m.num_faces(), 2);
    detect_boundary_corners();
    if (opt_.feature_angle > 0) detect_features();
    if (region) freeze(*region, own);
    if (opt_.track_points) {
      init_tracking(m);
      start_tracker();
    }
  }

  // The tracking thread, when options and the machine allow one.
  void start_tracker() {
    // (On a single core a second thread would only take turns.)
    if (opt_.track_points && !tracker_.worker && opt_.threads > 1 &&
        std::thread::hardware_concurrency() != 1)
      tracker_.worker = std::make_unique<detail::OrderedWorker<TrackTask>>(
          [this](TrackTask& t) { transfer_points(t); });
  }
  void set_threads(int threads) { opt_.threads = threads; }
  std::size_t quad_ids() const { return quads_.size(); }
  bool stopped_by_distance() const { return stopped_by_distance_; }
  // A copy that goes on as the split phase's second half: what the original
  // did so far is counted there, not twice.
  void forget_history() {
    stats_ = {};
    track_transfers_ = 0;
    track_fallbacks_ = 0;
    keyframes_.clear();
    keyframe_ids_.clear();
  }

  // Split phase: only the quads labelled `own` (by quad id; dead ones are
  // ignored) may change from now on; every other quad is frozen, and so is
  // every vertex of a frozen quad (it neither moves nor goes).
  void freeze(const std::vector<std::uint8_t>& label, std::uint8_t own) {
    qfrozen_.assign(quads_.size(), 0);
    pinned_.assign(pos_.size(), 0);
    frozen_quads_ = 0;
    for (std::size_t q = 0; q < quads_.size(); ++q) {
      if (!qalive_[q] || label[q] == own) continue;
      qfrozen_[q] = 1;
      ++frozen_quads_;
      for (Index v : quads_[q]) pinned_[v] = 1;
    }
    round_start_alive_ = alive_quads_;
  }

  std::size_t feature_edge_count() const { return input_features_; }
  const std::vector<std::array<Index, 2>>& input_feature_edges() const {
    return input_feature_list_;
  }
  std::vector<std::array<Index, 2>> feature_edges_of(const std::vector<Index>& remap) const {
    std::vector<std::array<Index, 2>> out;
    for (std::uint64_t k : features_) {
      const Index a = remap[Index(k >> 32)], b = remap[Index(k & 0xffffffffu)];
      if (a != kInvalidIndex && b != kInvalidIndex) out.push_back({std::min(a, b), std::max(a, b)});
    }
    std::sort(out.begin(), out.end());
    return out;
  }

  std::size_t alive_quads() const { return alive_quads_; }
  std::size_t extraordinary() const { return extraordinary_; }
  const SimplifyStats& stats() const { return stats_; }

  // The alive quads in increasing id order (the order of snapshot()'s faces).
  // (`skip_frozen`: of this region only.)
  std::vector<Index> alive_in_order(bool skip_frozen = false) const {
    std::vector<Index> ids;
    const bool filter = skip_frozen && !qfrozen_.empty();
    const auto wanted = [&](Index q) { return !filter || q >= qfrozen_.size() || !qfrozen_[q]; };
    ids.reserve(filter ? active_quads() : alive_quads_);
    if (alive_list_.size() * 16 > quads_.size()) {
      // Most ids alive (the fine levels): a scan is cheaper than a sort.
      for (std::size_t q = 0; q < quads_.size(); ++q)
        if (qalive_[q] && wanted(Index(q))) ids.push_back(Index(q));
      return ids;
    }
    for (Index q : alive_list_)
      if (wanted(q)) ids.push_back(q);
    std::sort(ids.begin(), ids.end());
    return ids;
  }

  // The alive quads as a mesh (`skip_frozen`: only those of this region).
  PolyMesh snapshot(std::vector<Index>* remap_out = nullptr, bool skip_frozen = false) const {
    PolyMesh out;
    std::vector<Index> remap(pos_.size(), kInvalidIndex);
    const std::vector<Index> ids = alive_in_order(skip_frozen);
    out.face_start.reserve(ids.size() + 1);
    out.corner_vertex.reserve(4 * ids.size());
    for (Index q : ids) {
      for (int i = 0; i < 4; ++i) {
        Index& r = remap[quads_[q][i]];
        if (r == kInvalidIndex) {
          r = Index(out.positions.size());
          out.positions.push_back(pos_[quads_[q][i]]);
        }
        out.corner_vertex.push_back(r);
      }
      out.face_start.push_back(Index(out.corner_vertex.size()));
    }
    if (remap_out) *remap_out = std::move(remap);
    return out;
  }

  // Runs the simplification until a target is met or no operation applies.
  // The quads an operation may still change (all of them outside the split
  // phase: frozen quads never go).
  std::size_t active_quads() const { return alive_quads_ - frozen_quads_; }

  // The split phase: simplifies this region (see the constructor) until it
  // has at most `target` quads or no operation applies in it, with the
  // strictest judgement only (the whole domain sees the relaxed ones), and
  // ends with its current state as a keyframe when keyframes are kept.
  void run_region(std::size_t target, const ProgressFn& progress) {
    split_target_ = std::max<std::size_t>(target, 1);
    region_start_ = active_quads();
    std::string unused_reason;
    bool unused_reached = false;
    run(progress, unused_reason, unused_reached);
    if (opt_.keep_keyframes && changed_since_keyframe_) commit_keyframe();
    finish_tracking();
  }

  // After the split phase, on region 1's simplifier: takes region 2's
  // simplified quads, vertices and tracked points from `b`, and unfreezes
  // everything. Both worked on copies of the same M, each changing only
  // its own quads and the vertices no other quad has, so the union is
  // what one simplifier doing both regions' operations would hold.
  void absorb(Simplifier& b) {
    finish_tracking();
    b.finish_tracking();
    // Both copies share the quad ids below this (the quads when the regions
    // were frozen); B's newer quads get ids here, and tracked points follow.
    const std::size_t input_quads = qfrozen_.size();
    std::vector<std::pair<Index, Index>> added;  // (id in b, id here)
    for (std::size_t q = 0; q < input_quads; ++q)
      if (!b.qfrozen_[q] && !b.qalive_[q] && qalive_[q]) {
        remove_quad(Index(q));
        if (q < host_head_.size()) host_head_[q] = kInvalidIndex;
      }
    for (std::size_t v = 0; v < pos_.size(); ++v)
      if (!b.pinned_[v]) {
        pos_[v] = b.pos_[v];
        nrm_[v] = b.nrm_[v];
        valive_[v] = b.valive_[v];
      }
    for (Index q : b.alive_in_order())
      if (q >= input_quads) added.push_back({q, add_quad(b.quads_[q])});
    for (std::size_t v = 0; v < pos_.size(); ++v) {
      assert(valive_[v] || vq_[v].empty());
      update_vertex(Index(v));
    }
    if (opt_.track_points) {
      tp_host_.resize(quads_.size());
      tp_dev_.resize(quads_.size(), 0.0);
      const auto take = [&](Index from, Index to) {
        tp_host_[to] =
            from < b.tp_host_.size() ? std::move(b.tp_host_[from]) : std::vector<Hosted>{};
        tp_dev_[to] = from < b.tp_dev_.size() ? b.tp_dev_[from] : 0.0;
      };
      // This copy's lists for B's quads are M's, out of date: B's replace
      // them (and those B removed host nothing here either).
      for (std::size_t q = 0; q < input_quads; ++q) {
        if (b.qfrozen_[q]) continue;
        if (b.qalive_[q]) {
          take(Index(q), Index(q));
        } else {
          std::vector<Hosted>().swap(tp_host_[q]);
          tp_dev_[q] = 0;
        }
      }
      for (const auto& [from, to] : added) take(from, to);
      track_transfers_ += b.track_transfers_;
      track_fallbacks_ += b.track_fallbacks_;
    }
    const SimplifyStats& o = b.stats_;
    stats_.collapses += o.collapses;
    stats_.doublets += o.doublets;
    stats_.rotations += o.rotations;
    stats_.polychords += o.polychords;
    stats_.rejected += o.rejected;
    stats_.smoothing_moves += o.smoothing_moves;
    stats_.keyframes_by_distance += o.keyframes_by_distance;
    stats_.keyframes_by_flip += o.keyframes_by_flip;
    stopped_by_distance_ = stopped_by_distance_ || b.stopped_by_distance_;
    qfrozen_.clear();
    pinned_.clear();
    frozen_quads_ = 0;
    split_target_ = 0;  // (run() refills the heap)
  }

  void run(const ProgressFn& progress, std::string& stop_reason, bool& target_reached) {
    const bool has_target = opt_.base_quads > 0 || opt_.max_extraordinary >= 0;
    const bool split = split_target_ > 0;
    auto reached = [&] { return split ? active_quads() <= split_target_ : target_met(); };
    std::size_t ops = 0;
    check_cancel(cancel_);
    if (opt_.keep_keyframes) start_keyframe();
    next_boundary_check_ = active_quads() - active_quads() / 20;
    min_quality_ = opt_.min_quality;
    heap_.clear();
    for (Index q : alive_list_) push_quad(q);
    std::size_t applied_since_refill = 0;
    // (A deviation stop in the split phase ends the whole run.)
    while (!stopped_by_distance_ && !reached() &&
           !(frozen_deviation_ && long(extraordinary_) <= opt_.extraordinary_goal)) {
      if (heap_.empty()) {
        if (split && applied_since_refill == 0) break;
        // Smoothing and rotations change the neighbourhoods of operations
        // that failed before: try everything again while that still helps.
        if (applied_since_refill == 0 && !try_polychords()) {
          // Last phase: accept any unfolded quad. Coarse domains of curved
          // or thin shapes need it; the floor kept the fine levels well shaped.
          if (frozen_deviation_) {
            // (Simplifying on keeps the judgement the domain had when it
            // first deviated: no worse-shaped quads than the stop's.)
            break;
          } else if (min_quality_ > 1e-3) {
            min_quality_ = 1e-3;
          } else if (judge_ == Judge::kSurfaceCorners) {
            judge_ = Judge::kOwnCorners;
          } else if (opt_.corners_only_at_boundary_corners && !corners_moved_ &&
                     too_many_smooth_corners()) {
            // Corners the input already has on a smooth boundary (a disc
            // that is one polygon: every boundary vertex of its split is
            // one) may move, as long as no more of them are made: else such
            // a domain cannot coarsen at all (the disc's fan of 64 thin
            // quads stayed as it was).
            corners_moved_ = true;
          } else if (judge_ == Judge::kOwnCorners && opt_.max_distance <= 0) {
            // Not under a deviation stop (the remesh's default): there a
            // well-shaped domain matters more than the last few quads, and
            // a domain the stop has not ended yet (features hold the shape)
            // would otherwise be coarsened into bad quads.
            enter_shape_only_phase();
          } else if (global_rounds_ < 20 && smooth_everything()) {
            ++global_rounds_;
          } else {
            break;
          }
        }
        applied_since_refill = 0;
        // (Corners move only while there are more than a disc needs.)
        if (corners_moved_ && !too_many_smooth_corners()) corners_moved_ = false;
        for (Index q : alive_list_) push_quad(q);
        continue;
      }
      const HeapEntry e = heap_.top();
      heap_.pop();
      if (!qalive_[e.quad] || (qversion_[e.quad] & 0x7fffffffu) != e.version()) continue;
      if ((++ops & 255) == 0) {
        check_cancel(cancel_);
        // In the split phase, as if the other region went at the same pace.
        const double alive =
            split ? double(active_quads()) * double(round_start_alive_) / double(region_start_)
                  : double(alive_quads_);
        // Never backwards (a split round's estimate may run a little ahead).
        progress_ = std::max(progress_,
                             1.0 - std::log(std::max(alive, 1.0)) / std::log(double(input_quads_)));
        if (progress) progress("simplify", progress_);
      }
      if (try_collapse(e.quad, e.diagonal()) || try_collapse(e.quad, e.diagonal() ^ 1)) {
        ++applied_since_refill;
        maybe_commit_keyframe();
        // Diagonal collapses coarsen the interior only: every time the mesh
        // has lost another 5% of its quads, let the boundary catch up.
        if (active_quads() < next_boundary_check_) {
          next_boundary_check_ = active_quads() - active_quads() / 20;
          if (!split) report_level();
          if (opt_.track_points && opt_.max_distance > 0) {
            finish_tracking();
            tracked_distance_ = tracked_deviation();
            if (tracked_distance_ > opt_.max_distance) {
              // SimplifyOptions::extraordinary_goal: short of it, the places
              // that deviate stay as they are and the rest goes on.
              if (split || opt_.extraordinary_goal < 0 ||
                  long(extraordinary_) <= opt_.extraordinary_goal) {
                stopped_by_distance_ = true;
                break;
              }
              if (freeze_deviating()) next_boundary_check_ = active_quads() - active_quads() / 20;
            }
          }
          min_quality_ = opt_.min_quality;
          balance_boundary();
        }
      } else {
        ++stats_.rejected;
      }
    }
    if (split) return;
    if (frozen_deviation_) {
      // The frozen places are the domain's again.
      stats_.kept_deviating = frozen_quads_;
      qfrozen_.clear();
      pinned_.clear();
      frozen_quads_ = 0;
      stopped_by_distance_ = true;
    }
    if (opt_.valence_collapses && stopped_by_distance_) valence_collapses();
    final_valence_pass();
    if (opt_.track_points && opt_.max_distance > 0) {
      // The deviation as the domain is handed on (the rotations moved points).
      finish_tracking();
      tracked_distance_ = tracked_deviation();
    }
    // With no target, the coarsest domain is what was asked for.
    target_reached = !has_target || reached() || stopped_by_distance_;
    if (stopped_by_distance_ && stats_.kept_deviating > 0) {
      char text[320];
      std::snprintf(text, sizeof text,
                    "the domain deviates from the input by more than %.3g of d_B (%.3g) in "
                    "places; simplified on elsewhere (%zu quads kept where it deviates) toward "
                    "at most %ld extraordinary vertices",
                    opt_.max_distance, tracked_distance_, stats_.kept_deviating,
                    opt_.extraordinary_goal);
      stop_reason = text;
    } else if (stopped_by_distance_) {
      char text[160];
      std::snprintf(text, sizeof text,
                    "the domain deviates from the input by more than %.3g of d_B (%.3g)",
                    opt_.max_distance, tracked_distance_);
      stop_reason = text;
    } else if (!has_target) {
      stop_reason = "coarsest domain the operators allow";
    } else if (target_reached) {
      stop_reason = "target reached";
    } else {
      stop_reason =
          "no operation can simplify further without breaking a guarantee; stopped before the "
          "target";
    }
    if (progress) progress("simplify", 1.0);
  }

 private:
  bool is_irregular(const FanShape& s) const {
    const Index val = s.valence();
    return s.boundary ? (val != 3 && val != 2) : val != 4;
  }

  // Corners of M's boundary loops (polyline_corners at 5% of d_B: a sheet's
  // corners and a slit's ends, not a round hole's or a scan's zigzag). No
  // operation removes them, so the base domain's outline keeps them and the
  // map can stay exact there.
  void detect_boundary_corners() {
    boundary_corner_.assign(pos_.size(), 0);
    // Boundary edges u -> w: no quad has w -> u. next_[u] = w.
    std::vector<Index> next(pos_.size(), kInvalidIndex);
    for (const Quad& Q : quads_)
      for (int i = 0; i < 4; ++i) {
        const Index u = Q[i], w = Q[(i + 1) % 4];
        bool twin = false;
        for (Index q : vq_[w]) {
          const Quad& R = quads_[q];
          for (int j = 0; j < 4 && !twin; ++j) twin = R[j] == w && R[(j + 1) % 4] == u;
          if (twin) break;
        }
        if (!twin) next[u] = w;
      }
    std::vector<std::uint8_t> seen(pos_.size(), 0);
    std::vector<Index> loop;
    std::vector<Vec3> pts;
    for (std::size_t s = 0; s < pos_.size(); ++s) {
      if (next[s] == kInvalidIndex || seen[s]) continue;
      loop.clear();
      for (Index v = Index(s); v != kInvalidIndex && !seen[v]; v = next[v]) {
        seen[v] = 1;
        loop.push_back(v);
      }
      pts.clear();
      for (Index v : loop) pts.push_back(pos_[v]);
      pts.push_back(pos_[loop.front()]);
      for (std::size_t i : polyline_corners(pts, true, 0.05 * diag_)) boundary_corner_[loop[i]] = 1;
      ++boundary_loops_;
    }
  }

  // Smooths every free vertex once; true if any moved.
  bool smooth_everything() {
    const std::size_t before = stats_.smoothing_moves;
    for (std::size_t v = 0; v < pos_.size(); ++v)
      if (valive_[v] && !vq_[v].empty()) smooth_around(Index(v));
    return stats_.smoothing_moves > before;
  }

  // Component labels and the sign of each component's enclosed volume, for
  // the last phase's volume check (closed components only: 0 for an open one).
  void enter_shape_only_phase() {
    judge_ = Judge::kShapeOnly;
    last_phase_quads_.clear();
    for (std::size_t q = 0; q < quads_.size(); ++q)
      if (qalive_[q]) last_phase_quads_.push_back(Index(q));
    // Components of the current domain (the same as the input's: every
    // operation keeps them).
    component_.assign(pos_.size(), kInvalidIndex);
    Index count = 0;
    std::vector<Index> stack;
    for (Index q0 : last_phase_quads_) {
      if (component_[quads_[q0][0]] != kInvalidIndex) continue;
      stack.assign(1, quads_[q0][0]);
      component_[quads_[q0][0]] = count;
      while (!stack.empty()) {
        const Index v = stack.back();
        stack.pop_back();
        for (Index q : vq_[v])
          for (Index w : quads_[q])
            if (component_[w] == kInvalidIndex) {
              component_[w] = count;
              stack.push_back(w);
            }
      }
      ++count;
    }
    std::vector<double> volume(count, 0.0);
    std::vector<std::uint8_t> open(count, 0);
    const Proposal none;
    for (Index q : last_phase_quads_)
      volume[component_[quads_[q][0]]] += proposed_volume_part(none, quads_[q]);
    for (std::size_t v = 0; v < pos_.size(); ++v)
      if (boundary_[v] && component_[v] != kInvalidIndex) open[component_[v]] = 1;
    // 0: an open component, whose volume means nothing.
    input_volume_sign_.resize(count);
    for (Index c = 0; c < count; ++c)
      input_volume_sign_[c] = open[c] ? 0.0 : (volume[c] < 0 ? -1.0 : 1.0);
  }

  Index add_quad(const Quad& q) {
    const Index id = Index(quads_.size());
    if (judge_ == Judge::kShapeOnly) last_phase_quads_.push_back(id);
    quads_.push_back(q);
    qalive_.push_back(1);
    qversion_.push_back(0);
    for (Index v : q) vq_[v].push_back(id);
    alive_slot_.push_back(Index(alive_list_.size()));
    alive_list_.push_back(id);
    ++alive_quads_;
    return id;
  }

  void remove_quad(Index id) {
    qalive_[id] = 0;
    ++qversion_[id];
    for (Index v : quads_[id]) {
      auto& l = vq_[v];
      const auto it = std::find(l.begin(), l.end(), id);
      assert(it != l.end());
      l.erase(it);
    }
    const Index slot = alive_slot_[id], last = alive_list_.back();
    alive_list_[slot] = last;
    alive_slot_[last] = slot;
    alive_list_.pop_back();
    --alive_quads_;
  }

  FanShape shape(Index v) {
    fan_buffer_.clear();
    for (Index q : vq_[v]) fan_buffer_.push_back(&quads_[q]);
    return fan_shape(v, fan_buffer_);
  }

  void push_quad(Index q) {
    if (!qalive_[q] || (q < qfrozen_.size() && qfrozen_[q])) return;
    // One entry per quad, keyed by its shorter diagonal (the collapse tries
    // that one first, then the other).
    const Quad& Q = quads_[q];
    const double d0 = sqr_norm(pos_[Q[0]] - pos_[Q[2]]), d1 = sqr_norm(pos_[Q[1]] - pos_[Q[3]]);
    heap_.push({std::min(d0, d1), q, (qversion_[q] << 1) | (d1 < d0 ? 1u : 0u)});
  }

  // Position/normal of vertex v as the proposal leaves it.
  void proposed(const Proposal& p, Index v, Vec3& x, Vec3& n) const {
    for (std::size_t i = 0; i < p.moved.size(); ++i)
      if (p.moved[i] == v) {
        x = p.moved_pos[i];
        n = p.moved_normal[i];
        return;
      }
    x = pos_[v];
    n = nrm_[v];
  }

  double proposed_quality(const Proposal& p, const Quad& q) const {
    Vec3 x[4], n[4];
    for (int i = 0; i < 4; ++i) proposed(p, q[i], x[i], n[i]);
    const Vec3 ref = normalized(n[0] + n[1] + n[2] + n[3]);
    return judge_ == Judge::kShapeOnly ? shape_quality(x) : quad_quality(x, ref, judge_);
  }

  double current_quality(Index q) const {
    Vec3 x[4];
    Vec3 ref;
    for (int i = 0; i < 4; ++i) {
      x[i] = pos_[quads_[q][i]];
      ref += nrm_[quads_[q][i]];
    }
    return judge_ == Judge::kShapeOnly ? shape_quality(x)
                                       : quad_quality(x, normalized(ref), judge_);
  }

  // Checks every guarantee on the proposal's result.
  bool valid(const Proposal& p, bool relaxed = false, bool allow_doublets = false) {
    return valid_topology(p, allow_doublets) && valid_geometry(p, relaxed);
  }

  // The topological half of valid(): depends on the quads only, not on the
  // positions, so candidates that differ only in positions check it once.
  bool valid_topology(const Proposal& p, bool allow_doublets) {
    if (!qfrozen_.empty() && touches_frozen(p)) return false;
    // Vertices whose fans change.
    // (In no particular order: each is judged, and later updated, alone.)
    touched_.clear();
    next_stamp();
    for (Index q : p.removed)
      for (Index v : quads_[q]) add_once(touched_, v);
    for (const Quad& q : p.added)
      for (Index v : q) add_once(touched_, v);
    std::vector<const Quad*>& qs = fan_buffer_;
    // (corners_only_at_boundary_corners, relaxed: the domain corners on a
    // smooth part of the boundary among these vertices, before and after.)
    int smooth_corners_before = 0, smooth_corners_after = 0;
    for (Index v : touched_) {
      const bool dies = std::find(p.dead.begin(), p.dead.end(), v) != p.dead.end();
      smooth_corners_before += boundary_[v] && vq_[v].size() == 1 && !boundary_corner_[v];
      qs.clear();
      for (Index q : vq_[v])
        if (std::find(p.removed.begin(), p.removed.end(), q) == p.removed.end())
          qs.push_back(&quads_[q]);
      for (const Quad& q : p.added)
        if (q[0] == v || q[1] == v || q[2] == v || q[3] == v) qs.push_back(&q);
      if (dies) {
        if (!qs.empty()) return false;
        continue;
      }
      const FanShape s = fan_shape(v, qs);
      if (!s.ok) return false;
      // Boundary status is kept; a survivor of merges is on the boundary iff
      // one of the merged vertices was.
      bool was_boundary = boundary_[v];
      for (const auto& [dead, survivor] : p.merged)
        if (survivor == v) was_boundary = was_boundary || boundary_[dead];
      if (s.boundary != was_boundary) return false;
      // See SimplifyOptions::corners_only_at_boundary_corners.
      if (opt_.corners_only_at_boundary_corners && s.boundary && s.quads == 1 &&
          !boundary_corner_[v]) {
        if (!corners_moved_ && vq_[v].size() >= 2) return false;
        ++smooth_corners_after;
      }
      // Interior valence 2 (a doublet) only as the transient of a collapse,
      // which removes it at once.
      if (!s.boundary && s.valence() < (allow_doublets ? 2u : 3u)) return false;
    }
    return !corners_moved_ || smooth_corners_after <= smooth_corners_before;
  }

  // A boundary vertex in a single quad where M's boundary has no corner
  // (corners_only_at_boundary_corners): M has them where a face of the input
  // has two boundary edges in a row (a polygon's fan on the boundary).
  std::size_t smooth_corners() const {
    std::size_t n = 0;
    for (std::size_t v = 0; v < pos_.size(); ++v)
      n += valive_[v] && boundary_[v] && vq_[v].size() == 1 && !boundary_corner_[v];
    return n;
  }
  // More of them than a disc needs (four a boundary loop): only then may
  // they move (a domain with its four spread round a disc keeps them).
  bool too_many_smooth_corners() const { return smooth_corners() > 4 * boundary_loops_; }

  bool valid_geometry(const Proposal& p, bool relaxed) {
    if (!pinned_.empty())
      for (std::size_t i = 0; i < p.moved.size(); ++i)
        if (pinned_[p.moved[i]] && !(p.moved_pos[i] == pos_[p.moved[i]])) return false;
    // Geometry: no quad folded over the surface, and none much worse than
    // what it replaces.
    double old_min = 1.0;
    for (Index q : p.removed) old_min = std::min(old_min, current_quality(q));
    // Doublet removals and polychord collapses (tried only when nothing else
    // applies) need only leave unfolded quads; smoothing then improves them.
    double floor = relaxed ? 1e-3 : std::min(min_quality_, std::max(old_min, 1e-3));
    if (judge_ == Judge::kShapeOnly) floor = kStarFloor + 1e-6;
    for (const Quad& q : p.added)
      if (proposed_quality(p, q) < floor) return false;
    // Quads that stay but have a moved corner.
    for (Index v : p.moved)
      for (Index q : vq_[v])
        if (std::find(p.removed.begin(), p.removed.end(), q) == p.removed.end()) {
          const double after = proposed_quality(p, quads_[q]);
          if (after <= -1.0 || after < std::min(floor, current_quality(q))) return false;
        }
    return judge_ != Judge::kShapeOnly || !folds(p);
  }

  // The last phase judges quads without the surface normals: on the coarsest
  // domains of thin limbs the normals under a quad's corners point every
  // way, so "facing the surface" stops every operation there. What keeps the
  // domain a sound surface instead: no two quads that share an edge, one of
  // them new or moved, turn by more than kMaxTurn about it (the domain does
  // not fold onto itself), and a closed component keeps the sign of its
  // enclosed volume (it does not turn inside out).
  static constexpr double kMaxTurnCos = -0.99;  // about 162 degrees

  // The split phase's rule: no operation removes a frozen quad or a vertex of
  // one (a pinned vertex); valid_geometry() keeps pinned vertices in place.
  bool touches_frozen(const Proposal& p) const {
    for (Index q : p.removed)
      if (q < qfrozen_.size() && qfrozen_[q]) return true;
    for (Index v : p.dead)
      if (pinned_[v]) return true;
    return false;
  }
  bool is_pinned(Index v) const { return !pinned_.empty() && pinned_[v]; }

  Vec3 proposed_normal(const Proposal& p, const Quad& q) const {
    Vec3 x[4], n;
    for (int i = 0; i < 4; ++i) proposed(p, q[i], x[i], n);
    return quad_normal(x);
  }

  double proposed_volume_part(const Proposal& p, const Quad& q) const {
    Vec3 x[4], n;
    for (int i = 0; i < 4; ++i) proposed(p, q[i], x[i], n);
    const Vec3 c = (x[0] + x[1] + x[2] + x[3]) * 0.25;
    double v = 0;
    for (int i = 0; i < 4; ++i) v += dot(c, cross(x[i], x[(i + 1) % 4]));
    return v / 6.0;
  }

  bool folds(const Proposal& p) {
    auto removed = [&](Index q) {
      return std::find(p.removed.begin(), p.removed.end(), q) != p.removed.end();
    };
    auto is_moved = [&](Index v) {
      return std::find(p.moved.begin(), p.moved.end(), v) != p.moved.end();
    };
    fold_centres_.clear();
    for (const Quad& q : p.added) fold_centres_.insert(fold_centres_.end(), q.begin(), q.end());
    fold_centres_.insert(fold_centres_.end(), p.moved.begin(), p.moved.end());
    std::sort(fold_centres_.begin(), fold_centres_.end());
    fold_centres_.erase(std::unique(fold_centres_.begin(), fold_centres_.end()),
                        fold_centres_.end());
    for (Index v : fold_centres_) {
      if (std::find(p.dead.begin(), p.dead.end(), v) != p.dead.end()) continue;
      // The quads around v after the proposal, with whether each changed.
      fold_fan_.clear();
      for (Index q : vq_[v])
        if (!removed(q)) {
          const Quad& Q = quads_[q];
          const bool changed = is_moved(Q[0]) || is_moved(Q[1]) || is_moved(Q[2]) || is_moved(Q[3]);
          fold_fan_.push_back({Q, changed});
        }
      for (const Quad& q : p.added)
        if (q[0] == v || q[1] == v || q[2] == v || q[3] == v) fold_fan_.push_back({q, true});
      for (std::size_t i = 0; i < fold_fan_.size(); ++i) {
        const Quad& A = fold_fan_[i].first;
        int ia = 0;
        while (A[ia] != v) ++ia;
        const Index next = A[(ia + 1) % 4];  // the edge (v, next) of A
        for (std::size_t j = 0; j < fold_fan_.size(); ++j) {
          if (j == i || !(fold_fan_[i].second || fold_fan_[j].second)) continue;
          const Quad& B = fold_fan_[j].first;
          int ib = 0;
          while (B[ib] != v) ++ib;
          if (B[(ib + 3) % 4] != next) continue;  // B has the edge (next, v)
          if (dot(proposed_normal(p, A), proposed_normal(p, B)) < kMaxTurnCos) return true;
        }
      }
    }
    // The enclosed volume of the proposal's component.
    Index any = p.moved.empty() ? (p.added.empty() ? kInvalidIndex : p.added[0][0]) : p.moved[0];
    if (any == kInvalidIndex) return false;
    const Index c = component_[any];
    if (input_volume_sign_[c] == 0) return false;
    double volume = 0;
    for (Index q : last_phase_quads_)
      if (qalive_[q] && component_[quads_[q][0]] == c && !removed(q))
        volume += proposed_volume_part(p, quads_[q]);
    for (const Quad& q : p.added) volume += proposed_volume_part(p, q);
    return !(volume * input_volume_sign_[c] > 0);
  }

  // The quads an apply() removed and the ids of those it added (for the
  // keyframe and tracking bookkeeping that follows).
  struct Applied {
    std::vector<Index> added_ids;
    std::vector<Index> removed_ids;
  };

  void apply(const Proposal& p, Applied* log = nullptr) {
    if (log) log->removed_ids = p.removed;
    if (opt_.track_points)
      for (Index v : p.moved) remember_old_position(v);
    for (Index q : p.removed) remove_quad(q);
    for (std::size_t i = 0; i < p.moved.size(); ++i) {
      pos_[p.moved[i]] = p.moved_pos[i];
      nrm_[p.moved[i]] = p.moved_normal[i];
    }
    for (Index v : p.dead) valive_[v] = 0;
    changed_since_keyframe_ = true;
    new_quads_.clear();
    for (const Quad& q : p.added) new_quads_.push_back(add_quad(q));
    if (log) log->added_ids = new_quads_;
    for (Index v : touched_) update_vertex(v);
    for (Index q : new_quads_) push_quad(q);
  }

  void update_vertex(Index v) {
    extraordinary_ -= irregular_[v];
    irregular_[v] = 0;
    if (!valive_[v]) return;
    const FanShape s = shape(v);
    boundary_[v] = s.boundary;
    irregular_[v] = is_irregular(s);
    extraordinary_ += irregular_[v];
  }

  // Closest point on the input surface M and its normal.
  // `bound`: a distance within which the surface is known to lie (a smaller
  // search radius makes the BVH query cheaper).
  static constexpr double kFirstSearch = 0.1;
  void project(const Vec3& x, Vec3& p, Vec3& n, double bound = HUGE_VAL) const {
    // Points moved along the surface's tangent plane are usually much nearer
    // to it than the bound: a small first search (exact whenever it finds
    // anything) visits far fewer BVH nodes.
    ClosestHit h;
    if (bound < HUGE_VAL) h = input_->bvh.closest_point(x, kFirstSearch * bound + 1e-12 * diag_);
    if (!h.found()) h = input_->bvh.closest_point(x, bound * (1 + 1e-9) + 1e-12 * diag_);
    if (!h.found()) h = input_->bvh.closest_point(x);
    p = h.point;
    // The normal field is M's, interpolated over M's own (fan) triangles.
    const SplitSurface::Fine f = input_->split.fine(h.triangle, h.barycentric);
    const auto& t = f.corners;
    n = normalized(surface_normals_[t[0]] * f.weights[0] + surface_normals_[t[1]] * f.weights[1] +
                   surface_normals_[t[2]] * f.weights[2]);
    if (sqr_norm(n) == 0) {
      const auto& P = input_->bvh.positions();
      n = normalized(cross(P[t[1]] - P[t[0]], P[t[2]] - P[t[0]]));
    }
  }

  // Replaces every quad around `from` by a copy using `to` instead.
  void rewrite_fan(Proposal& p, Index from, Index to, Index skip_quad) {
    for (Index q : vq_[from]) {
      if (q == skip_quad) continue;
      if (std::find(p.removed.begin(), p.removed.end(), q) != p.removed.end()) continue;
      p.removed.push_back(q);
      Quad nq = quads_[q];
      for (Index& v : nq)
        if (v == from) v = to;
      p.added.push_back(nq);
    }
  }

  // Diagonal collapse (quad-mesh simplification's "quad collapse"): merge the
  // two corners of a diagonal, removing the quad; then remove the doublets it
  // leaves at the other two corners.
  // --- Feature curves ----------------------------------------------------
  static std::uint64_t edge_key(Index a, Index b) {
    if (a > b) std::swap(a, b);
    return (std::uint64_t(a) << 32) | b;
  }
  bool is_feature(Index a, Index b) const {
    return !features_.empty() && features_.count(edge_key(a, b)) > 0;
  }

  void detect_features() {
    const double cos_limit = std::cos(opt_.feature_angle * 3.14159265358979323846 / 180.0);
    for (std::size_t q = 0; q < quads_.size(); ++q) {
      const Quad& Q = quads_[q];
      const Vec3 nq = normalized(cross(pos_[Q[2]] - pos_[Q[0]], pos_[Q[3]] - pos_[Q[1]]));
      for (int i = 0; i < 4; ++i) {
        int j = 0;
        const Index r = across(Index(q), i, j);
        if (r == kInvalidIndex || r < q) continue;
        const Quad& R = quads_[r];
        const Vec3 nr = normalized(cross(pos_[R[2]] - pos_[R[0]], pos_[R[3]] - pos_[R[1]]));
        if (dot(nq, nr) < cos_limit) features_.insert(edge_key(Q[i], Q[(i + 1) % 4]));
      }
    }
    input_features_ = features_.size();
    for (std::uint64_t k : features_)
      input_feature_list_.push_back({Index(k >> 32), Index(k & 0xffffffffu)});
    std::sort(input_feature_list_.begin(), input_feature_list_.end());
    fdeg_.assign(pos_.size(), 0);
    for (std::uint64_t k : features_) {
      ++fdeg_[Index(k >> 32)];
      ++fdeg_[Index(k & 0xffffffffu)];
    }
  }
  // Vertices on a feature curve do not move; corners of the curve network
  // (one or three and more feature edges) are never removed.
  bool on_feature(Index v) const { return !fdeg_.empty() && fdeg_[v] > 0; }
  bool feature_corner(Index v) const { return on_feature(v) && fdeg_[v] != 2; }

  bool target_met() const {
    return (opt_.base_quads > 0 && alive_quads_ <= opt_.base_quads) ||
           (opt_.max_extraordinary >= 0 && extraordinary_ <= std::size_t(opt_.max_extraordinary));
  }

  // --- Polychord collapse ------------------------------------------------
  // The quad across the edge (q[i] -> q[i+1]) of quad q, and the index of the
  // same edge in it; kInvalidIndex on the boundary.
  Index across(Index q, int i, int& j) const {
    const Index u = quads_[q][i], w = quads_[q][(i + 1) % 4];
    for (Index r : vq_[u]) {
      if (r == q) continue;
      const Quad& R = quads_[r];
      for (int k = 0; k < 4; ++k)
        if (R[k] == w && R[(k + 1) % 4] == u) {
          j = k;
          return r;
        }
    }
    return kInvalidIndex;
  }

  struct Polychord {
    std::vector<Index> quads;
    std::vector<std::pair<Index, Index>> edges;  // transverse edges, in order
    bool closed = false;
    double cost = 0;
  };

  // The polychord through the transverse edge i of quad q. Returns false for
  // a self-intersecting one (a quad crossed twice).
  bool trace_polychord(Index q, int i, Polychord& pc) const {
    pc = {};
    // Walk backward first to find one end (or the whole ring).
    Index cq = q;
    int ci = i;
    for (std::size_t steps = 0;; ++steps) {
      int j = 0;
      const Index r = across(cq, ci, j);
      if (r == kInvalidIndex) break;  // cq's edge ci is on the boundary: an end
      // In r the shared edge is j; the strip continues through r's opposite edge.
      cq = r;
      ci = (j + 2) % 4;
      if (cq == q && ci == i) {
        pc.closed = true;
        break;
      }
      if (steps > quads_.size()) return false;
    }
    // Now walk forward from (cq, ci): record edge ci, cross to the opposite edge.
    const Index start_q = cq;
    const int start_i = ci;
    for (;;) {
      const Quad& Q = quads_[cq];
      if (std::find(pc.quads.begin(), pc.quads.end(), cq) != pc.quads.end()) {
        if (pc.closed && cq == start_q) break;
        return false;  // crosses itself
      }
      pc.quads.push_back(cq);
      pc.edges.push_back({Q[ci], Q[(ci + 1) % 4]});
      const int oi = (ci + 2) % 4;
      int j = 0;
      const Index r = across(cq, oi, j);
      if (r == kInvalidIndex) {
        pc.edges.push_back({Q[oi], Q[(oi + 1) % 4]});
        break;
      }
      cq = r;
      ci = j;
      if (pc.closed && cq == start_q && ci == start_i) break;
      if (pc.quads.size() > quads_.size()) return false;
    }
    double len = 0;
    for (const auto& [x, y] : pc.edges) len += norm(pos_[x] - pos_[y]);
    pc.cost = len / double(pc.edges.size());
    return true;
  }

  // Collapses a polychord: every transverse edge (x, y) merges into one
  // vertex and the strip's quads disappear.
  bool try_collapse_polychord(const Polychord& pc) {
    Proposal& p = proposal_;
    p.clear();
    // Each vertex may be in one pair only (else merges would chain).
    std::vector<Index> seen;
    for (const auto& [x, y] : pc.edges) {
      seen.push_back(x);
      seen.push_back(y);
    }
    std::sort(seen.begin(), seen.end());
    if (std::adjacent_find(seen.begin(), seen.end()) != seen.end()) return false;
    // Feature curves: the two longitudinal edges of a strip quad merge, so at
    // most one of them may be a feature edge (its curve vertices survive, so
    // the curve keeps that edge); a transverse feature edge shortens its
    // curve, which is allowed between two plain curve vertices (the survivor
    // stays put).
    if (!features_.empty()) {
      for (Index q : pc.quads) {
        const Quad& Q = quads_[q];
        int longitudinal = 0;
        for (int i = 0; i < 4; ++i) {
          const Index u = Q[i], w = Q[(i + 1) % 4];
          if (!is_feature(u, w)) continue;
          bool transverse = false;
          for (const auto& [x, y] : pc.edges)
            transverse = transverse || edge_key(x, y) == edge_key(u, w);
          longitudinal += !transverse;
        }
        if (longitudinal > 1) return false;
      }
    }
    feature_moves_.clear();
    std::unordered_map<Index, Index> survivor;
    for (std::size_t k = 0; k < pc.edges.size(); ++k) {
      auto [x, y] = pc.edges[k];
      const bool end_edge = !pc.closed && (k == 0 || k + 1 == pc.edges.size());
      if (boundary_[x] && boundary_[y] && !end_edge) return false;  // would pinch
      if (boundary_[y] && !boundary_[x]) std::swap(x, y);
      // A corner of the input's boundary survives (in place: a boundary
      // survivor does not move).
      if (boundary_corner_[y] && !boundary_corner_[x]) std::swap(x, y);
      if (on_feature(x) || on_feature(y)) {
        if (is_feature(x, y)) {
          if (feature_corner(x) && feature_corner(y)) return false;
          if (feature_corner(y)) std::swap(x, y);
          if (boundary_[y] && !boundary_[x]) return false;
          feature_moves_.push_back({y, x});
        } else {
          if (on_feature(x) && on_feature(y)) return false;  // two curves would touch
          if (on_feature(y)) {
            if (boundary_[x]) return false;
            std::swap(x, y);
          }
        }
      }
      if (boundary_corner_[y]) return false;
      survivor[y] = x;
      p.dead.push_back(y);
      p.merged.push_back({y, x});
      p.moved.push_back(x);
      if (boundary_[x] || on_feature(x)) {
        p.moved_pos.push_back(pos_[x]);
        p.moved_normal.push_back(nrm_[x]);
      } else {
        Vec3 mx, mn;
        project((pos_[x] + pos_[y]) * 0.5, mx, mn, 0.5 * norm(pos_[x] - pos_[y]));
        p.moved_pos.push_back(mx);
        p.moved_normal.push_back(mn);
      }
    }
    p.removed = pc.quads;
    std::vector<Index> rewrite;
    for (const auto& [dead, surv] : p.merged)
      for (Index q : vq_[dead]) rewrite.push_back(q);
    std::sort(rewrite.begin(), rewrite.end());
    rewrite.erase(std::unique(rewrite.begin(), rewrite.end()), rewrite.end());
    for (Index q : rewrite) {
      if (std::find(pc.quads.begin(), pc.quads.end(), q) != pc.quads.end()) continue;
      Quad nq = quads_[q];
      for (Index& v : nq) {
        const auto it = survivor.find(v);
        if (it != survivor.end()) v = it->second;
      }
      p.removed.push_back(q);
      p.added.push_back(nq);
    }
    if (!valid(p, true)) {
      // Second try: every pair merges onto its survivor's position (the
      // strip folds onto one side instead of its middle).
      for (std::size_t i = 0; i < p.moved.size(); ++i) {
        p.moved_pos[i] = pos_[p.moved[i]];
        p.moved_normal[i] = nrm_[p.moved[i]];
      }
      if (!valid(p, true)) return false;
    }
    apply(p, &rotate_log_);
    rehost(rotate_log_.removed_ids, rotate_log_.added_ids);
    // The transverse feature edge (y, x) is gone; y's other feature edges now
    // end at x.
    for (const auto& [y, x] : feature_moves_) {
      features_.erase(edge_key(x, y));
      --fdeg_[x];
      --fdeg_[y];
      std::vector<std::uint64_t> moved;
      for (Index q : vq_[x])
        for (Index w : quads_[q])
          if (w != x && features_.count(edge_key(y, w))) moved.push_back(edge_key(y, w));
      std::sort(moved.begin(), moved.end());  // each w shows up in two quads
      moved.erase(std::unique(moved.begin(), moved.end()), moved.end());
      for (std::uint64_t k : moved) {
        const Index w = Index(k >> 32) == y ? Index(k & 0xffffffffu) : Index(k >> 32);
        features_.erase(k);
        --fdeg_[y];
        if (features_.insert(edge_key(x, w)).second)
          ++fdeg_[x];
        else
          --fdeg_[w];
      }
    }
    ++stats_.polychords;
    for (const auto& [dead, surv] : p.merged) smooth_around(surv);
    return true;
  }

  // Boundary loops and feature curves keep every vertex under diagonal
  // collapses. When their edges have become much shorter than the interior's,
  // collapse polychords that start on such an edge (each removes a vertex at
  // each boundary end, or shortens the curves it crosses), shortest first,
  // until the two scales match again.
  void balance_boundary() {
    double interior = 0, boundary = 0;
    std::size_t ni = 0;
    std::vector<std::pair<double, std::pair<Index, int>>> starts;
    for (Index q : alive_in_order(true)) {
      const Quad& Q = quads_[q];
      for (int i = 0; i < 4; ++i) {
        const double len = norm(pos_[Q[i]] - pos_[Q[(i + 1) % 4]]);
        int j = 0;
        const bool on_boundary =
            boundary_[Q[i]] && boundary_[Q[(i + 1) % 4]] && across(Index(q), i, j) == kInvalidIndex;
        // Feature edges are seen from both quads; count them once.
        const bool feature =
            !on_boundary && is_feature(Q[i], Q[(i + 1) % 4]) && Q[i] < Q[(i + 1) % 4];
        if (on_boundary || feature) {
          boundary += len;
          starts.push_back({len, {Index(q), i}});
        } else {
          interior += len;
          ++ni;
        }
      }
    }
    if (starts.empty() || ni == 0) return;
    const double mean_b = boundary / double(starts.size()), mean_i = interior / double(ni);
    if (mean_b > 0.5 * mean_i) return;
    std::sort(starts.begin(), starts.end());
    // Each collapse shortens a loop by 2 edges; aim at the interior's scale.
    std::size_t budget = std::size_t(double(starts.size()) * (1.0 - mean_b / mean_i) / 2.0);
    Polychord pc;
    for (const auto& [len, start] : starts) {
      if (budget == 0 || target_met()) break;
      check_cancel(cancel_);
      if (!qalive_[start.first]) continue;
      if (!trace_polychord(start.first, start.second, pc)) continue;
      if (pc.quads.size() > 64) continue;  // keep each step local
      if (try_collapse_polychord(pc)) {
        maybe_commit_keyframe();
        --budget;
      }
    }
  }

  // One round: every polychord, narrowest first; each is traced again when
  // its turn comes (earlier collapses change the strips). True if any collapsed.
  bool try_polychords() {
    std::vector<std::uint8_t> seen(quads_.size() * 4, 0);
    std::vector<std::pair<double, std::pair<Index, int>>> order;
    Polychord pc;
    for (std::size_t q = 0; q < quads_.size(); ++q) {
      if (!qalive_[q]) continue;
      for (int i = 0; i < 2; ++i) {
        if (seen[q * 4 + i]) continue;
        if (!trace_polychord(Index(q), i, pc)) {
          seen[q * 4 + i] = 1;
          continue;
        }
        // Mark both parities of each strip quad's transverse edges as seen.
        for (Index s : pc.quads)
          for (int k = 0; k < 4; ++k) {
            const Quad& S = quads_[s];
            for (const auto& [x, y] : pc.edges)
              if (S[k] == x && S[(k + 1) % 4] == y) {
                seen[s * 4 + (k % 2)] = 1;
              }
          }
        seen[q * 4 + i] = 1;
        order.push_back({pc.cost, {Index(q), i}});
      }
    }
    std::sort(order.begin(), order.end());
    bool any = false;
    for (const auto& [cost, start] : order) {
      check_cancel(cancel_);
      if (target_met()) break;
      if (!qalive_[start.first]) continue;
      if (!trace_polychord(start.first, start.second, pc)) continue;
      if (try_collapse_polychord(pc)) {
        maybe_commit_keyframe();
        any = true;
      }
    }
    return any;
  }

  bool try_collapse(Index q, std::uint8_t d) {
    const Quad Q = quads_[q];
    Index a = Q[d], c = Q[d + 2];
    // A boundary or feature vertex survives in place, as does a pinned one
    // (split phase); two such never merge across a quad.
    const auto fixed = [&](Index v) { return boundary_[v] || on_feature(v) || is_pinned(v); };
    if (fixed(a) && fixed(c)) return false;
    if (fixed(c)) std::swap(a, c);
    Proposal& p = proposal_;
    p.clear();
    p.removed.push_back(q);
    rewrite_fan(p, c, a, q);
    p.dead.push_back(c);
    p.merged.push_back({c, a});
    // Candidate positions for the merged vertex, best first: the midpoint of
    // the diagonal, the centroid of the merged fan's quads, either end. The
    // first one that passes every check is taken.
    p.moved.push_back(a);
    p.moved_pos.push_back({});
    p.moved_normal.push_back({});
    // In the relaxed phases (coarse domains, where every collapse counts) two
    // more points along the diagonal are tried.
    cand_.clear();
    auto add = [&](const Vec3& x, Index v) { cand_.push_back({x, v}); };
    const bool a_fixed = fixed(a);
    if (a_fixed) {
      add(pos_[a], a);
    } else {
      add((pos_[a] + pos_[c]) * 0.5, kInvalidIndex);
      Vec3 centroid;
      for (const Quad& nq : p.added)
        for (Index v : nq)
          if (v != a) centroid += pos_[v];
      if (!p.added.empty()) add(centroid / (3.0 * double(p.added.size())), kInvalidIndex);
      if (min_quality_ < opt_.min_quality) {
        add(pos_[a] * 0.75 + pos_[c] * 0.25, kInvalidIndex);
        add(pos_[a] * 0.25 + pos_[c] * 0.75, kInvalidIndex);
      }
      if (judge_ == Judge::kShapeOnly) {
        // The last phase's domains are coarse and every collapse counts:
        // search wider, over the diagonal, the merged fan's quad centroids
        // and the midpoints of its edges (each projected onto the surface).
        for (double t : {0.1, 0.4, 0.6, 0.9}) add(pos_[a] * (1 - t) + pos_[c] * t, kInvalidIndex);
        for (const Quad& nq : p.added) {
          Vec3 qc;
          for (Index v : nq) qc += v == a ? (pos_[a] + pos_[c]) * 0.5 : pos_[v];
          add(qc * 0.25, kInvalidIndex);
          for (int i = 0; i < 4; ++i)
            if (nq[i] == a) {
              add((pos_[a] + pos_[nq[(i + 1) % 4]]) * 0.5, kInvalidIndex);
              add((pos_[c] + pos_[nq[(i + 1) % 4]]) * 0.5, kInvalidIndex);
            }
        }
      }
      add(pos_[a], a);
      add(pos_[c], c);
    }
    // The two side corners lose quad q; an interior one left with two quads
    // is a doublet, removed in the same step (its two quads become one). The
    // checks below judge that final state, not the transient with the
    // doublet's two quads folded onto each other (a collapse next to the
    // centre of a split triangle always makes one).
    int doublets = 0;
    for (int k : {1, 3}) {
      const Index b = Q[(d + k) % 4];
      if (boundary_[b] || vq_[b].size() != 3) continue;
      if (on_feature(b) || !fold_doublet(p, b)) return false;
      ++doublets;
    }
    if (!valid_topology(p, false)) return false;
    bool ok = false;
    for (std::size_t i = 0; i < cand_.size() && !ok; ++i) {
      const auto& [x, at] = cand_[i];
      if (at != kInvalidIndex) {
        p.moved_pos[0] = pos_[at];
        p.moved_normal[0] = nrm_[at];
      } else {
        // a is on the surface, so the surface is within |candidate - a|.
        project(x, p.moved_pos[0], p.moved_normal[0], norm(x - pos_[a]));
      }
      ok = valid_geometry(p, false);
    }
    if (!ok) return false;
    apply(p, &collapse_log_);
    ++stats_.collapses;
    stats_.doublets += std::size_t(doublets);
    rehost(collapse_log_.removed_ids, collapse_log_.added_ids);
    improve_valences_around(a);
    smooth_around(a);
    return true;
  }

  // Folds the removal of the doublet at b into proposal p (whose result
  // leaves b with two quads): b dies and its two quads, as p leaves them,
  // become one. False when they do not form a doublet.
  bool fold_doublet(Proposal& p, Index b) {
    // The two quads at b after p: rewritten ones from p.added, or kept ones.
    int added_at[2] = {-1, -1};
    Index kept[2] = {kInvalidIndex, kInvalidIndex};
    Quad quad[2];
    int n = 0;
    for (std::size_t i = 0; i < p.added.size(); ++i) {
      const Quad& q = p.added[i];
      if (q[0] != b && q[1] != b && q[2] != b && q[3] != b) continue;
      if (n == 2) return false;
      added_at[n] = int(i);
      quad[n++] = q;
    }
    for (Index q : vq_[b]) {
      if (std::find(p.removed.begin(), p.removed.end(), q) != p.removed.end()) continue;
      if (n == 2) return false;
      kept[n] = q;
      quad[n++] = quads_[q];
    }
    if (n != 2) return false;
    const Quad& A = quad[0];
    const Quad& B = quad[1];
    int i = 0, j = 0;
    while (A[i] != b) ++i;
    while (B[j] != b) ++j;
    const Index pv = A[(i + 1) % 4], m1 = A[(i + 2) % 4], r = A[(i + 3) % 4];
    if (B[(j + 1) % 4] != r || B[(j + 3) % 4] != pv) return false;
    const Index m2 = B[(j + 2) % 4];
    if (m1 == m2 || m1 == b || m2 == b) return false;
    const Quad merged = {pv, m1, r, m2};
    // Erase the added ones from the back so that indices stay valid.
    for (int k = 1; k >= 0; --k)
      if (added_at[k] >= 0) p.added.erase(p.added.begin() + added_at[k]);
    for (Index q : kept)
      if (q != kInvalidIndex) p.removed.push_back(q);
    p.added.push_back(merged);
    p.dead.push_back(b);
    return true;
  }

  // --- Tracking M's points through every operation -----------------------
  // Every vertex and quad centroid of M is hosted by a current quad, as a
  // sub-triangle (corners k, k+1, centroid) and weights. An operation (or a
  // smoothing move) replaces a few quads by others over the same rim: both
  // sides are projected onto the plane of the old side and, when neither
  // projection flips a sub-triangle, a point goes to the new sub-triangle
  // under its projection. Both sides triangulate the same planar polygon, so
  // the map is a bijection, and it is geometric (points stay where they are
  // on the surface). A side that flips (a strongly curved region, a closed
  // polychord's ring) falls back to closest points in 3D.
  struct Tracked {
    Index quad;
    int k;
    double w0, w1;
  };
  // A point as its host quad's list keeps it. The location lives in the list
  // rather than in a table indexed by point: a transfer then reads and writes
  // the points of a region contiguously instead of scattered over the table.
  struct Hosted {
    Index id;
    int k;
    double w0, w1;
  };

 public:
  // Where every tracked point is now (kInvalidIndex quad: not tracked).
  std::vector<Tracked> tracked() const {
    std::vector<Tracked> out = tp_lost_;
    for (std::size_t q = 0; q < tp_host_.size(); ++q)
      for (const Hosted& h : tp_host_[q]) out[h.id] = {Index(q), h.k, h.w0, h.w1};
    return out;
  }
  // Where every tracked point is on snapshot()'s faces (the alive quads in
  // id order; an untracked point or one on no alive quad: kInvalidIndex).
  std::vector<TrackedLocation> tracked_on_snapshot() const {
    std::unordered_map<Index, Index> face;
    const std::vector<Index> alive = alive_in_order();
    for (std::size_t f = 0; f < alive.size(); ++f) face.emplace(alive[f], Index(f));
    const std::vector<Tracked> points = tracked();
    std::vector<TrackedLocation> out;
    out.reserve(points.size());
    for (const Tracked& t : points) {
      const auto it = t.quad == kInvalidIndex ? face.end() : face.find(t.quad);
      out.push_back(it == face.end() ? TrackedLocation{}
                                     : TrackedLocation{it->second, t.k, t.w0, t.w1});
    }
    return out;
  }
  // SimplifyOptions::on_level, with the domain as it is now.
  void report_level() {
    if (!opt_.on_level || !opt_.track_points) return;
    if (level_quads_ == 0) level_quads_ = input_quads_;
    if (2 * alive_quads_ > level_quads_) return;
    level_quads_ = alive_quads_;
    finish_tracking();
    std::vector<Index> remap;
    const PolyMesh domain = snapshot(&remap);
    const std::vector<TrackedLocation> at = tracked_on_snapshot();
    opt_.on_level(DomainLevel{domain, at, ids_of(remap, domain.num_vertices()), alive_in_order(),
                              steps_reported_});
  }
  std::size_t tracked_transfers() const { return track_transfers_; }
  std::size_t steps_reported() const { return steps_reported_; }
  std::size_t tracked_fallbacks() const { return track_fallbacks_; }

 private:
  void init_tracking(const PolyMesh& m) {
    surface_vertices_ = m.num_vertices();
    const std::size_t centroids = opt_.track_centroids ? m.num_faces() : 0;
    tp_lost_.assign(m.num_vertices() + centroids, Tracked{kInvalidIndex, 0, 0, 0});
    tp_host_.assign(quads_.size(), {});
    tp_dev_.assign(quads_.size(), 0.0);  // every point at its own vertex
    for (std::size_t v = 0; v < m.num_vertices(); ++v) {
      if (vq_[v].empty()) continue;
      const Index q = vq_[v].front();
      int k = 0;
      while (quads_[q][k] != v) ++k;
      tp_host_[q].push_back({Index(v), k, 1, 0});
    }
    for (std::size_t f = 0; f < centroids; ++f)
      tp_host_[f].push_back({Index(m.num_vertices() + f), 0, 0, 0});
  }

  // The position a vertex had before the current group of operations, kept
  // on its first move only. A slot per vertex instead of a hash map: the
  // lookups run for every corner of every quad a group touches.
  void remember_old_position(Index v) {
    if (group_old_slot_.size() < pos_.size()) group_old_slot_.resize(pos_.size(), -1);
    if (group_old_slot_[v] >= 0) return;
    group_old_slot_[v] = std::int32_t(group_old_.size());
    group_old_.push_back({v, pos_[v]});
  }
  void track_group(const std::vector<Index>& removed, const std::vector<Index>& added) {
    std::vector<Index>& before = track_before_;
    std::vector<Index>& after = track_after_;
    std::vector<Index>& added_sorted = track_added_;
    before.clear();
    after.clear();
    added_sorted.assign(added.begin(), added.end());
    std::sort(added_sorted.begin(), added_sorted.end());
    const auto was_added = [&](Index q) {
      return std::binary_search(added_sorted.begin(), added_sorted.end(), q);
    };
    for (Index q : removed)
      if (!qalive_[q] && !was_added(q)) before.push_back(q);
    for (Index q : added)
      if (qalive_[q]) after.push_back(q);
    // Quads that stayed but have a corner that moved (a polychord's
    // survivors) changed shape: they belong to both sides. (Not a frozen
    // quad of the split phase: its corners never move, and its points
    // belong to another region's simplifier.)
    for (const auto& [v, unused] : group_old_) {
      (void)unused;
      if (!valive_[v]) continue;
      for (Index q : vq_[v])
        if (!was_added(q) && !(q < qfrozen_.size() && qfrozen_[q])) {
          before.push_back(q);
          after.push_back(q);
        }
    }
    const auto old_pos = [&](Index v) {
      const std::int32_t s = v < group_old_slot_.size() ? group_old_slot_[v] : -1;
      return s >= 0 ? group_old_[s].second : pos_[v];
    };
    submit_transfer(old_pos);
    for (const auto& [v, unused] : group_old_) {
      (void)unused;
      group_old_slot_[v] = -1;
    }
    group_old_.clear();
  }

  void track_move(Index v, const Vec3& old_p) {
    track_before_.assign(vq_[v].begin(), vq_[v].end());
    track_after_.assign(vq_[v].begin(), vq_[v].end());
    const auto old_pos = [&](Index w) { return w == v ? old_p : pos_[w]; };
    submit_transfer(old_pos);
  }

  // One transfer of tracked points, self-contained: the quads of the old
  // side with their corners where they were, those of the new side where
  // they are, each list sorted by quad id.
  struct TrackQuad {
    Index id;
    Quad v;
    std::array<Vec3, 4> p;
  };
  struct TrackTask {
    std::vector<TrackQuad> before, after;
  };

  // The transfer from the quads in track_before_ (corners at old_pos) to
  // those in track_after_ (at pos_), as a task.
  template <class OldPos>
  void submit_transfer(const OldPos& old_pos) {
    std::vector<Index>& before = track_before_;
    std::vector<Index>& after = track_after_;
    std::sort(before.begin(), before.end());
    before.erase(std::unique(before.begin(), before.end()), before.end());
    std::sort(after.begin(), after.end());
    after.erase(std::unique(after.begin(), after.end()), after.end());
    TrackTask& t = track_task_;
    t.before.resize(before.size());
    t.after.resize(after.size());
    for (std::size_t j = 0; j < before.size(); ++j) {
      TrackQuad& e = t.before[j];
      e.id = before[j];
      e.v = quads_[before[j]];
      for (int i = 0; i < 4; ++i) e.p[i] = old_pos(e.v[i]);
    }
    for (std::size_t j = 0; j < after.size(); ++j) {
      TrackQuad& e = t.after[j];
      e.id = after[j];
      e.v = quads_[after[j]];
      for (int i = 0; i < 4; ++i) e.p[i] = pos_[e.v[i]];
    }
    if (opt_.on_step && split_target_ == 0 && alive_quads_ <= opt_.step_quads) {
      DomainStep step;
      for (int side = 0; side < 2; ++side)
        for (const TrackQuad& e : side == 0 ? t.before : t.after)
          (side == 0 ? step.before : step.after).push_back({e.id, e.v, e.p});
      opt_.on_step(step);
      ++steps_reported_;
    }
    if (tracker_.worker)
      tracker_.worker->submit(t);
    else
      transfer_points(t);
  }

 public:
  // Every submitted transfer done: the tracked points are current.
  void finish_tracking() {
    if (tracker_.worker) tracker_.worker->drain();
  }

 private:
  // Both sides over the unit disk: the rim (the same vertices on both sides)
  // on the circle by the old side's arc length, every other node (corners and
  // centroids) at the mean-value combination of its neighbours (Floater:
  // bijective with a convex boundary). For regions no plane flattens.
  bool circle_embedding(const TrackTask& task, std::unordered_map<Index, std::array<Vec2, 5>>& s2,
                        std::unordered_map<Index, std::array<Vec2, 5>>& t2) const {
    std::unordered_map<Index, Vec3> old_at;
    for (const TrackQuad& e : task.before)
      for (int k = 0; k < 4; ++k) old_at[e.v[k]] = e.p[k];
    const auto old_pos = [&](Index v) { return old_at.at(v); };
    auto cycle_of = [&](const std::vector<TrackQuad>& quads, std::vector<Index>& cycle) {
      std::unordered_set<std::uint64_t> directed;
      for (const TrackQuad& e : quads)
        for (int k = 0; k < 4; ++k)
          directed.insert((std::uint64_t(e.v[k]) << 32) | e.v[(k + 1) % 4]);
      std::unordered_map<Index, Index> next;
      for (const TrackQuad& e : quads)
        for (int k = 0; k < 4; ++k) {
          const Index a = e.v[k], b = e.v[(k + 1) % 4];
          if (directed.count((std::uint64_t(b) << 32) | a)) continue;
          if (!next.emplace(a, b).second) return false;
        }
      if (next.empty()) return false;
      cycle.clear();
      Index v = next.begin()->first;
      do {
        cycle.push_back(v);
        const auto it = next.find(v);
        if (it == next.end() || cycle.size() > next.size()) return false;
        v = it->second;
      } while (v != cycle.front());
      return cycle.size() == next.size();
    };
    std::vector<Index> sc, tc;
    if (!cycle_of(task.before, sc) || !cycle_of(task.after, tc)) return false;
    if (sc.size() != tc.size()) return false;
    // Same rim: the same vertices in the same order.
    std::size_t shift = 0;
    while (shift < tc.size() && tc[shift] != sc[0]) ++shift;
    if (shift == tc.size()) return false;
    for (std::size_t j = 0; j < sc.size(); ++j)
      if (tc[(j + shift) % tc.size()] != sc[j]) return false;
    std::unordered_map<Index, Vec2> rim;
    {
      std::vector<double> cum(sc.size() + 1, 0);
      for (std::size_t j = 0; j < sc.size(); ++j)
        cum[j + 1] =
            cum[j] + std::max(norm(old_pos(sc[(j + 1) % sc.size()]) - old_pos(sc[j])), 1e-300);
      for (std::size_t j = 0; j < sc.size(); ++j) {
        const double th = 6.283185307179586 * cum[j] / cum.back();
        rim[sc[j]] = {std::cos(th), std::sin(th)};
      }
    }
    // Mean-value embedding of one side; nodes: vertices, and ~quad for centroids.
    auto embed = [&](const std::vector<TrackQuad>& quads,
                     std::unordered_map<Index, std::array<Vec2, 5>>& out) {
      std::unordered_map<Index, Vec3> x;  // node -> 3D
      std::unordered_map<Index, std::vector<std::pair<Index, double>>> w;
      auto tan_half = [](const Vec3& u, const Vec3& v) {
        const double c = norm(cross(u, v)), d = norm(u) * norm(v) + dot(u, v);
        return d > 1e-300 ? c / d : 1e3;
      };
      for (const TrackQuad& e : quads) {
        Vec3 c;
        for (int k = 0; k < 4; ++k) c += e.p[k] * 0.25;
        x[~e.id] = c;
        for (int k = 0; k < 4; ++k) x[e.v[k]] = e.p[k];
      }
      for (const TrackQuad& e : quads)
        for (int k = 0; k < 4; ++k) {
          const Index tri[3] = {e.v[k], e.v[(k + 1) % 4], ~e.id};
          for (int a = 0; a < 3; ++a) {
            if (rim.count(tri[a])) continue;
            const Index b = tri[(a + 1) % 3], c = tri[(a + 2) % 3];
            const Vec3 eb = x[b] - x[tri[a]], ec = x[c] - x[tri[a]];
            const double t = tan_half(eb, ec);
            w[tri[a]].push_back({b, t / std::max(norm(eb), 1e-300)});
            w[tri[a]].push_back({c, t / std::max(norm(ec), 1e-300)});
          }
        }
      std::unordered_map<Index, Vec2> pos = rim;
      for (const auto& [n, unused] : w) {
        (void)unused;
        pos[n] = {0, 0};
      }
      for (int sweep = 0; sweep < 500; ++sweep) {
        double change = 0;
        for (const auto& [n, ws] : w) {
          Vec2 sum{0, 0};
          double total = 0;
          for (const auto& [m, wt] : ws) {
            const Vec2 p = pos[m];
            sum.u += wt * p.u;
            sum.v += wt * p.v;
            total += wt;
          }
          const Vec2 next{sum.u / total, sum.v / total};
          Vec2& cur = pos[n];
          change = std::max(change, std::fabs(next.u - cur.u) + std::fabs(next.v - cur.v));
          cur = next;
        }
        if (change < 1e-13) break;
      }
      out.clear();
      for (const TrackQuad& e : quads) {
        std::array<Vec2, 5> f;
        for (int k = 0; k < 4; ++k) f[k] = pos[e.v[k]];
        f[4] = pos[~e.id];
        for (int k = 0; k < 4; ++k) {
          const Vec2 a = f[k], b = f[(k + 1) % 4], c = f[4];
          if ((b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u) <= 0) return false;
        }
        out[e.id] = f;
      }
      return true;
    };
    return embed(task.before, s2) && embed(task.after, t2);
  }

  // Moves the points hosted by the task's old quads onto its new ones. Reads
  // nothing of the simplifier but the task and the points' own state; the
  // buffers are members so that the millions of small transfers allocate
  // nothing.
  void transfer_points(const TrackTask& task) {
    // Quad ids, sorted: the flattened quads are looked up by binary search.
    std::vector<Index>& before = tw_before_;
    std::vector<Index>& after = tw_after_;
    before.resize(task.before.size());
    after.resize(task.after.size());
    for (std::size_t j = 0; j < before.size(); ++j) before[j] = task.before[j].id;
    for (std::size_t j = 0; j < after.size(); ++j) after[j] = task.after[j].id;
    {
      Index top = 0;
      if (!before.empty()) top = std::max(top, before.back() + 1);
      if (!after.empty()) top = std::max(top, after.back() + 1);
      if (tp_host_.size() < top) {
        tp_host_.resize(std::max<std::size_t>(top, 2 * tp_host_.size()));
        tp_dev_.resize(tp_host_.size(), 0.0);
      }
    }
    auto slot = [](const std::vector<Index>& list, Index q) -> std::ptrdiff_t {
      const auto it = std::lower_bound(list.begin(), list.end(), q);
      return it != list.end() && *it == q ? it - list.begin() : -1;
    };
    // The points, each with the slot of its quad in `before`. (Most
    // transfers move a few quads' lists, each list a cache miss and its
    // header another: ask for all of them before reading any.)
    for (std::size_t j = 0; j < before.size(); ++j) __builtin_prefetch(&tp_host_[before[j]]);
    for (std::size_t j = 0; j < before.size(); ++j) __builtin_prefetch(tp_host_[before[j]].data());
    std::vector<std::pair<std::uint32_t, Hosted>>& pts = track_points_;
    pts.clear();
    for (std::size_t j = 0; j < before.size(); ++j) {
      for (const Hosted& h : tp_host_[before[j]]) pts.push_back({std::uint32_t(j), h});
      tp_host_[before[j]].clear();
    }
    if (pts.empty() || after.empty()) {
      // No quad to go to: the points stay where they were, out of the lists.
      for (const auto& [j, h] : pts) tp_lost_[h.id] = {before[j], h.k, h.w0, h.w1};
      return;
    }
    ++track_transfers_;
    // M's positions of the first points, read at the end of each point's
    // search (a cache miss each; the rest are asked for a few points ahead).
    const Vec3* surface_positions = input_->bvh.positions().data();
    constexpr std::size_t kAhead = 16;
    for (std::size_t i = 0; i < std::min(pts.size(), kAhead); ++i)
      if (pts[i].second.id < surface_vertices_)
        __builtin_prefetch(surface_positions + pts[i].second.id);
    // Each old quad's slot in `after` (a quad on both sides), or -1.
    std::vector<std::ptrdiff_t>& same_slot = track_same_;
    same_slot.resize(before.size());
    for (std::size_t j = 0; j < before.size(); ++j) {
      same_slot[j] = slot(after, before[j]);
      // A quad that leaves hosts nothing again: give its list's memory back
      // (cleared lists keep their capacity, and every quad ever made has
      // one: on a 280k-triangle input that held 2 GB).
      if (same_slot[j] < 0) std::vector<Hosted>().swap(tp_host_[before[j]]);
    }
    // Sub-triangle corners (3D) of both sides, by slot.
    auto corners = [&](std::size_t j, bool old_side, Vec3 c[5]) {
      const TrackQuad& e = old_side ? task.before[j] : task.after[j];
      for (int i = 0; i < 4; ++i) c[i] = e.p[i];
      c[4] = (c[0] + c[1] + c[2] + c[3]) * 0.25;
    };
    // The plane: the old side's, else the new side's, else both together.
    Vec3 n_before, n_after, origin;
    std::size_t count = 0;
    for (std::size_t j = 0; j < before.size(); ++j) {
      Vec3 c[5];
      corners(j, true, c);
      n_before += cross(c[2] - c[0], c[3] - c[1]);
      origin += c[4];
      ++count;
    }
    for (std::size_t j = 0; j < after.size(); ++j) {
      Vec3 c[5];
      corners(j, false, c);
      n_after += cross(c[2] - c[0], c[3] - c[1]);
    }
    origin = origin / double(count);
    auto area2 = [](const Vec2& a, const Vec2& b, const Vec2& c) {
      return (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
    };
    // Flattened sub-triangle corners, aligned with `before` and `after`.
    std::vector<std::array<Vec2, 5>>& s2 = track_s2_;
    std::vector<std::array<Vec2, 5>>& t2 = track_t2_;
    s2.resize(before.size());
    t2.resize(after.size());
    bool valid = false;
    for (const Vec3& candidate : {n_before, n_after, n_before + n_after}) {
      const Vec3 normal = normalized(candidate);
      if (sqr_norm(normal) == 0) continue;
      const Vec3 helper = std::fabs(normal.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
      const Vec3 e1 = normalized(cross(normal, helper)), e2 = cross(normal, e1);
      auto flat = [&](const Vec3& x) { return Vec2{dot(x - origin, e1), dot(x - origin, e2)}; };
      valid = true;
      for (int side = 0; side < 2 && valid; ++side) {
        const std::vector<Index>& list = side == 0 ? before : after;
        for (std::size_t j = 0; j < list.size() && valid; ++j) {
          Vec3 c[5];
          corners(j, side == 0, c);
          std::array<Vec2, 5>& f = (side == 0 ? s2 : t2)[j];
          for (int i = 0; i < 5; ++i) f[i] = flat(c[i]);
          for (int k = 0; k < 4 && valid; ++k) valid = area2(f[k], f[(k + 1) % 4], f[4]) > 0;
        }
      }
      if (valid) break;
    }
    if (!valid) {
      std::unordered_map<Index, std::array<Vec2, 5>> ms, mt;
      valid = circle_embedding(task, ms, mt);
      if (valid) {
        for (std::size_t j = 0; j < before.size(); ++j) s2[j] = ms.at(before[j]);
        for (std::size_t j = 0; j < after.size(); ++j) t2[j] = mt.at(after[j]);
      }
    }
    if (!valid) {
      ++track_fallbacks_;
      // The closest-point fallback maps whole regions (a closed polychord's
      // ring holds tens of thousands of points): the new side's sub-triangle
      // corners are computed once, with a bounding sphere per quad.
      track_corners_.resize(after.size());
      track_spheres_.resize(after.size());
      for (std::size_t j = 0; j < after.size(); ++j) {
        corners(j, false, track_corners_[j].data());
        double r = 0;
        for (int i = 0; i < 4; ++i)
          r = std::max(r, norm(track_corners_[j][i] - track_corners_[j][4]));
        track_spheres_[j] = r;
      }
    }
    if (valid) {
      track_boxes_.resize(after.size());
      for (std::size_t j = 0; j < after.size(); ++j) {
        std::array<double, 4>& box = track_boxes_[j];
        box = {HUGE_VAL, -HUGE_VAL, HUGE_VAL, -HUGE_VAL};
        for (const Vec2& c : t2[j]) {
          box[0] = std::min(box[0], c.u);
          box[1] = std::max(box[1], c.u);
          box[2] = std::min(box[2], c.v);
          box[3] = std::max(box[3], c.v);
        }
      }
    }
    // Every quad of the new side gets its points now: its deviation anew.
    for (Index q : after) tp_dev_[q] = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      // M's vertex positions are read in no order (a cache miss each): ask
      // for the one a few points ahead now.
      if (i + kAhead < pts.size() && pts[i + kAhead].second.id < surface_vertices_)
        __builtin_prefetch(surface_positions + pts[i + kAhead].second.id);
      const auto& [slot_before, t] = pts[i];
      const double wc = 1 - t.w0 - t.w1;
      Tracked best{after.front(), 0, 1, 0};
      std::size_t best_j = 0;
      double score = -HUGE_VAL;
      if (valid) {
        const auto& f = s2[slot_before];
        const Vec2 a = f[t.k], b = f[(t.k + 1) % 4], c = f[4];
        const Vec2 x{t.w0 * a.u + t.w1 * b.u + wc * c.u, t.w0 * a.v + t.w1 * b.v + wc * c.v};
        auto test = [&](std::size_t j, int k) {
          const auto& g = t2[j];
          const Vec2 p0 = g[k], p1 = g[(k + 1) % 4], p2 = g[4];
          const double d = area2(p0, p1, p2);
          const double l0 = area2(x, p1, p2) / d, l1 = area2(p0, x, p2) / d, l2 = 1 - l0 - l1;
          const double m = std::min({l0, l1, l2});
          if (m > score) {
            score = m;
            double u0 = std::max(0.0, l0), u1 = std::max(0.0, l1), u2 = std::max(0.0, l2);
            const double sum = u0 + u1 + u2;
            best = {after[j], k, u0 / sum, u1 / sum};
            best_j = j;
          }
        };
        // Most points stay in their quad (a smoothing move, a polychord's
        // survivors): try its sub-triangles first, and search every quad
        // of the new side only when the point is in none of them.
        const std::ptrdiff_t same = same_slot[slot_before];
        if (same >= 0)
          for (int dk = 0; dk < 4 && score < 0; ++dk) test(std::size_t(same), (t.k + dk) % 4);
        // The new side's sub-triangles do not overlap: the first that holds
        // the point strictly inside is the one, and quads whose box misses
        // the point are skipped. A point in none (outside the rim by
        // rounding) gets the best by barycentric coordinates over all.
        if (score < 0) {
          for (std::size_t j = 0; j < after.size() && score <= 0; ++j) {
            const std::array<double, 4>& box = track_boxes_[j];
            if (x.u < box[0] || x.u > box[1] || x.v < box[2] || x.v > box[3]) continue;
            for (int k = 0; k < 4 && score <= 0; ++k) test(j, k);
          }
        }
        if (score <= 0)
          for (std::size_t j = 0; j < after.size(); ++j)
            for (int k = 0; k < 4; ++k) test(j, k);
      } else {
        Vec3 c[5];
        corners(slot_before, true, c);
        const Vec3 x = c[t.k] * t.w0 + c[(t.k + 1) % 4] * t.w1 + c[4] * wc;
        // The answer is the first sub-triangle, in `after` order, at the least
        // distance. A quad whose sphere lies farther than some sub-triangle
        // already measured cannot hold it, so it is skipped; the quad with
        // the nearest centre is measured first to make that bound tight.
        std::size_t nearest = 0;
        double nearest_d2 = HUGE_VAL;
        for (std::size_t j = 0; j < after.size(); ++j) {
          const double d2 = sqr_norm(x - track_corners_[j][4]);
          if (d2 < nearest_d2) {
            nearest_d2 = d2;
            nearest = j;
          }
        }
        double bound = HUGE_VAL;
        {
          const auto& d = track_corners_[nearest];
          for (int k = 0; k < 4; ++k)
            bound = std::min(bound,
                             closest_point_on_triangle(x, d[k], d[(k + 1) % 4], d[4]).sq_distance);
        }
        bound = std::sqrt(bound) * (1 + 1e-9) + 1e-12 * diag_;
        for (std::size_t j = 0; j < after.size(); ++j) {
          const auto& d = track_corners_[j];
          if (norm(x - d[4]) - track_spheres_[j] > bound) continue;
          for (int k = 0; k < 4; ++k) {
            const TrianglePoint h = closest_point_on_triangle(x, d[k], d[(k + 1) % 4], d[4]);
            if (-h.sq_distance > score) {
              score = -h.sq_distance;
              best = {after[j], k, h.barycentric[0], h.barycentric[1]};
              best_j = j;
            }
          }
        }
      }
      tp_host_[best.quad].push_back({t.id, best.k, best.w0, best.w1});
      if (t.id < surface_vertices_) {
        // Its distance from where it is on M, as tracked_deviation() measures
        // it (the quad's corners stay as they are until its next transfer).
        Vec3 c[5];
        corners(best_j, false, c);
        const Vec3 x =
            c[best.k] * best.w0 + c[(best.k + 1) % 4] * best.w1 + c[4] * (1 - best.w0 - best.w1);
        double& d = tp_dev_[best.quad];
        d = std::max(d, sqr_norm(x - surface_positions[t.id]));
      }
    }
  }

  // SimplifyOptions::extraordinary_goal: freezes every quad that hosts a
  // point of M tracked farther than 3/4 of max_distance from it, and the
  // quads around it (sharing a vertex), and pins their vertices, as the split
  // phase freezes the other half; true when a quad is newly frozen. (Points
  // move only with an operation that removes their quad, so a frozen quad's
  // deviation stays what it is.)
  bool freeze_deviating() {
    constexpr double kShare = 0.75;
    const double far = kShare * opt_.max_distance * diag_;
    if (qfrozen_.size() < quads_.size()) qfrozen_.resize(quads_.size(), 0);
    if (pinned_.size() < pos_.size()) pinned_.resize(pos_.size(), 0);
    std::vector<Index> seeds;
    for (Index q : alive_list_)
      if (!qfrozen_[q] && q < tp_dev_.size() && tp_dev_[q] > far * far) seeds.push_back(q);
    const std::size_t before = frozen_quads_;
    for (Index q : seeds)
      for (Index v : quads_[q])
        for (Index r : vq_[v])
          if (!qfrozen_[r]) {
            qfrozen_[r] = 1;
            ++frozen_quads_;
            for (Index w : quads_[r]) pinned_[w] = 1;
          }
    frozen_deviation_ = frozen_deviation_ || frozen_quads_ > before;
    return frozen_quads_ > before;
  }

  // Largest distance from a vertex of M to its tracked point, over d_B.
  double tracked_deviation() const {
    double worst = 0;
    const auto deviation = [&](const Quad& Q, int k, double w0, double w1, Index v) {
      const Vec3 c = (pos_[Q[0]] + pos_[Q[1]] + pos_[Q[2]] + pos_[Q[3]]) * 0.25;
      const Vec3 x = pos_[Q[k]] * w0 + pos_[Q[(k + 1) % 4]] * w1 + c * (1 - w0 - w1);
      worst = std::max(worst, sqr_norm(x - input_->bvh.positions()[v]));
    };
    // The hosted points: each quad's worst, kept by transfer_points.
    for (Index q : alive_list_)
      if (q < tp_dev_.size()) worst = std::max(worst, tp_dev_[q]);
    for (std::size_t v = 0; v < surface_vertices_; ++v) {
      const Tracked& t = tp_lost_[v];
      if (t.quad != kInvalidIndex) deviation(quads_[t.quad], t.k, t.w0, t.w1, Index(v));
    }
    return std::sqrt(worst) / diag_;
  }

 public:
  double tracked_distance() const { return tracked_distance_; }

 private:
  bool stopped_by_distance_ = false;
  // corners_only_at_boundary_corners, relaxed: an operation may move a
  // domain corner along a smooth boundary (make one where it removes one).
  bool corners_moved_ = false;
  std::size_t boundary_loops_ = 0;  // of M (detect_boundary_corners)
  // SimplifyOptions::extraordinary_goal: places frozen where the domain
  // deviates (how many quads, once the run ends: stats_.kept_deviating).
  bool frozen_deviation_ = false;
  double tracked_distance_ = 0;
  std::size_t surface_vertices_ = 0;
  std::vector<Tracked> tp_lost_;  // points no quad took (normally none)
  std::vector<std::vector<Hosted>> tp_host_;
  // Per quad: the largest squared distance from a hosted vertex of M's
  // tracked point to the vertex (tracked_deviation's part for that quad).
  std::vector<double> tp_dev_;
  std::vector<std::ptrdiff_t> track_same_;
  std::vector<std::pair<Index, Vec3>> group_old_;   // (vertex, position before the group)
  std::vector<std::array<double, 4>> track_boxes_;  // transfer_points()'s: per new quad, its box
  std::vector<std::int32_t> group_old_slot_;        // vertex -> its entry, or -1
  std::vector<Index> track_before_, track_after_, track_added_;
  TrackTask track_task_;
  std::vector<Index> tw_before_, tw_after_;  // transfer_points' (the tracking side's)
  std::vector<std::pair<std::uint32_t, Hosted>> track_points_;
  std::vector<std::array<Vec2, 5>> track_s2_, track_t2_;
  std::vector<std::array<Vec3, 5>> track_corners_;
  std::vector<double> track_spheres_;
  std::size_t track_transfers_ = 0, track_fallbacks_ = 0;

  // --- Keyframes (section 3.2) -------------------------------------------
  // Every vertex of the last keyframe K^m is hosted by the current quad it
  // projects onto. An operation hands the points of the quads it removes to
  // the quads it adds (closest point on their four-triangle split around the
  // centroid, section 3.3), so only the operation's neighbourhood is
  // inspected. When a point lands farther than d from its new host, or on a
  // sub-triangle whose normal opposes the point's normal in K^m (the
  // projection of K^m would flip there), the current mesh becomes a keyframe.

  void start_keyframe() {
    changed_since_keyframe_ = false;
    kf_pos_.clear();
    kf_nrm_.clear();
    // Dead quads' lists are empty already.
    if (host_head_.size() < quads_.size()) host_head_.resize(quads_.size(), kInvalidIndex);
    // The keyframe's vertices (those of alive quads) in increasing order. In
    // the split phase only the region's: frozen quads never change, nor
    // lose the points they host.
    kf_vertices_.clear();
    next_stamp();
    for (Index q : alive_list_) {
      host_head_[q] = kInvalidIndex;
      if (q < qfrozen_.size() && qfrozen_[q]) continue;
      for (Index v : quads_[q]) add_once(kf_vertices_, v);
    }
    if (kf_vertices_.size() * 16 > pos_.size()) {
      // Most vertices in it (the fine levels): a scan of the stamps is
      // cheaper than a sort.
      kf_vertices_.clear();
      for (std::size_t v = 0; v < pos_.size(); ++v)
        if (vstamp_[v] == stamp_) kf_vertices_.push_back(Index(v));
    } else {
      std::sort(kf_vertices_.begin(), kf_vertices_.end());
    }
    host_next_.resize(kf_vertices_.size());
    for (Index v : kf_vertices_) {
      host_push(vq_[v].front(), Index(kf_pos_.size()));
      kf_pos_.push_back(pos_[v]);
      kf_nrm_.push_back(nrm_[v]);
    }
  }

  // Closest point of x on the four-triangle split of quad q; squared distance
  // and the quad's normal.
  double host_distance(const Vec3& x, Index q, Vec3& normal) const {
    const Quad& Q = quads_[q];
    const Vec3 c = (pos_[Q[0]] + pos_[Q[1]] + pos_[Q[2]] + pos_[Q[3]]) * 0.25;
    double best = HUGE_VAL;
    for (int i = 0; i < 4; ++i)
      best = std::min(
          best, closest_point_on_triangle(x, pos_[Q[i]], pos_[Q[(i + 1) % 4]], c).sq_distance);
    normal = cross((pos_[Q[1]] - pos_[Q[0]]) + (pos_[Q[2]] - pos_[Q[3]]),
                   (pos_[Q[2]] - pos_[Q[1]]) + (pos_[Q[3]] - pos_[Q[0]]));
    return best;
  }

  // Each quad's keyframe points: a list threaded through host_next_ (no
  // allocation per quad; a point moves between lists in O(1)).
  void host_push(Index q, Index k) {
    host_next_[k] = host_head_[q];
    host_head_[q] = k;
  }

  void rehost(const std::vector<Index>& removed, const std::vector<Index>& added) {
    if (opt_.track_points) track_group(removed, added);
    if (!opt_.keep_keyframes) return;
    if (host_head_.size() < quads_.size()) host_head_.resize(quads_.size(), kInvalidIndex);
    targets_.clear();
    for (Index q : added)
      if (qalive_[q]) targets_.push_back(q);
    if (targets_.empty()) return;
    ring_targets_.clear();
    if (bounds_.size() < quads_.size()) bounds_.resize(quads_.size());
    auto bound = [&](Index q) {
      const Quad& Q = quads_[q];
      const Vec3 c = (pos_[Q[0]] + pos_[Q[1]] + pos_[Q[2]] + pos_[Q[3]]) * 0.25;
      double r = 0;
      for (Index v : Q) r = std::max(r, norm(pos_[v] - c));
      bounds_[q] = {c, r};
    };
    for (Index q : targets_) bound(q);
    const double limit2 = std::pow(opt_.keyframe_distance * diag_, 2);
    for (Index r : removed) {
      if (qalive_[r]) continue;
      for (Index k = host_head_[r], next; k != kInvalidIndex; k = next) {
        next = host_next_[k];
        const Vec3& x = kf_pos_[k];
        // Exact distances only for quads whose bounding sphere could beat the
        // best so far, starting with the one whose centre is nearest.
        auto best_of = [&](const std::vector<Index>& cands, double& best, Index& best_q,
                           Vec3& best_n) {
          std::size_t first = 0;
          double near = HUGE_VAL;
          for (std::size_t i = 0; i < cands.size(); ++i) {
            const double d = sqr_norm(x - bounds_[cands[i]].first);
            if (d < near) {
              near = d;
              first = i;
            }
          }
          for (std::size_t k = 0; k < cands.size(); ++k) {
            const Index q = cands[k == 0 ? first : (k == first ? 0 : k)];
            const double lb = std::max(0.0, norm(x - bounds_[q].first) - bounds_[q].second);
            if (lb * lb >= best) continue;
            Vec3 n;
            const double d = host_distance(x, q, n);
            if (d < best) {
              best = d;
              best_q = q;
              best_n = n;
            }
          }
        };
        double best = HUGE_VAL;
        Index best_q = targets_[0];
        Vec3 best_n;
        best_of(targets_, best, best_q, best_n);
        // A point near the rim of the changed region may now be closest to a
        // neighbouring quad: look there only when the new quads fail the test.
        if (best > limit2 || dot(best_n, kf_nrm_[k]) < 0) {
          if (ring_targets_.empty()) {
            for (Index q : targets_)
              for (Index v : quads_[q])
                for (Index n : vq_[v]) ring_targets_.push_back(n);
            std::sort(ring_targets_.begin(), ring_targets_.end());
            ring_targets_.erase(std::unique(ring_targets_.begin(), ring_targets_.end()),
                                ring_targets_.end());
            for (Index q : ring_targets_) bound(q);
          }
          best_of(ring_targets_, best, best_q, best_n);
        }
        host_push(best_q, k);
        if (best > limit2) {
          keyframe_due_ = true;
          due_to_distance_ = true;
        } else if (dot(best_n, kf_nrm_[k]) < 0) {
          keyframe_due_ = true;
        }
      }
      host_head_[r] = kInvalidIndex;
    }
  }

  void maybe_commit_keyframe() {
    if (!keyframe_due_ || !opt_.keep_keyframes) return;
    keyframe_due_ = false;
    ++(due_to_distance_ ? stats_.keyframes_by_distance : stats_.keyframes_by_flip);
    due_to_distance_ = false;
    commit_keyframe();
  }
  // In the split phase a keyframe holds the region's quads only (see
  // merge_region_keyframes); the places extraordinary_goal freezes are in it.
  void commit_keyframe() {
    std::vector<Index> remap;
    keyframes_.push_back(snapshot(&remap, split_target_ > 0 && !qfrozen_.empty()));
    keyframe_ids_.push_back(ids_of(remap, keyframes_.back().num_vertices()));
    start_keyframe();
  }

 public:
  std::vector<PolyMesh> take_keyframes() { return std::exchange(keyframes_, {}); }
  std::vector<std::vector<Index>> take_keyframe_ids() { return std::exchange(keyframe_ids_, {}); }
  // The simplifier's vertex of each snapshot vertex (the inverse of a remap).
  static std::vector<Index> ids_of(const std::vector<Index>& remap, std::size_t n) {
    std::vector<Index> ids(n, kInvalidIndex);
    for (std::size_t v = 0; v < remap.size(); ++v)
      if (remap[v] != kInvalidIndex) ids[remap[v]] = Index(v);
    return ids;
  }

 private:
  // Valence energy of a vertex for a given valence: distance from regular.
  int valence_cost(Index v, int valence) const {
    const int ideal = boundary_[v] ? 3 : 4;
    return (valence - ideal) * (valence - ideal);
  }
  int valence_of(Index v) const { return int(vq_[v].size()) + (boundary_[v] ? 1 : 0); }

  // Edge rotation: the two quads on an interior edge (u, w) form a hexagon;
  // replacing the edge by one of the hexagon's other two diagonals moves one
  // valence from u and w to the new edge's ends. Applied when it brings the
  // four valences closer to regular (Tarini et al. 2010).
  bool try_rotate(Index u, Index w) {
    Index q1 = kInvalidIndex, q2 = kInvalidIndex;
    int i1 = 0, i2 = 0;
    for (Index q : vq_[u]) {
      const Quad& Q = quads_[q];
      for (int i = 0; i < 4; ++i) {
        if (Q[i] == u && Q[(i + 1) % 4] == w) {
          q1 = q;
          i1 = i;
        }
        if (Q[i] == w && Q[(i + 1) % 4] == u) {
          q2 = q;
          i2 = i;
        }
      }
    }
    if (q1 == kInvalidIndex || q2 == kInvalidIndex || q1 == q2) return false;
    if (is_feature(u, w)) return false;
    const Quad A = quads_[q1], B = quads_[q2];
    const Index x = A[(i1 + 2) % 4], y = A[(i1 + 3) % 4];
    const Index z = B[(i2 + 2) % 4], t = B[(i2 + 3) % 4];
    const int vu = valence_of(u), vw = valence_of(w);
    // Cheap refusals before the full check: u and w each lose an edge.
    if (vu - 1 < (boundary_[u] ? 2 : 3) || vw - 1 < (boundary_[w] ? 2 : 3)) return false;
    const int base = valence_cost(u, vu) + valence_cost(w, vw);
    const int after_uw = valence_cost(u, vu - 1) + valence_cost(w, vw - 1);
    // Option a: diagonal x-z; option b: diagonal y-t.
    const int gain_a =
        base + valence_cost(x, valence_of(x)) + valence_cost(z, valence_of(z)) -
        (after_uw + valence_cost(x, valence_of(x) + 1) + valence_cost(z, valence_of(z) + 1));
    const int gain_b =
        base + valence_cost(y, valence_of(y)) + valence_cost(t, valence_of(t)) -
        (after_uw + valence_cost(y, valence_of(y) + 1) + valence_cost(t, valence_of(t) + 1));
    for (int option = 0; option < 2; ++option) {
      const bool use_a = (gain_a >= gain_b) == (option == 0);
      if ((use_a ? gain_a : gain_b) <= 0) continue;
      if (rotate_keeps_count_ && adds_irregular(u, w, use_a ? x : y, use_a ? z : t)) continue;
      if (use_a ? edge_exists(x, z) : edge_exists(y, t)) continue;  // would double an edge
      Proposal& p = proposal_;
      p.clear();
      p.removed = {q1, q2};
      if (use_a) {
        p.added.push_back({x, y, u, z});
        p.added.push_back({z, t, w, x});
      } else {
        p.added.push_back({y, u, z, t});
        p.added.push_back({t, w, x, y});
      }
      // The two new quads' shapes are cheaper to check than six fans.
      if (!valid_geometry(p, false) || !valid_topology(p, false)) continue;
      apply(p, &rotate_log_);
      rehost(rotate_log_.removed_ids, rotate_log_.added_ids);
      ++stats_.rotations;
      return true;
    }
    return false;
  }

  // Whether rotating edge (u, w) onto (p, q) leaves more irregular vertices
  // among the four (the final pass takes no such rotation).
  [[gnu::noinline]] bool adds_irregular(Index u, Index w, Index p, Index q) const {
    const auto irr = [&](Index v, int val) { return val != (boundary_[v] ? 3 : 4) ? 1 : 0; };
    const int vu = valence_of(u), vw = valence_of(w), vp = valence_of(p), vq = valence_of(q);
    return irr(u, vu - 1) + irr(w, vw - 1) + irr(p, vp + 1) + irr(q, vq + 1) >
           irr(u, vu) + irr(w, vw) + irr(p, vp) + irr(q, vq);
  }

  // ring_ = the centre and every vertex sharing a quad with it, sorted.
  void collect_ring(Index centre) {
    ring_.clear();
    next_stamp();
    add_once(ring_, centre);
    for (Index q : vq_[centre])
      for (Index v : quads_[q]) add_once(ring_, v);
    std::sort(ring_.begin(), ring_.end());
  }

  // Duplicate-free lists of vertices without sorting: a vertex is in the
  // list being built iff its stamp is the current one.
  void next_stamp() {
    if (++stamp_ == 0) {
      std::fill(vstamp_.begin(), vstamp_.end(), 0u);
      stamp_ = 1;
    }
  }
  void add_once(std::vector<Index>& list, Index v) {
    if (vstamp_[v] == stamp_) return;
    vstamp_[v] = stamp_;
    list.push_back(v);
  }

  bool edge_exists(Index a, Index b) const {
    for (Index q : vq_[a]) {
      const Quad& Q = quads_[q];
      for (int i = 0; i < 4; ++i)
        if (Q[i] == a && (Q[(i + 1) % 4] == b || Q[(i + 3) % 4] == b)) return true;
    }
    return false;
  }

  // The change in the number of irregular vertices if quad Q collapsed
  // along diagonal `diag` (corners diag and diag + 2 merged, the other two
  // losing a quad each), doublets aside.
  int collapse_irregularity_change(const Quad& Q, int diag) const {
    const Index a = Q[diag], b = Q[diag + 1], c = Q[diag + 2], d = Q[(diag + 3) % 4];
    const auto irr = [](std::size_t quads, bool boundary) {
      return boundary ? quads != 1 && quads != 2 : quads != 4;
    };
    const std::size_t qa = vq_[a].size(), qb = vq_[b].size(), qc = vq_[c].size(),
                      qd = vq_[d].size();
    const int before = irr(qa, boundary_[a]) + irr(qb, boundary_[b]) + irr(qc, boundary_[c]) +
                       irr(qd, boundary_[d]);
    const int after = irr(qa + qc - 2, boundary_[a] || boundary_[c]) + irr(qb - 1, boundary_[b]) +
                      irr(qd - 1, boundary_[d]);
    return after - before;
  }

  // SimplifyOptions::valence_collapses: after the deviation stop, the
  // diagonal collapses that take two or more irregular vertices off (a quad
  // with valence-3 corners across one diagonal and valence 5 across the
  // other leaves four regular ones), among interior quads, largest gain and
  // then shortest diagonal first, in rounds until none applies. Not where
  // the domain already deviates from M by half the tolerance (a quad at
  // either merged corner hosting a point tracked that far): there a collapse
  // would cut a tip off.
  void valence_collapses() {
    constexpr int kMinGain = 2;
    finish_tracking();
    const double far = 0.5 * opt_.max_distance * diag_;
    const auto near_far_points = [&](const Quad& Q, int d) {
      for (int k : {d, d + 2})
        for (Index r : vq_[Q[k]])
          if (r < tp_dev_.size() && tp_dev_[r] > far * far) return true;
      return false;
    };
    std::vector<std::tuple<int, double, Index, int>> candidates;
    for (int round = 0; round < 8; ++round) {
      check_cancel(cancel_);
      candidates.clear();
      for (Index q : alive_list_) {
        const Quad& Q = quads_[q];
        if (!qalive_[q] || boundary_[Q[0]] || boundary_[Q[1]] || boundary_[Q[2]] || boundary_[Q[3]])
          continue;
        for (int d = 0; d < 2; ++d) {
          const int gain = -collapse_irregularity_change(Q, d);
          if (gain >= kMinGain)
            candidates.push_back({-gain, sqr_norm(pos_[Q[d]] - pos_[Q[d + 2]]), q, d});
        }
      }
      std::sort(candidates.begin(), candidates.end());
      std::size_t applied = 0;
      for (const auto& [negative_gain, length, q, d] : candidates) {
        (void)negative_gain;
        (void)length;
        // Earlier collapses of the round may have changed the quad's corners.
        if (!qalive_[q] || -collapse_irregularity_change(quads_[q], d) < kMinGain) continue;
        finish_tracking();
        if (near_far_points(quads_[q], d)) continue;
        if (try_collapse(q, std::uint8_t(d))) {
          ++applied;
          ++stats_.valence_collapses;
        }
      }
      if (applied == 0) break;
    }
  }

  // Edge rotations at every irregular vertex of the finished domain, until
  // none helps: improve_valences_around only ever revisits the rings of the
  // latest collapses, and smoothing since may have made a refused rotation
  // valid.
  void final_valence_pass() {
    rotate_keeps_count_ = true;
    for (int round = 0; round < 8; ++round) {
      check_cancel(cancel_);
      std::size_t applied = 0;
      for (std::size_t s = 0; s < pos_.size(); ++s) {
        const Index v = Index(s);
        if (!valive_[v] || !irregular_[v] || !rotate_at(v)) continue;
        ++applied;
        maybe_commit_keyframe();
      }
      if (applied == 0) break;
    }
    rotate_keeps_count_ = false;
  }

  // Edge rotations toward valence 4 around the latest collapse; see
  // SimplifyOptions::fine_level_rotations for the finest levels.
  static constexpr std::size_t kRotationsFrom = 8;
  void improve_valences_around(Index centre) {
    if (!opt_.fine_level_rotations && alive_quads_ > input_quads_ / kRotationsFrom) return;
    collect_ring(centre);
    const std::vector<Index> ring = ring_;
    for (Index v : ring)
      if (valive_[v] && irregular_[v]) rotate_at(v);
  }

  // The first edge rotation at v that applies, trying v's edges in order.
  bool rotate_at(Index v) {
    // Neighbours by edge: the next corner in each quad around v.
    std::vector<Index>& nbrs = rotate_nbrs_;
    nbrs.clear();
    for (Index q : vq_[v]) {
      const Quad& Q = quads_[q];
      for (int i = 0; i < 4; ++i)
        if (Q[i] == v) nbrs.push_back(Q[(i + 1) % 4]);
    }
    for (Index w : nbrs)
      if (valive_[v] && valive_[w] && try_rotate(v, w)) return true;
    return false;
  }

  // Tangential relaxation of a vertex and its neighbours toward the centroid
  // of their quads' centroids (section 3.3's relaxation, used here to keep the
  // domain's quads well shaped), reprojected onto the surface; a move is kept
  // only if no quad around the vertex gets worse than the floor.
  void smooth_around(Index centre) {
    collect_ring(centre);
    for (Index v : ring_) {
      if (!valive_[v] || boundary_[v] || on_feature(v) || is_pinned(v) || vq_[v].empty()) continue;
      Vec3 target;
      for (Index q : vq_[v]) {
        const Quad& Q = quads_[q];
        target += (pos_[Q[0]] + pos_[Q[1]] + pos_[Q[2]] + pos_[Q[3]]) * 0.25;
      }
      target = target / double(vq_[v].size());
      Vec3 delta = target - pos_[v];
      delta -= nrm_[v] * dot(delta, nrm_[v]);
      {
        // Skip moves under a tenth of the mean edge length at v: they cost a
        // projection and buy nothing visible.
        double edge = 0;
        for (Index q : vq_[v]) {
          const Quad& Q = quads_[q];
          int i = 0;
          while (Q[i] != v) ++i;
          edge += norm(pos_[Q[(i + 1) % 4]] - pos_[v]);
        }
        edge /= double(vq_[v].size());
        if (sqr_norm(delta) < 0.01 * edge * edge) continue;
      }
      const Vec3 old_p = pos_[v], old_n = nrm_[v];
      Vec3 new_p, new_n;
      project(old_p + delta * 0.5, new_p, new_n, 0.5 * norm(delta));
      pos_[v] = new_p;
      nrm_[v] = new_n;
      // Kept only if no quad around v ends folded or below min(its own
      // quality before, the floor); the quality before is needed only for
      // quads that end below the floor.
      bool keep = true;
      for (std::size_t i = 0; i < vq_[v].size() && keep; ++i) {
        const double after = current_quality(vq_[v][i]);
        if (after <= -1.0) {
          keep = false;
        } else if (after < min_quality_) {
          pos_[v] = old_p;
          nrm_[v] = old_n;
          const double before = current_quality(vq_[v][i]);
          pos_[v] = new_p;
          nrm_[v] = new_n;
          keep = after >= before;
        }
      }
      if (keep && judge_ == Judge::kShapeOnly) {
        pos_[v] = old_p;
        nrm_[v] = old_n;
        smooth_proposal_.clear();
        smooth_proposal_.moved.push_back(v);
        smooth_proposal_.moved_pos.push_back(new_p);
        smooth_proposal_.moved_normal.push_back(new_n);
        keep = !folds(smooth_proposal_);
        pos_[v] = new_p;
        nrm_[v] = new_n;
      }
      if (!keep) {
        pos_[v] = old_p;
        nrm_[v] = old_n;
        continue;
      }
      // Heap keys of the quads around v go slightly stale; that only
      // perturbs the order of later collapses, not their checks.
      ++stats_.smoothing_moves;
      changed_since_keyframe_ = true;
      if (opt_.track_points) track_move(v, old_p);
    }
  }

  SimplifyOptions opt_;
  std::size_t level_quads_ = 0;     // report_level()'s last (0: none yet)
  std::size_t steps_reported_ = 0;  // to SimplifyOptions::on_step
  const std::atomic<bool>* cancel_;
  std::shared_ptr<const InputSurface> input_;
  // Split phase (empty otherwise): frozen quads (by id; quads made later are
  // never frozen), pinned vertices, and the region's target.
  std::vector<std::uint8_t> qfrozen_, pinned_;
  std::size_t frozen_quads_ = 0, split_target_ = 0, region_start_ = 0, round_start_alive_ = 0;
  std::size_t input_quads_ = 2;
  bool changed_since_keyframe_ = false;
  double progress_ = 0;  // the last fraction reported
  double diag_ = 0;
  std::vector<Vec3> pos_, nrm_, surface_normals_;
  std::vector<std::vector<Index>> vq_;
  std::vector<std::uint8_t> valive_, boundary_, irregular_, boundary_corner_;
  std::vector<Quad> quads_;
  std::vector<std::uint8_t> qalive_;
  // The alive quads' ids, in no particular order, and each one's slot there.
  std::vector<Index> alive_list_, alive_slot_;
  std::vector<Index> kf_vertices_;
  std::vector<std::uint32_t> qversion_;
  std::size_t alive_quads_ = 0, extraordinary_ = 0;
  std::size_t next_boundary_check_ = 0;
  std::unordered_set<std::uint64_t> features_;  // feature edges, by vertex pair
  std::vector<std::uint8_t> fdeg_;              // feature edges per vertex
  std::size_t input_features_ = 0;
  std::vector<std::array<Index, 2>> input_feature_list_;  // M's, (low, high)
  double min_quality_ = 0;
  Judge judge_ = Judge::kSurfaceCorners;
  // The last phase's fold check (folds()).
  std::vector<std::pair<Vec3, Index>>
      cand_;  // collapse positions (vertex already there or kInvalidIndex)
  int global_rounds_ = 0;
  std::vector<Index> component_, last_phase_quads_, fold_centres_;
  std::vector<double> input_volume_sign_;
  std::vector<std::pair<Quad, bool>> fold_fan_;
  Proposal smooth_proposal_;
  bool rotate_keeps_count_ = false;  // see final_valence_pass()
  std::vector<Index> rotate_nbrs_;   // rotate_at()'s
  QuadHeap heap_;
  SimplifyStats stats_;
  Proposal proposal_;
  Applied collapse_log_, rotate_log_;
  std::vector<Index> group_removed_, group_added_, targets_, ring_targets_;
  std::vector<std::pair<Vec3, double>> bounds_;  // centre and radius of candidate hosts
  // Keyframes: committed meshes, and the points of the last one.
  std::vector<PolyMesh> keyframes_;
  std::vector<Vec3> kf_pos_, kf_nrm_;
  std::vector<Index> host_head_, host_next_;  // keyframe points by host quad
  bool keyframe_due_ = false, due_to_distance_ = false;
  std::vector<Index> touched_, new_quads_, ring_;
  std::vector<std::uint32_t> vstamp_;  // see add_once()
  std::uint32_t stamp_ = 0;
  std::vector<const Quad*> fan_buffer_;
  std::vector<std::pair<Index, Index>> feature_moves_;
  std::vector<std::vector<Index>> keyframe_ids_;
  // Last: stopped and joined first, before the state its jobs use goes.
  // A copy of the simplifier (the split phase's second region) starts
  // without one.
  struct TrackerSlot {
    std::unique_ptr<detail::OrderedWorker<TrackTask>> worker;
    TrackerSlot() = default;
    TrackerSlot(const TrackerSlot&) {}
    TrackerSlot& operator=(const TrackerSlot&) = delete;
  };
  TrackerSlot tracker_;
};

// --- Split phase ------------------------------------------------------------
// On a large M the finest levels hold most of the operations. They are run in
// rounds of two independent simplifications, one per half of the domain (cut
// by the plane through the median quad centroid, across the longest side of
// the bounding box in the first round, the next longest in the second, ...),
// on two threads. A band of quads along the cut is frozen in both halves, so
// their changes never meet. Once each half is down to 1/kSplitFraction of its
// quads, the first half's simplifier takes the second's state; the next round
// cuts the merged domain again, and the run goes on over the whole domain
// when it is too small to split (starting with the band, whose quads are the
// smallest). The result does not depend on the number of threads: the halves
// are independent and merged in a fixed order.

constexpr std::size_t kSplitMinQuads = 50000;       // smaller inputs run whole
constexpr std::size_t kSplitMinRoundQuads = 12000;  // later rounds: down to this size
constexpr std::size_t kSplitFraction = 8;           // each half down to 1/8 of its quads
constexpr int kBandRings = 2;                       // vertex rings frozen on each side of the cut

// A label per face of m (a quad mesh): 1 or 2 for the halves, 0 for the band
// between them. `round` picks the axis (longest side first).
std::vector<std::uint8_t> split_regions(const PolyMesh& m, int round) {
  const std::size_t n = m.num_faces();
  const BoundingBox box = bounding_box(m);
  const Vec3 extent = box.max - box.min;
  std::array<std::pair<double, int>, 3> axes = {{{-extent.x, 0}, {-extent.y, 1}, {-extent.z, 2}}};
  std::sort(axes.begin(), axes.end());
  const int axis = axes[std::size_t(round) % 3].second;
  std::vector<double> key(n);
  for (std::size_t f = 0; f < n; ++f) {
    const Index* v = m.face_vertices(f);
    double c = 0;
    for (int i = 0; i < 4; ++i) {
      const Vec3& p = m.positions[v[i]];
      c += axis == 0 ? p.x : (axis == 1 ? p.y : p.z);
    }
    key[f] = c;
  }
  std::vector<double> sorted = key;
  std::nth_element(sorted.begin(), sorted.begin() + std::ptrdiff_t(n / 2), sorted.end());
  const double median = sorted[n / 2];
  std::vector<std::uint8_t> label(n);
  for (std::size_t f = 0; f < n; ++f) label[f] = key[f] < median ? 1 : 2;
  // The band: quads within kBandRings vertex rings of the cut.
  std::vector<std::uint8_t> seen(m.num_vertices(), 0), marked(m.num_vertices(), 0);
  for (std::size_t f = 0; f < n; ++f)
    for (int i = 0; i < 4; ++i) seen[m.face_vertices(f)[i]] |= label[f];
  for (std::size_t v = 0; v < marked.size(); ++v) marked[v] = seen[v] == 3;
  for (int ring = 0; ring < kBandRings; ++ring) {
    for (std::size_t f = 0; f < n; ++f) {
      const Index* v = m.face_vertices(f);
      if (marked[v[0]] || marked[v[1]] || marked[v[2]] || marked[v[3]]) label[f] = 0;
    }
    for (std::size_t f = 0; f < n; ++f)
      if (label[f] == 0)
        for (int i = 0; i < 4; ++i) marked[m.face_vertices(f)[i]] = 1;
  }
  return label;
}

// Appends `piece` (a mesh whose vertex i is simplifier vertex ids[i]) to
// `out`, sharing the vertices already there (slot: simplifier vertex -> out's);
// with `label`, only the piece's faces labelled `which`.
void append_piece(PolyMesh& out, std::vector<Index>& out_ids, std::vector<Index>& slot,
                  const PolyMesh& piece, const std::vector<Index>& ids,
                  const std::vector<std::uint8_t>* label = nullptr, std::uint8_t which = 0) {
  for (std::size_t f = 0; f < piece.num_faces(); ++f) {
    if (label && (*label)[f] != which) continue;
    const Index* v = piece.face_vertices(f);
    for (Index i = 0; i < piece.face_size(f); ++i) {
      Index& s = slot[ids[v[i]]];
      if (s == kInvalidIndex) {
        s = Index(out.positions.size());
        out.positions.push_back(piece.positions[v[i]]);
        out_ids.push_back(ids[v[i]]);
      }
      out.corner_vertex.push_back(s);
    }
    out.face_start.push_back(Index(out.corner_vertex.size()));
  }
}

// The faces of m (whose vertex i is simplifier vertex m_ids[i], all below
// `vertices`) labelled `which`, as a piece for append_piece.
PolyMesh region_of(const PolyMesh& m, const std::vector<Index>& m_ids,
                   const std::vector<std::uint8_t>& label, std::uint8_t which, std::size_t vertices,
                   std::vector<Index>& ids) {
  PolyMesh out;
  std::vector<Index> slot(vertices, kInvalidIndex);
  ids.clear();
  append_piece(out, ids, slot, m, m_ids, &label, which);
  return out;
}

// The keyframes of a split round for the whole domain: keyframe i is each
// half's i-th (or its last, when it has fewer) with the band. Consecutive
// ones differ in at most the two halves' consecutive keyframes, so every
// step keeps the keyframe rule (within d, no flip) region by region. `start`
// is the domain when the round began (already a keyframe), `vertices`
// (simplifier vertex ids, >= every id) sizes the lookup.
void merge_region_keyframes(const PolyMesh& start, const std::vector<Index>& start_ids,
                            const std::vector<std::uint8_t>& label, std::size_t vertices,
                            std::vector<PolyMesh> kf[2], std::vector<std::vector<Index>> ids[2],
                            std::vector<PolyMesh>& out, std::vector<std::vector<Index>>& out_ids) {
  std::vector<Index> band_ids;
  const PolyMesh band = region_of(start, start_ids, label, 0, vertices, band_ids);
  for (int h = 0; h < 2; ++h) {
    // Each half's list starts with its part of `start`.
    std::vector<Index> first_ids;
    kf[h].insert(kf[h].begin(),
                 region_of(start, start_ids, label, std::uint8_t(h + 1), vertices, first_ids));
    ids[h].insert(ids[h].begin(), std::move(first_ids));
  }
  const std::size_t count = std::max(kf[0].size(), kf[1].size()) - 1;
  std::vector<Index> slot(vertices, kInvalidIndex);
  for (std::size_t i = 1; i <= count; ++i) {
    PolyMesh k;
    std::vector<Index> k_ids;
    for (int h = 0; h < 2; ++h) {
      const std::size_t j = std::min(i, kf[h].size() - 1);
      append_piece(k, k_ids, slot, kf[h][j], ids[h][j]);
    }
    append_piece(k, k_ids, slot, band, band_ids);
    for (Index v : k_ids) slot[v] = kInvalidIndex;
    out.push_back(std::move(k));
    out_ids.push_back(std::move(k_ids));
  }
}

}  // namespace

SimplifyResult simplify_to_base_domain(const PolyMesh& quads, const SimplifyOptions& options,
                                       const ProgressFn& progress,
                                       const std::atomic<bool>* cancel) {
  if (!quads.is_quad_only())
    throw InvalidMeshError("not_quad_only",
                           "simplification needs a quad-only mesh (run the quad split first)");
  if (options.max_extraordinary < -1)
    throw OptionError("max_extraordinary", "max_extraordinary must be >= 0");
  if (!(options.feature_angle >= 0 && options.feature_angle <= 180))
    throw OptionError("feature_angle", "feature_angle must be between 0 and 180 degrees");
  if (!(options.keyframe_distance > 0) || !std::isfinite(options.keyframe_distance))
    throw OptionError("keyframe_distance", "keyframe_distance must be a positive number");
  if (options.threads < 1) throw OptionError("threads", "threads must be 1 or more");
  SimplifyResult r;
  r.input_quads = quads.num_faces();
  auto input = std::make_shared<const InputSurface>(quads);
  std::unique_ptr<Simplifier> whole;
  // The split phase's keyframes, for the whole domain.
  std::vector<PolyMesh> split_keyframes;
  std::vector<std::vector<Index>> split_keyframe_ids;
  // Neither with feature curves (they would need merging too) nor with an
  // extraordinary target (the halves cannot count the other's vertices).
  if (quads.num_faces() >= kSplitMinQuads && options.feature_angle == 0 &&
      options.max_extraordinary < 0) {
    SimplifyOptions half_options = options;
    half_options.threads = 1;  // the two halves take the two cores
    const bool parallel = options.threads > 1 && std::thread::hardware_concurrency() != 1;
    for (int round = 0;; ++round) {
      const std::size_t alive = whole ? whole->alive_quads() : quads.num_faces();
      if (round > 0 && (alive < kSplitMinRoundQuads || whole->stopped_by_distance() ||
                        options.base_quads * 2 >= alive))
        break;
      // The domain as the round starts (M, or the last round's merged
      // keyframe) and its labels, by face and by quad id.
      PolyMesh snapshot;
      std::vector<Index> start_ids, by_face;
      if (whole) {
        std::vector<Index> remap;
        snapshot = whole->snapshot(&remap);
        start_ids = Simplifier::ids_of(remap, snapshot.num_vertices());
        by_face = whole->alive_in_order();
      } else {
        start_ids.resize(quads.num_vertices());
        for (std::size_t v = 0; v < start_ids.size(); ++v) start_ids[v] = Index(v);
      }
      const PolyMesh& start = whole ? snapshot : quads;
      const std::vector<std::uint8_t> label = split_regions(start, round);
      std::vector<std::uint8_t> by_id;
      if (whole) {
        by_id.assign(whole->quad_ids(), 0);
        for (std::size_t f = 0; f < by_face.size(); ++f) by_id[by_face[f]] = label[f];
      }
      const std::vector<std::uint8_t>& region = whole ? by_id : label;
      std::size_t size[3] = {0, 0, 0};
      for (std::uint8_t l : label) ++size[l];
      // A base-quad target is never overshot: each half keeps at least its
      // share of it (by size), so the halves and the band hold at least the
      // target between them.
      const auto target = [&](int h) {
        std::size_t t = size[h] / kSplitFraction;
        if (options.base_quads > 0) {
          const std::size_t halves = std::max<std::size_t>(size[1] + size[2], 1);
          t = std::max(t, (options.base_quads * size[h] + halves - 1) / halves);
        }
        return t;
      };
      std::unique_ptr<Simplifier> other;
      if (whole) {
        // The second half starts as a copy of the whole domain.
        other = std::make_unique<Simplifier>(*whole);
        other->forget_history();
        other->freeze(region, 2);
        whole->freeze(region, 1);
      }
      std::exception_ptr failed;
      const auto run_other = [&] {
        try {
          if (!other)
            other = std::make_unique<Simplifier>(quads, half_options, cancel, input, &region, 2);
          other->run_region(target(2), {});
        } catch (...) {
          failed = std::current_exception();
        }
      };
      const auto run_whole = [&] {
        if (!whole)
          whole = std::make_unique<Simplifier>(quads, half_options, cancel, input, &region, 1);
        whole->run_region(target(1), progress);
      };
      if (parallel) {
        std::thread t(run_other);
        try {
          run_whole();
        } catch (...) {
          t.join();
          throw;
        }
        t.join();
      } else {
        run_whole();
        run_other();
      }
      if (failed) std::rethrow_exception(failed);
      if (options.keep_keyframes) {
        std::vector<PolyMesh> kf[2] = {whole->take_keyframes(), other->take_keyframes()};
        std::vector<std::vector<Index>> ids[2] = {whole->take_keyframe_ids(),
                                                  other->take_keyframe_ids()};
        merge_region_keyframes(start, start_ids, label, quads.num_vertices(), kf, ids,
                               split_keyframes, split_keyframe_ids);
      }
      whole->absorb(*other);
      ++r.split_rounds;
      // A round that took off less than 5% (the halves at their share of
      // a target, or stuck) is the last.
      if (whole->alive_quads() * 20 > alive * 19) break;
    }
    whole->set_threads(options.threads);
    whole->start_tracker();
  } else {
    whole = std::make_unique<Simplifier>(quads, options, cancel, input);
  }
  Simplifier& s = *whole;
  s.run(progress, r.stop_reason, r.target_reached);
  s.finish_tracking();
  if (options.keep_keyframes) {
    r.keyframes.push_back(quads);
    r.keyframe_ids.push_back({});  // (identity, filled below)
    for (std::size_t i = 0; i < split_keyframes.size(); ++i) {
      r.keyframes.push_back(std::move(split_keyframes[i]));
      r.keyframe_ids.push_back(std::move(split_keyframe_ids[i]));
    }
    for (PolyMesh& k : s.take_keyframes()) r.keyframes.push_back(std::move(k));
    std::vector<Index> identity(quads.num_vertices());
    for (std::size_t v = 0; v < identity.size(); ++v) identity[v] = Index(v);
    r.keyframe_ids.front() = std::move(identity);
    for (std::vector<Index>& ids : s.take_keyframe_ids()) r.keyframe_ids.push_back(std::move(ids));
  }
  std::vector<Index> remap;
  r.base = s.snapshot(&remap);
  if (options.track_points) {
    // Base faces are the alive quads in id order (snapshot's order).
    r.point_map = s.tracked_on_snapshot();
    if (options.on_level)
      options.on_level(DomainLevel{r.base, r.point_map,
                                   Simplifier::ids_of(remap, r.base.num_vertices()),
                                   s.alive_in_order(), s.steps_reported()});
    r.tracked_transfers = s.tracked_transfers();
    r.tracked_fallbacks = s.tracked_fallbacks();
    r.tracked_distance = s.tracked_distance();
  }
  r.feature_edges = s.feature_edge_count();
  r.input_feature_edges = s.input_feature_edges();
  r.base_feature_edges = s.feature_edges_of(remap);
  r.base_quads = s.alive_quads();
  r.extraordinary = s.extraordinary();
  r.stats = s.stats();
  // K^0 is the base domain; drop a last committed keyframe with its quads
  // (its positions may differ by the last phase's smoothing only).
  if (options.keep_keyframes) {
    if (r.keyframes.size() > 1 && r.keyframes.back().num_faces() == r.base.num_faces() &&
        r.keyframes.back().corner_vertex == r.base.corner_vertex) {
      r.keyframes.pop_back();
      r.keyframe_ids.pop_back();
    }
    r.keyframes.push_back(r.base);
    r.keyframe_ids.push_back(Simplifier::ids_of(remap, r.base.num_vertices()));
  }
  return r;
}

}  // namespace qmap
