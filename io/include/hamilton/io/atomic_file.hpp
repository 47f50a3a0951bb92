// hamilton — write a file so that readers see either the old file or the complete new one, and
// publish several files as one set.
#pragma once

#include <cstddef>
#include <filesystem>
#include <memory>
#include <ostream>
#include <vector>

namespace hamilton::io {

/// What an output path names once its symbolic links are followed (see resolve_output_path).
enum class OutputKind {
  new_file,          ///< nothing exists there yet: staged in a temporary, then renamed into place
  regular_file,      ///< an existing regular file: replaced atomically, keeping its mode
  character_device,  ///< e.g. /dev/null or a terminal: written directly, never replaced
  fifo,              ///< a named pipe: written directly (opening it waits for a reader)
  standard_output,   ///< file descriptor 1 (AtomicFile::standard_output())
};

/// The file an output path really designates: `path` with its symbolic links followed, however
/// many and whether relative (to the link's own directory) or absolute, down to the first name
/// that is not a link. A dangling link resolves to the name it points to, which a write creates
/// (as a shell redirection would). Only the last component is followed here; links in the
/// directory part are left to the kernel. Throws std::system_error (ELOOP) after 40 links.
std::filesystem::path resolve_output_path(const std::filesystem::path& path);

/// An output file that appears under its name only when complete.
///
/// Targets (after resolve_output_path; a symbolic link is never replaced, its target is):
///   * a new name or an existing regular file: the content goes to a temporary in the target's
///     directory (same file system, so the final rename is atomic; created exclusively, so
///     concurrent writers never share one), named `.<NAME>.hmtmp-<PID>-<6 × [0-9a-z]>` (hidden,
///     at most 25 bytes more than NAME; when that would exceed NAME_MAX = 255 bytes, NAME is
///     truncated in the temporary's name only). A replaced file keeps its permission bits (and,
///     when the process runs as root, its owner and group, best effort); a new file gets
///     0666 & ~umask. A hard link to the old file keeps the old content (rename makes a new inode).
///   * a character device or a FIFO: opened for writing and written directly, without a
///     temporary (commit() only flushes). Whatever was written before a failure has reached it.
///   * anything else (a directory, a block device, a socket) is refused: std::system_error
///     (EISDIR for a directory, EINVAL otherwise) whose message says what the path is.
///
/// Stale temporaries: when the temporary is created, the directory is searched for temporaries of
/// the same target (the exact pattern above) whose PID is not a live process (kill(PID, 0) fails
/// with ESRCH), left by a writer killed with SIGKILL; those regular files are removed. Nothing else
/// is ever removed. (Two NAMEs longer than 230 bytes that share their first 230 bytes share the
/// truncated pattern; on a file system shared by several hosts a PID may belong to another host.)
///
/// Write through stream(). commit() = finish() + publish() + fsync of the directory. If the
/// content is never published — an exception unwinds past the writer, or the caller gives up —
/// the destructor removes the temporary and an existing target is left untouched.
///
/// Errors (the directory does not exist or is not writable, the disk is full, ...) are thrown as
/// std::system_error naming the file; the temporary is removed first. Not thread-safe.
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path target);
  /// Writes to file descriptor 1 directly (the program's `--out -`); never closes it.
  static AtomicFile standard_output();

  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  AtomicFile(AtomicFile&&) noexcept;
  AtomicFile& operator=(AtomicFile&&) noexcept;
  /// Removes the temporary unless it was published. Never throws.
  ~AtomicFile();

  /// The stream to write to; valid until finish() or destruction. Its buffer writes straight to
  /// the temporary (or the device); a write error sets badbit and is reported by finish().
  std::ostream& stream();

  /// Makes the content complete and durable without publishing it: flushes, fsyncs, sets the
  /// mode, closes. Throws std::system_error on any failure (then the temporary is gone and the old
  /// target, if any, is intact). Precondition: not yet finished.
  void finish();
  /// Renames the finished temporary over the target (nothing to do for a device, FIFO or
  /// stdout). Does not fsync the directory (commit() and OutputSet do). Throws std::system_error
  /// (the temporary is then removed). Precondition: finish() succeeded, not yet published.
  void publish();
  /// finish(), publish(), then fsync of the target's directory. Precondition: not yet finished.
  void commit();

  bool committed() const noexcept;
  /// The path as given (for messages).
  const std::filesystem::path& target() const noexcept;
  /// Where the content ends up: target() with symbolic links followed (resolve_output_path).
  const std::filesystem::path& resolved_target() const noexcept;
  /// Where the content is written until publish(); empty for direct writes.
  const std::filesystem::path& temporary_path() const noexcept;
  OutputKind kind() const noexcept;

 private:
  AtomicFile();
  struct State;
  std::unique_ptr<State> state_;
};

/// Several outputs published all together or not at all.
///
/// Stage every file (stage() or add()), write them all, then commit_all():
///   1. finish() every file, in order: content complete and on disk. Any failure (a write error,
///      a full disk) throws here, every temporary is removed, and no target has changed.
///   2. When the set has more than one file and the last one (the "index": dataset.json of a
///      dataset, the estimate of `hamilton estimate`) replaces an existing regular file, that old
///      file is removed first, so that the set is never seen with an old index over new data.
///   3. publish() the files in the order they were staged, the index last; directories are fsynced
///      before the index is renamed, and after it.
/// A crash (or a failing rename, which needs a file system fault or a concurrent change of the
/// directory) during steps 2–3 leaves the files before it new and those after it old, and the
/// index missing: the set is then visibly incomplete, never silently mixed. Files written
/// directly (devices, FIFOs, stdout) receive their data while it is written and cannot be taken
/// back; step 1 flushes them.
/// Destroying the set without commit_all() discards every staged temporary. Not thread-safe.
class OutputSet {
 public:
  OutputSet() = default;
  OutputSet(const OutputSet&) = delete;
  OutputSet& operator=(const OutputSet&) = delete;

  /// Stages a new AtomicFile for `target` (added last) and returns it; the reference stays valid
  /// for the life of the set.
  AtomicFile& stage(const std::filesystem::path& target);
  /// Adds an already staged, unfinished file (e.g. from a dataset writer's stage()), last.
  AtomicFile& add(AtomicFile file);
  /// Publishes the set as described above. Throws std::system_error, after removing every temporary
  /// not yet renamed (the set is then empty). Precondition: not yet called.
  void commit_all();

  std::size_t size() const noexcept { return files_.size(); }
  bool committed() const noexcept { return committed_; }

 private:
  void publish_in_order();
  std::vector<std::unique_ptr<AtomicFile>> files_;
  bool committed_ = false;
};

}  // namespace hamilton::io
