#pragma once
// JSON views of the core's reports. The core knows nothing of JSON; the CLI
// and the server both speak it through these functions, so the keys written
// down in proto/*.schema.json are produced in one place.

#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "qmap/io/read_mesh.h"
#include "qmap/mesh_repair.h"
#include "qmap/metrics.h"
#include "qmap/remesh.h"
#include "qmap/simplify.h"
#include "qmap/topology.h"

namespace qmap::app {

nlohmann::json topology_json(const TopologyReport& topology);
nlohmann::json repairs_json(const RepairReport& repairs);
// The mesh report of `qmap info`: topology of the repaired mesh + repairs.
nlohmann::json mesh_report_json(const TopologyReport& topology, const RepairReport& repairs,
                                MeshFormat format, const std::vector<std::string>& warnings);
// The metrics JSON of proto/metrics.schema.json.
nlohmann::json metrics_json(const RemeshMetrics& metrics);
// The summary of `qmap simplify`: base domain size, keyframes, operation counts.
nlohmann::json simplify_json(const SimplifyResult& result);

// Remesh options from a JSON object with the core's option names
// (base_quads, max_extraordinary, base_tolerance, target_vertices, level,
// feature_angle, keyframe_distance). Unknown names, wrong types and values out
// of range throw OptionError naming the option.
RemeshOptions remesh_options_from_json(const nlohmann::json& options);
// Parses one option given as text (a query parameter or a CLI flag value) into
// `options`; same errors.
void set_remesh_option(RemeshOptions& options, const std::string& name, const std::string& value);
nlohmann::json remesh_options_json(const RemeshOptions& options);
// The metrics JSON of a finished remesh: metrics_json() plus the base domain,
// UV checks, options used and stage times (proto/metrics.schema.json).
nlohmann::json remesh_metrics_json(const RemeshResult& result, const RemeshOptions& options);

}  // namespace qmap::app
