// qmap_bench: the figures the issues ask for, as medians over repeated runs.
//   qmap_bench [--repeats N] [--data DIR]
// Prints, for tests/data/stanford-bunny.obj: read time, repair time, quad
// split time, metrics (against its own quad split) time; and per model: the
// counts after repair and the split. Machines are shared and noisy: read the
// medians, and compare ratios within one run.

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "qmap/backproject.h"
#include "qmap/base_charts.h"
#include "qmap/base_grid.h"
#include "qmap/io/read_mesh.h"
#include "qmap/io/write_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/metrics.h"
#include "qmap/quad_quality.h"
#include "qmap/quad_split.h"
#include "qmap/simplify.h"
#include "qmap/topology.h"

namespace {

double median_seconds(int repeats, const std::function<void()>& fn) {
  std::vector<double> t;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

}  // namespace

// Work in progress (issue 4/5): M's points tracked through the simplification,
// a uniform grid of about 10,000 vertices on the base domain located in M's
// image (exact backward projection). Prints what that remesh would measure.
void bench_tracked_map(const std::string& data) {
  std::printf(
      "\ntracked map + backward projection, uniform grid (work in progress; not what remesh "
      "uses)\n%-22s %6s %6s %9s %9s %8s %8s %8s\n",
      "model", "base", "grid", "simp_s", "locate_s", "H/d_B", "SJ_med", "inverted");
  for (const char* name : {"decimated-knight.off", "suzanne.obj", "spot.obj", "cow.obj"}) {
    qmap::PolyMesh original = qmap::read_mesh_file(data + "/" + name).mesh;
    qmap::repair_mesh(original);
    const qmap::PolyMesh m = qmap::catmull_clark_split(original);
    for (std::size_t target : {std::size_t(300), std::size_t(0)}) {
      qmap::SimplifyOptions so;
      so.keep_keyframes = false;
      so.track_points = true;
      so.base_quads = target;
      const auto t0 = std::chrono::steady_clock::now();
      const qmap::SimplifyResult s = qmap::simplify_to_base_domain(m, so);
      const auto t1 = std::chrono::steady_clock::now();
      const std::size_t nv = m.num_vertices(), nf = m.num_faces();
      std::vector<qmap::Vec3> node_pos(m.positions);
      std::vector<qmap::BasePoint> node_base(nv + nf);
      std::vector<std::array<qmap::Index, 3>> tris;
      for (std::size_t f = 0; f < nf; ++f) {
        const qmap::Index* q = m.face_vertices(f);
        node_pos.push_back(
            (m.positions[q[0]] + m.positions[q[1]] + m.positions[q[2]] + m.positions[q[3]]) * 0.25);
        for (int k = 0; k < 4; ++k) tris.push_back({q[k], q[(k + 1) % 4], qmap::Index(nv + f)});
      }
      for (std::size_t i = 0; i < node_base.size(); ++i) {
        const auto& l = s.point_map[i];
        if (l.face == qmap::kInvalidIndex) continue;
        const qmap::Vec2 uv = qmap::subtriangle_uv(l.k, l.w0, l.w1, 1 - l.w0 - l.w1);
        node_base[i] = {l.face, std::clamp(uv.u, 0.0, 1.0), std::clamp(uv.v, 0.0, 1.0)};
      }
      const qmap::BaseCharts charts(s.base);
      const qmap::BaseLocator locator(s.base, charts, node_pos, node_base, tris);
      const std::size_t n = qmap::grid_size_for_vertices(s.base_quads, 10000);
      qmap::BaseGrid g = qmap::refine_base_domain(s.base, n);
      for (std::size_t v = 0; v < g.mesh.num_vertices(); ++v)
        g.mesh.positions[v] = locator.locate(g.point[v]).position;
      const auto t2 = std::chrono::steady_clock::now();
      const qmap::RemeshMetrics r = qmap::compute_metrics(original, g.mesh);
      std::printf("%-22s %6zu %6zu %9.3f %9.3f %8.4f %8.3f %8zu\n", name, s.base_quads, n,
                  std::chrono::duration<double>(t1 - t0).count(),
                  std::chrono::duration<double>(t2 - t1).count(), r.hausdorff_over_diag,
                  r.quality.scaled_jacobian.median, r.quality.inverted);
      std::fflush(stdout);
    }
  }
}

int main(int argc, char** argv) {
  int repeats = 7;
  std::string data = QMAP_TEST_DATA_DIR;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--repeats") && i + 1 < argc)
      repeats = std::max(1, std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--data") && i + 1 < argc)
      data = argv[++i];
    else {
      std::fprintf(stderr, "usage: qmap_bench [--repeats N] [--data DIR]\n");
      return 2;
    }
  }
  try {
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

    const char* models[] = {"stanford-bunny.obj", "fertility.off",
                            "3holes.off",         "fandisk.obj",
                            "camelhead.off",      "cow.obj",
                            "spot.obj",           "horse_quad.obj",
                            "suzanne.obj",        "decimated-knight.off"};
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
        "\nsimplify to the coarsest domain (keyframes kept; peak = max RSS of a process "
        "that reads, splits and simplifies)\n");
    std::printf("%-22s %8s %6s %6s %6s %9s %8s %8s\n", "model", "quads", "base", "extra", "keyfr",
                "seconds", "peak_MB", "inverted");
    std::fflush(stdout);
    for (const char* name : models) {
      int fds[2];
      if (pipe(fds) != 0) throw std::runtime_error("pipe failed");
      const pid_t pid = fork();
      if (pid == 0) {
        close(fds[0]);
        char line[256];
        try {
          qmap::PolyMesh mesh = qmap::read_mesh_file(data + "/" + name).mesh;
          qmap::repair_mesh(mesh);
          const qmap::PolyMesh quads = qmap::catmull_clark_split(mesh);
          const auto t0 = std::chrono::steady_clock::now();
          const qmap::SimplifyResult r = qmap::simplify_to_base_domain(quads);
          const double t =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          std::snprintf(line, sizeof line, "%8zu %6zu %6zu %6zu %9.3f", r.input_quads, r.base_quads,
                        r.extraordinary, r.keyframes.size(), t);
          std::string out = line;
          std::snprintf(line, sizeof line, " %zu", qmap::mesh_quality(r.base).inverted);
          out += line;
          if (write(fds[1], out.data(), out.size()) < 0) _exit(3);
          _exit(0);
        } catch (const std::exception& e) {
          std::snprintf(line, sizeof line, "failed: %s", e.what());
          if (write(fds[1], line, std::strlen(line)) < 0) _exit(3);
          _exit(1);
        }
      }
      close(fds[1]);
      std::string got;
      char buf[256];
      for (ssize_t n; (n = read(fds[0], buf, sizeof buf)) > 0;) got.append(buf, std::size_t(n));
      close(fds[0]);
      int status = 0;
      struct rusage ru {};
      wait4(pid, &status, 0, &ru);
      // Split off the trailing inverted count to print peak memory before it.
      const auto sp = got.rfind(' ');
      std::printf("%-22s %s %8.1f %8s\n", name, got.substr(0, sp).c_str(),
                  double(ru.ru_maxrss) / 1024.0,
                  sp == std::string::npos ? "" : got.substr(sp + 1).c_str());
      std::fflush(stdout);
    }
    bench_tracked_map(data);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "qmap_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
