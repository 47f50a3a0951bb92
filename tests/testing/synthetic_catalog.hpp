// A synthetic star catalog for tests that simulate: stars uniform on the sphere, magnitudes uniform
// in [0, 8], no proper motion. Deterministic for a seed; each test file keeps its own seed so that
// its simulated records (and the thresholds tuned on them) do not depend on another file's.
#pragma once

#include <hamilton/sky/catalog.hpp>

#include "random.hpp"

#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace hamilton::testing {

inline sky::Catalog make_synthetic_catalog(unsigned seed, std::uint32_t count = 20000) {
  Rng rng(seed);
  std::vector<sky::CatalogStar> stars;
  stars.reserve(count);
  for (std::uint32_t i = 0; i < count; ++i) {
    sky::CatalogStar s;
    s.id = i + 1;
    s.r_I = rng.unit_vector();
    s.ra_rad = std::atan2(s.r_I.y(), s.r_I.x());
    if (s.ra_rad < 0) s.ra_rad += 2 * std::numbers::pi;
    s.dec_rad = std::asin(s.r_I.z());
    s.v_mag = rng.uniform(0.0, 8.0);
    stars.push_back(s);
  }
  return sky::Catalog(std::move(stars));
}

}  // namespace hamilton::testing
