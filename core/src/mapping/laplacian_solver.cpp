#include "laplacian_solver.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "qmap/progress.h"

namespace qmap::detail {

namespace {

// Below this many nodes a level is solved directly.
constexpr std::size_t kDirectSize = 400;

// Aggregates of the graph: each free node whose neighbours are all free
// starts one with them; the nodes left join the neighbour's aggregate they
// are most strongly tied to; any still left (no aggregated neighbour) are
// their own. Returns the aggregate count.
std::size_t aggregate(const LaplacianMatrix& a, std::vector<Index>& of) {
  const std::size_t n = a.size();
  of.assign(n, kInvalidIndex);
  std::size_t count = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (of[i] != kInvalidIndex) continue;
    bool free = true;
    for (Index k = a.row[i]; k < a.row[i + 1] && free; ++k) free = of[a.col[k]] == kInvalidIndex;
    if (!free) continue;
    of[i] = Index(count);
    for (Index k = a.row[i]; k < a.row[i + 1]; ++k) of[a.col[k]] = Index(count);
    ++count;
  }
  std::vector<Index> joined(n, kInvalidIndex);
  for (std::size_t i = 0; i < n; ++i) {
    if (of[i] != kInvalidIndex) continue;
    double strongest = 0;
    for (Index k = a.row[i]; k < a.row[i + 1]; ++k)
      if (of[a.col[k]] != kInvalidIndex && a.val[k] > strongest) {
        strongest = a.val[k];
        joined[i] = of[a.col[k]];
      }
  }
  for (std::size_t i = 0; i < n; ++i)
    if (of[i] == kInvalidIndex) of[i] = joined[i] != kInvalidIndex ? joined[i] : Index(count++);
  return count;
}

// The coarse matrix: the fine one summed over aggregates (P^T A P with P
// the aggregates' indicator).
LaplacianMatrix coarsen(const LaplacianMatrix& a, const std::vector<Index>& of,
                        std::size_t coarse) {
  const std::size_t n = a.size();
  LaplacianMatrix c;
  c.diag.assign(coarse, 0.0);
  std::vector<std::vector<std::pair<Index, double>>> rows(coarse);
  for (std::size_t i = 0; i < n; ++i) {
    const Index I = of[i];
    c.diag[I] += a.diag[i];
    for (Index k = a.row[i]; k < a.row[i + 1]; ++k) {
      const Index J = of[a.col[k]];
      if (J == I)
        c.diag[I] -= a.val[k];  // (a tie inside the aggregate)
      else
        rows[I].push_back({J, a.val[k]});
    }
  }
  c.row.assign(coarse + 1, 0);
  for (std::size_t I = 0; I < coarse; ++I) {
    std::vector<std::pair<Index, double>>& r = rows[I];
    std::sort(r.begin(), r.end());
    for (std::size_t k = 0; k < r.size();) {
      const Index J = r[k].first;
      double w = 0;
      for (; k < r.size() && r[k].first == J; ++k) w += r[k].second;
      c.col.push_back(J);
      c.val.push_back(w);
    }
    c.row[I + 1] = Index(c.col.size());
  }
  return c;
}

// One Gauss-Seidel sweep on A x = b, forward or backward.
void gauss_seidel(const LaplacianMatrix& a, const std::vector<double>& b, std::vector<double>& x,
                  bool forward) {
  const std::size_t n = a.size();
  for (std::size_t s = 0; s < n; ++s) {
    const std::size_t i = forward ? s : n - 1 - s;
    double sum = b[i];
    for (Index k = a.row[i]; k < a.row[i + 1]; ++k) sum += a.val[k] * x[a.col[k]];
    x[i] = sum / a.diag[i];
  }
}

}  // namespace

void LaplacianMatrix::multiply(const std::vector<double>& x, std::vector<double>& y) const {
  const std::size_t n = size();
  y.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    double s = diag[i] * x[i];
    for (Index k = row[i]; k < row[i + 1]; ++k) s -= val[k] * x[col[k]];
    y[i] = s;
  }
}

LaplacianSolver::LaplacianSolver(LaplacianMatrix a) {
  levels_.push_back({std::move(a), {}});
  while (levels_.back().a.size() > kDirectSize) {
    Level& fine = levels_.back();
    const std::size_t coarse = aggregate(fine.a, fine.aggregate);
    // (Aggregation that no longer shrinks the graph: solve here instead.)
    if (coarse * 10 > fine.a.size() * 9) {
      fine.aggregate.clear();
      break;
    }
    LaplacianMatrix c = coarsen(fine.a, fine.aggregate, coarse);
    levels_.push_back({std::move(c), {}});
  }
  // Dense Cholesky of the coarsest level (when small enough; else it is
  // smoothed only).
  const LaplacianMatrix& last = levels_.back().a;
  coarsest_ = last.size();
  if (coarsest_ <= 2 * kDirectSize) {
    const std::size_t m = coarsest_;
    cholesky_.assign(m * m, 0.0);
    for (std::size_t i = 0; i < m; ++i) {
      cholesky_[i * m + i] = last.diag[i];
      for (Index k = last.row[i]; k < last.row[i + 1]; ++k)
        cholesky_[i * m + last.col[k]] -= last.val[k];
    }
    for (std::size_t j = 0; j < m; ++j) {
      double d = cholesky_[j * m + j];
      for (std::size_t k = 0; k < j; ++k) d -= cholesky_[j * m + k] * cholesky_[j * m + k];
      // (A node tied to no fixed one through the graph makes the matrix
      // singular: its pivot is left at 1, the solve stays finite.)
      d = d > 1e-300 ? std::sqrt(d) : 1.0;
      cholesky_[j * m + j] = d;
      for (std::size_t i = j + 1; i < m; ++i) {
        double s = cholesky_[i * m + j];
        for (std::size_t k = 0; k < j; ++k) s -= cholesky_[i * m + k] * cholesky_[j * m + k];
        cholesky_[i * m + j] = s / d;
      }
    }
  }
}

void LaplacianSolver::cycle(std::size_t l, const std::vector<double>& r,
                            std::vector<double>& z) const {
  const Level& level = levels_[l];
  const std::size_t n = level.a.size();
  z.assign(n, 0.0);
  if (l + 1 == levels_.size()) {
    if (!cholesky_.empty()) {
      const std::size_t m = coarsest_;
      for (std::size_t i = 0; i < m; ++i) {
        double s = r[i];
        for (std::size_t k = 0; k < i; ++k) s -= cholesky_[i * m + k] * z[k];
        z[i] = s / cholesky_[i * m + i];
      }
      for (std::size_t i = m; i-- > 0;) {
        double s = z[i];
        for (std::size_t k = i + 1; k < m; ++k) s -= cholesky_[k * m + i] * z[k];
        z[i] = s / cholesky_[i * m + i];
      }
    } else {
      for (int sweep = 0; sweep < 10; ++sweep) {
        gauss_seidel(level.a, r, z, true);
        gauss_seidel(level.a, r, z, false);
      }
    }
    return;
  }
  gauss_seidel(level.a, r, z, true);
  std::vector<double> az;
  level.a.multiply(z, az);
  const std::size_t coarse = levels_[l + 1].a.size();
  std::vector<double> rc(coarse, 0.0), zc;
  for (std::size_t i = 0; i < n; ++i) rc[level.aggregate[i]] += r[i] - az[i];
  cycle(l + 1, rc, zc);
  if (l + 2 < levels_.size()) {
    // A W-cycle: the coarse system gets a second cycle on what the first
    // left (unsmoothed aggregates make a V-cycle's coarse correction weak).
    std::vector<double> ac, zc2;
    levels_[l + 1].a.multiply(zc, ac);
    for (std::size_t i = 0; i < coarse; ++i) ac[i] = rc[i] - ac[i];
    cycle(l + 1, ac, zc2);
    for (std::size_t i = 0; i < coarse; ++i) zc[i] += zc2[i];
  }
  for (std::size_t i = 0; i < n; ++i) z[i] += zc[level.aggregate[i]];
  gauss_seidel(level.a, r, z, false);
}

int LaplacianSolver::solve(std::vector<double>& x, const std::vector<double>& b, double tolerance,
                           int max_iterations, const std::atomic<bool>* cancel) const {
  const LaplacianMatrix& a = levels_.front().a;
  const std::size_t n = a.size();
  if (n == 0) return 0;
  std::vector<double> r(n), z, p, ap;
  a.multiply(x, ap);
  double bnorm = 0;
  for (std::size_t i = 0; i < n; ++i) {
    r[i] = b[i] - ap[i];
    bnorm += b[i] * b[i];
  }
  bnorm = std::sqrt(std::max(bnorm, 1e-300));
  cycle(0, r, z);
  p = z;
  double rz = 0;
  for (std::size_t i = 0; i < n; ++i) rz += r[i] * z[i];
  for (int it = 0; it < max_iterations; ++it) {
    double rnorm = 0;
    for (double v : r) rnorm += v * v;
    if (std::sqrt(rnorm) <= tolerance * bnorm) return it;
    if (it % 8 == 0) check_cancel(cancel);
    a.multiply(p, ap);
    double pap = 0;
    for (std::size_t i = 0; i < n; ++i) pap += p[i] * ap[i];
    // (No positive curvature left short of the tolerance: a singular
    // system, a node tied to no fixed one. Not converged.)
    if (!(pap > 0)) return -std::max(it, 1);
    const double alpha = rz / pap;
    for (std::size_t i = 0; i < n; ++i) {
      x[i] += alpha * p[i];
      r[i] -= alpha * ap[i];
    }
    cycle(0, r, z);
    double rz_new = 0;
    for (std::size_t i = 0; i < n; ++i) rz_new += r[i] * z[i];
    const double beta = rz_new / rz;
    rz = rz_new;
    for (std::size_t i = 0; i < n; ++i) p[i] = z[i] + beta * p[i];
  }
  return -max_iterations;
}

}  // namespace qmap::detail
