#pragma once
// Solves the systems of a weighted graph Laplacian with fixed (Dirichlet)
// nodes, as the layout map's Tutte embeddings need:
//   diag_i x_i - sum_j w_ij x_j = b_i,  w_ij = w_ji > 0,  diag_i >= sum_j w_ij,
// by conjugate gradients preconditioned with one W-cycle of aggregation
// multigrid (Vanek, Mandel and Brezina's aggregates, unsmoothed: each
// aggregate a node and its free neighbours; the coarse system the sum of
// the fine one over aggregates; symmetric Gauss-Seidel before and after the
// coarse correction, two cycles on each coarse system; the coarsest solved
// by dense Cholesky). Jacobi-
// preconditioned CG takes O(sqrt(n)) iterations per digit on a mesh of n
// nodes (2,400 for 1e-12 on the 40,000-node regions of the coarsest Bunny);
// this takes a few dozen, about independent of n.

#include <atomic>
#include <cstddef>
#include <vector>

#include "qmap/mesh.h"

namespace qmap::detail {

// The matrix: off-diagonal weights in compressed rows (row i's neighbours
// col[row[i]] .. col[row[i+1]-1] with weights val[..], each pair listed in
// both rows with the same weight), and the diagonal.
struct LaplacianMatrix {
  std::vector<Index> row{0}, col;
  std::vector<double> val, diag;
  std::size_t size() const { return diag.size(); }
  // y = A x
  void multiply(const std::vector<double>& x, std::vector<double>& y) const;
};

class LaplacianSolver {
 public:
  explicit LaplacianSolver(LaplacianMatrix a);

  // Conjugate gradients from x (its start) until |b - A x| <= tolerance |b|;
  // returns the iterations taken, negated when it stopped short of the
  // tolerance (max_iterations ran out, or the system is singular).
  // Throws CancelledError when `cancel` is set.
  int solve(std::vector<double>& x, const std::vector<double>& b, double tolerance,
            int max_iterations, const std::atomic<bool>* cancel = nullptr) const;

  std::size_t levels() const { return levels_.size(); }

 private:
  struct Level {
    LaplacianMatrix a;
    std::vector<Index> aggregate;  // node -> node of the next level
  };
  std::vector<Level> levels_;
  std::vector<double> cholesky_;  // of the coarsest level, dense, lower
  std::size_t coarsest_ = 0;
  // z = (one W-cycle from level l) r
  void cycle(std::size_t l, const std::vector<double>& r, std::vector<double>& z) const;
};

}  // namespace qmap::detail
