#pragma once
// The resampling of section 3.5, on the surface: relaxation of a quad mesh
// whose vertices lie on a reference surface, keeping its connectivity (so
// its extraordinary vertices stay those of the layout). Moves: tangential,
// toward the area-weighted mean of the quads' centroids or the mean of the
// edge neighbours (relax), toward the centroid of the surface samples
// nearest each vertex (lloyd), onto surface points the mesh cut off
// (cover), and patch-wise re-placement of tangles (untangle). The paper
// pulls its vertices back with an inverse-distance estimate; here every
// accepted position is an exact closest point of the surface.
//
// Constraints: vertices on a curve (the surface's boundary, or its feature
// edges, split into polylines at junctions) slide along their polyline only;
// pinned vertices do not move. A guarded move is taken only when no quad
// around the vertex ends worse than `min_quality` (or than it was, if it was
// worse already) and no more of them are folded, with quality the scaled
// Jacobian and a quad facing away from the surface counting as folded: no
// guarded move folds a quad.

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <utility>
#include <vector>

#include "qmap/mesh.h"
#include "qmap/raycast/embree_scene.h"

namespace qmap {

// The reference surface: closest points on it and on its curves.
class SurfaceProjector {
 public:
  // Curves: boundary edges, and with feature_angle_deg > 0 the edges whose
  // dihedral angle (between the face normals) is above it.
  SurfaceProjector(const PolyMesh& surface, double feature_angle_deg);

  struct Hit {
    Vec3 point;
    Vec3 normal;  // unit normal of the triangle hit
    Index triangle = kInvalidIndex;
    bool found() const { return triangle != kInvalidIndex; }
  };
  Hit on_surface(const Vec3& p, double max_dist = std::numeric_limits<double>::infinity()) const;

  // The closest point to `p` among the triangles connected to `start`
  // through triangles within `radius` of `p` (so it does not jump to
  // another sheet of a thin part the way the global closest point can);
  // falls back to the global search when the patch grows past a bound.
  // Thread-safe: each thread keeps its own visit stamp per triangle (a
  // thread_local array as long as the largest surface it walked).
  Hit near(const Vec3& p, Index start, double radius) const;

  std::size_t num_segments() const { return segments_.size(); }
  // The nearest curve segment (any curve).
  Index nearest_segment(const Vec3& p) const;
  // Curves are split into polylines at junctions (surface vertices where
  // three or more curve edges meet, or one ends).
  Index polyline_of(Index segment) const { return polyline_[segment]; }
  Index nearest_segment_on(const Vec3& p, Index polyline) const;
  // Arc length along a polyline (from the end it is listed from) of the
  // closest point to p; the point at arc length t (wrapped on a closed
  // polyline, clamped on an open one) and its segment.
  double curve_parameter(Index polyline, const Vec3& p) const;
  double curve_length(Index polyline) const;
  bool curve_closed(Index polyline) const;
  // +1 when arc length grows along the polyline the way the surface's faces
  // run along it (a boundary: each of its segments in one face only, that
  // face having it in this direction), -1 the other way, 0 when neither
  // holds (a feature curve, faces on both sides).
  int curve_orientation(Index polyline) const { return polyline_path_[polyline].orientation; }
  Vec3 curve_point(Index polyline, double t, Index& segment) const;
  // Corners of a polyline, as arc lengths (ascending): vertices where it
  // turns by more than 60 degrees both at the vertex (its two segments) and
  // over a larger scale (the directions to its points an arc length r away
  // on either side, r = 5% of the surface's bounding-box diagonal or an
  // eighth of the polyline, whichever is shorter; polyline_corners at 5%
  // of the diagonal). A square's corners are corners, and a small hole's
  // only if it runs straight between them, else only where it turns back on
  // itself (a slit's ends); the zigzag of a scanned outline and a round hole
  // have none.
  const std::vector<double>& curve_corners(Index polyline) const {
    return polyline_path_[polyline].corners;
  }
  // The polylines passing within `tol` of p (several at a junction).
  std::vector<Index> polylines_at(const Vec3& p, double tol) const;
  // The closest point of the polyline through `segment`, found by walking
  // it from there (never past a junction); `segment` is updated to the
  // segment holding the answer.
  Vec3 on_curve(const Vec3& p, Index& segment) const;

 private:
  TriangleBvh surface_;
  std::vector<Vec3> normals_;                   // per triangle
  std::vector<Vec3> points_;                    // surface positions
  std::vector<Index> vt_start_, vt_;            // vertex -> triangles
  std::vector<std::array<Index, 2>> segments_;  // curve edges (vertex pairs)
  std::vector<std::vector<Index>> vertex_segments_;
  std::vector<Index> polyline_;  // per segment
  std::vector<std::vector<Index>> polyline_segments_;
  struct PolylinePath {
    std::vector<Index> vertices;  // in order; a closed one repeats its first
    std::vector<Index> segments;  // segments[k] joins vertices k and k+1
    std::vector<double> length;   // arc length at each vertex
    bool closed = false;
    std::vector<double> corners;  // arc lengths of its corners, ascending
    int orientation = 0;          // see curve_orientation()
  };
  std::vector<PolylinePath> polyline_path_;
  void find_corners(PolylinePath& path, double radius) const;
  std::unique_ptr<TriangleBvh> segment_bvh_;  // segments as degenerate triangles
};

struct SurfaceRelaxOptions {
  int iterations = 20;
  double step = 0.5;         // fraction of the way to the neighbours' mean
  double min_quality = 0.3;  // see the header comment
  // Free vertices move toward the area-weighted mean of their quads'
  // centroids (evens out the density) instead of their neighbours' mean
  // (evens out the shapes).
  bool area_weighted = false;
  // With area_weighted: each quad weighs as its area times
  // 1 + min(3, chord_weight (d / l)^2), d the distance from its centre to the
  // surface (updated every 5 iterations) and l the square root of its area,
  // so quads that cut through a curved part pull their neighbours in and
  // shrink. 0 = area only.
  double chord_weight = 0;
  unsigned threads = 0;  // for the sweeps and the Lloyd queries; 0 = all cores
};

// cover()'s patch moves: a corner that cannot move onto an uncovered point
// alone goes there with the vertices of `rings` rings around it (2, then 4,
// ... up to patch_rings), which follow it by tangential smoothing on the
// surface with the patch's outermost ring held, so the cells stretch over a
// tip instead of one quad spiking up to it. The move is kept only when no
// quad of the patch ends below patch_min_quality (or below the patch's worst
// before, if that was lower) and no more of them are folded; a corner whose
// patch moves failed is not tried again in the same call. (Over the test
// models at 17 grid sizes, 170 remeshes: Hausdorff/d_B mean 0.0170 ->
// 0.0152, inverted quads 111 -> 89; README "Resampling".)
struct CoverOptions {
  int patch_rings = 4;  // 0: single moves only
  double patch_min_quality = 0.3;
  unsigned threads = 0;  // for the points' distances; 0 = all cores
};

// tighten()'s moves (see there). The quality bound is that of cover()'s
// single moves: these moves trade a little shape for distance where a quad
// cuts across the surface.
struct TightenOptions {
  int patch_rings = 4;        // patches of 1, 2, 4, ... rings up to this
  double min_quality = 0.05;  // no quad of a patch ends below (or below its worst before)
  double progress = 0.98;     // the quad's mean deviation must fall below this fraction of it
  int rounds = 3;             // or until a round moves nothing
  // At most this many targets a round per quad of the mesh (the worst):
  // 250 on a 10,000-quad grid, more than any test model has at default
  // options; a grid far off everywhere would have thousands.
  double targets_per_face = 0.025;
  unsigned threads = 0;  // for the quads' deviations and the points' distances; 0 = all cores
};

struct SurfaceRelaxStats {
  std::size_t moves = 0;     // accepted
  std::size_t rejected = 0;  // refused by the quality or surface checks
};

// Relaxation of one quad mesh on the surface. `curve_edges`: edges of
// `mesh` that must follow the surface's curves (a vertex on exactly two of
// them slides; on one, or more than two, it is pinned). `pinned`: empty, or
// per vertex, true = never moves. The mesh is modified in place and must
// outlive the relaxer. Long calls throw CancelledError when `cancel` is set.
class SurfaceRelaxer {
 public:
  SurfaceRelaxer(PolyMesh& mesh, const SurfaceProjector& surface,
                 const std::vector<std::array<Index, 2>>& curve_edges,
                 const std::vector<char>& pinned);

  SurfaceRelaxStats relax(const SurfaceRelaxOptions& options,
                          const std::atomic<bool>* cancel = nullptr);

  // Lloyd iterations toward a centroidal Voronoi tessellation of the
  // surface: every sample (a point of the surface with its normal and area)
  // goes to its nearest vertex, and each free vertex moves (guarded, as in
  // relax) toward the weighted centroid of its samples. Unlike the local
  // smoothing, this pulls vertices into parts of the surface the mesh
  // undersamples (protrusions a coarse placement squeezed).
  SurfaceRelaxStats lloyd(const std::vector<Vec3>& samples, const std::vector<Vec3>& sample_normals,
                          const std::vector<double>& weights, int iterations,
                          const SurfaceRelaxOptions& options,
                          const std::atomic<bool>* cancel = nullptr);

  // The "ballooning" of section 3.5, exact: for each of `points` (on the
  // surface) farther than `tolerance` from the mesh, farthest first, the
  // nearest free corner of the closest face moves onto it (when that folds
  // no quad) and is pinned there. Smoothing pulls vertices off tips and
  // thin protrusions; this puts them back. Where no corner can go alone
  // (the point is a tip several cells out, or the ring would fold), a
  // corner goes with a patch around it (CoverOptions). Returns the
  // vertices moved.
  std::size_t cover(const std::vector<Vec3>& points, double tolerance,
                    const std::atomic<bool>* cancel = nullptr, const CoverOptions& options = {});

  // The other side of cover(): quads whose middles leave the surface by
  // more than `tolerance` although their corners lie on it (a quad spanning
  // a crease or a groove), worst first. A corner of the quad moves toward
  // the surface point nearest the quad's farthest point, all the way or
  // part of it, alone or with a patch around it that follows (as in cover).
  // A move is kept only when the quad's mean deviation falls (by 2% or
  // more), no quad of the patch ends below TightenOptions::min_quality (or
  // below its worst before) or folded, no quad of the patch ends farther
  // from the surface than it was unless within the tolerance or below the
  // quad's deviation before, and none of `points` (on the surface) that
  // the patch had nearest ends farther from the mesh than it was unless
  // within the tolerance: neither side's largest distance grows. The corner
  // is pinned there. A corner cover() pinned may move too: the guard keeps
  // each of `points` it covered within the tolerance (other targets cover()
  // had are not guarded). No move is tried among folded quads (the
  // untangling and the climbs have had their go there). Up to
  // TightenOptions::rounds rounds (a corner moves once a round). Returns
  // the moves kept.
  std::size_t tighten(const std::vector<Vec3>& points, double tolerance,
                      const std::atomic<bool>* cancel = nullptr,
                      const TightenOptions& options = {});

  // Tangles the guarded moves cannot undo (folded quads among bunched
  // vertices): the folded quads and `rings` rings of quads around them are
  // re-placed as a whole by unguarded Laplacian smoothing on the surface
  // with the patch's outline held, and the new placement is kept only when
  // the patch has fewer folded quads than before. Returns the folded quads
  // left in the mesh.
  std::size_t untangle(int rings, int iterations, const std::atomic<bool>* cancel = nullptr);

  // Hill-climbing on the worst quads: each vertex of a folded or nearly
  // folded quad (scaled Jacobian <= 0.05) that may move (a boundary or
  // feature vertex along its curve) goes to whichever of a few candidate
  // positions (toward its neighbours, their mean, the far corners of its
  // quads, a compass of tangent directions) improves its ring's graded_score
  // most, if any does; up to `sweeps` sweeps. Returns the folded quads left.
  std::size_t raise_worst(int sweeps, const std::atomic<bool>* cancel = nullptr);

  // Last resort on the folded quads left (quality <= 0): each corner that may
  // move (a vertex cover() pinned included) goes to the candidate position,
  // from a denser set than raise_worst's, that leaves fewer folded quads in
  // its ring, or as many with a better worst one; never more. Then, while
  // at most 16 quads are folded, two corners of each at once (mend_pair).
  // Meant for the finished mesh only (it trades the cover of a tip for an
  // unfolded quad).
  // Up to `sweeps` sweeps, ending after three that leave no fewer folded
  // quads than the fewest yet. Returns the folded quads left.
  std::size_t mend_folds(int sweeps, const std::atomic<bool>* cancel = nullptr);

  // The surface triangle each vertex lies on.
  const std::vector<Index>& host_triangles() const { return host_; }

 private:
  enum Role : std::uint8_t { kFree, kCurve, kFixed };
  // Fills sweep_levels_.
  void schedule_sweeps();
  // One Gauss-Seidel sweep in vertex order, run by sweep_levels_: move(v)
  // returns 1 moved, 0 refused, -1 not tried; the counts go to `stats`.
  template <class Move>
  void sweep(unsigned threads, SurfaceRelaxStats& stats, Move&& move);
  // relax()'s move of v: 1 moved, 0 refused, -1 not tried (fixed, or no
  // neighbours to move toward).
  int relax_vertex(Index v, const SurfaceRelaxOptions& options,
                   const std::vector<double>& chord_factor);
  // cover()'s patch move of v onto `target` (see CoverOptions); on success
  // v is pinned there and the patch marked in `touched`.
  bool cover_with_patch(Index v, const SurfaceProjector::Hit& target, int rings, double min_quality,
                        std::vector<char>& touched);
  // A patch move (cover_with_patch, tighten): v and the vertices up to
  // `rings` edges out; `free` are those inside the outermost ring that may
  // follow (free role, not in `touched`), `faces` every quad touching the
  // patch; the positions before the move, to undo it.
  struct PatchMove {
    std::vector<Index> verts, faces, free, moving;  // moving: free, then v
    std::vector<Vec3> saved_pos, saved_normal;
    std::vector<Index> saved_host;
  };
  PatchMove patch_around(Index v, int rings, const std::vector<char>& touched);
  // Puts v on `target` and lets the free vertices follow for `sweeps`
  // tangential smoothing sweeps on the surface (the outline held).
  void apply_patch_move(PatchMove& m, const SurfaceProjector::Hit& target, int sweeps);
  void revert_patch_move(const PatchMove& m);
  // mend_folds' move of two corners at once: corners a and b of folded
  // quad f to the pair of candidate places (each corner's as in
  // move_targets, with 8 tangent directions at 4, 1 and 1/2 times its mean
  // edge length, and toward the corner across the quad, at steps 1, 1/2,
  // 1/4) that
  // leaves the fewest folded quads round them, or as many with the best
  // worst one, if better than they stand; false when none is.
  bool mend_pair(Index f, int a, int b);

  // The worst quality among `faces` and how many of them are folded.
  std::pair<double, std::size_t> worst_and_folded(const std::vector<Index>& faces) const;
  // The largest distance to the surface over the points (i, j, k) / steps
  // of each of f's fan triangles (the triangles the metrics sample), where
  // it is, and the mean over those points.
  double face_deviation(Index f, Vec3* worst = nullptr, double* mean = nullptr,
                        int steps = 6) const;
  double quality(Index f, Index v, const Vec3& p, const Vec3& n) const;
  double face_quality(Index f) const;  // quality() as the mesh stands
  double ring_quality(Index v, const Vec3& p, const Vec3& n, double stop_below) const;
  // quality(), but graded where that is flat: a quad facing against its
  // corners' normals scores in [-3, -1] by how far its worst corner turns
  // against them, so a hill climb can leave such a fold step by step.
  double graded_quality(Index f, Index v, const Vec3& p, const Vec3& n) const;
  // The ring's worst graded quality, then (a tenth as much) the mean of the
  // bad quads' ones: a move that mends one of two folds counts.
  double graded_score(Index v, const Vec3& p, const Vec3& n) const;
  bool acceptable(Index v, const Vec3& p, const Vec3& n, double min_quality) const;
  // Moves v toward `target` (tangentially, then onto the surface or its
  // curve), trying step, step/2, step/4; false when every try is refused.
  bool try_move(Index v, const Vec3& target, double step, double min_quality);
  // Candidate targets for a hill-climbing move of v (raise_worst, mend_folds):
  // its neighbours, their mean, its quads' far corners, and `directions`
  // tangent directions at each of `radii` times its mean edge length.
  std::vector<Vec3> move_targets(Index v, int directions,
                                 std::initializer_list<double> radii) const;
  // v moved `step` of the way toward `target` (tangentially, then onto the
  // surface without changing sheet, or along its curve): false when there is
  // no such point.
  bool place_toward(Index v, const Vec3& target, double step, SurfaceProjector::Hit& h,
                    Index& segment) const;

  PolyMesh& mesh_;
  const SurfaceProjector& surface_;
  std::vector<Index> vf_start_, vf_;
  std::vector<std::vector<Index>> nbr_, curve_nbr_;
  // The vertices with quads in levels: a vertex comes after every lower
  // vertex of its quads, so relax() and lloyd() move a level's vertices in
  // parallel and end exactly where the sweep in vertex order would.
  std::vector<std::vector<Index>> sweep_levels_;
  std::vector<std::size_t> sweep_level_sizes_;
  std::vector<std::uint8_t> role_;
  std::vector<std::uint8_t> covered_;  // pinned by cover()
  std::vector<int> patch_ring_;        // cover_with_patch's scratch
  std::vector<Index> segment_;
  std::vector<Vec3> normal_;
  std::vector<Index> host_;
};

}  // namespace qmap
