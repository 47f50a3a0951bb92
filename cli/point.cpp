// `hamilton point`: the gimbal angles that put a two-axis gimbal's boresight on a target given in
// ECI (GCRS) or ECR (ITRS), for a vehicle attitude q_ECI_B and an instant.
#include "commands.hpp"

#include <hamilton/core/frames.hpp>
#include <hamilton/core/pointing.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/sky/earth_frames.hpp>

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace hamilton::cli {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kArcsec = std::numbers::pi / 648000.0;
// How far from unit norm an attitude or mounting quaternion may be: enough for values printed
// with 7 or more significant digits, tight enough to catch a wrong component order or a typo.
constexpr double kUnitTolerance = 1e-6;

struct PointOptions {
  std::vector<double> attitude;  // q_ECI_B, [qx, qy, qz, qw]
  std::vector<double> target;
  std::vector<double> observer;
  std::string frame = "eci";
  std::string time;
  double dut1 = 0.0;
  std::vector<double> polar_motion_arcsec;
  std::vector<double> mount;  // q_B_ABF, [qx, qy, qz, qw]
  bool deck_mount = false;
  std::vector<double> az_axis{1.0, 0.0, 0.0};
  std::vector<double> el_axis{0.0, 1.0, 0.0};
  std::vector<double> boresight{0.0, 0.0, 1.0};
  std::vector<double> az_limits_deg;
  std::vector<double> el_limits_deg;
  bool json = false;
};

// A usage problem found after parsing (CLI11 cannot express it): reported like CLI11's own, exit 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

void require_finite(const std::vector<double>& v, const char* option) {
  for (const double x : v) {
    if (!std::isfinite(x)) throw std::invalid_argument(fmt::format("{}: every component must be finite", option));
  }
}

Eigen::Vector3d vector3(const std::vector<double>& v, const char* option) {
  require_finite(v, option);
  return {v[0], v[1], v[2]};
}

// The quaternion as given, after checking that it is unit within kUnitTolerance (the caller
// normalizes it once, where it is stored).
Quaternion checked_quaternion(const std::vector<double>& v, const char* option, const char* meaning) {
  require_finite(v, option);
  const Quaternion q = Quaternion::from_xyzw(v[0], v[1], v[2], v[3]);
  if (!q.is_unit(kUnitTolerance)) {
    throw std::invalid_argument(fmt::format("{}: {} must be a unit quaternion qx,qy,qz,qw (scalar last); its norm is "
                                            "{:.9g}, more than {:g} from 1",
                                            option, meaning, q.norm(), kUnitTolerance));
  }
  return q;
}

// Fixed decimals without "-0.000…".
std::string num(double x, int decimals) {
  const double half_unit = 0.5 * std::pow(10.0, -decimals);
  return fmt::format("{:.{}f}", std::abs(x) < half_unit ? 0.0 : x, decimals);
}

std::string vec_json(const Eigen::Vector3d& v) {
  return fmt::format("[{}, {}, {}]", num(v.x(), 12), num(v.y(), 12), num(v.z(), 12));
}

const char* status_name(GimbalStatus s) {
  switch (s) {
    case GimbalStatus::ok:
      return "ok";
    case GimbalStatus::singular:
      return "singular";
    case GimbalStatus::unreachable:
      return "unreachable";
  }
  return "unknown";
}

int run_point(const PointOptions& o) {
  const bool ecr = o.frame == "ecr";
  if (ecr && o.time.empty()) throw UsageError("--frame ecr needs --time (the instant of the Earth's rotation)");
  if (!ecr && (o.dut1 != 0.0 || !o.polar_motion_arcsec.empty())) {
    throw UsageError("--dut1 and --polar-motion-arcsec apply only with --frame ecr");
  }

  // The attitude and the two directions printed carry their frames as types (core/frames.hpp), so
  // that a swapped rotate/transform or a body vector taken for an ECI one does not compile.
  const auto q_ECI_B = Rotation<frames::ECI, frames::Body>::from_quaternion(
      checked_quaternion(o.attitude, "--attitude", "the attitude q_ECI_B"));
  const Quaternion q_B_ABF = o.deck_mount     ? TwoAxisGimbal::deck_q_B_ABF()
                             : o.mount.empty() ? Quaternion::identity()
                                               : checked_quaternion(o.mount, "--mount", "the mounting q_B_ABF").normalized();
  GimbalLimits limits;
  if (!o.az_limits_deg.empty()) {
    require_finite(o.az_limits_deg, "--az-limits-deg");
    limits.az_min = o.az_limits_deg[0] * kDeg;
    limits.az_max = o.az_limits_deg[1] * kDeg;
  }
  if (!o.el_limits_deg.empty()) {
    require_finite(o.el_limits_deg, "--el-limits-deg");
    limits.el_min = o.el_limits_deg[0] * kDeg;
    limits.el_max = o.el_limits_deg[1] * kDeg;
  }
  // A degenerate geometry throws PointingError with its reason, which main() reports (exit 1).
  const TwoAxisGimbal gimbal(q_B_ABF, vector3(o.az_axis, "--az-axis"), vector3(o.el_axis, "--el-axis"),
                             vector3(o.boresight, "--boresight"), limits);

  // Line of sight in the frame of --target (a direction, or target − observer for positions).
  Eigen::Vector3d los = vector3(o.target, "--target");
  if (!o.observer.empty()) los -= vector3(o.observer, "--observer");
  if (!los.allFinite() || los.isZero(0.0)) {
    throw std::invalid_argument(o.observer.empty() ? "--target: the direction must be non-zero"
                                                   : "--target and --observer are the same point");
  }

  std::optional<sky::Instant> t;
  if (!o.time.empty()) t = sky::Instant::from_utc_iso(o.time);
  sky::EarthOrientation eop;
  eop.dut1 = o.dut1;
  if (!o.polar_motion_arcsec.empty()) {
    require_finite(o.polar_motion_arcsec, "--polar-motion-arcsec");
    eop.xp = o.polar_motion_arcsec[0] * kArcsec;
    eop.yp = o.polar_motion_arcsec[1] * kArcsec;
  }
  const Eigen::Vector3d los_ECI = ecr ? sky::ecr_to_eci(*t, los, eop) : los;
  const GimbalSolution sol = solve_gimbal_angles(gimbal, q_ECI_B.quaternion(), los_ECI);
  const Vector<frames::ECI> u_ECI(los_ECI.normalized());
  const Vector<frames::Body> u_B = transform(q_ECI_B, u_ECI);

  if (sol.status == GimbalStatus::unreachable) {
    const double a = gimbal.angle_az_el(), b = gimbal.angle_boresight_el();
    throw std::runtime_error(fmt::format(
        "the target is out of this gimbal's reach: it is {:.6f} deg from the azimuth axis, the boresight can reach "
        "{:.6f} to {:.6f} deg",
        sol.target_from_az_axis / kDeg, std::abs(a - b) / kDeg, std::min(a + b, 2.0 * std::numbers::pi - a - b) / kDeg));
  }
  if (!sol.angles[0].within_limits && !sol.angles[1].within_limits) {
    throw std::runtime_error(fmt::format(
        "neither solution is within the gimbal limits (az_deg = {}, el_deg = {}; az_deg = {}, el_deg = {})",
        num(sol.angles[0].az / kDeg, 6), num(sol.angles[0].el / kDeg, 6), num(sol.angles[1].az / kDeg, 6),
        num(sol.angles[1].el / kDeg, 6)));
  }

  if (o.json) {
    std::string out = fmt::format("{{\"status\": \"{}\", \"frame\": \"{}\", ", status_name(sol.status), o.frame);
    out += t ? fmt::format("\"time\": \"{}\", ", t->to_utc_iso(3)) : std::string("\"time\": null, ");
    out += fmt::format("\"target_eci\": {}, \"target_body\": {}, \"target_from_az_axis_deg\": {}, \"solutions\": [",
                       vec_json(u_ECI.v()), vec_json(u_B.v()), num(sol.target_from_az_axis / kDeg, 9));
    for (std::size_t i = 0; i < sol.angles.size(); ++i) {
      const GimbalAngles& s = sol.angles[i];
      out += fmt::format("{}{{\"az_deg\": {}, \"el_deg\": {}, \"within_limits\": {}}}", i == 0 ? "" : ", ",
                         num(s.az / kDeg, 9), num(s.el / kDeg, 9), s.within_limits ? "true" : "false");
    }
    out += "]}\n";
    fmt::print("{}", out);
    return 0;
  }
  fmt::print("status: {}\n", status_name(sol.status));
  if (t) fmt::print("time: {}\n", t->to_utc_iso(3));
  fmt::print("line of sight, ECI:  [{}, {}, {}]\n", num(u_ECI.v().x(), 9), num(u_ECI.v().y(), 9), num(u_ECI.v().z(), 9));
  fmt::print("line of sight, body: [{}, {}, {}]\n", num(u_B.v().x(), 9), num(u_B.v().y(), 9), num(u_B.v().z(), 9));
  if (sol.status == GimbalStatus::singular) {
    fmt::print("note: the target lies along the azimuth axis, so any azimuth points at it (0 is reported)\n");
  }
  for (std::size_t i = 0; i < sol.angles.size(); ++i) {
    const GimbalAngles& s = sol.angles[i];
    fmt::print("solution {}: az_deg = {}, el_deg = {}{}\n", i + 1, num(s.az / kDeg, 6), num(s.el / kDeg, 6),
               s.within_limits ? "" : "  (outside the limits)");
  }
  return 0;
}

}  // namespace

void add_point(CLI::App& app, Registry& registry) {
  CLI::App* sub = app.add_subcommand("point", "Gimbal angles that point a two-axis gimbal at a target in ECI or ECR");
  auto o = std::make_shared<PointOptions>();

  sub->add_option("--attitude", o->attitude, "Vehicle attitude q_ECI_B (maps body components to ECI) as qx,qy,qz,qw, scalar last, unit within 1e-6")
      ->required()
      ->delimiter(',')
      ->expected(4);
  sub->add_option("--target", o->target,
                  "Target x,y,z in --frame: a direction (any length), or a position [m] when --observer is given")
      ->required()
      ->delimiter(',')
      ->expected(3);
  sub->add_option("--observer", o->observer, "Vehicle position x,y,z [m] in --frame; the line of sight is target - observer")
      ->delimiter(',')
      ->expected(3);
  sub->add_option("--frame", o->frame, "Frame of --target and --observer: eci (GCRS) or ecr (ITRS, Earth-fixed)")
      ->check(CLI::IsMember({"eci", "ecr"}))
      ->capture_default_str();
  sub->add_option("--time", o->time, "UTC instant YYYY-MM-DDThh:mm:ss[.fff]Z (required with --frame ecr)");
  sub->add_option("--dut1", o->dut1, "UT1 - UTC [s] from IERS Bulletin A (default 0: Earth angle error up to 13.5 arcsec)");
  sub->add_option("--polar-motion-arcsec", o->polar_motion_arcsec, "Polar motion xp,yp [arcsec] (default 0,0)")
      ->delimiter(',')
      ->expected(2);
  auto* mount = sub->add_option("--mount", o->mount,
                                "Gimbal base mounting q_B_ABF as qx,qy,qz,qw (default identity: base frame = body frame)")
                    ->delimiter(',')
                    ->expected(4);
  sub->add_flag("--deck-mount", o->deck_mount, "Use the deck's mounting Q_VABF = Q_P90 * Q_Y180 instead of --mount")
      ->excludes(mount);
  sub->add_option("--az-axis", o->az_axis, "Azimuth axis in the base frame (default 1,0,0)")->delimiter(',')->expected(3);
  sub->add_option("--el-axis", o->el_axis, "Elevation axis in the azimuth frame (default 0,1,0)")
      ->delimiter(',')
      ->expected(3);
  sub->add_option("--boresight", o->boresight, "Boresight in the antenna frame (default 0,0,1)")
      ->delimiter(',')
      ->expected(3);
  sub->add_option("--az-limits-deg", o->az_limits_deg, "Azimuth limits min,max [deg] (default none)")
      ->delimiter(',')
      ->expected(2);
  sub->add_option("--el-limits-deg", o->el_limits_deg, "Elevation limits min,max [deg] (default none)")
      ->delimiter(',')
      ->expected(2);
  sub->add_flag("--json", o->json, "Print the result as one JSON object");
  sub->footer(
      "Gimbal: az rotates about --az-axis, then el about --el-axis; at az = el = 0 the boresight is --boresight in\n"
      "the base frame. Angles are printed in degrees, both solutions (the first has the smaller |el|).\n"
      "ECR targets are rotated to ECI with IAU 2006/2000A (ERFA) at --time; UT1 = UTC + --dut1.\n\n"
      "Examples:\n"
      "  hamilton point --attitude 0,0,0,1 --target 0.34202,-0.46985,0.81380\n"
      "      (az_deg = 30, el_deg = 20 for the default gimbal)\n"
      "  hamilton point --attitude 0,0,0,1 --frame ecr --time 2026-03-20T00:00:00Z --target 0,0,1 --json\n\n"
      "Exit codes: 0 success, 1 bad value or unreachable target, 2 bad usage.");

  registry[sub] = [o]() {
    try {
      return run_point(*o);
    } catch (const UsageError& e) {
      fmt::print(stderr, "hamilton point: error: {}\nRun with --help for more information.\n", e.what());
      return 2;
    }
  };
}

}  // namespace hamilton::cli
