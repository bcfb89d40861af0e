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

}  // namespace qmap::app
