// qmap_bench: the figures the issues ask for, as medians over repeated runs.
//   qmap_bench [--repeats N] [--data DIR]
//              [--table1 | --map | --scaling | --sweep [SIZES] | --scaled [FACTORS]]
// Prints, for tests/data/stanford-bunny.obj: read time, repair time, quad
// split time, metrics (against its own quad split) time; per model: the
// counts after repair and the split, the simplification to the coarsest
// domain, the map onto the base domain at the coarsest domain and at 100
// base quads (--map: only that), and the paper's Table 1 for a remesh at
// default options (--table1: only that). --scaling: the Bunny's remesh at
// default options as it is and split 1-to-4 (the same shape from four times
// the triangles), to show how the time grows with the input. --sweep: every
// model at default options at eleven grid sizes around 10,000 vertices (or
// the SIZES given), the quality figures per model and over all (see
// bench_sweep); --scaled: the same for every model scaled by eight factors
// near 1 (or the FACTORS given), each another base domain. Machines are
// shared and noisy: read the medians, and compare ratios within one run.

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "qmap/io/read_mesh.h"
#include "qmap/io/write_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/metrics.h"
#include "qmap/quad_quality.h"
#include "qmap/quad_split.h"
#include "qmap/remesh.h"
#include "qmap/simplify.h"
#include "qmap/topology.h"

namespace {

// (The mean of the middle two for an even count.)
double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

double median_seconds(int repeats, const std::function<void()>& fn) {
  std::vector<double> t;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return median(std::move(t));
}

// Runs `fn` in a child process (so that its peak memory, the max RSS from
// wait4, is its own) and returns the line it printed and that peak in MB.
std::pair<std::string, double> run_forked(const std::function<std::string()>& fn) {
  int fds[2];
  if (pipe(fds) != 0) throw std::runtime_error("pipe failed");
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    close(fds[0]);
    std::string out;
    int code = 0;
    try {
      out = fn();
    } catch (const std::exception& e) {
      out = std::string("failed: ") + e.what();
      code = 1;
    }
    if (write(fds[1], out.data(), out.size()) < 0) _exit(3);
    _exit(code);
  }
  close(fds[1]);
  std::string got;
  char buf[256];
  for (ssize_t n; (n = read(fds[0], buf, sizeof buf)) > 0;) got.append(buf, std::size_t(n));
  close(fds[0]);
  int status = 0;
  struct rusage ru {};
  wait4(pid, &status, 0, &ru);
  return {got, double(ru.ru_maxrss) / 1024.0};
}

// The paper's Table 1 for every model: qmap::remesh at default options (what
// `qmap remesh IN -o OUT` and a server job do), then at the coarsest base
// domain (base_quads = 1), with the paper's columns: input vertices, stage
// times I (simplify, with the map tracked inside it), II (the map's
// relaxation, see README "Mapping"), III (resample), T (total, including
// repair, split and metrics), remesh vertices, extraordinary vertices,
// worst valence, scaled Jacobian (median, worst), corner angles (median,
// standard deviation), error (Hausdorff and mean distance over d_B) and
// peak memory; and ours: inverted quads, bad UV faces, the map's folds.
void bench_table1_at(const std::string& data, const std::vector<const char*>& models,
                     std::size_t base_quads) {
  std::printf(
      "%-22s %6s %6s %5s %6s %6s %6s %7s %7s %5s %7s %6s %6s %6s %7s %8s %5s %5s %13s %7s\n",
      "model", "in_V", "base", "extra", "out_V", "I_s", "II_s", "III_s", "T_s", "val", "SJ_med",
      "SJ_min", "ang_md", "ang_sd", "H/d_B", "mean/d_B", "inv", "uvbad", "map_folds", "peak_MB");
  std::fflush(stdout);
  for (const char* name : models) {
    const auto [line, peak] = run_forked([&] {
      const qmap::PolyMesh mesh = qmap::read_mesh_file(data + "/" + name).mesh;
      qmap::RemeshOptions options;
      options.base_quads = base_quads;
      const qmap::RemeshResult r = qmap::remesh(mesh, options);
      char folds[64];
      std::snprintf(folds, sizeof folds, "%zu -> %zu", r.map_flips_before, r.map_flips_after);
      const qmap::MeshQuality& q = r.metrics.quality;
      char buf[512];
      std::snprintf(buf, sizeof buf,
                    "%6zu %6zu %5zu %6zu %6.2f %6.2f %7.2f %7.2f %5zu %7.3f %6.2f %6.1f %6.1f "
                    "%7.4f %8.5f %5zu %5zu %13s",
                    r.metrics.original_topology.vertices, r.base_quads, r.base_extraordinary,
                    r.remesh.num_vertices(), r.seconds.simplify, r.seconds.map, r.seconds.resample,
                    r.seconds.total, q.max_valence, q.scaled_jacobian.median, q.scaled_jacobian.min,
                    q.angle_deg.median, q.angle_deg.stddev, r.metrics.hausdorff_over_diag,
                    r.metrics.mean_distance_over_diag, q.inverted,
                    r.uv.flipped_faces + r.uv.overlapping_faces, folds);
      return std::string(buf);
    });
    std::printf("%-22s %s %7.1f\n", name, line.c_str(), peak);
    std::fflush(stdout);
  }
}

void bench_table1(const std::string& data, const std::vector<const char*>& models) {
  std::printf(
      "\nTable 1: remesh at default options (base_tolerance 0.1, 10,000 target vertices); "
      "in_V = input vertices; seconds I simplify (+ map tracking), II map relaxation, III "
      "resample, T total; val = worst valence; ang = corner angles in degrees (median, standard "
      "deviation); peak = max RSS of the process; map_folds = M's sub-triangles folded on the "
      "base domain before -> after the map's relaxation\n");
  bench_table1_at(data, models, 0);
  std::printf("\nTable 1 at the coarsest base domain (base_quads 1, 10,000 target vertices)\n");
  bench_table1_at(data, models, 1);
}

// Each triangle into four at its edges' midpoints (other faces are kept):
// the same surface from four times the triangles.
qmap::PolyMesh split_triangles(const qmap::PolyMesh& in) {
  qmap::PolyMesh out;
  out.positions = in.positions;
  std::map<std::pair<qmap::Index, qmap::Index>, qmap::Index> mid;
  auto midpoint = [&](qmap::Index a, qmap::Index b) {
    const auto key = std::minmax(a, b);
    const auto [it, added] = mid.try_emplace(key, qmap::Index(out.positions.size()));
    if (added) out.positions.push_back((in.positions[a] + in.positions[b]) * 0.5);
    return it->second;
  };
  for (std::size_t f = 0; f < in.num_faces(); ++f) {
    const qmap::Index* v = in.face_vertices(f);
    if (in.face_size(f) != 3) {
      out.add_face(std::vector<qmap::Index>(v, v + in.face_size(f)));
      continue;
    }
    const qmap::Index ab = midpoint(v[0], v[1]), bc = midpoint(v[1], v[2]),
                      ca = midpoint(v[2], v[0]);
    out.add_face({v[0], ab, ca});
    out.add_face({ab, v[1], bc});
    out.add_face({ca, bc, v[2]});
    out.add_face({ab, bc, ca});
  }
  return out;
}

// Remesh time against input size (PIPELINE: near-linear speed): the Bunny
// and its 1-to-4 split, remeshed at default options in their own processes,
// `repeats` runs each; the medians per stage, peak memory, and the ratio of
// the totals (4.0 would be linear in the input's triangles).
void bench_scaling(const std::string& data, int repeats) {
  const qmap::PolyMesh bunny = qmap::read_mesh_file(data + "/stanford-bunny.obj").mesh;
  std::printf(
      "\nscaling: qmap::remesh at default options of stanford-bunny.obj and of its 1-to-4 "
      "triangle split (median of %d runs each, each in its own process; seconds I simplify, II "
      "map, III resample, T total; peak = the largest max RSS)\n",
      repeats);
  std::printf("%-8s %8s %6s %7s %7s %7s %7s %8s %8s\n", "input", "tris", "base", "I_s", "II_s",
              "III_s", "T_s", "H/d_B", "peak_MB");
  std::fflush(stdout);
  double first_total = 0;
  std::size_t first_tris = 0;
  qmap::PolyMesh mesh = bunny;
  for (const int times : {1, 4}) {
    if (times > 1) mesh = split_triangles(bunny);
    std::vector<std::array<double, 4>> runs;
    double peak = 0, h = 0;
    std::size_t base = 0;
    for (int run = 0; run < repeats; ++run) {
      const auto [line, run_peak] = run_forked([&] {
        const qmap::RemeshResult r = qmap::remesh(mesh, qmap::RemeshOptions{});
        char buf[256];
        std::snprintf(buf, sizeof buf, "%.6f %.6f %.6f %.6f %zu %.6f", r.seconds.simplify,
                      r.seconds.map, r.seconds.resample, r.seconds.total, r.base_quads,
                      r.metrics.hausdorff_over_diag);
        return std::string(buf);
      });
      std::array<double, 4> t{};
      if (std::sscanf(line.c_str(), "%lf %lf %lf %lf %zu %lf", &t[0], &t[1], &t[2], &t[3], &base,
                      &h) != 6)
        throw std::runtime_error("remesh of the Bunny (" + std::to_string(mesh.num_faces()) +
                                 " triangles) failed: " + line);
      runs.push_back(t);
      peak = std::max(peak, run_peak);
    }
    std::array<double, 4> med{};
    for (int k = 0; k < 4; ++k) {
      std::vector<double> col;
      for (const auto& t : runs) col.push_back(t[std::size_t(k)]);
      med[std::size_t(k)] = median(std::move(col));
    }
    char label[16];
    std::snprintf(label, sizeof label, "x%d", times);
    std::printf("%-8s %8zu %6zu %7.2f %7.2f %7.2f %7.2f %8.4f %8.1f\n", label, mesh.num_faces(),
                base, med[0], med[1], med[2], med[3], h, peak);
    if (times == 1) {
      first_total = med[3];
      first_tris = mesh.num_faces();
    } else {
      std::printf("total time ratio %.2f for %.2f times the triangles\n", med[3] / first_total,
                  double(mesh.num_faces()) / double(first_tris));
    }
    std::fflush(stdout);
  }
}

// The map onto the base domain (issue 4; what `qmap map` makes) for every
// model at its coarsest base domain and at about 100 base quads: the
// tracked map's folds, the layout (fold-free by construction where it is
// routed), the multigrid CG's iterations, and where the seconds go.
void bench_map(const std::string& data, const std::vector<const char*>& models) {
  std::printf(
      "\nmap onto the base domain (qmap::map_to_base_domain, as `qmap map`): base = quads of "
      "the base domain (1 = the coarsest); tracked = M's sub-triangles folded by the tracked map "
      "(before -> after its relaxation, which runs only when the first layout fails; sweeps = "
      "its sweeps); levels = domains the tracked map was checked on as the quads halved, down "
      "to the base, worst = the most folded sub-triangles on one of them; layout = "
      "bijective or why not (carried down: the layout of a finer level changed step by step "
      "as the simplifier changed the domain); cg = most CG iterations of a region; seconds: route "
      "(corners and "
      "paths), embed (Tutte + pull), refine (splits for room), map = the whole map stage, simpl "
      "= the simplification with the tracking (and the levels' counts)\n");
  std::printf("%-22s %5s %5s %17s %6s %6s %6s %-9s %6s %5s %4s %7s %7s %7s %7s %8s\n", "model",
              "asked", "base", "tracked", "sweeps", "levels", "worst", "layout", "rounds", "refs",
              "cg", "route_s", "embed_s", "refine_s", "map_s", "simpl_s");
  std::fflush(stdout);
  for (const char* name : models)
    for (const std::size_t asked : {std::size_t(1), std::size_t(100)}) {
      const auto [line, peak] = run_forked([&] {
        const qmap::PolyMesh mesh = qmap::read_mesh_file(data + "/" + name).mesh;
        qmap::RemeshOptions o;
        o.base_quads = asked;
        const qmap::BaseMap b =
            qmap::map_to_base_domain(mesh, o, {}, nullptr, /*layout=*/true, {}, /*levels=*/true);
        const qmap::LayoutMapStats& l = b.layout;
        char tracked[64];
        std::snprintf(tracked, sizeof tracked, "%zu -> %zu", b.relaxation.before.flipped,
                      b.relaxation.after.flipped);
        std::size_t worst = 0;
        for (const qmap::MapLevel& level : b.levels) worst = std::max(worst, level.flips.flipped);
        char buf[512];
        std::snprintf(buf, sizeof buf,
                      "%5zu %17s %6d %6zu %6zu %-9s %6d %5d %4d %7.2f %7.2f %7.2f %7.2f %8.2f",
                      b.simplified.base.num_faces(), tracked, b.relaxation.sweeps, b.levels.size(),
                      worst, l.bijective ? "bijective" : "FAILED", l.rounds, l.refinements,
                      l.cg_iterations, l.route_seconds, l.embed_seconds, l.refine_seconds,
                      b.seconds.map, b.seconds.simplify);
        std::string out = buf;
        if (!l.bijective) out += "  (" + l.failure + ")";
        if (l.replayed_steps > 0)
          out += "  (carried down from " + std::to_string(l.replayed_from_quads) + " quads, " +
                 std::to_string(l.replayed_steps) + " steps replayed)";
        return out;
      });
      (void)peak;
      std::printf("%-22s %5zu %s\n", name, asked, line.c_str());
      std::fflush(stdout);
    }
}

// The resampling is chaotic: a grid a few cells larger or smaller can move
// a model's Hausdorff distance by half or leave an inverted quad where the
// next has none, so one remesh per model (Table 1) says little about a
// change. --sweep remeshes every model at default options but for
// target_vertices, at each of `sizes`; --scaled remeshes it at default
// options scaled by each of `factors` (the same shape, other last bits of
// its coordinates: the simplification is chaotic in those, so each factor
// is another base domain, which the sizes of --sweep never change). Both
// print per model and over all: Hausdorff/d_B (median, mean, worst; how
// many within 1%), inverted quads (in all; remeshes with none), the median
// scaled Jacobian, extraordinary vertices (median; remeshes with at most
// 100) and how many of the remeshes differ (vertex count, H and SJ median).
struct SweepVariant {
  std::size_t target_vertices = 10000;
  double scale = 1.0;
};

void bench_sweep(const std::string& data, const std::vector<const char*>& models,
                 const std::vector<SweepVariant>& variants, bool scaled, long goal) {
  if (scaled) {
    std::printf("\nscaled: qmap::remesh at default options of each model scaled by %zu factors (",
                variants.size());
    for (std::size_t i = 0; i < variants.size(); ++i)
      std::printf(i ? " %g" : "%g", variants[i].scale);
  } else {
    std::printf("\nsweep: qmap::remesh at default options at %zu values of target_vertices (",
                variants.size());
    for (std::size_t i = 0; i < variants.size(); ++i)
      std::printf(i ? " %zu" : "%zu", variants[i].target_vertices);
  }
  std::printf(
      ")%s; H = Hausdorff/d_B; EV = extraordinary vertices; distinct = remeshes that differ "
      "(vertex count, H and SJ median); SJ>=.95 = remeshes with a median scaled Jacobian of 0.95 "
      "or more; gates = remeshes meeting all four of the issue's gates (H <= 1%%, no inverted "
      "quad, SJ median >= 0.95, EV <= 100)\n",
      goal >= 0 ? (", extraordinary_goal " + std::to_string(goal)).c_str() : "");
  std::printf("%-22s %8s %8s %8s %6s %6s %6s %6s %7s %6s %6s %6s %9s\n", "model", "H_med", "H_mean",
              "H_max", "H<=1%", "inv", "no_inv", "SJ_med", "SJ>=.95", "EV_med", "EV<=100", "gates",
              "distinct");
  std::fflush(stdout);
  std::vector<double> all_h;
  std::size_t all_ok = 0, all_inv = 0, all_clean = 0, all_distinct = 0, all_few = 0;
  std::size_t all_square = 0, all_gates = 0;
  std::vector<double> all_ev;
  for (const char* name : models) {
    const qmap::PolyMesh original = qmap::read_mesh_file(data + "/" + name).mesh;
    std::vector<double> h, sj, ev;
    std::size_t ok = 0, inv = 0, clean = 0, few = 0, square = 0, gates = 0;
    std::vector<std::array<double, 3>> seen;
    for (const SweepVariant& variant : variants) {
      qmap::PolyMesh mesh = original;
      if (variant.scale != 1.0)
        for (qmap::Vec3& p : mesh.positions) p = p * variant.scale;
      qmap::RemeshOptions o;
      o.target_vertices = variant.target_vertices;
      o.extraordinary_goal = goal;
      const qmap::RemeshResult r = qmap::remesh(mesh, o);
      const double hd = r.metrics.hausdorff_over_diag;
      const std::size_t bad = r.metrics.quality.inverted;
      const std::size_t extraordinary = r.metrics.quality.extraordinary.total();
      h.push_back(hd);
      sj.push_back(r.metrics.quality.scaled_jacobian.median);
      ev.push_back(double(extraordinary));
      ok += hd <= 0.01;
      inv += bad;
      clean += bad == 0;
      few += extraordinary <= 100;
      const bool sq = r.metrics.quality.scaled_jacobian.median >= 0.95;
      square += sq;
      gates += hd <= 0.01 && bad == 0 && sq && extraordinary <= 100;
      const std::array<double, 3> key{double(r.remesh.num_vertices()), hd,
                                      r.metrics.quality.scaled_jacobian.median};
      if (std::find(seen.begin(), seen.end(), key) == seen.end()) seen.push_back(key);
    }
    double mean = 0;
    for (double x : h) mean += x / double(h.size());
    std::printf("%-22s %8.4f %8.4f %8.4f %6zu %6zu %6zu %6.3f %7zu %6.0f %6zu %6zu %9zu\n", name,
                median(h), mean, *std::max_element(h.begin(), h.end()), ok, inv, clean, median(sj),
                square, median(ev), few, gates, seen.size());
    std::fflush(stdout);
    all_h.insert(all_h.end(), h.begin(), h.end());
    all_ev.insert(all_ev.end(), ev.begin(), ev.end());
    all_ok += ok;
    all_inv += inv;
    all_clean += clean;
    all_few += few;
    all_square += square;
    all_gates += gates;
    all_distinct += seen.size();
  }
  double mean = 0;
  for (double x : all_h) mean += x / double(all_h.size());
  std::printf(
      "%-22s %8.4f %8.4f %8.4f %6zu %6zu %6zu %6s %7zu %6.0f %6zu %6zu %9zu  (of %zu remeshes)\n",
      "all", median(all_h), mean, *std::max_element(all_h.begin(), all_h.end()), all_ok, all_inv,
      all_clean, "", all_square, median(all_ev), all_few, all_gates, all_distinct, all_h.size());
}

// A comma-separated list of numbers into `out` (replacing it); false at
// the first item that is not a number or that `ok` refuses.
bool parse_numbers(const char* text, const std::function<bool(double)>& ok,
                   std::vector<double>& out) {
  out.clear();
  for (const char* at = text; *at;) {
    char* end = nullptr;
    const double v = std::strtod(at, &end);
    if (end == at || !ok(v)) return false;
    out.push_back(v);
    at = *end == ',' ? end + 1 : end;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 7;
  std::string data = QMAP_TEST_DATA_DIR;
  bool table1_only = false, map_only = false, scaling_only = false, sweep_only = false,
       scaled_only = false, assets_only = false;
  long goal = -1;  // --extraordinary-goal N: the sweeps with RemeshOptions::extraordinary_goal
  std::string only_models;  // --models a.obj,b.off: the sweeps and Table 1 on these only
  std::vector<double> scale_factors{1.0, 1.0007, 0.9993, 1.0031, 0.9969, 1.0013, 0.9987, 1.0052};
  std::vector<std::size_t> sweep_sizes{9400,  9600,  9700,  9800,  9900, 10000,
                                       10100, 10200, 10300, 10400, 10600};
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--repeats") && i + 1 < argc)
      repeats = std::max(1, std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--data") && i + 1 < argc)
      data = argv[++i];
    else if (!std::strcmp(argv[i], "--extraordinary-goal") && i + 1 < argc)
      goal = std::atol(argv[++i]);
    else if (!std::strcmp(argv[i], "--models") && i + 1 < argc)
      only_models = argv[++i];
    else if (!std::strcmp(argv[i], "--table1"))
      table1_only = true;
    else if (!std::strcmp(argv[i], "--map"))
      map_only = true;
    else if (!std::strcmp(argv[i], "--assets"))
      assets_only = true;
    else if (!std::strcmp(argv[i], "--scaling"))
      scaling_only = true;
    else if (!std::strcmp(argv[i], "--sweep")) {
      sweep_only = true;
      // An optional list of sizes: --sweep 9000,10000,11000
      if (i + 1 < argc && argv[i + 1][0] != '-') {
        std::vector<double> sizes;
        if (!parse_numbers(
                argv[++i], [](double v) { return v >= 16 && v == std::floor(v); }, sizes)) {
          std::fprintf(stderr, "qmap_bench: --sweep needs sizes >= 16 separated by commas\n");
          return 2;
        }
        sweep_sizes.assign(sizes.begin(), sizes.end());
      }
    } else if (!std::strcmp(argv[i], "--scaled")) {
      scaled_only = true;
      // An optional list of factors: --scaled 1,1.001,0.999
      if (i + 1 < argc && argv[i + 1][0] != '-' &&
          !parse_numbers(
              argv[++i], [](double v) { return v > 0 && std::isfinite(v); }, scale_factors)) {
        std::fprintf(stderr, "qmap_bench: --scaled needs positive factors separated by commas\n");
        return 2;
      }
    } else {
      std::fprintf(stderr,
                   "usage: qmap_bench [--repeats N] [--data DIR] [--models NAME,NAME,...] "
                   "[--extraordinary-goal N] "
                   "[--table1 | --assets | --map | --scaling | --sweep [SIZE,SIZE,...] | --scaled "
                   "[FACTOR,FACTOR,...]]\n");
      return 2;
    }
  }
  const char* models[] = {"stanford-bunny.obj", "fertility.off",
                          "3holes.off",         "fandisk.obj",
                          "camelhead.off",      "cow.obj",
                          "spot.obj",           "horse_quad.obj",
                          "suzanne.obj",        "decimated-knight.off"};
  std::vector<const char*> chosen;
  for (const char* name : models)
    if (only_models.empty() ||
        ("," + only_models + ",").find("," + std::string(name) + ",") != std::string::npos)
      chosen.push_back(name);
  if (chosen.empty()) {
    std::fprintf(stderr, "qmap_bench: --models names none of the shipped models\n");
    return 2;
  }
  try {
    if (assets_only) {
      // The real assets of tests/data/assets (README "Beyond the shipped
      // models"), in Table 1's columns at default options.
      const std::vector<const char*> assets{"assets/homer.obj", "assets/cheburashka.obj",
                                            "assets/woody.obj", "assets/beetle.obj",
                                            "assets/rocker-arm.obj"};
      std::printf("\nassets: remesh at default options, Table 1's columns\n");
      bench_table1_at(data, assets, 0);
      return 0;
    }
    if (map_only) {
      bench_map(data, chosen);
      return 0;
    }
    if (scaling_only) {
      bench_scaling(data, repeats);
      return 0;
    }
    if (sweep_only || scaled_only) {
      std::vector<SweepVariant> variants;
      if (sweep_only)
        for (std::size_t size : sweep_sizes) variants.push_back({size, 1.0});
      else
        for (double f : scale_factors) variants.push_back({10000, f});
      bench_sweep(data, chosen, variants, scaled_only, goal);
      return 0;
    }
    if (table1_only) {
      bench_table1(data, chosen);
      return 0;
    }
    const std::string bunny_path = data + "/stanford-bunny.obj";
    qmap::ReadResult bunny;
    const double t_read =
        median_seconds(repeats, [&] { bunny = qmap::read_mesh_file(bunny_path); });
    qmap::PolyMesh repaired;
    const double t_repair = median_seconds(repeats, [&] {
      repaired = bunny.mesh;
      qmap::repair_mesh(repaired);
    });
    qmap::PolyMesh split;
    const double t_split =
        median_seconds(repeats, [&] { split = qmap::catmull_clark_split(repaired); });
    qmap::RemeshMetrics m;
    const double t_metrics = median_seconds(std::max(1, repeats / 2),
                                            [&] { m = qmap::compute_metrics(repaired, split); });
    // `qmap metrics ORIGINAL REMESH` end to end: read and repair both, then metrics.
    const std::string split_path = "/tmp/qmap_bench_bunny_split.obj";
    qmap::write_mesh_file(split, split_path);
    const double t_metrics_cmd = median_seconds(std::max(1, repeats / 2), [&] {
      qmap::PolyMesh a = qmap::read_mesh_file(bunny_path).mesh,
                     b = qmap::read_mesh_file(split_path).mesh;
      qmap::repair_mesh(a);
      qmap::repair_mesh(b);
      m = qmap::compute_metrics(a, b);
    });
    std::remove(split_path.c_str());
    std::printf(
        "stanford-bunny.obj: %zu vertices, %zu faces; split %zu quads (median of %d runs)\n",
        repaired.num_vertices(), repaired.num_faces(), split.num_faces(), repeats);
    std::printf("  read         %8.4f s   (target: well under 0.2 s)\n", t_read);
    std::printf("  repair       %8.4f s\n", t_repair);
    std::printf("  quad split   %8.4f s\n", t_split);
    std::printf(
        "  metrics      %8.4f s   (target: under 2 s; %zu samples per surface, "
        "hausdorff/d_B %.2e)\n",
        t_metrics, m.samples_per_surface, m.hausdorff_over_diag);
    std::printf(
        "  metrics cmd  %8.4f s   (read + repair both meshes + metrics, as `qmap metrics`;"
        " target: under 2 s)\n",
        t_metrics_cmd);

    std::printf("\n%-22s %8s %8s %6s %6s %6s %7s %8s %8s\n", "model", "verts", "faces", "comps",
                "loops", "genus", "repairs", "quads", "load_s");
    for (const char* name : models) {
      qmap::PolyMesh mesh;
      qmap::RepairReport rep;
      const double t = median_seconds(repeats, [&] {
        mesh = qmap::read_mesh_file(data + "/" + name).mesh;
        rep = qmap::repair_mesh(mesh);
      });
      const qmap::TopologyReport topo = qmap::analyze_topology(mesh);
      std::printf("%-22s %8zu %8zu %6zu %6zu %6ld %7zu %8zu %8.4f\n", name, topo.vertices,
                  topo.faces, topo.components, topo.boundary_loops, topo.genus, rep.total(),
                  qmap::catmull_clark_split(mesh).num_faces(), t);
    }
    // Simplification to the coarsest domain (issue 3): each model in a child
    // process, so that its peak memory (max RSS, from wait4) is its own.
    std::printf(
        "\nsimplify to the coarsest domain (keyframes kept; seconds: median of %d runs, each in "
        "its own process; peak = the largest max RSS of a process that reads, splits and "
        "simplifies)\n",
        repeats);
    std::printf("%-22s %8s %6s %6s %6s %9s %8s %8s\n", "model", "quads", "base", "extra", "keyfr",
                "seconds", "peak_MB", "inverted");
    std::fflush(stdout);
    for (const char* name : models) {
      // Each run in its own process; the domain is the same every time
      // (deterministic), the seconds are the median.
      std::vector<double> times;
      std::size_t quads = 0, base = 0, extra = 0, keyframes = 0, inverted = 0;
      double peak = 0;
      for (int run = 0; run < repeats; ++run) {
        const auto [line, run_peak] = run_forked([&] {
          qmap::PolyMesh mesh = qmap::read_mesh_file(data + "/" + name).mesh;
          qmap::repair_mesh(mesh);
          const qmap::PolyMesh split = qmap::catmull_clark_split(mesh);
          const auto t0 = std::chrono::steady_clock::now();
          const qmap::SimplifyResult r = qmap::simplify_to_base_domain(split);
          const double t =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          char out[256];
          std::snprintf(out, sizeof out, "%zu %zu %zu %zu %.6f %zu", r.input_quads, r.base_quads,
                        r.extraordinary, r.keyframes.size(), t,
                        qmap::mesh_quality(r.base).inverted);
          return std::string(out);
        });
        double t = 0;
        if (std::sscanf(line.c_str(), "%zu %zu %zu %zu %lf %zu", &quads, &base, &extra, &keyframes,
                        &t, &inverted) != 6)
          throw std::runtime_error("simplification of " + std::string(name) + " failed: " + line);
        times.push_back(t);
        peak = std::max(peak, run_peak);
      }
      std::printf("%-22s %8zu %6zu %6zu %6zu %9.3f %8.1f %8zu\n", name, quads, base, extra,
                  keyframes, median(times), peak, inverted);
      std::fflush(stdout);
    }
    bench_map(data, std::vector<const char*>(std::begin(models), std::end(models)));
    bench_table1(data, std::vector<const char*>(std::begin(models), std::end(models)));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "qmap_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
