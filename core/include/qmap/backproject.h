#pragma once
// Backward projection (section 3.5, "Projections"), exact instead of the
// paper's inverse-distance estimate: given where every node of M (vertices
// and quad centroids) lies on the base domain, a base point is located in the
// image of M's sub-triangles in its chart (neighbouring charts unfolded, see
// base_charts.h) and interpolated barycentrically, so the result lies on M.

#include <array>
#include <cstddef>
#include <vector>

#include "qmap/base_charts.h"
#include "qmap/base_grid.h"
#include "qmap/mesh.h"

namespace qmap {

class BaseLocator {
 public:
  // `node_pos` and `node_base`: M's nodes in 3D and on the base; `tris`:
  // M's sub-triangles as node triples (counter-clockwise).
  BaseLocator(const PolyMesh& base, const BaseCharts& charts, std::vector<Vec3> node_pos,
              const std::vector<BasePoint>& node_base,
              const std::vector<std::array<Index, 3>>& tris);

  struct Hit {
    Vec3 position;
    bool inside = false;  // false: outside every triangle, the nearest one was used
  };
  Hit locate(const BasePoint& p) const;

 private:
  struct Tri {
    std::array<Index, 3> node;
    std::array<Vec2, 3> uv;  // in the chart's frame
  };
  struct Chart {
    std::vector<Tri> tris;
    int grid = 1;
    std::vector<Index> cell_start, cell_items;
  };
  std::vector<Vec3> node_pos_;
  std::vector<Chart> charts_;
};

}  // namespace qmap
