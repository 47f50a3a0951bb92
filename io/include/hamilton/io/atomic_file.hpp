// hamilton — write a file so that readers see either the old file or the complete new one.
#pragma once

#include <filesystem>
#include <memory>
#include <ostream>

namespace hamilton::io {

/// An output file that appears under its name only when complete.
///
/// The constructor creates `<name>.tmp.<unique>` in the target's directory (same file system, so
/// the final rename is atomic; created exclusively, so concurrent writers never share one).
/// Write through stream(). commit() flushes, fsyncs the data, renames the temporary over the target
/// (replacing an existing file in one step) and fsyncs the directory. If commit() is never called —
/// an exception unwinds past the writer, or the caller gives up — the destructor removes the
/// temporary and an existing target is left untouched.
///
/// Errors (the directory does not exist or is not writable, the disk is full, ...) are thrown as
/// std::system_error naming the file; the temporary is removed first. Not thread-safe.
/// The new file gets mode 0666 & ~umask, as a plain open() would.
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path target);
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  AtomicFile(AtomicFile&&) noexcept;
  AtomicFile& operator=(AtomicFile&&) noexcept;
  /// Removes the temporary unless commit() succeeded. Never throws.
  ~AtomicFile();

  /// The stream to write to; valid until commit() or destruction. Its buffer writes straight to the
  /// temporary file; a write error sets badbit and is reported by commit().
  std::ostream& stream();

  /// Makes the content visible under target(). Throws std::system_error on any failure (then the
  /// temporary is gone and the old target, if any, is intact). Precondition: not yet committed.
  void commit();

  bool committed() const noexcept;
  const std::filesystem::path& target() const noexcept;
  /// Where the content is written until commit().
  const std::filesystem::path& temporary_path() const noexcept;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace hamilton::io
