// Star trackers that output their own attitude (TrackerSimulation::output): the solution is the
// QUEST solution of the very star vectors the stars output holds (recomputed here from the pairs
// and the covariance formula, not through the simulator), its errors against the truth agree with
// the σ it carries (Monte Carlo over exposures), too few stars give no solution, the stars are the
// same in every mode, and the scenario key is strict.
#include <hamilton/core/input_error.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/wahba.hpp>
#include <hamilton/sim/simulate.hpp>

#include "testing/synthetic_catalog.hpp"
#include "testing/temp_dir.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <numbers>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace hamilton::sim {
namespace {

const sky::Catalog& synthetic_catalog() {
  static const sky::Catalog catalog = testing::make_synthetic_catalog(20261221);
  return catalog;
}

// The default scenario's geometry, shortened, every tracker in `mode`.
Scenario with_output(TrackerOutput mode, double duration, double false_fraction = 0.0) {
  Scenario s = builtin_scenario("default");
  s.duration = duration;
  for (TrackerSimulation& t : s.trackers) {
    t.output = mode;
    t.false_star_fraction = false_fraction;
  }
  return s;
}

bool same_exposures(const std::vector<StarExposure>& a, const std::vector<StarExposure>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a[i].t != b[i].t || a[i].tracker != b[i].tracker || a[i].stars.size() != b[i].stars.size()) return false;
    for (std::size_t j = 0; j < a[i].stars.size(); ++j) {
      const StarObservation& x = a[i].stars[j];
      const StarObservation& y = b[i].stars[j];
      if (x.b_S != y.b_S || x.r_I != y.r_I || x.sigma != y.sigma || x.star_id != y.star_id) return false;
    }
  }
  return true;
}

// "both": every attitude is QUEST of the written true stars of the same exposure, with the
// covariance (Σ σ⁻² (I − b̂b̂ᵀ))⁻¹ at b̂ = transform(q, r), evaluated here from its definition;
// every exposure with at least two true stars has one. With 10% false stars, which must be left out.
TEST(AttitudeOutput, BothModeAttitudeIsQuestOfTheWrittenTrueStars) {
  const Scenario s = with_output(TrackerOutput::both, 60.0, 0.1);
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 5);
  ASSERT_FALSE(d.exposures.empty());
  ASSERT_FALSE(d.false_stars.empty());
  std::map<std::size_t, std::vector<std::size_t>> false_of;
  for (const FalseStar& f : d.false_stars) false_of[f.exposure].push_back(f.star);

  std::map<std::pair<double, std::size_t>, const TrackerAttitude*> by_key;
  for (const TrackerAttitude& a : d.attitudes) by_key[{a.t, a.tracker}] = &a;
  ASSERT_EQ(by_key.size(), d.attitudes.size());

  std::size_t checked = 0;
  for (std::size_t e = 0; e < d.exposures.size(); ++e) {
    const StarExposure& x = d.exposures[e];
    std::vector<VectorPair> pairs;
    for (std::size_t j = 0; j < x.stars.size(); ++j) {
      const std::vector<std::size_t>& bad = false_of[e];
      if (std::find(bad.begin(), bad.end(), j) != bad.end()) continue;
      pairs.push_back({x.stars[j].b_S, x.stars[j].r_I, x.stars[j].sigma});
    }
    const auto it = by_key.find({x.t, x.tracker});
    if (pairs.size() < 2) {
      EXPECT_EQ(it, by_key.end()) << "t = " << x.t;
      continue;
    }
    ASSERT_NE(it, by_key.end()) << "t = " << x.t;
    const TrackerAttitude& a = *it->second;
    const WahbaSolution ref = quest(pairs);
    EXPECT_LT(error_angle(a.q_I_S, ref.q_I_B), 1e-12);
    Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
    for (const VectorPair& p : pairs) {
      const Eigen::Vector3d b = transform(a.q_I_S, p.r_I.normalized().eval());
      info += (Eigen::Matrix3d::Identity() - b * b.transpose()) / (p.sigma * p.sigma);
    }
    const Eigen::Matrix3d P = info.inverse();
    // The dataset keeps σ² per axis (the file's form); the function gives the whole matrix.
    const Eigen::Matrix3d P_diag = P.diagonal().asDiagonal();
    EXPECT_LT((a.cov_S - P_diag).norm(), 1e-6 * P.norm()) << "t = " << x.t;
    const std::optional<TrackerAttitude> full = tracker_attitude_from_stars(x, s.trackers[x.tracker].sigma, false_of[e]);
    ASSERT_TRUE(full.has_value());
    EXPECT_LT((full->cov_S - P).norm(), 1e-6 * P.norm()) << "t = " << x.t;
    EXPECT_EQ(full->cov_S, full->cov_S.transpose());
    ++checked;
  }
  EXPECT_EQ(checked, d.attitudes.size());
  EXPECT_GT(checked, 100u);
}

// The mode changes what is output, never the noise: the stars (and false stars, gyro, truth) of
// "stars" and "both" are identical, "attitude" writes no stars and the same attitudes as "both".
TEST(AttitudeOutput, ModesShareTheDraws) {
  const SimulatedDataset stars = simulate(with_output(TrackerOutput::stars, 40.0, 0.1), synthetic_catalog(), 9);
  const SimulatedDataset both = simulate(with_output(TrackerOutput::both, 40.0, 0.1), synthetic_catalog(), 9);
  const SimulatedDataset att = simulate(with_output(TrackerOutput::attitude, 40.0, 0.1), synthetic_catalog(), 9);
  EXPECT_TRUE(stars.attitudes.empty());
  EXPECT_TRUE(same_exposures(stars.exposures, both.exposures));
  ASSERT_EQ(stars.false_stars.size(), both.false_stars.size());
  for (std::size_t i = 0; i < stars.false_stars.size(); ++i) {
    EXPECT_EQ(stars.false_stars[i].exposure, both.false_stars[i].exposure);
    EXPECT_EQ(stars.false_stars[i].star, both.false_stars[i].star);
  }
  ASSERT_EQ(stars.gyro.size(), att.gyro.size());
  for (std::size_t k = 0; k < stars.gyro.size(); ++k) EXPECT_EQ(stars.gyro[k].omega_G, att.gyro[k].omega_G);
  EXPECT_TRUE(att.exposures.empty());
  EXPECT_TRUE(att.false_stars.empty());
  ASSERT_EQ(att.attitudes.size(), both.attitudes.size());
  for (std::size_t i = 0; i < att.attitudes.size(); ++i) {
    EXPECT_EQ(att.attitudes[i].t, both.attitudes[i].t);
    EXPECT_EQ(att.attitudes[i].q_I_S.xyzw(), both.attitudes[i].q_I_S.xyzw());
    EXPECT_EQ(att.attitudes[i].cov_S, both.attitudes[i].cov_S);
  }
  // Stars-only trackers declare no attitude σ; attitude trackers declare a positive one.
  for (const StarTracker& t : stars.info.trackers) EXPECT_TRUE((t.attitude_sigma.array() == 0.0).all());
  for (const StarTracker& t : att.info.trackers) EXPECT_TRUE((t.attitude_sigma.array() > 0.0).all());
}

// Monte Carlo over exposures (each has independent noise): the error v_S = Log(q_true_I_S* ⊗ q_I_S)
// per axis, normalized by the σ the row carries, has RMS 1 (N ≈ 600: 1σ of an RMS is 1/√(2N) ≈
// 3%, the limit 12%), the mean NEES is 3, and the roll about the boresight is several times less
// certain than the cross axes. The declared default σ is the per-axis median of the rows'.
TEST(AttitudeOutput, ErrorsAgreeWithTheWrittenSigma) {
  const Scenario s = with_output(TrackerOutput::attitude, 300.0);
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 11);
  const TruthTrajectory truth(s);
  ASSERT_GT(d.attitudes.size(), 500u);
  Eigen::Vector3d sum_sq = Eigen::Vector3d::Zero();
  double nees = 0.0;
  std::vector<double> ratio;
  for (const TrackerAttitude& a : d.attitudes) {
    // No latency in this scenario: the tag is the true time.
    const Quaternion q_true = truth.at(a.t).q_I_B * s.trackers[a.tracker].q_B_S;
    const Eigen::Vector3d v = boxminus(a.q_I_S, q_true);
    for (int k = 0; k < 3; ++k) sum_sq[k] += v[k] * v[k] / a.cov_S(k, k);
    nees += v.dot(a.cov_S.ldlt().solve(v));  // E = tr(diag(P)⁻¹ P) = 3 with the diagonal too
    ratio.push_back(std::sqrt(a.cov_S(2, 2) / std::max(a.cov_S(0, 0), a.cov_S(1, 1))));
  }
  const auto n = static_cast<double>(d.attitudes.size());
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(std::sqrt(sum_sq[k] / n), 1.0, 0.12) << "axis " << k;
  // NEES mean: χ²(3) has variance 6, so its mean's σ is √(6/N) ≈ 0.1; limit 4σ.
  EXPECT_NEAR(nees / n, 3.0, 4.0 * std::sqrt(6.0 / n));
  std::sort(ratio.begin(), ratio.end());
  EXPECT_GT(ratio[ratio.size() / 2], 5.0);  // median roll σ / worst cross σ (8 here)
  EXPECT_GT(ratio.front(), 3.0);

  for (std::size_t i = 0; i < s.trackers.size(); ++i) {
    const Eigen::Vector3d declared = d.info.trackers[i].attitude_sigma;
    for (int k = 0; k < 3; ++k) {
      std::size_t below = 0, total = 0;
      for (const TrackerAttitude& a : d.attitudes) {
        if (a.tracker != i) continue;
        ++total;
        below += std::sqrt(a.cov_S(k, k)) < declared[k];
      }
      ASSERT_GT(total, 0u);
      EXPECT_LE(below, total / 2) << "tracker " << i << " axis " << k;
      EXPECT_GE(below + 1, total / 2) << "tracker " << i << " axis " << k;
    }
    EXPECT_GT(declared.z(), 3.0 * declared.x());
  }
}

// Fewer than two true stars, or a degenerate pair, give no attitude (and the exposure is counted
// as seen: the outage list is about stars, not about the solver).
TEST(AttitudeOutput, TooFewStarsGiveNoAttitude) {
  Scenario s = with_output(TrackerOutput::both, 30.0);
  for (TrackerSimulation& t : s.trackers) t.max_stars = 1;
  const SimulatedDataset one = simulate(s, synthetic_catalog(), 3);
  EXPECT_FALSE(one.exposures.empty());
  EXPECT_TRUE(one.attitudes.empty());
  for (const ExposureRecord& r : one.schedule) EXPECT_FALSE(r.attitude);
  for (const StarTracker& t : one.info.trackers) EXPECT_TRUE((t.attitude_sigma.array() == 0.0).all());

  // Two stars of which one is often false: an attitude exactly when both are true.
  for (TrackerSimulation& t : s.trackers) {
    t.max_stars = 2;
    t.false_star_fraction = 0.4;
  }
  const SimulatedDataset two = simulate(s, synthetic_catalog(), 3);
  std::map<std::size_t, std::size_t> false_count;
  for (const FalseStar& f : two.false_stars) ++false_count[f.exposure];
  std::size_t expected = 0;
  for (std::size_t e = 0; e < two.exposures.size(); ++e) {
    expected += two.exposures[e].stars.size() == 2 && false_count[e] == 0;
  }
  EXPECT_GT(expected, 0u);
  EXPECT_LT(expected, two.exposures.size());
  EXPECT_EQ(two.attitudes.size(), expected);

  // Direct: one star, two coincident stars, and a good pair.
  StarExposure x;
  x.t = 1.5;
  x.tracker = 1;
  StarObservation a;
  a.b_S = a.r_I = Eigen::Vector3d::UnitZ();
  a.sigma = 1e-5;
  x.stars = {a};
  EXPECT_FALSE(tracker_attitude_from_stars(x, 1e-5).has_value());
  x.stars = {a, a};
  EXPECT_FALSE(tracker_attitude_from_stars(x, 1e-5).has_value());
  StarObservation b = a;
  b.b_S = b.r_I = Eigen::Vector3d(0.1, 0.0, 1.0).normalized();
  b.sigma = 0.0;  // not given: the default σ
  x.stars = {a, b};
  const std::optional<TrackerAttitude> sol = tracker_attitude_from_stars(x, 2e-5);
  ASSERT_TRUE(sol.has_value());
  EXPECT_EQ(sol->t, 1.5);
  EXPECT_EQ(sol->tracker, 1u);
  EXPECT_LT(error_angle(sol->q_I_S, Quaternion::identity()), 1e-12);
  EXPECT_FALSE(tracker_attitude_from_stars(x, 2e-5, {0}).has_value());  // one left
  // Two stars 20″ apart: QUEST solves it, but the σ about their common direction is ≈ √2 σ/20″ ≈
  // 0.4 rad, beyond first order and the format's 0.1 rad: no solution.
  StarObservation c = a;
  c.b_S = c.r_I = Eigen::Vector3d(20.0 * std::numbers::pi / 648000.0, 0.0, 1.0).normalized();
  x.stars = {a, c};
  const std::vector<VectorPair> close = {{a.b_S, a.r_I, 6e-5 / 2.0}, {c.b_S, c.r_I, 6e-5 / 2.0}};
  const WahbaSolution q_close = quest(close);
  EXPECT_GT(q_close.P_dtheta.diagonal().maxCoeff(), 0.1 * 0.1);
  EXPECT_FALSE(tracker_attitude_from_stars(x, 3e-5).has_value());
  // Two stars: the cross axis normal to their plane (y here) is fixed by both, the roll about
  // the boresight by their 0.1 rad separation only: σ_z ≫ σ_y.
  EXPECT_GT(sol->cov_S(2, 2), 50.0 * sol->cov_S(1, 1));
}

// The files: attitude mode writes tracker_attitudes.csv and no stars.csv, and the dataset reads
// back with the in-memory solutions (q to the last bit, σ = √diag cov_S); "both" writes both
// files; a later stars-only run in the same directory leaves no stale tracker_attitudes.csv.
TEST(AttitudeOutput, WritesTrackerAttitudesAndReadsThemBack) {
  namespace fs = std::filesystem;
  hamilton::testing::TempDir dir("attitude_output");
  Scenario s = builtin_scenario("attitude-output");
  s.duration = 20.0;
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 4);
  ASSERT_FALSE(d.attitudes.empty());
  write_simulation(dir.path, s, d);
  EXPECT_FALSE(fs::exists(dir.path / "stars.csv"));
  ASSERT_TRUE(fs::exists(dir.path / "tracker_attitudes.csv"));
  const io::Dataset back = io::load_dataset(dir.path);
  EXPECT_TRUE(back.exposures.empty());
  ASSERT_EQ(back.attitudes.size(), d.attitudes.size());
  for (std::size_t i = 0; i < d.attitudes.size(); ++i) {
    const TrackerAttitude& a = d.attitudes[i];
    const TrackerAttitude& b = back.attitudes[i];
    EXPECT_EQ(b.t, a.t);
    EXPECT_EQ(b.tracker, a.tracker);
    EXPECT_LT(error_angle(b.q_I_S, a.q_I_S), 1e-15);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(std::sqrt(b.cov_S(k, k)), std::sqrt(a.cov_S(k, k)), 1e-15 * std::sqrt(a.cov_S(k, k)));
  }
  for (std::size_t i = 0; i < 2; ++i) EXPECT_EQ(back.info.trackers[i].attitude_sigma, d.info.trackers[i].attitude_sigma);

  s.trackers[0].output = TrackerOutput::both;
  s.trackers[1].output = TrackerOutput::stars;
  const SimulatedDataset mixed = simulate(s, synthetic_catalog(), 4);
  write_simulation(dir.path, s, mixed);
  const io::Dataset both = io::load_dataset(dir.path);
  EXPECT_EQ(both.exposures.size(), mixed.exposures.size());
  EXPECT_EQ(both.attitudes.size(), mixed.attitudes.size());
  for (const TrackerAttitude& a : both.attitudes) EXPECT_EQ(a.tracker, 0u);  // st2 gives stars only
  EXPECT_TRUE((both.info.trackers[1].attitude_sigma.array() == 0.0).all());

  s.trackers[0].output = TrackerOutput::stars;
  write_simulation(dir.path, s, simulate(s, synthetic_catalog(), 4));
  EXPECT_TRUE(fs::exists(dir.path / "stars.csv"));
  EXPECT_FALSE(fs::exists(dir.path / "tracker_attitudes.csv"));
  EXPECT_TRUE(io::load_dataset(dir.path).attitudes.empty());
}

TEST(AttitudeOutput, ScenarioKeyIsStrictAndRoundTrips) {
  const std::string base = "{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\",\n\"output\": ";
  EXPECT_EQ(parse_scenario(base + "\"attitude\"}]\n}").trackers[0].output, TrackerOutput::attitude);
  EXPECT_EQ(parse_scenario(base + "\"both\"}]\n}").trackers[0].output, TrackerOutput::both);
  EXPECT_EQ(parse_scenario(base + "\"stars\"}]\n}").trackers[0].output, TrackerOutput::stars);
  for (const char* bad : {"\"pictures\"", "1", "\"Attitude\""}) {
    SCOPED_TRACE(bad);
    try {
      parse_scenario(base + bad + "}]\n}", "bad.json");
      ADD_FAILURE() << "no error";
    } catch (const InputError& e) {
      EXPECT_EQ(e.file(), "bad.json");
      EXPECT_EQ(e.line(), 4u) << e.what();
      EXPECT_NE(std::string(e.what()).find("output"), std::string::npos) << e.what();
    }
  }
  // The default mode is not printed (stars-only scenarios print as before); others round-trip.
  EXPECT_EQ(format_scenario(builtin_scenario("default")).find("\"output\""), std::string::npos);
  const Scenario b = builtin_scenario("attitude-output");
  ASSERT_EQ(b.trackers.size(), 2u);
  const Scenario r = parse_scenario(format_scenario(b));
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(b.trackers[i].output, TrackerOutput::attitude);
    EXPECT_EQ(r.trackers[i].output, TrackerOutput::attitude);
  }
}

}  // namespace
}  // namespace hamilton::sim
