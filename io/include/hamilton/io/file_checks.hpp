// hamilton — what a path names, checked before a file is opened: inputs must be regular files, and
// no output of a run may be one of its inputs or another of its outputs.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>

namespace hamilton::io {

/// The identity of a file: device and inode numbers (st_dev, st_ino). Two paths with the same
/// identity are one file, whatever their names: through symbolic links, hard links, "..".
struct FileId {
  std::uint64_t device = 0;
  std::uint64_t inode = 0;
  friend bool operator==(const FileId&, const FileId&) = default;
};

/// The identity of the file `path` names, symbolic links followed (stat); nullopt when there is
/// no such file or it cannot be examined.
std::optional<FileId> file_id(const std::filesystem::path& path);

/// Why `path` cannot be read as an input file, or nullopt when it is a regular file (symbolic links
/// followed). Only stat/lstat are used: nothing is opened, so a FIFO never blocks. The text is one
/// of "file not found", "is a dangling symbolic link", "is a directory", "is a FIFO", "is a
/// character device", "is a block device", "is a socket", "is not a regular file", or
/// "cannot access: <reason>" (e.g. a directory on the way is not searchable).
std::optional<std::string> input_file_problem(const std::filesystem::path& path);

/// Throws hamilton::InputError(path, 0, …) unless `path` is a regular file: "file not found", or
/// e.g. "is a FIFO, not a regular file". Every reader of the project calls this before it opens
/// a file.
void check_regular_input(const std::filesystem::path& path);

/// Why `path` cannot be an output, or nullopt when AtomicFile can write it (a new name, a regular
/// file, a character device, a FIFO; symbolic links followed, dangling ones included): "is a
/// directory", "is a block device", "is a socket", "is not a regular file", or a symbolic-link
/// loop. Only lstat/stat are used. A missing directory is not checked here (the write reports it).
std::optional<std::string> output_file_problem(const std::filesystem::path& path);

/// A path of a run and what it is to the user, for messages: {"--out", "est.csv"},
/// {"the gyro file of run1", "run1/gyro.csv"}.
struct RunPath {
  std::string role;
  std::filesystem::path path;
};

/// The place an output path writes to, for comparing outputs that may not exist yet:
/// resolve_output_path (symbolic links followed, also dangling ones), then the parent made
/// canonical (when it exists; else absolute and lexically normal) and the file name appended.
std::filesystem::path output_location(const std::filesystem::path& path);

/// The first way in which `outputs` would overwrite one of `inputs` or each other, as a message
/// for the user ("--out 'x.csv' is the same file as the gyro file of run1 'run1/gyro.csv'"), or
/// nullopt. An output is an input when both exist and have one FileId; two outputs clash when
/// they have one FileId, or (when either does not exist yet) one output_location. The path "-"
/// (standard output) is skipped; two outputs that are one character device (/dev/null) do not clash.
std::optional<std::string> find_output_conflict(std::span<const RunPath> inputs, std::span<const RunPath> outputs);

}  // namespace hamilton::io
