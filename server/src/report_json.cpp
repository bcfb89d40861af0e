#include "qmap_app/report_json.h"

#include <cmath>
#include <functional>
#include <nlohmann/json.hpp>

#include "qmap/errors.h"

namespace qmap::app {

using nlohmann::json;

json topology_json(const TopologyReport& t) {
  json by_size = json::object();
  for (const auto& [size, count] : t.faces_by_size) by_size[std::to_string(size)] = count;
  json comps = json::array();
  for (const ComponentTopology& c : t.per_component)
    comps.push_back({{"vertices", c.vertices},
                     {"edges", c.edges},
                     {"faces", c.faces},
                     {"boundary_loops", c.boundary_loops},
                     {"euler_characteristic", c.euler_characteristic},
                     {"genus", c.genus}});
  return {{"vertices", t.vertices},
          {"edges", t.edges},
          {"faces", t.faces},
          {"faces_by_size", by_size},
          {"components", t.components},
          {"boundary_loops", t.boundary_loops},
          {"boundary_edges", t.boundary_edges},
          {"euler_characteristic", t.euler_characteristic},
          {"genus", t.genus},
          {"per_component", comps},
          {"isolated_vertices", t.isolated_vertices},
          {"manifold", t.manifold()},
          {"consistently_oriented", t.consistently_oriented()},
          {"closed", t.closed()},
          {"non_manifold_edges", t.non_manifold_edges},
          {"non_manifold_vertices", t.non_manifold_vertices}};
}

json repairs_json(const RepairReport& r) {
  return {{"welded_vertices", r.welded_vertices},
          {"repeated_index_faces", r.repeated_index_faces},
          {"repeated_corners", r.repeated_corners},
          {"non_simple_faces", r.non_simple_faces},
          {"zero_area_faces", r.zero_area_faces},
          {"duplicate_faces", r.duplicate_faces},
          {"cut_edges", r.cut_edges},
          {"bridging_faces", r.bridging_faces},
          {"split_vertices", r.split_vertices},
          {"flipped_faces", r.flipped_faces},
          {"reoriented_components", r.reoriented_components},
          {"unreferenced_vertices", r.unreferenced_vertices},
          {"total", r.total()},
          {"summary", r.describe()}};
}

json mesh_report_json(const TopologyReport& topology, const RepairReport& repairs,
                      MeshFormat format, const std::vector<std::string>& warnings) {
  json j = topology_json(topology);
  j["format"] = format_name(format);
  j["repairs"] = repairs_json(repairs);
  j["warnings"] = warnings;
  return j;
}

json metrics_json(const RemeshMetrics& m) {
  const MeshQuality& q = m.quality;
  return {
      {"vertices", q.vertices},
      {"faces", q.faces},
      {"quad_only", q.quad_only},
      {"extraordinary_vertices",
       {{"interior", q.extraordinary.interior},
        {"boundary", q.extraordinary.boundary},
        {"corners", q.extraordinary.corners},
        {"total", q.extraordinary.total()}}},
      {"max_valence", q.max_valence},
      {"scaled_jacobian",
       {{"median", q.scaled_jacobian.median},
        {"mean", q.scaled_jacobian.mean},
        {"min", q.scaled_jacobian.min},
        {"inverted", q.inverted},
        {"quads", q.scaled_jacobian.count}}},
      {"angle_deg",
       {{"median", q.angle_deg.median},
        {"stddev", q.angle_deg.stddev},
        {"min", q.angle_deg.min},
        {"max", q.angle_deg.max}}},
      {"edge_length",
       {{"median", q.edge_length.median},
        {"min", q.edge_length.min},
        {"max", q.edge_length.max},
        {"crushed_faces", q.crushed_faces}}},
      {"hausdorff_over_diag", m.hausdorff_over_diag},
      {"mean_distance_over_diag", m.mean_distance_over_diag},
      {"hausdorff_sides",
       {{"original_to_remesh",
         {{"over_diag", m.original_to_remesh_over_diag},
          {"at", {m.original_farthest.x, m.original_farthest.y, m.original_farthest.z}}}},
        {"remesh_to_original",
         {{"over_diag", m.remesh_to_original_over_diag},
          {"at", {m.remesh_farthest.x, m.remesh_farthest.y, m.remesh_farthest.z}}}}}},
      {"bbox_diagonal", m.diagonal},
      {"samples_per_surface", m.samples_per_surface},
      {"genus", {{"original", m.original_topology.genus}, {"remesh", m.remesh_topology.genus}}},
      {"boundary_loops",
       {{"original", m.original_topology.boundary_loops},
        {"remesh", m.remesh_topology.boundary_loops}}},
      {"components",
       {{"original", m.original_topology.components}, {"remesh", m.remesh_topology.components}}},
      {"original",
       {{"vertices", m.original_topology.vertices}, {"faces", m.original_topology.faces}}}};
}

json simplify_json(const SimplifyResult& r) {
  json sizes = json::array();
  for (const PolyMesh& k : r.keyframes) sizes.push_back(k.num_faces());
  return {{"input_quads", r.input_quads},
          {"base_quads", r.base_quads},
          {"extraordinary_vertices", r.extraordinary},
          {"target_reached", r.target_reached},
          {"feature_edges", {{"input", r.feature_edges}, {"base", r.base_feature_edges.size()}}},
          {"stop_reason", r.stop_reason},
          {"keyframes",
           {{"count", r.keyframes.size()},
            {"quads", sizes},
            {"by_distance", r.stats.keyframes_by_distance},
            {"by_flip", r.stats.keyframes_by_flip}}},
          {"operations",
           {{"diagonal_collapses", r.stats.collapses},
            {"doublet_removals", r.stats.doublets},
            {"edge_rotations", r.stats.rotations},
            {"rejected", r.stats.rejected},
            {"smoothing_moves", r.stats.smoothing_moves},
            {"split_rounds", r.split_rounds}}}};
}

}  // namespace qmap::app

namespace qmap::app {

namespace {

// Integer option from JSON: a number with no fractional part.
long long json_integer(const json& v, const std::string& name) {
  if (v.is_number_integer()) return v.get<long long>();
  if (v.is_number_float()) {
    const double d = v.get<double>();
    if (std::isfinite(d) && d == std::floor(d) && std::fabs(d) < 9e15)
      return static_cast<long long>(d);
  }
  throw OptionError("bad_option", "option '" + name + "' must be an integer");
}

double json_number(const json& v, const std::string& name) {
  if (v.is_number()) return v.get<double>();
  throw OptionError("bad_option", "option '" + name + "' must be a number");
}

long long text_integer(const std::string& text, const std::string& name) {
  std::size_t used = 0;
  long long value = 0;
  try {
    value = std::stoll(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size())
    throw OptionError("bad_option", "option '" + name + "' must be an integer, got '" + text + "'");
  return value;
}

double text_number(const std::string& text, const std::string& name) {
  std::size_t used = 0;
  double value = 0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size())
    throw OptionError("bad_option", "option '" + name + "' must be a number, got '" + text + "'");
  return value;
}

std::size_t non_negative(long long v, const std::string& name) {
  if (v < 0) throw OptionError("bad_option", "option '" + name + "' must not be negative");
  return static_cast<std::size_t>(v);
}

// One setter per option; the JSON and the text paths both end here.
template <class Get>
void set_option(RemeshOptions& o, const std::string& name, Get&& integer_of, Get&& number_of) {
  if (name == "base_quads") {
    o.base_quads = non_negative(integer_of(), name);
  } else if (name == "max_extraordinary") {
    o.max_extraordinary = static_cast<long>(non_negative(integer_of(), name));
  } else if (name == "base_tolerance") {
    o.base_tolerance = number_of();
  } else if (name == "extraordinary_goal") {
    const long long g = integer_of();
    if (g < -1)
      throw OptionError("bad_option",
                        "option 'extraordinary_goal' must be -1 (off) or a number of vertices");
    o.extraordinary_goal = static_cast<long>(g);
  } else if (name == "target_vertices") {
    o.target_vertices = non_negative(integer_of(), name);
  } else if (name == "level") {
    const long long l = integer_of();
    if (l < 0 || l > 16) throw OptionError("bad_option", "option 'level' must be in 0..16");
    o.level = static_cast<int>(l);
  } else if (name == "feature_angle") {
    o.feature_angle = number_of();
  } else if (name == "keyframe_distance") {
    o.keyframe_distance = number_of();
  } else {
    throw OptionError("unknown_option",
                      "unknown option '" + name +
                          "' (known: base_quads, max_extraordinary, base_tolerance, "
                          "extraordinary_goal, target_vertices, level, feature_angle, "
                          "keyframe_distance)");
  }
}

}  // namespace

void set_remesh_option(RemeshOptions& options, const std::string& name, const std::string& value) {
  std::function<double()> integer_of = [&] { return double(text_integer(value, name)); };
  std::function<double()> number_of = [&] { return text_number(value, name); };
  set_option(options, name, integer_of, number_of);
}

RemeshOptions remesh_options_from_json(const json& j) {
  if (!j.is_object())
    throw OptionError("bad_option", "options must be a JSON object of option names to values");
  RemeshOptions o;
  for (const auto& [name, value] : j.items()) {
    std::function<double()> integer_of = [&] { return double(json_integer(value, name)); };
    std::function<double()> number_of = [&] { return json_number(value, name); };
    set_option(o, name, integer_of, number_of);
  }
  validate(o);
  return o;
}

json remesh_options_json(const RemeshOptions& o) {
  json j = {{"base_tolerance", o.base_tolerance},
            {"target_vertices", o.target_vertices},
            {"level", o.level},
            {"feature_angle", o.feature_angle},
            {"keyframe_distance", o.keyframe_distance}};
  j["base_quads"] = o.base_quads ? json(o.base_quads) : json(nullptr);
  j["max_extraordinary"] = o.max_extraordinary >= 0 ? json(o.max_extraordinary) : json(nullptr);
  j["extraordinary_goal"] = o.extraordinary_goal >= 0 ? json(o.extraordinary_goal) : json(nullptr);
  return j;
}

json remesh_metrics_json(const RemeshResult& r, const RemeshOptions& options) {
  json j = metrics_json(r.metrics);
  j["base_domain"] = {{"quads", r.base_quads},
                      {"extraordinary_vertices", r.base_extraordinary},
                      {"keyframes", r.keyframes},
                      {"stop_reason", r.simplify_stop_reason},
                      {"tolerance", r.base_tolerance},
                      {"retries", r.base_retries},
                      {"valence_collapses", r.base_valence_collapses},
                      {"kept_deviating", r.base_kept_deviating}};
  j["uv"] = {{"charts", r.uv.charts},
             {"flipped_faces", r.uv.flipped_faces},
             {"overlapping_faces", r.uv.overlapping_faces},
             {"texel_anisotropy",
              {{"median", r.uv.texel_anisotropy_median}, {"p95", r.uv.texel_anisotropy_p95}}}};
  j["input_refinement"] = {{"thin_area_fraction", r.refinement.thin_fraction},
                           {"thin_face_fraction", r.refinement.thin_face_fraction},
                           {"sliver_faces", r.slivers.thin_faces_before},
                           {"sliver_faces_left", r.slivers.thin_faces_after},
                           {"collapsed_edges", r.slivers.collapsed_edges},
                           {"split_edges", r.refinement.split_edges},
                           {"flipped_edges", r.refinement.flipped_edges},
                           {"triangulated_faces", r.refinement.triangulated_faces},
                           {"nonconvex_polygons", r.polygons.nonconvex_polygons},
                           {"triangulated_polygons", r.polygons.triangulated}};
  j["map"] = {{"folded_triangles_before_relaxation", r.map_flips_before},
              {"folded_triangles", r.map_flips_after}};
  j["options"] = remesh_options_json(options);
  j["input"] = topology_json(r.input_topology);
  j["repairs"] = repairs_json(r.repairs);
  const StageTimes& t = r.seconds;
  j["stage_seconds"] = {{"repair", t.repair}, {"split", t.split},       {"simplify", t.simplify},
                        {"map", t.map},       {"resample", t.resample}, {"metrics", t.metrics},
                        {"total", t.total}};
  j["seconds"] = t.total;
  j["approximate"] = r.approximate;
  j["warnings"] = r.warnings;
  return j;
}

}  // namespace qmap::app
