// Shared test utilities: seeded random rotations and vectors, sign-independent comparisons, and
// central-difference numeric Jacobians. Every test that draws random inputs uses a fixed seed so
// that a failure reproduces.
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace hamilton::testing {

/// Number of random points for property tests (at least 1000).
inline constexpr int kRandomTrials = 1000;

class Rng {
 public:
  explicit Rng(unsigned seed) : gen_(seed) {}

  /// Uniform over SO(3): a normalized 4-D Gaussian (Shoemake), random sign of w.
  Quaternion rotation() {
    std::normal_distribution<double> n(0.0, 1.0);
    return Quaternion::from_xyzw(n(gen_), n(gen_), n(gen_), n(gen_)).normalized();
  }
  /// Uniform on the unit sphere.
  Eigen::Vector3d unit_vector() {
    std::normal_distribution<double> n(0.0, 1.0);
    return Eigen::Vector3d(n(gen_), n(gen_), n(gen_)).normalized();
  }
  /// Gaussian vector with standard deviation sigma per component.
  Eigen::Vector3d gaussian(double sigma) {
    std::normal_distribution<double> n(0.0, sigma);
    return Eigen::Vector3d(n(gen_), n(gen_), n(gen_));
  }
  double uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(gen_); }
  std::mt19937_64& engine() { return gen_; }

 private:
  std::mt19937_64 gen_;
};

/// Asserts two attitudes are the same rotation within tol_rad (by error angle, sign-independent).
inline ::testing::AssertionResult SameRotation(const Quaternion& a, const Quaternion& b, double tol_rad) {
  const double angle = error_angle(a, b);
  if (angle <= tol_rad) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "error angle " << angle << " rad > " << tol_rad << " between ["
                                       << a.xyzw().transpose() << "] and [" << b.xyzw().transpose() << "]";
}

/// The source deck prints its results to a fixed number of decimals, sometimes rounded and
/// sometimes truncated (e.g. −0.169105 is printed −0.16910, 0.492799 is printed 0.49280).
/// A computed value "comes out as printed" when rounding or truncating it to that many decimals
/// gives exactly the printed digits.
inline ::testing::AssertionResult MatchesPrinted(double value, double printed, int decimals) {
  const double scale = std::pow(10.0, decimals);
  const double target = std::round(printed * scale);
  if (std::round(value * scale) == target || std::trunc(value * scale) == target) {
    return ::testing::AssertionSuccess();
  }
  return ::testing::AssertionFailure() << value << " does not print as " << printed << " to " << decimals
                                       << " decimals";
}

/// Central-difference Jacobian of f: ℝⁿ → ℝᵐ at x.
template <int M, int N, typename F>
Eigen::Matrix<double, M, N> numeric_jacobian(F&& f, const Eigen::Matrix<double, N, 1>& x, double h = 1e-6) {
  Eigen::Matrix<double, M, N> J;
  for (int i = 0; i < N; ++i) {
    Eigen::Matrix<double, N, 1> xp = x, xm = x;
    xp[i] += h;
    xm[i] -= h;
    J.col(i) = (f(xp) - f(xm)) / (2.0 * h);
  }
  return J;
}

}  // namespace hamilton::testing
