// hamilton — a streaming reader that reads ahead on a thread of its own, so that two files (the
// gyro on the caller's thread, the stars on a prefetching one) are parsed at the same time.
//
// Prefetched<Reader, Item> owns a reader (GyroReader, StarReader, TrackerAttitudeReader,
// TruthReader) and calls its next() on a background thread, into a bounded ring of chunks of
// items. Its own next() hands the items out in the order the reader produced them, so a caller
// sees exactly what it would have seen from the reader itself:
//   * the same items, bit for bit, in the same order (the reader is sequential; the thread only
//     moves its calls earlier in time);
//   * the same end: next() returns false where the reader's next() did;
//   * the same errors at the same point: an exception of the reader's next() (an InputError
//     "FILE:LINE: ...", std::bad_alloc, ...) is held and rethrown by the caller's next() that
//     would have called the reader's next() which threw, after every item before it has been handed
//     out; later calls throw it again. The reader's constructor (which reads and checks the header)
//     runs on the caller's thread, before Prefetched is made, so header errors are immediate too.
// Memory is bounded: at most `chunks` chunks of `items_per_chunk` items exist, whatever the file
// length; the thread waits when all are full. Items are handed out by swapping them with the
// caller's `out`, so an item's buffers (StarExposure::stars) are reused by the thread.
// Destroying a Prefetched, at any point of the file, stops the thread and joins it.
// Thread safety: one Prefetched is used by one thread at a time (as a reader is). A moved-from
// Prefetched may only be destroyed or assigned to.
#pragma once

#include <hamilton/io/dataset.hpp>

#include <cstddef>
#include <memory>

namespace hamilton::io {

/// How far a Prefetched reads ahead.
struct PrefetchOptions {
  std::size_t items_per_chunk = 1024;  ///< items per hand-over between the threads (≥ 1)
  std::size_t chunks = 4;              ///< chunks in the ring (≥ 2: one being filled, one handed out)
};

/// A Reader (with `bool next(Item&)` and `std::size_t line() const`) read ahead on its own thread.
/// Instantiated for the dataset's readers below.
template <class Reader, class Item>
class Prefetched {
 public:
  /// Starts the thread. Precondition: `reader` is not null. Throws std::invalid_argument for options
  /// out of range, std::system_error when no thread can be started.
  explicit Prefetched(std::unique_ptr<Reader> reader, PrefetchOptions options = {});
  Prefetched(Prefetched&&) noexcept;
  Prefetched& operator=(Prefetched&&) noexcept;
  Prefetched(const Prefetched&) = delete;
  Prefetched& operator=(const Prefetched&) = delete;
  /// Stops the thread (it finishes at most the item it is reading) and joins it.
  ~Prefetched();

  /// The reader's next item into `out` (whose previous content is reused); false at the end.
  /// Rethrows the reader's exception at the item where it was thrown.
  bool next(Item& out);
  /// The reader's line() after the item last returned (0 before the first).
  std::size_t line() const;

 private:
  struct Shared;
  std::unique_ptr<Shared> shared_;
};

extern template class Prefetched<GyroReader, GyroSample>;
extern template class Prefetched<StarReader, StarExposure>;
extern template class Prefetched<TrackerAttitudeReader, TrackerAttitude>;
extern template class Prefetched<TruthReader, AttitudeSample>;

using PrefetchedGyroReader = Prefetched<GyroReader, GyroSample>;
using PrefetchedStarReader = Prefetched<StarReader, StarExposure>;
using PrefetchedTrackerAttitudeReader = Prefetched<TrackerAttitudeReader, TrackerAttitude>;
using PrefetchedTruthReader = Prefetched<TruthReader, AttitudeSample>;

}  // namespace hamilton::io
