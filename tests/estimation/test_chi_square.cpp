// The χ² quantile and the regularized upper incomplete gamma function, against independent
// values: published χ² tables, closed forms of Q (Q(1, x) = e^{−x}, the Poisson sum for integer a,
// erfc for a = ½) and of the χ² CDF for 1, 2, 3 and even degrees of freedom; and the error type
// for arguments outside the domain.
#include <hamilton/estimation/chi_square.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace hamilton {
namespace {

// Q(n, x) = e^{−x} Σ_{j<n} x^j / j! for integer n ≥ 1, summed in long double.
double poisson_q(int n, double x) {
  long double term = 1.0L, sum = 0.0L;
  for (int j = 0; j < n; ++j) {
    sum += term;
    term *= static_cast<long double>(x) / (j + 1);
  }
  return static_cast<double>(std::exp(-static_cast<long double>(x)) * sum);
}

// ---------------------------------------------------------------------------------------------
// Regularized upper incomplete gamma function
// ---------------------------------------------------------------------------------------------
TEST(RegularizedGammaQ, ExponentialForAOne) {
  // Both branches: the series below x = 2, the continued fraction above.
  for (double x : {1e-12, 1e-6, 1e-3, 0.1, 0.5, 1.0, 1.999, 2.0, 2.5, 5.0, 10.0, 50.0, 200.0, 700.0}) {
    const double expected = std::exp(-x);
    EXPECT_NEAR(regularized_gamma_q(1.0, x), expected, 1e-13 * expected) << x;
  }
}

TEST(RegularizedGammaQ, PoissonSumForIntegerA) {
  for (int n = 1; n <= 40; ++n) {
    for (double x : {0.01, 0.3, 1.0, 2.0, 4.5, 9.0, 15.0, 25.0, 40.0, 60.0, 100.0}) {
      const double expected = poisson_q(n, x);
      if (expected < 1e-300) continue;
      EXPECT_NEAR(regularized_gamma_q(n, x), expected, 1e-13 * expected + 1e-15) << n << " " << x;
    }
  }
}

TEST(RegularizedGammaQ, ErfcForAOneHalf) {
  // Q(½, x) = erfc(√x): the χ²(1) tail at 2x.
  for (double x : {1e-8, 1e-4, 0.01, 0.2, 1.0, 1.5, 2.0, 5.0, 20.0, 100.0}) {
    const double expected = std::erfc(std::sqrt(x));
    EXPECT_NEAR(regularized_gamma_q(0.5, x), expected, 1e-13 * expected) << x;
  }
}

TEST(RegularizedGammaQ, EndsOfTheDomain) {
  EXPECT_EQ(regularized_gamma_q(3.0, 0.0), 1.0);
  EXPECT_EQ(regularized_gamma_q(3.0, std::numeric_limits<double>::infinity()), 0.0);
  EXPECT_EQ(regularized_gamma_q(0.5, 0.0), 1.0);
}

// ---------------------------------------------------------------------------------------------
// χ² quantiles
// ---------------------------------------------------------------------------------------------
// Published χ² table values (upper percentage points, as printed to 3–5 significant digits),
// each checked to half a unit of its last printed digit.
TEST(ChiSquareQuantile, MatchesPublishedTables) {
  struct Row {
    int dof;
    double probability;
    double value;
    double half_unit;
  };
  const Row rows[] = {
      {1, 0.95, 3.8415, 5e-5},    {1, 0.99, 6.6349, 5e-5},   {1, 0.05, 0.0039321, 5e-8},
      {2, 0.99, 9.2103, 5e-5},    {2, 0.95, 5.9915, 5e-5},   {3, 0.99, 11.3449, 5e-5},
      {3, 0.95, 7.8147, 5e-5},    {4, 0.50, 3.3567, 5e-5},   {5, 0.95, 11.0705, 5e-5},
      {10, 0.95, 18.307, 5e-4},   {10, 0.05, 3.9403, 5e-5},  {20, 0.95, 31.410, 5e-4},
      {30, 0.99, 50.892, 5e-4},   {100, 0.95, 124.342, 5e-4}, {100, 0.05, 77.929, 5e-4},
  };
  for (const Row& r : rows) {
    EXPECT_NEAR(chi_square_quantile(r.probability, r.dof), r.value, r.half_unit) << r.dof << " " << r.probability;
  }
}

TEST(ChiSquareQuantile, MatchesClosedFormDistributions) {
  for (double p : {0.5, 0.9, 0.95, 0.99, 0.9999, 0.999999}) {
    // dof 2: CDF = 1 − exp(−x/2).
    EXPECT_NEAR(chi_square_quantile(p, 2), -2.0 * std::log(1.0 - p), 1e-10);
    // Even dof: CDF = 1 − exp(−x/2) Σ_{k<n} (x/2)^k / k!.
    for (int n : {2, 5, 10, 32}) {
      const double x = chi_square_quantile(p, 2 * n);
      double term = 1.0, sum = 0.0;
      for (int k = 0; k < n; ++k) {
        sum += term;
        term *= 0.5 * x / (k + 1);
      }
      EXPECT_NEAR(std::exp(-0.5 * x) * sum, 1.0 - p, 1e-11 * (1.0 - p) + 1e-15) << p << " " << n;
    }
    // dof 1: erf(√(x/2)); dof 3: erf(√(x/2)) − √(2x/π) e^{−x/2}.
    const double x1 = chi_square_quantile(p, 1);
    EXPECT_NEAR(std::erfc(std::sqrt(0.5 * x1)), 1.0 - p, 1e-10 * (1.0 - p));
    const double x3 = chi_square_quantile(p, 3);
    EXPECT_NEAR(std::erfc(std::sqrt(0.5 * x3)) + std::sqrt(2 * x3 / M_PI) * std::exp(-0.5 * x3), 1.0 - p,
                1e-10 * (1.0 - p));
  }
  EXPECT_NEAR(chi_square_quantile(0.9999, 2), 18.4207, 1e-4);
}

// The quantile inverts Q: Q(k/2, x/2) = 1 − p at the returned x, over a range of dof and
// probabilities (including the gates' p close to 1 and the lower ends of confidence intervals).
TEST(ChiSquareQuantile, InvertsTheUpperTail) {
  for (int dof : {1, 2, 3, 7, 16, 57, 128, 300, 1000}) {
    for (double p : {1e-6, 0.025, 0.5, 0.975, 0.9999, 1.0 - 1e-9}) {
      const double x = chi_square_quantile(p, dof);
      EXPECT_NEAR(regularized_gamma_q(0.5 * dof, 0.5 * x), 1.0 - p, 1e-11 * (1.0 - p)) << dof << " " << p;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------
TEST(ChiSquareErrors, ArgumentsOutsideTheDomainThrowChiSquareError) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (double p : {0.0, 1.0, -0.5, 1.5, nan, inf}) EXPECT_THROW(chi_square_quantile(p, 2), ChiSquareError) << p;
  for (int dof : {0, -1, -100}) EXPECT_THROW(chi_square_quantile(0.5, dof), ChiSquareError) << dof;
  for (double a : {0.0, -1.0, nan, inf}) EXPECT_THROW(regularized_gamma_q(a, 1.0), ChiSquareError) << a;
  for (double x : {-1e-300, -1.0, nan, -inf}) EXPECT_THROW(regularized_gamma_q(1.0, x), ChiSquareError) << x;
  // ChiSquareError is a std::invalid_argument.
  EXPECT_THROW(chi_square_quantile(0.5, 0), std::invalid_argument);
}

}  // namespace
}  // namespace hamilton
