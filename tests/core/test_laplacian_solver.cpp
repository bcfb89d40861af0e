#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <vector>

#include "../../core/src/mapping/laplacian_solver.h"

using qmap::Index;
using qmap::detail::LaplacianMatrix;
using qmap::detail::LaplacianSolver;

namespace {

// The inside nodes of an n x n grid whose outer ring is fixed at f(x, y),
// 4-neighbour weights w(i, j) (symmetric), as the layout map builds its
// systems: fixed neighbours go to the right-hand side.
template <class F, class W>
LaplacianMatrix grid_system(int n, F f, W w, std::vector<double>& b) {
  auto inside = [&](int x, int y) { return x > 0 && y > 0 && x < n - 1 && y < n - 1; };
  auto id = [&](int x, int y) { return Index((y - 1) * (n - 2) + (x - 1)); };
  LaplacianMatrix a;
  b.assign(std::size_t(n - 2) * std::size_t(n - 2), 0.0);
  for (int y = 1; y < n - 1; ++y)
    for (int x = 1; x < n - 1; ++x) {
      double d = 0;
      const int nx[4] = {x + 1, x - 1, x, x}, ny[4] = {y, y, y + 1, y - 1};
      for (int k = 0; k < 4; ++k) {
        const double wt = w(std::min(x, nx[k]), std::min(y, ny[k]), k < 2);
        d += wt;
        if (inside(nx[k], ny[k])) {
          a.col.push_back(id(nx[k], ny[k]));
          a.val.push_back(wt);
        } else {
          b[id(x, y)] += wt * f(nx[k], ny[k]);
        }
      }
      a.diag.push_back(d);
      a.row.push_back(Index(a.col.size()));
    }
  return a;
}

double residual(const LaplacianMatrix& a, const std::vector<double>& x,
                const std::vector<double>& b) {
  std::vector<double> ax;
  a.multiply(x, ax);
  double r = 0, bb = 0;
  for (std::size_t i = 0; i < b.size(); ++i) {
    r += (b[i] - ax[i]) * (b[i] - ax[i]);
    bb += b[i] * b[i];
  }
  return std::sqrt(r / bb);
}

}  // namespace

TEST_CASE("LaplacianSolver reproduces a linear function on a uniform grid", "[laplacian]") {
  // With equal weights a linear function is harmonic: the solution is
  // x + 2y exactly, whatever the solver.
  const int n = 202;  // 40,000 unknowns
  std::vector<double> b;
  const LaplacianMatrix a = grid_system(
      n, [](int x, int y) { return double(x) + 2.0 * double(y); },
      [](int, int, bool) { return 1.0; }, b);
  const LaplacianSolver solver(a);
  CHECK(solver.levels() >= 3);
  std::vector<double> x(b.size(), 0.0);
  const int it = solver.solve(x, b, 1e-12, 1000);
  // Jacobi-preconditioned CG needs about a thousand here; the multigrid
  // cycle keeps it to a few dozen.
  REQUIRE(it > 0);
  CHECK(it < 80);
  double worst = 0;
  for (int y = 1; y < n - 1; ++y)
    for (int x0 = 1; x0 < n - 1; ++x0)
      worst = std::max(worst, std::fabs(x[std::size_t((y - 1) * (n - 2) + (x0 - 1))] -
                                        (double(x0) + 2.0 * double(y))));
  CHECK(worst < 1e-6);
}

TEST_CASE("LaplacianSolver converges with weights spread over six orders", "[laplacian]") {
  // Mean-value weights on a distorted mesh vary widely; a deterministic
  // pseudo-random field of weights in [1e-3, 1e3].
  std::uint64_t state = 12345;
  std::vector<double> table(2 * 160 * 160);
  for (double& t : table) {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    t = std::pow(10.0, 6.0 * double(state >> 11) / double(1ULL << 53) - 3.0);
  }
  std::vector<double> b;
  const LaplacianMatrix a = grid_system(
      160, [](int x, int y) { return std::sin(0.1 * x) + std::cos(0.07 * y); },
      [&](int x, int y, bool horizontal) {
        return table[std::size_t(2 * (y * 160 + x) + (horizontal ? 0 : 1))];
      },
      b);
  const LaplacianSolver solver(a);
  std::vector<double> x(b.size(), 0.0);
  const int it = solver.solve(x, b, 1e-10, 2000);
  REQUIRE(it > 0);
  CHECK(residual(a, x, b) <= 1e-10);
  // A maximum principle holds for the exact solution: within the border's range.
  for (double v : x) CHECK((v >= -2.0 - 1e-6 && v <= 2.0 + 1e-6));
}

TEST_CASE("LaplacianSolver starts from the given x and stops at once when it is the solution",
          "[laplacian]") {
  std::vector<double> b;
  const LaplacianMatrix a = grid_system(
      30, [](int x, int) { return double(x); }, [](int, int, bool) { return 1.0; }, b);
  const LaplacianSolver solver(a);
  std::vector<double> x(b.size());
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = double(i % 28 + 1);  // x = column
  CHECK(solver.solve(x, b, 1e-12, 100) == 0);
  // Out of iterations: the count comes back negated.
  std::vector<double> zero(b.size(), 0.0);
  CHECK(solver.solve(zero, b, 1e-14, 2) == -2);
}

TEST_CASE("LaplacianSolver stays finite on a part tied to no fixed node", "[laplacian]") {
  // Two nodes joined to each other only: singular (any constant solves the
  // homogeneous system); the answer must still be finite.
  LaplacianMatrix a;
  a.diag = {1.0, 1.0, 3.0};
  a.col = {1, 0};
  a.val = {1.0, 1.0};
  a.row = {0, 1, 2, 2};
  const LaplacianSolver solver(a);
  std::vector<double> x(3, 0.0), b = {0.0, 0.0, 6.0};
  solver.solve(x, b, 1e-12, 50);
  for (double v : x) CHECK(std::isfinite(v));
  CHECK(x[2] == Approx(2.0));
}
