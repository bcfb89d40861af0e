// qmap: the command-line front end of the core.
//   qmap info FILE [--json]
//   qmap split IN -o OUT
//   qmap convert IN -o OUT
//   qmap metrics ORIGINAL REMESH [-o METRICS.json] [--samples N] [--seed N]
// Exit codes: 0 success, 1 internal error or unwritable output, 2 bad usage,
// 3 invalid input (unreadable file, unknown format, invalid or unrepairable mesh).

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "qmap/base_grid.h"
#include "qmap/errors.h"
#include "qmap/io/read_mesh.h"
#include "qmap/io/write_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/metrics.h"
#include "qmap/quad_split.h"
#include "qmap/remesh.h"
#include "qmap/simplify.h"
#include "qmap/topology.h"
#include "qmap_app/report_json.h"

namespace {

constexpr int kExitOk = 0, kExitInternal = 1, kExitUsage = 2, kExitInput = 3, kExitFolded = 4;

const char* kUsage =
    "usage: qmap <command> [options]\n"
    "\n"
    "commands:\n"
    "  info FILE [--json]                  topology report of the mesh after repair\n"
    "  split IN -o OUT                     one Catmull-Clark split step: a quad-only mesh\n"
    "  convert IN -o OUT                   read, repair, write (format by extension)\n"
    "  metrics ORIGINAL REMESH [-o FILE]   Table-1 quality metrics as JSON\n"
    "          [--samples N] [--seed N]\n"
    "  simplify IN -o BASE                 quad split, then quad simplification to a base\n"
    "          [--base-quads N | --max-extraordinary N]   domain (paper 3.1, 3.2); JSON summary\n"
    "          [--feature-angle DEG] [--keyframe-distance D] [--keyframes-dir DIR]\n"
    "          [--progress | --no-progress]   (a bar on stderr; default: when a terminal)\n"
    "  map IN -o MAPPED [--base BASE]     the base domain's map, as a debugging view: M with "
    "every\n"
    "          [--base-quads N | --max-extraordinary N]   vertex at its image on the base\n"
    "          [--feature-angle DEG] [--keyframe-distance D] [--base-tolerance T]   domain;\n"
    "          [--guide-weights W[,W...]] [--carry-down fallback|first|never]\n"
    "          [--extraordinary-goal N] [--allow-folds] [--progress | --no-progress]\n"
    "          (JSON summary; --guide-weights: the layout's routing guide, each weight\n"
    "          tried in turn until the paths get apart; default 50,5; --carry-down: when\n"
    "          to try the layout of a finer level carried down the simplification's\n"
    "          steps: after the base's own fails (default), before it, or never)\n"
    "  remesh IN -o OUT                   the whole pipeline: quad remesh with UVs + metrics\n"
    "          [--base-quads N | --max-extraordinary N] [--target-vertices N | --level L]\n"
    "          [--feature-angle DEG] [--keyframe-distance D] [--metrics FILE] [--base FILE]\n"
    "          [--base-tolerance T] [--extraordinary-goal N] [--progress | --no-progress]\n"
    "          (--base-tolerance: with no base target, stop simplifying where the base\n"
    "          deviates from the input by more than T of the bounding-box diagonal, default\n"
    "          0.1; --extraordinary-goal: where it first deviates with more extraordinary\n"
    "          vertices than N, simplify on where it does not yet, toward N; default off)\n"
    "\n"
    "formats read: OBJ, OFF, PLY (ascii/binary), STL (ascii/binary), Draco (.drc);\n"
    "detected from the content. Written: by the extension of OUT (.obj .off .ply .stl .drc).\n"
    "exit codes: 0 ok, 1 internal error or output not writable, 2 bad usage, 3 invalid input,\n"
    "4 the map is folded (map without --allow-folds; its outputs are written).\n";

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Splits argv into positionals and --flags with values.
struct Args {
  std::vector<std::string> positional;
  std::vector<std::pair<std::string, std::string>> options;  // name -> value ("" for flags)

  std::optional<std::string> get(const std::string& name) const {
    for (const auto& [k, v] : options)
      if (k == name) return v;
    return std::nullopt;
  }
  bool has(const std::string& name) const { return get(name).has_value(); }
};

Args parse_args(int argc, char** argv, const std::vector<std::string>& with_value,
                const std::vector<std::string>& flags) {
  Args a;
  for (int i = 2; i < argc; ++i) {
    std::string s = argv[i];
    if (s.size() > 1 && s[0] == '-') {
      std::string value;
      const auto eq = s.find('=');
      if (eq != std::string::npos) {
        value = s.substr(eq + 1);
        s = s.substr(0, eq);
      }
      const bool takes_value =
          std::find(with_value.begin(), with_value.end(), s) != with_value.end();
      const bool is_flag = std::find(flags.begin(), flags.end(), s) != flags.end();
      if (!takes_value && !is_flag) throw UsageError("unknown option " + s);
      if (takes_value && eq == std::string::npos) {
        if (i + 1 >= argc) throw UsageError("option " + s + " needs a value");
        value = argv[++i];
      }
      a.options.emplace_back(s, value);
    } else {
      a.positional.push_back(s);
    }
  }
  return a;
}

std::uint64_t parse_count(const std::string& name, const std::string& text) {
  try {
    std::size_t used = 0;
    const long long v = std::stoll(text, &used);
    if (used != text.size() || v < 0) throw std::invalid_argument("");
    return static_cast<std::uint64_t>(v);
  } catch (const std::exception&) {
    throw UsageError("option " + name + " needs a non-negative integer, got '" + text + "'");
  }
}

struct Loaded {
  qmap::ReadResult read;
  qmap::RepairReport repairs;
};

Loaded load(const std::string& path) {
  Loaded l;
  l.read = qmap::read_mesh_file(path);
  l.repairs = qmap::repair_mesh(l.read.mesh);
  for (const std::string& w : l.read.warnings) std::cerr << "qmap: warning: " << w << "\n";
  return l;
}

void print_repairs(const qmap::RepairReport& r) {
  for (const std::string& line : r.describe()) std::cerr << "qmap: repaired: " << line << "\n";
}

int cmd_info(const Args& a) {
  if (a.positional.size() != 1) throw UsageError("info needs exactly one FILE");
  const Loaded l = load(a.positional[0]);
  const qmap::TopologyReport t = qmap::analyze_topology(l.read.mesh);
  if (a.has("--json")) {
    std::cout << qmap::app::mesh_report_json(t, l.repairs, l.read.format, l.read.warnings).dump(2)
              << "\n";
    return kExitOk;
  }
  std::cout << a.positional[0] << " (" << qmap::format_name(l.read.format) << ")\n"
            << "  vertices             " << t.vertices << "\n"
            << "  faces                " << t.faces << " (";
  bool first = true;
  for (const auto& [size, count] : t.faces_by_size) {
    std::cout << (first ? "" : ", ") << count;
    if (size == 3)
      std::cout << " triangles";
    else if (size == 4)
      std::cout << " quads";
    else
      std::cout << " " << size << "-gons";
    first = false;
  }
  std::cout << ")\n"
            << "  edges                " << t.edges << "\n"
            << "  components           " << t.components << "\n"
            << "  boundary loops       " << t.boundary_loops << "\n"
            << "  euler characteristic " << t.euler_characteristic << "\n"
            << "  genus                " << t.genus;
  if (t.components > 1) {
    std::cout << " (per component:";
    for (const auto& c : t.per_component) std::cout << " " << c.genus;
    std::cout << ")";
  }
  std::cout << "\n  manifold             " << (t.manifold() ? "yes" : "no") << "\n"
            << "  repairs              " << (l.repairs.total() ? "" : "none") << "\n";
  for (const std::string& line : l.repairs.describe()) std::cout << "    " << line << "\n";
  return kExitOk;
}

std::string need_output(const Args& a, const char* cmd) {
  const auto out = a.get("-o");
  if (!out || out->empty()) throw UsageError(std::string(cmd) + " needs -o OUT");
  if (qmap::format_from_extension(*out) == qmap::MeshFormat::Unknown)
    throw UsageError("cannot tell the output format from '" + *out +
                     "': use .obj, .off, .ply, .stl or .drc");
  return *out;
}

int cmd_split(const Args& a) {
  if (a.positional.size() != 1) throw UsageError("split needs exactly one input file");
  const std::string out = need_output(a, "split");
  const Loaded l = load(a.positional[0]);
  print_repairs(l.repairs);
  const qmap::PolyMesh m = qmap::catmull_clark_split(l.read.mesh);
  qmap::write_mesh_file(m, out);
  std::cerr << "qmap: " << l.read.mesh.num_faces() << " faces -> " << m.num_faces()
            << " quads, written to " << out << "\n";
  return kExitOk;
}

int cmd_convert(const Args& a) {
  if (a.positional.size() != 1) throw UsageError("convert needs exactly one input file");
  const std::string out = need_output(a, "convert");
  const Loaded l = load(a.positional[0]);
  print_repairs(l.repairs);
  qmap::write_mesh_file(l.read.mesh, out);
  return kExitOk;
}

int cmd_metrics(const Args& a) {
  if (a.positional.size() != 2) throw UsageError("metrics needs ORIGINAL and REMESH");
  qmap::MetricsOptions opt;
  if (auto s = a.get("--samples")) opt.samples = parse_count("--samples", *s);
  if (auto s = a.get("--seed")) opt.seed = parse_count("--seed", *s);
  const Loaded original = load(a.positional[0]);
  const Loaded remesh = load(a.positional[1]);
  const auto t0 = std::chrono::steady_clock::now();
  const qmap::RemeshMetrics m = qmap::compute_metrics(original.read.mesh, remesh.read.mesh, opt);
  nlohmann::json j = qmap::app::metrics_json(m);
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (remesh.repairs.total()) j["remesh_repairs"] = qmap::app::repairs_json(remesh.repairs);
  const std::string text = j.dump(2) + "\n";
  if (auto out = a.get("-o")) {
    std::ofstream f(*out);
    if (!(f << text)) throw qmap::IoError("write_error", "cannot write " + *out);
  } else {
    std::cout << text;
  }
  return kExitOk;
}

double parse_number(const std::string& name, const std::string& text) {
  try {
    std::size_t used = 0;
    const double v = std::stod(text, &used);
    if (used != text.size() || !std::isfinite(v)) throw std::invalid_argument("");
    return v;
  } catch (const std::exception&) {
    throw UsageError("option " + name + " needs a number, got '" + text + "'");
  }
}

// Simplification options shared by `simplify` and `map`.
qmap::SimplifyOptions simplify_options(const Args& a) {
  qmap::SimplifyOptions opt;
  if (auto s = a.get("--base-quads")) opt.base_quads = parse_count("--base-quads", *s);
  if (auto s = a.get("--max-extraordinary"))
    opt.max_extraordinary = long(parse_count("--max-extraordinary", *s));
  if (a.has("--base-quads") && a.has("--max-extraordinary"))
    throw UsageError("give --base-quads or --max-extraordinary, not both");
  if (auto s = a.get("--keyframe-distance"))
    opt.keyframe_distance = parse_number("--keyframe-distance", *s);
  if (auto s = a.get("--feature-angle")) opt.feature_angle = parse_number("--feature-angle", *s);
  return opt;
}

// A progress bar on stderr with --progress, or by default when stderr is a
// terminal (so pipelines and logs stay clean); one line per stage.
class ProgressBar {
 public:
  explicit ProgressBar(const Args& a)
      : show_(a.has("--progress") || (!a.has("--no-progress") && isatty(2))) {}
  ~ProgressBar() {
    if (show_ && !stage_.empty()) std::fputc('\n', stderr);
  }
  qmap::ProgressFn fn() {
    return [this](std::string_view stage, double fraction) {
      const int pct = int(fraction * 100.0 + 0.5);
      if (!show_ || (pct == last_ && stage == stage_)) return;
      if (!stage_.empty() && stage != stage_) std::fputc('\n', stderr);
      last_ = pct;
      stage_ = std::string(stage);
      const int filled = pct * 30 / 100;
      std::fprintf(stderr, "\r%-9.*s [%-30s] %3d%%", int(stage.size()), stage.data(),
                   std::string(std::size_t(filled), '#').c_str(), pct);
      std::fflush(stderr);
    };
  }

 private:
  bool show_;
  int last_ = -1;
  std::string stage_;
};

int cmd_simplify(const Args& a) {
  if (a.positional.size() != 1) throw UsageError("simplify needs exactly one input file");
  const std::string out = need_output(a, "simplify");
  qmap::SimplifyOptions opt = simplify_options(a);
  const auto dir = a.get("--keyframes-dir");
  opt.keep_keyframes = dir.has_value();
  const Loaded l = load(a.positional[0]);
  print_repairs(l.repairs);
  const auto t0 = std::chrono::steady_clock::now();
  const qmap::PolyMesh m = qmap::catmull_clark_split(l.read.mesh);
  ProgressBar bar(a);
  const qmap::ProgressFn progress = bar.fn();
  const qmap::SimplifyResult r = qmap::simplify_to_base_domain(m, opt, progress);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  qmap::write_mesh_file(r.base, out);
  nlohmann::json j = qmap::app::simplify_json(r);
  // The target asked for, beside what was reached (a target the topology
  // cannot reach is not an error: "target_reached" says so).
  nlohmann::json requested = nlohmann::json::object();
  if (opt.base_quads > 0) requested["base_quads"] = opt.base_quads;
  if (opt.max_extraordinary >= 0) requested["max_extraordinary"] = opt.max_extraordinary;
  j["requested"] = requested;
  j["seconds"] = seconds;
  j["output"] = out;
  if (dir) {
    std::filesystem::create_directories(*dir);
    // K^M = M is keyframe 0 in the file names' order of the stack (M first).
    for (std::size_t k = 0; k < r.keyframes.size(); ++k) {
      char name[64];
      std::snprintf(name, sizeof name, "keyframe-%04zu.obj", k);
      qmap::write_mesh_file(r.keyframes[k], (std::filesystem::path(*dir) / name).string());
    }
    j["keyframes_dir"] = *dir;
  }
  std::cout << j.dump(2) << "\n";
  return kExitOk;
}

// The remesh options given as flags: the core's option names with dashes
// (the server's query parameters and the Python client use the same names
// with underscores).
qmap::RemeshOptions remesh_options(const Args& a, std::initializer_list<const char*> names) {
  qmap::RemeshOptions opt;
  for (const char* name : names) {
    if (auto v = a.get(std::string("--") + name)) {
      std::string key = name;
      std::replace(key.begin(), key.end(), '-', '_');
      qmap::app::set_remesh_option(opt, key, *v);
    }
  }
  return opt;
}

// The map of the input onto its base domain, the one `qmap remesh` makes
// with the layout and quad centroids added (qmap::map_to_base_domain; the
// same base domain, the vertices' tracked images the same before their
// relaxation): M with every vertex moved to its image on
// the base domain, a debugging view for MeshLab or Blender next to --base,
// and a JSON summary. A map with folded sub-triangles left after the
// relaxation is not bijective: the outputs are written for inspection and
// the exit code says so (kExitFolded), unless --allow-folds.
int cmd_map(const Args& a) {
  if (a.positional.size() != 1) throw UsageError("map needs exactly one input file");
  const std::string out = need_output(a, "map");
  const qmap::RemeshOptions opt =
      remesh_options(a, {"base-quads", "max-extraordinary", "feature-angle", "keyframe-distance",
                         "base-tolerance", "extraordinary-goal"});
  qmap::validate(opt);
  const qmap::ReadResult in = qmap::read_mesh_file(a.positional[0]);
  for (const std::string& w : in.warnings) std::cerr << "qmap: warning: " << w << "\n";
  qmap::LayoutMapOptions lo;
  if (auto s = a.get("--guide-weights")) {
    lo.guide_weights.clear();
    std::size_t at = 0;
    for (;;) {
      const std::size_t comma = s->find(',', at);
      const double w = parse_number("--guide-weights", s->substr(at, comma - at));
      if (w < 0) throw UsageError("option --guide-weights needs weights >= 0, got '" + *s + "'");
      lo.guide_weights.push_back(w);
      if (comma == std::string::npos) break;
      at = comma + 1;
    }
  }
  if (auto s = a.get("--carry-down")) {
    using CarryDown = qmap::LayoutMapOptions::CarryDown;
    if (*s == "fallback")
      lo.carry_down = CarryDown::kFallback;
    else if (*s == "first")
      lo.carry_down = CarryDown::kFirst;
    else if (*s == "never")
      lo.carry_down = CarryDown::kNever;
    else
      throw UsageError("option --carry-down takes fallback, first or never, got '" + *s + "'");
  }
  std::optional<ProgressBar> bar(a);
  const qmap::BaseMap m =
      qmap::map_to_base_domain(in.mesh, opt, bar->fn(), nullptr, /*layout=*/true, lo,
                               /*levels=*/true);
  bar.reset();
  for (const std::string& w : m.warnings) std::cerr << "qmap: warning: " << w << "\n";
  const qmap::PolyMesh& base = m.simplified.base;
  qmap::PolyMesh image = m.quads;
  std::size_t unmapped = 0;
  for (std::size_t v = 0; v < image.num_vertices(); ++v) {
    if (m.node_base[v].quad == qmap::kInvalidIndex)
      ++unmapped;
    else
      image.positions[v] = qmap::base_position(base, m.node_base[v]);
  }
  qmap::write_mesh_file(image, out);
  if (auto b = a.get("--base")) qmap::write_mesh_file(base, *b);
  const qmap::MapUntangleStats& rel = m.relaxation;
  const qmap::LayoutMapStats& lay = m.layout;
  // Bijective: the layout's embedding held (checked triangle by triangle),
  // or the tracked map has no fold and every sub-triangle was checked.
  const bool bijective =
      unmapped == 0 && (lay.bijective || (m.flips.flipped == 0 && m.flips.unchecked == 0));
  const bool folded = !bijective;
  // The tracked map level by level: where its folds come in as the domain
  // gets coarser (the last level is the base domain, before the relaxation).
  nlohmann::json levels = nlohmann::json::array();
  std::size_t worst_folds = 0;
  for (const qmap::MapLevel& l : m.levels) {
    levels.push_back({{"quads", l.quads},
                      {"extraordinary", l.extraordinary},
                      {"folded_triangles", l.flips.flipped},
                      {"unchecked_triangles", l.flips.unchecked}});
    worst_folds = std::max(worst_folds, l.flips.flipped);
  }
  nlohmann::json j = {{"input_quads", m.quads.num_faces()},
                      {"base_quads", m.simplified.base_quads},
                      {"base_extraordinary", m.simplified.extraordinary},
                      {"base_tolerance", m.base_tolerance},
                      {"base_retries", m.base_retries},
                      {"nodes", m.node_base.size()},
                      {"unmapped_vertices", unmapped},
                      {"triangles", m.triangles.size()},
                      {"map",
                       {{"levels", levels},
                        {"worst_level_folds", worst_folds},
                        {"tracked_folded_before_relaxation", rel.before.flipped},
                        {"tracked_folded_after_relaxation", rel.after.flipped},
                        {"relaxation_sweeps", rel.sweeps},
                        {"relaxation_moves", rel.moves},
                        {"layout",
                         {{"bijective", lay.bijective},
                          {"failure", lay.failure},
                          {"paths", lay.paths},
                          {"shortcuts", lay.shortcuts},
                          {"rounds", lay.rounds},
                          {"corner_direction_weight", lay.corner_direction_weight},
                          {"guide_weight", lay.guide_weight},
                          {"regions", lay.regions},
                          {"flipped", lay.flipped},
                          {"degenerate", lay.degenerate},
                          {"refinements", lay.refinements},
                          {"nodes_added", lay.nodes_added},
                          {"carried_down_from_quads", lay.replayed_from_quads},
                          {"replayed_steps", lay.replayed_steps},
                          {"cg_iterations", lay.cg_iterations},
                          {"cg_unconverged", lay.cg_unconverged}}},
                        // Of the map kept: the layout's when it held, else the tracked one.
                        {"folded_triangles", m.flips.flipped},
                        // Sub-triangles whose corners lie in base quads too far apart to
                        // unfold into one chart (around a base vertex): not checked.
                        {"unchecked_triangles", m.flips.unchecked},
                        {"bijective", bijective}}},
                      {"seconds",
                       {{"repair", m.seconds.repair},
                        {"split", m.seconds.split},
                        {"simplify", m.seconds.simplify},
                        {"map", m.seconds.map},
                        // (Of the map stage: the layout's routing, embedding, splits.)
                        {"map_route", lay.route_seconds},
                        {"map_embed", lay.embed_seconds},
                        {"map_refine", lay.refine_seconds}}},
                      {"warnings", m.warnings},
                      {"output", out}};
  std::cout << j.dump(2) << "\n";
  if (folded && !a.has("--allow-folds")) {
    std::cerr << "qmap: error: mapping_failed: no fold-free layout ("
              << (lay.failure.empty() ? "its embedding came out with flipped or flat triangles"
                                      : lay.failure)
              << "), and the tracked map has " << m.flips.flipped << " of " << m.triangles.size()
              << " sub-triangles folded on the base domain after its relaxation ("
              << rel.before.flipped
              << " before it), so this map is not bijective there; the outputs were written "
                 "for inspection (--allow-folds exits 0)\n";
    return kExitFolded;
  }
  return kExitOk;
}

int cmd_remesh(const Args& a) {
  if (a.positional.size() != 1) throw UsageError("remesh needs exactly one input file");
  const std::string out = need_output(a, "remesh");
  const qmap::RemeshOptions opt = remesh_options(
      a, {"base-quads", "max-extraordinary", "target-vertices", "level", "feature-angle",
          "keyframe-distance", "base-tolerance", "extraordinary-goal"});
  if (a.has("--target-vertices") && a.has("--level"))
    throw UsageError("give --target-vertices or --level, not both");
  qmap::validate(opt);
  const qmap::ReadResult in = qmap::read_mesh_file(a.positional[0]);
  for (const std::string& w : in.warnings) std::cerr << "qmap: warning: " << w << "\n";
  std::optional<ProgressBar> bar(a);
  const qmap::ProgressFn progress = bar->fn();
  const qmap::RemeshResult r = qmap::remesh(in.mesh, opt, progress);
  bar.reset();  // ends the bar's line before the warnings
  for (const std::string& w : r.warnings) std::cerr << "qmap: warning: " << w << "\n";
  qmap::write_mesh_file(r.remesh, out);
  if (auto base = a.get("--base")) qmap::write_mesh_file(r.base, *base);
  nlohmann::json j = qmap::app::remesh_metrics_json(r, opt);
  j["output"] = out;
  const std::string text = j.dump(2) + "\n";
  if (auto m = a.get("--metrics")) {
    std::ofstream f(*m);
    if (!(f << text)) throw qmap::IoError("write_error", "cannot write " + *m);
  } else {
    std::cout << text;
  }
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << kUsage;
    return kExitUsage;
  }
  const std::string cmd = argv[1];
  try {
    if (cmd == "-h" || cmd == "--help" || cmd == "help") {
      std::cout << kUsage;
      return kExitOk;
    }
    if (cmd == "info") return cmd_info(parse_args(argc, argv, {}, {"--json"}));
    if (cmd == "split") return cmd_split(parse_args(argc, argv, {"-o"}, {}));
    if (cmd == "convert") return cmd_convert(parse_args(argc, argv, {"-o"}, {}));
    if (cmd == "metrics")
      return cmd_metrics(parse_args(argc, argv, {"-o", "--samples", "--seed"}, {}));
    if (cmd == "simplify")
      return cmd_simplify(parse_args(argc, argv,
                                     {"-o", "--base-quads", "--max-extraordinary",
                                      "--keyframe-distance", "--keyframes-dir", "--feature-angle"},
                                     {"--progress", "--no-progress"}));
    if (cmd == "map")
      return cmd_map(parse_args(argc, argv,
                                {"-o", "--base", "--base-quads", "--max-extraordinary",
                                 "--keyframe-distance", "--feature-angle", "--base-tolerance",
                                 "--extraordinary-goal", "--guide-weights", "--carry-down"},
                                {"--allow-folds", "--progress", "--no-progress"}));
    if (cmd == "remesh")
      return cmd_remesh(
          parse_args(argc, argv,
                     {"-o", "--base-quads", "--max-extraordinary", "--target-vertices", "--level",
                      "--feature-angle", "--keyframe-distance", "--base-tolerance",
                      "--extraordinary-goal", "--metrics", "--base"},
                     {"--progress", "--no-progress"}));
    throw UsageError("unknown command '" + cmd + "'");
  } catch (const UsageError& e) {
    std::cerr << "qmap: " << e.what() << "\n(run 'qmap --help' for usage)\n";
    return kExitUsage;
  } catch (const qmap::OptionError& e) {
    std::cerr << "qmap: error: " << e.code() << ": " << e.what() << "\n";
    return kExitUsage;
  } catch (const qmap::Error& e) {
    std::cerr << "qmap: error: " << e.code() << ": " << e.what() << "\n";
    // An output that cannot be written is not the input's fault.
    return e.code() == "write_error" ? kExitInternal : kExitInput;
  } catch (const std::exception& e) {
    std::cerr << "qmap: internal error: " << e.what() << "\n";
    return kExitInternal;
  }
}
