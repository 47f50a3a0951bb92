// hamilton — the definition of io::Prefetched (prefetch.hpp), for instantiating it with a Reader
// of one's own: any class with `bool next(Item&)` and `std::size_t line() const`, whose Item is
// default-constructible and swappable. The contract is prefetch.hpp's. Including it instantiates
// Prefetched implicitly where it is used (the dataset's readers are instantiated once, in the io
// library, and declared extern in prefetch.hpp).
#pragma once

#include <hamilton/io/prefetch.hpp>
#include <atomic>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <utility>
#include <vector>

namespace hamilton::io {

template <class Reader, class Item>
struct Prefetched<Reader, Item>::Shared {
  struct Chunk {
    std::vector<Item> items;         // grows to items_per_chunk once; the slots are reused
    std::vector<std::size_t> lines;  // reader.line() after each item
    std::size_t count = 0;           // items filled
    bool end = false;                // the reader returned false after them
    std::exception_ptr error;        // the reader threw after them
  };

  Shared(std::unique_ptr<Reader> r, PrefetchOptions o) : reader(std::move(r)), options(o), ring(o.chunks) {
    for (Chunk& c : ring) c.lines.resize(options.items_per_chunk);
  }

  // The thread: fills ring[filled % size] while the ring has a free chunk.
  void produce() {
    for (;;) {
      {
        std::unique_lock lock(mutex);
        free_chunk.wait(lock, [&] { return stop || filled - released < ring.size(); });
        if (stop) return;
      }
      // Slot `filled` is neither handed out nor waiting: only this thread touches it until it is
      // published below (the mutex orders the accesses).
      Chunk& c = ring[filled % ring.size()];
      c.count = 0;
      c.end = false;
      c.error = nullptr;
      try {
        while (c.count < options.items_per_chunk) {
          if (stopping.load(std::memory_order_relaxed)) return;
          if (c.items.size() == c.count) c.items.emplace_back();
          if (!reader->next(c.items[c.count])) {
            c.end = true;
            break;
          }
          c.lines[c.count] = reader->line();
          ++c.count;
        }
      } catch (...) {
        c.error = std::current_exception();
      }
      const bool last = c.end || c.error;
      {
        std::lock_guard lock(mutex);
        ++filled;
      }
      full_chunk.notify_one();
      if (last) return;
    }
  }

  std::unique_ptr<Reader> reader;
  const PrefetchOptions options;
  std::vector<Chunk> ring;

  std::mutex mutex;
  std::condition_variable free_chunk;  // the thread waits for a chunk to fill
  std::condition_variable full_chunk;  // the caller waits for a filled chunk
  std::size_t filled = 0;              // chunks published by the thread
  std::size_t taken = 0;               // chunks taken by the caller
  std::size_t released = 0;            // chunks given back by the caller
  bool stop = false;
  std::atomic<bool> stopping{false};   // `stop`, read without the mutex while filling a chunk

  // The caller's side (only the caller's thread touches these).
  Chunk* current = nullptr;
  std::size_t index = 0;
  std::size_t line = 0;

  std::thread thread;  // last: started once everything above exists
};

template <class Reader, class Item>
Prefetched<Reader, Item>::Prefetched(std::unique_ptr<Reader> reader, PrefetchOptions options) {
  if (!reader) throw std::invalid_argument("Prefetched: no reader");
  if (options.items_per_chunk == 0 || options.chunks < 2) {
    throw std::invalid_argument("Prefetched: items_per_chunk must be >= 1 and chunks >= 2");
  }
  shared_ = std::make_unique<Shared>(std::move(reader), options);
  Shared* s = shared_.get();
  s->thread = std::thread([s] { s->produce(); });
}

template <class Reader, class Item>
Prefetched<Reader, Item>::Prefetched(Prefetched&&) noexcept = default;

template <class Reader, class Item>
Prefetched<Reader, Item>& Prefetched<Reader, Item>::operator=(Prefetched&& other) noexcept {
  if (this != &other) {
    Prefetched old(std::move(*this));  // stops and joins this one's thread
    shared_ = std::move(other.shared_);
  }
  return *this;
}

template <class Reader, class Item>
Prefetched<Reader, Item>::~Prefetched() {
  if (!shared_) return;
  {
    std::lock_guard lock(shared_->mutex);
    shared_->stop = true;
  }
  shared_->stopping.store(true, std::memory_order_relaxed);
  shared_->free_chunk.notify_all();
  if (shared_->thread.joinable()) shared_->thread.join();
}

template <class Reader, class Item>
bool Prefetched<Reader, Item>::next(Item& out) {
  Shared& s = *shared_;
  while (s.current == nullptr || s.index == s.current->count) {
    if (s.current != nullptr) {
      // Used up: what followed its items is the reader's end or its exception.
      if (s.current->error) std::rethrow_exception(s.current->error);
      if (s.current->end) return false;
      {
        std::lock_guard lock(s.mutex);
        ++s.released;
      }
      s.free_chunk.notify_one();
      s.current = nullptr;
    }
    std::unique_lock lock(s.mutex);
    s.full_chunk.wait(lock, [&] { return s.taken < s.filled; });
    s.current = &s.ring[s.taken % s.ring.size()];
    ++s.taken;
    s.index = 0;
  }
  using std::swap;
  swap(out, s.current->items[s.index]);
  s.line = s.current->lines[s.index];
  ++s.index;
  return true;
}

template <class Reader, class Item>
std::size_t Prefetched<Reader, Item>::line() const {
  return shared_->line;
}

}  // namespace hamilton::io
