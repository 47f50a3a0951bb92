#include <hamilton/io/file_checks.hpp>

#include <hamilton/core/input_error.hpp>
#include <hamilton/io/atomic_file.hpp>

#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <string>
#include <system_error>

namespace hamilton::io {

namespace fs = std::filesystem;

std::optional<FileId> file_id(const fs::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  return FileId{static_cast<std::uint64_t>(st.st_dev), static_cast<std::uint64_t>(st.st_ino)};
}

std::optional<std::string> input_file_problem(const fs::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    const int err = errno;
    if (err == ENOENT) {
      struct stat lst {};
      if (::lstat(path.c_str(), &lst) == 0 && S_ISLNK(lst.st_mode)) return "is a dangling symbolic link";
      return "file not found";
    }
    return std::string("cannot access: ") + std::strerror(err);
  }
  if (S_ISREG(st.st_mode)) return std::nullopt;
  if (S_ISDIR(st.st_mode)) return "is a directory";
  if (S_ISFIFO(st.st_mode)) return "is a FIFO";
  if (S_ISCHR(st.st_mode)) return "is a character device";
  if (S_ISBLK(st.st_mode)) return "is a block device";
  if (S_ISSOCK(st.st_mode)) return "is a socket";
  return "is not a regular file";
}

void check_regular_input(const fs::path& path) {
  const std::optional<std::string> problem = input_file_problem(path);
  if (!problem) return;
  // "file not found" says it all; the kinds of file need the reminder of what was expected.
  const bool is_kind = problem->starts_with("is a ") && *problem != "is a dangling symbolic link";
  throw InputError(path.string(), 0, is_kind ? *problem + ", not a regular file" : *problem);
}

std::optional<std::string> output_file_problem(const fs::path& path) {
  fs::path resolved;
  try {
    resolved = resolve_output_path(path);
  } catch (const std::system_error& e) {
    return std::string(e.what());
  }
  struct stat st {};
  if (::stat(resolved.c_str(), &st) != 0) return std::nullopt;
  if (S_ISREG(st.st_mode) || S_ISCHR(st.st_mode) || S_ISFIFO(st.st_mode)) return std::nullopt;
  if (S_ISDIR(st.st_mode)) return "is a directory";
  if (S_ISBLK(st.st_mode)) return "is a block device";
  if (S_ISSOCK(st.st_mode)) return "is a socket";
  return "is not a regular file";
}

fs::path output_location(const fs::path& path) {
  fs::path resolved;
  try {
    resolved = resolve_output_path(path);
  } catch (const std::system_error&) {
    resolved = path;  // a link loop: the write itself will report it
  }
  const fs::path parent = resolved.parent_path().empty() ? fs::path(".") : resolved.parent_path();
  std::error_code ec;
  fs::path dir = fs::canonical(parent, ec);
  if (ec) dir = fs::absolute(parent, ec).lexically_normal();
  return dir / resolved.filename();
}

namespace {

std::string describe(const RunPath& p) { return p.role + " '" + p.path.string() + "'"; }

bool is_character_device(const fs::path& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISCHR(st.st_mode);
}

}  // namespace

std::optional<std::string> find_output_conflict(std::span<const RunPath> inputs, std::span<const RunPath> outputs) {
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const RunPath& out = outputs[i];
    if (out.path == "-") continue;
    const std::optional<FileId> out_id = file_id(out.path);
    if (out_id) {
      for (const RunPath& in : inputs) {
        if (file_id(in.path) == out_id) return describe(out) + " is the same file as " + describe(in);
      }
    }
    const fs::path out_place = output_location(out.path);
    for (std::size_t j = 0; j < i; ++j) {
      const RunPath& other = outputs[j];
      if (other.path == "-") continue;
      const std::optional<FileId> other_id = file_id(other.path);
      const bool same = out_id && other_id ? *out_id == *other_id : out_place == output_location(other.path);
      if (same && !is_character_device(out.path)) return describe(out) + " is the same file as " + describe(other);
    }
  }
  return std::nullopt;
}

}  // namespace hamilton::io
