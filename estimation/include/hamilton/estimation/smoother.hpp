// hamilton — the Rauch–Tung–Striebel (RTS) fixed-interval smoother over an MEKF forward pass.
//
// Error state as in the MEKF (mekf.hpp): x = [δθ; δb], q_true = q̂ ⊗ Exp(δθ) (body frame, full
// angle), b_true = b̂ + δb. After every update the MEKF resets its error state into (q̂, b̂), so
// the error states of two epochs are defined about different nominal states. The backward pass
// therefore works with tangent vectors between nominal states (derivation in docs/estimators.md):
//
//   d_{k+1} = [q^s_{k+1} ⊟ q̂_{k+1|k};  b^s_{k+1} − b̂_{k+1|k}]       (smoothed − predicted)
//   C_k     = P_{k|k} Φ_kᵀ P_{k+1|k}⁻¹
//   δx^s_k  = C_k d_{k+1}           (the filtered error-state mean δx̂_{k|k} is 0 after the reset,
//                                    and δx̂_{k+1|k} = Φ_k · 0 = 0 about the prediction)
//   P^s_k   = P_{k|k} + C_k (J⁻¹ P^s_{k+1} J⁻ᵀ − P_{k+1|k}) C_kᵀ,  J = blkdiag(J_r(d_θ), I)
//   q^s_k   = q̂_{k|k} ⊞ δx^s_{k,θ},  b^s_k = b̂_{k|k} + δx^s_{k,b},
//   and P^s_k is moved to the tangent space at q^s_k with blkdiag(J_r(δx^s_θ), I).
// Φ_k is the product of the per-step transitions between the two measurement epochs (the MEKF
// accumulates it), so only the measurement epochs are stored, whatever the gyro rate.
// References: H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates of linear
// dynamic systems", AIAA Journal 3(8), 1965; J. L. Crassidis, J. L. Junkins, "Optimal Estimation
// of Dynamic Systems", 2nd ed., CRC 2012 (the fixed-interval RTS smoother, and the MEKF);
// F. L. Markley, J. L. Crassidis, "Fundamentals of Spacecraft Attitude Determination and
// Control", Springer 2014, ch. 6 (MEKF, reset).
//
// Memory (O(N) in the number N of measurement epochs, whatever the gyro rate; measured in
// docs/benchmarks.md): one EpochRecord per measurement epoch (bytes_per_epoch() = 992 bytes on
// x86-64: three 6×6 matrices, two nominal states, the time), plus one SmoothedEpoch (368 bytes)
// per epoch for the result of smooth(); 86,400 epochs (a day of 1 Hz exposures) ≈ 118 MB. No
// gyro sample and no star is stored: smooth_at() reads the gyro record again as a stream and
// holds only the samples of one interval between two epochs. Time: linear in the number of
// epochs (one 6×6 solve per epoch) and, for smooth_at(), in the number of gyro samples.
//
// In-flight calibration (MEKF with MekfParameters::calibration; docs/estimators.md, "In-flight
// calibration (MEKF and smoother)"). Construct the smoother with RtsSmoother(const Mekf&) (or with
// the layout and prior σ): the backward pass then runs on the augmented state [δθ; δb; δc],
//   Φ_a = [[Φ_k, Φ_xc,k], [0, I]],  P_a = [[P, P_xc], [P_xcᵀ, P_cc]],  d_c = c^s_{k+1} − ĉ_k,
// the same recursion as above with J = blkdiag(J_r(d_θ), I, I): the exact RTS of the augmented
// linear-Gaussian system, so the smoothed attitude and bias account for the calibration through
// the cross-covariances. Since c is constant with no process noise, its predicted mean and
// covariance at k+1 are the filtered ones at k (they are not stored), and its smoothed value is the
// last filtered one with the final filtered P_cc (calibration()). SmoothedEpoch::P is the 6×6
// marginal of [δθ; δb], calibration uncertainty included.
// Memory when calibrating (n = layout size): bytes_per_epoch(n) = bytes_per_epoch() +
// 8 (10 n + n(n+1)/2) per epoch (ĉ, P_xc, the lower triangle of P_cc and the attitude rows of
// Φ_xc, whose bias rows are zero; the predicted P_xc = Φ P_xc + Φ_xc P_cc of the next epoch is
// formed again in the backward pass, with the filter's own arithmetic), e.g. 2,952 bytes for
// n = 14 (gyro, alignment and latency of two trackers); nothing more when not calibrating. Time:
// one (6 + n)-sized LDLT solve per epoch instead of a 6×6 one, on fixed-size matrices for the
// common sizes n = 9, 10, 11, 14.
// Storage: the records (and the calibration part) go into blocks of 2 MiB that never move
// (smoother_storage::BlockArena): growing the store copies nothing, and on Linux the blocks are marked for
// transparent huge pages, so a day of epochs is faulted in ~100 pages instead of ~60,000.
// smooth_at() when calibrating: the rates are corrected with the smoothed k̂ (R_B_G A(k̂)⁻¹ ω̃_c − b̂)
// and the recursion inside an interval is the 6-state one started from the filtered epoch: the
// calibration enters the sample estimates through their end epochs' smoothed values (an
// approximation inside the interval: its cross-covariance with the calibration is not carried).
// Across a re-initialization (a new segment) the earlier segment keeps its own last filtered
// calibration.
//
// Re-initialization: an epoch at which the MEKF re-initialized the attitude (MekfEpoch::linked
// false) discarded its prior; the smoother treats it as the start of a new segment. The epoch
// before it ends the previous segment (smoothed = filtered there).
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/estimation/calibration_state.hpp>
#include <hamilton/estimation/measurements.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/estimation/models.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cstddef>
#include <functional>
#include <memory>
#include <new>
#include <span>
#include <stdexcept>
#include <type_traits>
#include <utility>
#include <vector>

namespace hamilton {

// The smoother's record storage. It is in this installed header only because RtsSmoother holds it
// by value; it is not an interface of its own (no stability promise), and users need not name it.
namespace smoother_storage {

/// Raw blocks of kSmootherBlockBytes bytes for BlockArena (smoother.cpp): aligned to their size
/// and, on Linux, marked for transparent huge pages, so that a day of records faults in ~100
/// pages instead of ~60,000. Released with release_smoother_block().
inline constexpr std::size_t kSmootherBlockBytes = std::size_t{1} << 21;
void* allocate_smoother_block();
void release_smoother_block(void* p) noexcept;

/// Append-only storage of items of `stride` consecutive T each, in blocks of kSmootherBlockBytes
/// that never move: growing copies nothing (a std::vector doubling would copy everything stored so
/// far and fault in the new buffer each time). T must be trivially destructible. Copies are deep.
template <class T>
class BlockArena {
  static_assert(std::is_trivially_destructible_v<T>);

 public:
  explicit BlockArena(std::size_t stride = 1)
      : stride_(stride), per_block_(std::max<std::size_t>(1, smoother_storage::kSmootherBlockBytes / (sizeof(T) * stride))) {
    if (sizeof(T) * stride > smoother_storage::kSmootherBlockBytes) throw std::length_error("BlockArena: item too large");
  }
  BlockArena(const BlockArena& o) : stride_(o.stride_), per_block_(o.per_block_) { copy_from(o); }
  BlockArena& operator=(const BlockArena& o) {
    if (this != &o) {
      BlockArena c(o);
      *this = std::move(c);
    }
    return *this;
  }
  BlockArena(BlockArena&&) noexcept = default;
  BlockArena& operator=(BlockArena&&) noexcept = default;
  ~BlockArena() = default;

  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  /// The first of the `stride` elements of item k (k < size()).
  const T* item(std::size_t k) const { return block_ptr(k / per_block_) + (k % per_block_) * stride_; }
  const T& operator[](std::size_t k) const { return *item(k); }
  const T& back() const { return *item(size_ - 1); }
  /// Storage for one more item: `stride` default-initialized elements.
  T* append() {
    if (size_ % per_block_ == 0) blocks_.emplace_back(smoother_storage::allocate_smoother_block());
    T* p = block_ptr(size_ / per_block_) + (size_ % per_block_) * stride_;
    ++size_;
    return std::uninitialized_default_construct_n(p, stride_), p;
  }
  void push_back(const T& v) { *append() = v; }
  /// Bytes reserved (whole blocks).
  std::size_t capacity_bytes() const {
    return blocks_.size() * smoother_storage::kSmootherBlockBytes + blocks_.capacity() * sizeof(blocks_[0]);
  }

 private:
  struct Release {
    void operator()(void* p) const noexcept { smoother_storage::release_smoother_block(p); }
  };
  T* block_ptr(std::size_t b) const { return std::launder(static_cast<T*>(blocks_[b].get())); }
  void copy_from(const BlockArena& o) {
    for (std::size_t k = 0; k < o.size_; ++k) std::uninitialized_copy_n(o.item(k), stride_, append());
  }
  std::size_t stride_, per_block_, size_ = 0;
  std::vector<std::unique_ptr<void, Release>> blocks_;
};

}  // namespace smoother_storage

/// Thrown for epochs given out of time order, or non-measurement input where one is required.
class SmootherError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// A smoothed estimate.
struct SmoothedEpoch {
  double t = 0.0;                                     ///< [s]
  Quaternion q_I_B = Quaternion::identity();          ///< canonical sign (w ≥ 0)
  Eigen::Vector3d bias_B = Eigen::Vector3d::Zero();   ///< [rad/s], body frame
  Matrix6d P = Matrix6d::Zero();                      ///< covariance of [δθ; δb] about (q_I_B, bias_B)
};

class RtsSmoother {
 public:
  /// What the backward pass keeps of one measurement epoch.
  struct EpochRecord {
    double t = 0.0;
    bool linked = false;
    Quaternion q_I_B = Quaternion::identity();       // filtered (after update)
    Quaternion q_pred_I_B = Quaternion::identity();  // predicted (before update)
    Eigen::Vector3d bias_B = Eigen::Vector3d::Zero();
    Eigen::Vector3d bias_pred_B = Eigen::Vector3d::Zero();
    Matrix6d P = Matrix6d::Zero();
    Matrix6d P_pred = Matrix6d::Zero();
    Matrix6d Phi = Matrix6d::Identity();             // previous epoch → this prediction
  };

  /// gyro: the same model the MEKF used (mounting and noise), needed only by smooth_at().
  /// A smoother built this way takes only epochs of a filter that does not calibrate.
  explicit RtsSmoother(GyroModel gyro = {}) : gyro_(std::move(gyro)) {}
  /// For the epochs of a calibrating filter: the layout of c and its prior σ
  /// (Mekf::calibration().layout and .prior_sigma). An empty layout is the plain smoother.
  /// Throws SmootherError when prior_sigma.size() != layout.size().
  RtsSmoother(GyroModel gyro, CalibrationLayout layout, Eigen::VectorXd prior_sigma);
  /// The smoother for the epochs of `filter`: its gyro model and, when it calibrates, its layout
  /// and prior σ.
  explicit RtsSmoother(const Mekf& filter);

  /// Stores a measurement epoch; gyro epochs (MekfEpoch::Kind::gyro) are ignored. Epochs must come
  /// in increasing time order (throws SmootherError otherwise). Throws SmootherError also when the
  /// epoch's calibration part does not match the smoother's layout (present with none, absent or
  /// of another size with one, or Φ_xc with non-zero bias rows).
  void add(const MekfEpoch& epoch);
  void add(std::span<const MekfEpoch> epochs) {
    for (const MekfEpoch& e : epochs) add(e);
  }

  std::size_t size() const { return records_.size(); }
  /// The stored epoch k (k < size()), in time order.
  const EpochRecord& record(std::size_t k) const { return records_[k]; }
  static constexpr std::size_t bytes_per_epoch() { return sizeof(EpochRecord); }
  /// Bytes per stored epoch of a smoother with a calibration vector of n elements (see the file
  /// comment): bytes_per_epoch() + 8 (10 n + n(n+1)/2); bytes_per_epoch() for n = 0.
  static constexpr std::size_t bytes_per_epoch(std::size_t n) {
    return sizeof(EpochRecord) + sizeof(double) * (10 * n + n * (n + 1) / 2);
  }
  std::size_t memory_bytes() const {
    return records_.capacity_bytes() + cal_blocks_.capacity_bytes();
  }
  /// Whether the smoother runs on the augmented state (a non-empty calibration layout).
  bool calibrating() const { return cal_n_ > 0; }
  /// The smoothed calibration: the last epoch's filtered ĉ and P_cc (exact for constants), with
  /// the layout and prior σ; with no epoch, the prior. Empty (layout size 0) when not calibrating.
  CalibrationEstimate calibration() const;

  /// The backward pass: one smoothed estimate per stored epoch, in time order. At the last
  /// epoch (and at the last epoch of every segment) it equals the filtered estimate.
  std::vector<SmoothedEpoch> smooth() const;

  /// Smoothed estimates at the gyro sample times inside [first epoch, last epoch], given the
  /// result of smooth() and the gyro samples the MEKF used (samples_per_step = 1 propagation).
  /// Method: between two linked epochs k and k+1 the filtered state at k is propagated again
  /// sample by sample (the MEKF's exact step and gyro_error_transition) and the RTS recursion is
  /// run backward over those steps from the smoothed epoch k+1; this is the RTS smoother at gyro
  /// resolution (with no measurements in between it agrees with the epoch smoother at k, whose
  /// Φ is the product of those steps). Before an unlinked epoch (a re-initialization) the
  /// samples get the forward prediction from epoch k. Samples after the last epoch get the
  /// forward prediction from it; samples before the first epoch are not output. A gyro sample at
  /// an epoch time gets that epoch's smoothed estimate.
  std::vector<SmoothedEpoch> smooth_at(std::span<const GyroSample> gyro,
                                       const std::vector<SmoothedEpoch>& smoothed) const;

  /// smooth_at() over a stream: `next_gyro` fills in the next gyro sample (increasing time) and
  /// returns false at the end; `out` receives each smoothed estimate, in time order, as soon as
  /// its interval is done. Memory: the gyro samples strictly inside one interval between two
  /// linked epochs (interval_bytes_per_sample() each), for the backward pass over them; samples
  /// before an unlinked epoch or after the last one are passed on one at a time. The raw record
  /// is never held.
  void smooth_at(const std::function<bool(GyroSample&)>& next_gyro, const std::vector<SmoothedEpoch>& smoothed,
                 const std::function<void(const SmoothedEpoch&)>& out) const;
  /// What smooth_at() holds per gyro sample of the interval in progress [bytes].
  static std::size_t interval_bytes_per_sample();

 private:
  std::vector<SmoothedEpoch> smooth_calibrated() const;

  GyroModel gyro_;
  smoother_storage::BlockArena<EpochRecord> records_;
  // Calibration (cal_n_ > 0 only): per epoch, cal_stride() doubles, what the backward pass reads:
  // [ĉ (n) | P_xc (6n) | P_cc's lower triangle by columns (n(n+1)/2) | Φ_xc's attitude rows (3n)],
  // column-major matrices, in the same kind of blocks as the records. The predicted P_xc is not
  // stored: the backward pass forms it from the previous epoch's P_xc and P_cc (smoother.cpp).
  CalibrationLayout cal_layout_;
  Eigen::VectorXd cal_prior_sigma_;
  Eigen::Index cal_n_ = 0;
  smoother_storage::BlockArena<double> cal_blocks_;
  std::size_t cal_stride() const { return static_cast<std::size_t>(10 * cal_n_ + cal_n_ * (cal_n_ + 1) / 2); }
  const double* cal_at(std::size_t k) const { return cal_blocks_.item(k); }
};

}  // namespace hamilton
