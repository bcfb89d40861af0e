#include "qmap/raycast/embree_scene.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "qmap/errors.h"

#if defined(__SSE__) || defined(__x86_64__) || defined(_M_X64)
#include <xmmintrin.h>
#define QMAP_HAVE_MXCSR 1
#endif

namespace qmap {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Embree refuses vertices beyond this magnitude (its FLT_LARGE); we refuse them
// first, with a message, rather than let Embree drop the triangles silently.
constexpr double kMaxCoordinate = 1e18;

// ---------------------------------------------------------------------------
// Exact point-triangle distance.

// Closest point of p on segment [a, b]; s is the parameter (0 at a, 1 at b).
// A zero-length segment gives a. The end points are returned exactly.
inline void closest_on_segment(const Vec3& p, const Vec3& a, const Vec3& b, double& s, Vec3& q,
                               double& d2) {
  const Vec3 ab = b - a;
  const double l2 = dot(ab, ab);
  s = 0;
  if (l2 > 0) s = std::clamp(dot(p - a, ab) / l2, 0.0, 1.0);
  q = s == 0 ? a : (s == 1 ? b : a + ab * s);
  d2 = sqr_norm(p - q);
}

// Edge e of the triangle: 0 = (a, b), 1 = (b, c), 2 = (c, a). Updates `best`
// when the edge is strictly closer.
inline void try_edge(const Vec3& p, const Vec3* v, int e, TrianglePoint& best) {
  const int i = e;
  const int j = (e + 1) % 3;
  double s, d2;
  Vec3 q;
  closest_on_segment(p, v[i], v[j], s, q, d2);
  if (d2 < best.sq_distance) {
    best.point = q;
    best.sq_distance = d2;
    best.barycentric = {0, 0, 0};
    best.barycentric[i] = 1 - s;
    best.barycentric[j] = s;
  }
}

}  // namespace

TrianglePoint closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b,
                                        const Vec3& c) {
  const Vec3 v[3] = {a, b, c};
  const Vec3 ab = b - a, ac = c - a, bc = c - b;
  const Vec3 n = cross(ab, ac);
  const double nn = dot(n, n);
  const double l2max = std::max({dot(ab, ab), dot(ac, ac), dot(bc, bc)});

  TrianglePoint best;
  best.sq_distance = kInf;

  // nn = |ab|^2 |ac|^2 sin^2(angle). Below this the plane is numerically
  // meaningless (sine ~1e-12) and the triangle is as good as its edges.
  if (nn > 1e-24 * l2max * l2max) {
    // Signed sub-areas (times |n|) of the projection of p, one per corner, each
    // from that corner's opposite edge: the height of p above the plane drops
    // out of cross(edge, p - x) . n, and no weight is derived from the others.
    const double wa = dot(cross(bc, p - b), n);
    const double wb = dot(cross(a - c, p - c), n);
    const double wc = dot(cross(ab, p - a), n);
    if (wa >= 0 && wb >= 0 && wc >= 0) {
      const double sum = wa + wb + wc;
      if (sum > 0) {
        const double u = wb / sum, w = wc / sum;
        best.barycentric = {wa / sum, u, w};
        best.point = a + ab * u + ac * w;
        best.sq_distance = sqr_norm(p - best.point);
        return best;
      }
    }
    // Outside: the closest point is on an edge the projection lies beyond.
    if (wc < 0) try_edge(p, v, 0, best);
    if (wa < 0) try_edge(p, v, 1, best);
    if (wb < 0) try_edge(p, v, 2, best);
    if (best.sq_distance < kInf) return best;
  }
  // Degenerate (or all weights non-positive by rounding): the union of the edges.
  for (int e = 0; e < 3; ++e) try_edge(p, v, e, best);
  if (!(best.sq_distance < kInf)) {  // NaN input: report corner a
    best.point = a;
    best.barycentric = {1, 0, 0};
    best.sq_distance = sqr_norm(p - a);
  }
  return best;
}

FanTriangulation fan_triangulate(const PolyMesh& mesh) {
  FanTriangulation out;
  std::size_t count = 0;
  for (std::size_t f = 0; f < mesh.num_faces(); ++f)
    if (mesh.face_size(f) >= 3) count += mesh.face_size(f) - 2;
  out.triangles.reserve(count);
  out.face.reserve(count);
  out.fan.reserve(count);
  const std::size_t nv = mesh.num_vertices();
  for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
    const Index n = mesh.face_size(f);
    const Index* fv = mesh.face_vertices(f);
    for (Index i = 0; i < n; ++i)
      if (fv[i] >= nv)
        throw InvalidMeshError("bad_index", "face " + std::to_string(f) + " names vertex " +
                                                std::to_string(fv[i]) + " but the mesh has " +
                                                std::to_string(nv) + " vertices");
    for (Index k = 0; k + 2 < n; ++k) {
      out.triangles.push_back({fv[0], fv[k + 1], fv[k + 2]});
      out.face.push_back(static_cast<Index>(f));
      out.fan.push_back(k);
    }
  }
  return out;
}

// ---------------------------------------------------------------------------
// Embree device and scene.

namespace {

thread_local std::string t_last_embree_error;

void embree_error_callback(void*, RTCError code, const char* message) {
  if (code == RTC_ERROR_NONE) return;
  t_last_embree_error = message ? message : "unknown Embree error";
}

const char* embree_error_name(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE:
      return "none";
    case RTC_ERROR_INVALID_ARGUMENT:
      return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION:
      return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY:
      return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU:
      return "unsupported CPU";
    case RTC_ERROR_CANCELLED:
      return "cancelled";
    default:
      return "unknown error";
  }
}

// One device per process, created on first use. A failed creation throws and
// is retried by the next caller (a static whose constructor throws is not
// considered initialised).
struct Device {
  RTCDevice device = nullptr;
  Device() {
    device = rtcNewDevice(nullptr);
    if (!device) {
      const RTCError code = rtcGetDeviceError(nullptr);
      throw Error("embree_device",
                  std::string("cannot create the Embree device: ") + embree_error_name(code) +
                      (code == RTC_ERROR_UNSUPPORTED_CPU ? " (Embree needs at least SSE2)" : ""));
    }
    rtcSetDeviceErrorFunction(device, embree_error_callback, nullptr);
  }
  ~Device() {
    if (device) rtcReleaseDevice(device);
  }
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;
};

RTCDevice embree_device() {
  static Device d;
  return d.device;
}

[[noreturn]] void throw_embree(RTCDevice device, const char* what) {
  const RTCError code = rtcGetDeviceError(device);
  std::string msg = std::string("Embree failed to ") + what + ": " + embree_error_name(code);
  if (!t_last_embree_error.empty()) msg += " (" + t_last_embree_error + ")";
  t_last_embree_error.clear();
  throw Error("embree_error", msg);
}

// Rounds up to the next float so the float radius Embree culls with is never
// below the double bound.
inline float float_at_least(double x) {
  if (!(x < static_cast<double>(std::numeric_limits<float>::max())))
    return std::numeric_limits<float>::infinity();
  float f = static_cast<float>(x);
  if (static_cast<double>(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}

}  // namespace

struct TriangleBvh::Impl {
  std::vector<Vec3> positions;
  FanTriangulation tris;
  BoundingBox box;
  // Embree gets every point less `shift` (the centre of the used vertices'
  // box): a model far from the origin keeps its float precision there.
  Vec3 shift;
  double coord_scale = 0;  // largest |coordinate - shift| of a used vertex
  RTCScene scene = nullptr;

  Impl() = default;
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
  }

  void build();
};

void TriangleBvh::Impl::build() {
  const std::size_t nv = positions.size();
  std::vector<char> used(nv, 0);
  for (std::size_t t = 0; t < tris.size(); ++t)
    for (Index v : tris.triangles[t]) {
      if (v >= nv)
        throw InvalidMeshError("bad_index", "triangle " + std::to_string(t) + " names vertex " +
                                                std::to_string(v) + " but there are " +
                                                std::to_string(nv) + " vertices");
      used[v] = 1;
    }
  for (std::size_t v = 0; v < nv; ++v) {
    if (!used[v]) continue;
    const Vec3& p = positions[v];
    const double m = std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)});
    if (!(m <= kMaxCoordinate))
      throw InvalidMeshError(
          "invalid_position",
          "vertex " + std::to_string(v) + " has a non-finite coordinate or one beyond 1e18");
    box.extend(p);
  }
  if (tris.size() == 0) return;
  shift = box.center();
  for (std::size_t v = 0; v < nv; ++v)
    if (used[v]) {
      const Vec3 d = positions[v] - shift;
      coord_scale = std::max({coord_scale, std::fabs(d.x), std::fabs(d.y), std::fabs(d.z)});
    }
  if (tris.size() > 0xfffffff0u)
    throw InvalidMeshError("too_large", "more than 4 billion triangles");

  RTCDevice device = embree_device();
  scene = rtcNewScene(device);
  if (!scene) throw_embree(device, "create a scene");
  rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_MEDIUM);

  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  if (!geom) throw_embree(device, "create a triangle geometry");
  auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0,
                                                         RTC_FORMAT_FLOAT3, 3 * sizeof(float), nv));
  auto* ib = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), tris.size()));
  if (!vb || !ib) {
    rtcReleaseGeometry(geom);
    throw_embree(device, "allocate geometry buffers");
  }
  for (std::size_t v = 0; v < nv; ++v) {
    // Unused vertices may hold anything; Embree never reads them for bounds.
    const Vec3 p = used[v] ? positions[v] - shift : Vec3{};
    vb[3 * v + 0] = static_cast<float>(p.x);
    vb[3 * v + 1] = static_cast<float>(p.y);
    vb[3 * v + 2] = static_cast<float>(p.z);
  }
  for (std::size_t t = 0; t < tris.size(); ++t)
    for (int k = 0; k < 3; ++k) ib[3 * t + k] = tris.triangles[t][k];
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene);
  if (rtcGetDeviceError(device) != RTC_ERROR_NONE) throw_embree(device, "build the BVH");
}

TriangleBvh::TriangleBvh(const PolyMesh& mesh) : impl_(std::make_unique<Impl>()) {
  impl_->tris = fan_triangulate(mesh);
  impl_->positions = mesh.positions;
  impl_->build();
}

TriangleBvh::TriangleBvh(std::vector<Vec3> positions, std::vector<std::array<Index, 3>> triangles)
    : impl_(std::make_unique<Impl>()) {
  impl_->positions = std::move(positions);
  impl_->tris.triangles = std::move(triangles);
  const std::size_t n = impl_->tris.triangles.size();
  impl_->tris.face.resize(n);
  impl_->tris.fan.assign(n, 0);
  for (std::size_t t = 0; t < n; ++t) impl_->tris.face[t] = static_cast<Index>(t);
  impl_->build();
}

TriangleBvh::~TriangleBvh() = default;
TriangleBvh::TriangleBvh(TriangleBvh&&) noexcept = default;
TriangleBvh& TriangleBvh::operator=(TriangleBvh&&) noexcept = default;

std::size_t TriangleBvh::num_triangles() const {
  return impl_->tris.size();
}
const std::vector<Vec3>& TriangleBvh::positions() const {
  return impl_->positions;
}
const std::array<Index, 3>& TriangleBvh::triangle(std::size_t t) const {
  return impl_->tris.triangles[t];
}
Index TriangleBvh::triangle_face(std::size_t t) const {
  return impl_->tris.face[t];
}
Index TriangleBvh::triangle_fan_index(std::size_t t) const {
  return impl_->tris.fan[t];
}
const FanTriangulation& TriangleBvh::triangulation() const {
  return impl_->tris;
}
BoundingBox TriangleBvh::bounds() const {
  return impl_->box;
}

namespace {

struct PointQueryState {
  const Vec3* positions;
  const std::array<Index, 3>* triangles;
  Vec3 p;
  double slack;       // absolute float-rounding allowance for the culling radius
  double tie_margin;  // absolute double-rounding allowance for the box test
  double best_d2;
  double reject_d2;  // triangles whose box is farther than this cannot win
  Index best_tri;
  TrianglePoint best;
};

// Embree culls with a float sphere around a float query point against float
// boxes of float vertices. The radius it gets is the exact double bound
// widened by a relative 1e-6 plus `slack` (1e-6 of the coordinate magnitude,
// ~16 float ulps), so no triangle at or below the exact best distance is ever
// culled: the answer is the exact minimum over all triangles.
inline float culling_radius(double dist, double slack) {
  return float_at_least(dist * (1 + 1e-6) + slack);
}

bool point_query_callback(RTCPointQueryFunctionArguments* args) {
  auto* s = static_cast<PointQueryState*>(args->userPtr);
  const Index t = args->primID;
  const std::array<Index, 3>& tri = s->triangles[t];
  const Vec3& a = s->positions[tri[0]];
  const Vec3& b = s->positions[tri[1]];
  const Vec3& c = s->positions[tri[2]];
  // Embree calls back for every triangle of a leaf whose box meets the sphere;
  // most are rejected by their own box, much cheaper than the exact distance.
  // (Conservative: the box distance never exceeds the triangle distance.)
  // The margin in reject_d2 keeps rounding from deciding a near-tie here, so
  // the answer stays the exact argmin whatever the visiting order.
  if (s->reject_d2 < kInf) {
    double box_d2 = 0;
    for (int k = 0; k < 3; ++k) {
      const double lo = std::min({a[k], b[k], c[k]}), hi = std::max({a[k], b[k], c[k]});
      const double e = s->p[k] < lo ? lo - s->p[k] : (s->p[k] > hi ? s->p[k] - hi : 0.0);
      box_d2 += e * e;
    }
    if (box_d2 > s->reject_d2) return false;
  }
  const TrianglePoint tp = closest_point_on_triangle(s->p, a, b, c);
  if (tp.sq_distance < s->best_d2 || (tp.sq_distance == s->best_d2 && t < s->best_tri)) {
    s->best = tp;
    s->best_d2 = tp.sq_distance;
    s->best_tri = t;
    const double dist = std::sqrt(tp.sq_distance);
    s->reject_d2 = (dist + s->tie_margin) * (dist + s->tie_margin);
    const float r = culling_radius(dist, s->slack);
    if (r < args->query->radius) {
      args->query->radius = r;
      return true;
    }
  }
  return false;
}

}  // namespace

ClosestHit TriangleBvh::closest_point(const Vec3& p, double max_dist) const {
  ClosestHit hit;
  const Impl& im = *impl_;
  if (!im.scene || !is_finite(p) || !(max_dist >= 0)) return hit;

  const Vec3 ps = p - im.shift;
  const double pm = std::max({std::fabs(ps.x), std::fabs(ps.y), std::fabs(ps.z)});
  if (!(pm < 1e30)) return hit;  // beyond float: Embree cannot place it
  PointQueryState s;
  s.positions = im.positions.data();
  s.triangles = im.tris.triangles.data();
  s.p = p;
  s.slack = 1e-6 * (im.coord_scale + pm);
  s.tie_margin = 1e-6 * s.slack;
  s.best_d2 = max_dist == kInf ? kInf : max_dist * max_dist;
  s.reject_d2 = max_dist == kInf ? kInf : (max_dist + s.tie_margin) * (max_dist + s.tie_margin);
  s.best_tri = kInvalidIndex;

  RTCPointQuery q;
  q.x = static_cast<float>(ps.x);
  q.y = static_cast<float>(ps.y);
  q.z = static_cast<float>(ps.z);
  q.time = 0;
  q.radius =
      max_dist == kInf ? std::numeric_limits<float>::infinity() : culling_radius(max_dist, s.slack);
  RTCPointQueryContext ctx;
  rtcInitPointQueryContext(&ctx);
  rtcPointQuery(im.scene, &q, &ctx, point_query_callback, &s);

  if (s.best_tri == kInvalidIndex) return hit;
  hit.point = s.best.point;
  hit.sq_distance = s.best.sq_distance;
  hit.triangle = s.best_tri;
  hit.face = im.tris.face[s.best_tri];
  hit.barycentric = s.best.barycentric;
  return hit;
}

std::optional<RayHit> TriangleBvh::intersect(const Vec3& origin, const Vec3& dir, double tnear,
                                             double tfar) const {
  const Impl& im = *impl_;
  if (!im.scene || !is_finite(origin) || !is_finite(dir) || sqr_norm(dir) == 0) return {};
  if (!(tnear >= 0) || !(tnear <= tfar)) return {};

  RTCRayHit rh;
  const Vec3 os = origin - im.shift;
  rh.ray.org_x = static_cast<float>(os.x);
  rh.ray.org_y = static_cast<float>(os.y);
  rh.ray.org_z = static_cast<float>(os.z);
  rh.ray.dir_x = static_cast<float>(dir.x);
  rh.ray.dir_y = static_cast<float>(dir.y);
  rh.ray.dir_z = static_cast<float>(dir.z);
  // Widen the float interval by rounding outwards; t is clamped back below.
  float fnear = static_cast<float>(tnear);
  if (static_cast<double>(fnear) > tnear) fnear = std::nextafter(fnear, 0.0f);
  rh.ray.tnear = fnear;
  rh.ray.tfar = float_at_least(tfar);
  rh.ray.time = 0;
  rh.ray.mask = 0xffffffffu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  for (unsigned& id : rh.hit.instID) id = RTC_INVALID_GEOMETRY_ID;

  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  rtcIntersect1(im.scene, &ctx, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return {};

  RayHit out;
  out.triangle = rh.hit.primID;
  out.face = im.tris.face[out.triangle];
  const std::array<Index, 3>& tri = im.tris.triangles[out.triangle];
  const Vec3& a = im.positions[tri[0]];
  const Vec3& b = im.positions[tri[1]];
  const Vec3& c = im.positions[tri[2]];
  const Vec3 n = cross(b - a, c - a);
  const double nn = dot(n, n);
  out.normal = normalized(n);

  // Refine in double: intersect the ray with the triangle's plane, then take
  // the barycentrics of that point (clamped onto the triangle).
  const double denom = dot(dir, n);
  bool refined = false;
  if (denom != 0 && nn > 0) {
    const double t = dot(a - origin, n) / denom;
    if (std::isfinite(t)) {
      out.t = std::clamp(t, tnear, tfar);
      const Vec3 x = origin + dir * out.t;
      double w[3] = {dot(cross(c - b, x - b), n), dot(cross(a - c, x - c), n),
                     dot(cross(b - a, x - a), n)};
      for (double& wi : w) wi = std::max(0.0, wi);
      const double sum = w[0] + w[1] + w[2];
      if (sum > 0) {
        out.barycentric = {w[0] / sum, w[1] / sum, w[2] / sum};
        refined = true;
      }
    }
  }
  if (!refined) {
    const double u = std::clamp(static_cast<double>(rh.hit.u), 0.0, 1.0);
    const double v = std::clamp(static_cast<double>(rh.hit.v), 0.0, 1.0 - u);
    out.barycentric = {1 - u - v, u, v};
    out.t = std::clamp(static_cast<double>(rh.ray.tfar), tnear, tfar);
  }
  out.point = a * out.barycentric[0] + b * out.barycentric[1] + c * out.barycentric[2];
  return out;
}

ScopedFlushDenormals::ScopedFlushDenormals() {
#ifdef QMAP_HAVE_MXCSR
  saved_ = _mm_getcsr();
  _mm_setcsr(saved_ | 0x8040u);  // FTZ (bit 15) | DAZ (bit 6)
#endif
}

ScopedFlushDenormals::~ScopedFlushDenormals() {
#ifdef QMAP_HAVE_MXCSR
  _mm_setcsr(saved_);
#endif
}

}  // namespace qmap
