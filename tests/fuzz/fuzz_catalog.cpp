// libFuzzer target for the star catalog reader: arbitrary bytes as stars.dat text, parsed in
// memory. Only hamilton::InputError may escape the parser; anything else (another exception, a
// crash, a sanitizer report) is a bug. Accepted catalogs are also queried and propagated, so the
// index and the astrometry see whatever the parser lets through.
#include <hamilton/sky/catalog.hpp>
#include <hamilton/core/input_error.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const hamilton::sky::Catalog cat = hamilton::sky::Catalog::parse(text, "fuzz");
    hamilton::sky::ConeQuery q;
    q.center_I = cat.stars().front().r_I;
    q.half_angle_rad = 0.3;
    q.max_magnitude = 9.0;
    if (cat.query_cone(q) != cat.query_cone_linear(q)) std::abort();
    for (const hamilton::sky::CatalogStar& s : cat.stars()) {
      const Eigen::Vector3d r = hamilton::sky::apparent_direction(s, hamilton::sky::kJ2000JulianDate + 3652.5,
                                                             Eigen::Vector3d(3e4, 7.5e3, 0.0));
      if (!r.allFinite() || std::abs(r.norm() - 1.0) > 1e-12) std::abort();
    }
  } catch (const hamilton::InputError&) {
  }
  return 0;
}
