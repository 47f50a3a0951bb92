// hamilton — the star catalog: loading, field-of-view queries, catalog astrometry.
//
// The catalog is the Hipparcos/Tycho-derived `stars.dat` shipped in Debian's kstars-data package
// (125 982 stars to V ≈ 9, positions at epoch J2000.0 in the ICRS; GPL data read at run time,
// never copied into the repository; scripts/setup.sh fetches it to data/catalog/stars.dat).
//
// Conventions (see docs/catalog.md):
//   * Frame I is the ICRF (ICRS axes). A star's unit vector is
//       r_I = [cos δ cos α, cos δ sin α, sin δ].
//   * Angles in radians, time in Julian years of 365.25 days (TT), velocities in m/s, positions
//     in m. The catalog file's units (hours/degrees sexagesimal, mas, mas/yr) appear only in the
//     parser and in names ending in _mas.
//   * Proper motion in right ascension is μα* = μα·cos δ (the Hipparcos convention; the file's
//     value for Sirius is −546.0 mas/yr, Hipparcos gives μα* = −546.01 mas/yr), i.e. the rate of
//     motion along the local east direction on the sky, not dα/dt.
//   * A star's id is its 1-based record number in the file: comment lines are not counted, so
//     the first data line has id 1 (Sirius, in the KStars file). Ids are stable for a given file.
#pragma once

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::sky {

/// Photometric variability as given by the catalog (Hipparcos fields H49/H50-like).
struct StarVariability {
  double amplitude_mag = 0.0;  ///< ΔV, the variability amplitude [mag], ≥ 0.
  double period_days = 0.0;    ///< Period [days] as printed; the file has 0.00 for some variables.
};

/// One catalog entry, at the catalog epoch J2000.0.
struct CatalogStar {
  std::uint32_t id = 0;           ///< 1-based record number in the source (see the header comment).
  double ra_rad = 0.0;            ///< Right ascension α, ICRS, epoch J2000.0 [rad], in [0, 2π).
  double dec_rad = 0.0;           ///< Declination δ, ICRS, epoch J2000.0 [rad], in (−π/2, π/2).
  double pm_ra_cosdec_rad_per_yr = 0.0;  ///< μα* = μα cos δ [rad / Julian year].
  double pm_dec_rad_per_yr = 0.0;        ///< μδ [rad / Julian year].
  /// Annual parallax ϖ [rad], ≥ 0. Zero means "not measured/not positive" (1374 stars in the
  /// KStars file): such a star is treated as infinitely far (no parallax shift).
  double parallax_rad = 0.0;
  double v_mag = 0.0;             ///< Visual magnitude V.
  double b_v = 0.0;               ///< Colour index B − V [mag].
  std::string spectral_type;      ///< Two-character spectral class as printed, trailing blanks removed.
  bool multiple = false;          ///< The catalog's multiplicity flag ("b?" column).
  std::optional<StarVariability> variability;  ///< Present when the record has the ΔV/period fields.
  std::string genitive;           ///< Bayer/Flamsteed designation, e.g. "alp CMa"; empty if none.
  std::string name;               ///< Proper name, e.g. "Sirius"; empty if none.
  Eigen::Vector3d r_I = Eigen::Vector3d::UnitX();  ///< Unit direction in ICRF at J2000.0.
};

/// Parses one data record of stars.dat (not a comment line). `line` excludes the line terminator;
/// a trailing '\r' is tolerated. The fixed-width layout (0-based columns) is
///   [0,9) RA hhmmss.ss  [10,19) Dec ±ddmmss.s  [20,29) μα* ±dddddd.d mas/yr
///   [29,38) μδ ±dddddd.d mas/yr  [38,45) ϖ ddddd.d mas  [46,51) V  [51,56) B−V  (dd.dd or -d.dd)
///   [56,58) spectral type  [59] multiplicity 0/1, optionally followed by
///   [60,72) " d.dd" ΔV and a right-aligned period ("   2.07"), or 12 blanks when names follow,
///   then optionally ", " + 7-character genitive (may be blank) and optionally ", " + long name.
/// Seconds of 60.0 (a rounding artefact present in the file) are accepted and carried over.
/// Throws InputError(source, line_number, message naming the column) for any deviation.
CatalogStar parse_catalog_record(std::string_view line, std::uint32_t id, const std::string& source,
                                 std::size_t line_number);

/// A cone on the sky: every star with v_mag ≤ max_magnitude whose direction r_I satisfies
/// r_I · center_I ≥ cos(half_angle_rad).
struct ConeQuery {
  Eigen::Vector3d center_I = Eigen::Vector3d::UnitZ();  ///< Cone axis in ICRF; any non-zero length.
  double half_angle_rad = 0.0;  ///< In [0, π]. π selects the whole sky.
  double max_magnitude = 6.0;   ///< Inclusive faint limit (finite).
  std::optional<std::size_t> max_count;  ///< Keep only the brightest max_count stars; none = all.
};

/// The whole catalog in memory, with a spatial index for cone queries.
///
/// Index: a cube map (6 faces × 32 × 32 cells, equal-angle mapping), grouped into 4 × 4 blocks;
/// every cell and block carries a bounding cap (centre, radius = largest angle to any of its stars
/// plus a 1e-6 rad margin), so a cone visits a cell only if it can contain one of its stars, and
/// the result is exactly that of the linear scan. Stars inside a cell are sorted by magnitude, so
/// the faint end of each cell is never read; each entry carries the star's brightness rank, so the
/// result is ordered by sorting integers.
class Catalog {
 public:
  /// Resolution of the default location: $HAMILTON_CATALOG if set and non-empty, else the path
  /// compiled in (HAMILTON_DEFAULT_CATALOG = <source tree>/data/catalog/stars.dat).
  static std::filesystem::path default_path();

  /// Loads default_path(). Throws InputError if the file is absent (the message says where it
  /// looked and that scripts/setup.sh fetches it) or malformed (FILE:LINE).
  static Catalog load();
  /// Loads the file at `path` (same errors).
  static Catalog load(const std::filesystem::path& path);
  /// Parses catalog text already in memory; `source` names it in error messages.
  static Catalog parse(std::string_view text, const std::string& source);
  /// Reads `in` to the end and parses it.
  static Catalog parse(std::istream& in, const std::string& source);

  /// Builds a catalog (and its index) from stars given directly, e.g. synthetic ones. Each r_I
  /// must be finite and of unit length within 1e-9, each v_mag finite; otherwise throws
  /// std::invalid_argument. Ids are kept as given.
  explicit Catalog(std::vector<CatalogStar> stars);

  /// Stars in record order: stars()[k].id == k + 1 for a loaded file.
  const std::vector<CatalogStar>& stars() const noexcept { return stars_; }
  std::size_t size() const noexcept { return stars_.size(); }

  /// Indexed cone query. Returns indices into stars(), brightest first; equal magnitudes in
  /// increasing index order. Throws std::invalid_argument for a zero or non-finite centre, a
  /// half angle outside [0, π] or non-finite magnitude limit.
  std::vector<std::size_t> query_cone(const ConeQuery& query) const;
  /// Same, reusing `out` (cleared first) to avoid allocation in a loop.
  void query_cone(const ConeQuery& query, std::vector<std::size_t>& out) const;

  /// The reference: tests every star, then sorts. Same contract and result as query_cone.
  std::vector<std::size_t> query_cone_linear(const ConeQuery& query) const;
  void query_cone_linear(const ConeQuery& query, std::vector<std::size_t>& out) const;

 private:
  struct Entry {  // one star in index order
    double x, y, z, v_mag;
    std::uint32_t rank;  // position of the star in (v_mag, index) order
  };
  struct Cap {  // bounding cap of a cell or block: centre, radius r [rad] and its cos/sin
    double x, y, z, r, cos_r, sin_r;
  };
  void build_index();

  std::vector<CatalogStar> stars_;
  std::vector<std::uint32_t> rank_to_star_;  // stars() indices sorted by (v_mag, index)
  std::vector<Entry> entries_;            // grouped by cell, each cell sorted by rank
  std::vector<std::uint32_t> cell_begin_;  // cells + 1 offsets into entries_
  std::vector<Cap> cell_caps_;
  std::vector<Cap> block_caps_;
  std::vector<double> block_min_mag_;
};

// ---- astrometry (ERFA) -------------------------------------------------------------------------
//
// The chain from the catalog to what an instrument sees, all in ICRF axes:
//   1. space motion from J2000.0 to the epoch (proper motion, parallax-scaled; radial velocity is
//      unknown in this catalog and taken as 0), barycentric direction — eraPmsafe;
//   2. parallax for an observer at barycentric position x_obs: direction ∝ r − ϖ·x_obs/1 au
//      (ϖ in rad), i.e. the star seen from the observer instead of the barycentre;
//   3. stellar aberration for the observer's barycentric velocity (Earth's orbital velocity,
//      ≈ 30 km/s, plus the spacecraft's orbital velocity, ≈ 7.5 km/s) — eraAb, special-relativistic.
// Not modelled: gravitational light deflection by the Sun (≈ 4 mas at 90° from the Sun, 1.75″ at
// the limb) and by planets. The epoch is given as a Julian date in TT; TT − TDB (< 2 ms) is
// irrelevant for proper motion.

/// Julian date (TT) of the catalog epoch J2000.0.
inline constexpr double kJ2000JulianDate = 2451545.0;

/// Barycentric unit direction (ICRF) of `star` at the epoch `jd_tt`, applying proper motion and the
/// parallax-dependent space-motion terms with zero radial velocity (eraPmsafe, which also guards
/// against the excessive space velocity a tiny or zero parallax would imply). At jd_tt = J2000.0
/// it returns star.r_I. Throws std::invalid_argument for a non-finite jd_tt, std::domain_error if
/// ERFA reports a failure.
Eigen::Vector3d catalog_direction_at_epoch(const CatalogStar& star, double jd_tt);

/// Moves a barycentric direction `r_I` of a star with parallax `parallax_rad` to the observer at
/// barycentric position `observer_position_I_m` [m]: unit vector along r_I − ϖ·x_obs/au. Zero
/// parallax gives r_I. Throws std::invalid_argument on non-unit r_I or non-finite inputs.
Eigen::Vector3d apply_parallax(const Eigen::Vector3d& r_I, double parallax_rad,
                               const Eigen::Vector3d& observer_position_I_m);

/// Stellar aberration: the apparent direction, for an observer moving with barycentric velocity
/// `observer_velocity_I_mps` [m/s], of light arriving from the (natural) direction `r_I`. The
/// apparent direction tilts towards the velocity by ≈ |v|/c · sin θ (θ the angle between r_I and
/// v; 5.16″ for 7.5 km/s at 90°). Uses eraAb with the Sun–observer distance 1 au (that only enters
/// a 2e-8 relative term). Throws std::invalid_argument if |v| ≥ c, r_I is not a unit vector, or an
/// input is non-finite.
Eigen::Vector3d apply_aberration(const Eigen::Vector3d& r_I, const Eigen::Vector3d& observer_velocity_I_mps);

/// The whole chain: catalog_direction_at_epoch, then apply_parallax (observer position, default
/// the barycentre, i.e. none), then apply_aberration (observer velocity). Returns the unit
/// direction in ICRF an instrument at the observer would measure (before its own attitude).
Eigen::Vector3d apparent_direction(const CatalogStar& star, double jd_tt,
                                   const Eigen::Vector3d& observer_velocity_I_mps,
                                   const Eigen::Vector3d& observer_position_I_m = Eigen::Vector3d::Zero());

}  // namespace hamilton::sky
