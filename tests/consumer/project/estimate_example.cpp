// Attitude and gyro bias from a recorded dataset with hamilton's MEKF.
#include <hamilton/io/dataset.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const hamilton::io::Dataset d = hamilton::io::load_dataset(argv[1], hamilton::io::TruthLoading::skip);
  hamilton::MekfParameters p;
  p.gyro = d.info.gyro;          // mounting, ARW, RRW, bias prior from dataset.json
  p.trackers = d.info.trackers;  // mountings and default σ
  hamilton::Mekf filter(p);
  std::size_t next = 0;
  for (const hamilton::GyroSample& g : d.gyro) {
    while (next < d.exposures.size() && d.exposures[next].t <= g.t) filter.add_exposure(d.exposures[next++]);
    filter.add_gyro(g);
  }
  filter.finish();
  const hamilton::MekfState s = filter.state();
  std::printf("t = %.1f s  q_I_B = [%.6f %.6f %.6f %.6f]  bias_B = [%.3e %.3e %.3e] rad/s\n", s.t, s.q_I_B.x(),
              s.q_I_B.y(), s.q_I_B.z(), s.q_I_B.w(), s.bias_B.x(), s.bias_B.y(), s.bias_B.z());
  return s.status == hamilton::MekfStatus::initialized ? 0 : 1;
}
