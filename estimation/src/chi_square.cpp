#include <hamilton/estimation/chi_square.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace hamilton {

namespace {

// Q(a, x) without argument checks, for a > 0 and finite x (x ≤ 0 gives 1). The series stands for
// P below x = a + 1 and the continued fraction for Q above it (see the header for the references).
double gamma_q(double a, double x) {
  if (x <= 0.0) return 1.0;
  const double log_prefactor = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1.0) {
    double term = 1.0 / a;
    double sum = term;
    for (int n = 1; n < 10000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-17) break;
    }
    return 1.0 - sum * std::exp(log_prefactor);
  }
  // Modified Lentz evaluation of the continued fraction.
  constexpr double tiny = 1e-300;
  double b = x + 1.0 - a;
  double c = 1.0 / tiny;
  double d = 1.0 / b;
  double h = d;
  for (int i = 1; i < 10000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-16) break;
  }
  return std::exp(log_prefactor) * h;
}

}  // namespace

double regularized_gamma_q(double a, double x) {
  if (!(std::isfinite(a) && a > 0.0)) throw ChiSquareError("regularized_gamma_q: a must be finite and > 0");
  if (!(x >= 0.0)) throw ChiSquareError("regularized_gamma_q: x must be >= 0");
  if (x == std::numeric_limits<double>::infinity()) return 0.0;
  return gamma_q(a, x);
}

double chi_square_quantile(double probability, int dof) {
  if (!(probability > 0.0 && probability < 1.0)) {
    throw ChiSquareError("chi_square_quantile: probability must be in (0, 1)");
  }
  if (dof < 1) throw ChiSquareError("chi_square_quantile: dof must be >= 1");
  const double a = 0.5 * dof;
  const double tail = 1.0 - probability;
  // The quantile in terms of y = x/2: Q(a, y) = tail; Q decreases monotonically in y.
  double lo = 0.0, hi = std::max(1.0, a);
  while (gamma_q(a, hi) > tail) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-15 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (gamma_q(a, mid) > tail) lo = mid; else hi = mid;
  }
  return lo + hi;  // 2 · midpoint
}

}  // namespace hamilton
