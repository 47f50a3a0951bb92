// hamilton — the χ² distribution's quantile and the regularized upper incomplete gamma function it
// is computed from. The estimators use them for their χ² gates and consistency tests (mekf.hpp,
// MekfCoefficients) and the tests for their χ² confidence intervals.
//
// Definitions. For a > 0 and x ≥ 0 the regularized upper incomplete gamma function is
//     Q(a, x) = Γ(a, x) / Γ(a) = (1/Γ(a)) ∫ₓ^∞ t^{a−1} e^{−t} dt,      P(a, x) = 1 − Q(a, x),
// and a χ² variable with k degrees of freedom has the upper tail P(χ²_k > x) = Q(k/2, x/2).
// Special cases that the tests use as independent references: Q(1, x) = e^{−x}, and for an integer
// n ≥ 1, Q(n, x) = e^{−x} Σ_{j<n} x^j / j! (the Poisson probability of fewer than n events).
// Everything here is dimensionless.
//
// Method (Abramowitz & Stegun, "Handbook of Mathematical Functions", 1964, §6.5; the same split is
// described in Press, Teukolsky, Vetterling & Flannery, "Numerical Recipes", 3rd ed., 2007, §6.2):
//   * x < a + 1: the power series of the lower function P(a, x) (A&S 6.5.29), summed until a term
//     falls below 1e-17 of the sum, and Q = 1 − P;
//   * x ≥ a + 1: Legendre's continued fraction of Γ(a, x) (A&S 6.5.31, in its even contraction),
//     evaluated by the modified Lentz algorithm (W. J. Lentz, Applied Optics 15(3), 1976;
//     I. J. Thompson, A. R. Barnett, J. Computational Physics 64, 1986) until a factor is within
//     1e-16 of 1.
// Each branch is used where it converges fast. Computing the upper tail directly (rather than
// 1 − P) keeps its relative accuracy when Q is tiny, i.e. for gate probabilities close to 1.
// The prefactor e^{−x} x^a / Γ(a) is formed as exp(−x + a ln x − lgamma(a)); the rounding of that
// exponent dominates the error for large a or x.
//
// Accuracy, measured against 40-digit evaluations (mpmath) of Q and of the quantile's defining
// equation, is stated with each function below.
#pragma once

#include <stdexcept>

namespace hamilton {

/// Thrown for arguments outside the domain of the functions of this header.
class ChiSquareError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Q(a, x) = Γ(a, x)/Γ(a), the regularized upper incomplete gamma function (see the top of this
/// header). Domain: a finite and > 0; x ≥ 0 (x = 0 gives 1, x = +∞ gives 0). Throws
/// ChiSquareError otherwise (including NaN). Accuracy where Q ≥ 1e-300: relative error ≤ 1e-13
/// for a ≤ 128 and x ≤ 1000, ≤ 2.2e-13 for a ≤ 500 (measured); it grows with the size of the
/// exponent −x + a ln x − ln Γ(a). Cost: one series or continued fraction of at most 10 000
/// terms; no allocation.
double regularized_gamma_q(double a, double x);

/// The quantile of the χ² distribution with `dof` degrees of freedom: the x with
/// P(χ²_dof ≤ x) = probability, i.e. Q(dof/2, x/2) = 1 − probability. Preconditions:
/// 0 < probability < 1, dof ≥ 1; throws ChiSquareError otherwise. Method: bisection on
/// Q(dof/2, ·) (monotonically decreasing) after bracketing by doubling, to a relative width of
/// 1e-15 (at most 200 halvings, each one evaluation of Q). Accuracy: relative error ≤ 2e-14 for
/// probability ≥ 0.025 (measured, dof 1 … 1000, up to probability 1 − 1e-9). Below that the
/// lower tail is 1 − Q with an absolute error of ~1e-16, so the relative error grows like
/// ~1e-16/probability (5e-11 at probability 1e-6, dof 1). Example: chi_square_quantile(0.9999, 2)
/// = −2 ln(1e−4) = 18.4207; chi_square_quantile(0.95, 1) = 3.8415.
double chi_square_quantile(double probability, int dof);

}  // namespace hamilton
