#include "qmap_app/report_json.h"

#include <nlohmann/json.hpp>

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
      {"hausdorff_over_diag", m.hausdorff_over_diag},
      {"mean_distance_over_diag", m.mean_distance_over_diag},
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
            {"smoothing_moves", r.stats.smoothing_moves}}}};
}

}  // namespace qmap::app
