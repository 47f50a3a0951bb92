#include <hamilton/io/atomic_file.hpp>

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <streambuf>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

namespace hamilton::io {
namespace {

namespace fs = std::filesystem;

// A minimal output buffer over a POSIX descriptor. std::ofstream gives no access to the
// descriptor, and finish() must fsync before the rename or a crash could publish an empty file.
class FdBuf final : public std::streambuf {
 public:
  explicit FdBuf(int fd) : fd_(fd), buffer_(64 * 1024) { setp(buffer_.data(), buffer_.data() + buffer_.size()); }
  FdBuf(const FdBuf&) = delete;
  FdBuf& operator=(const FdBuf&) = delete;

  int error() const { return error_; }

 protected:
  int_type overflow(int_type c) override {
    if (!flush_buffer()) return traits_type::eof();
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(c);
      pbump(1);
    }
    return traits_type::not_eof(c);
  }
  int sync() override { return flush_buffer() ? 0 : -1; }

 private:
  bool flush_buffer() {
    const char* p = pbase();
    std::size_t left = static_cast<std::size_t>(pptr() - pbase());
    while (left > 0) {
      const ssize_t n = ::write(fd_, p, left);
      if (n < 0) {
        if (errno == EINTR) continue;
        error_ = errno;
        return false;
      }
      p += n;
      left -= static_cast<std::size_t>(n);
    }
    setp(buffer_.data(), buffer_.data() + buffer_.size());
    return true;
  }

  int fd_;
  std::vector<char> buffer_;
  int error_ = 0;
};

std::system_error file_error(int err, const std::string& what, const fs::path& file) {
  return std::system_error(err, std::generic_category(), what + " '" + file.string() + "'");
}

// The temporary's name is "." + prefix + kTempMarker + PID + "-" + kSaltLength characters.
constexpr std::string_view kTempMarker = ".hmtmp-";
constexpr std::size_t kSaltLength = 6;
constexpr std::size_t kMaxPidDigits = 10;  // pid_t is 32 bits
constexpr std::size_t kNameMax = 255;
constexpr std::size_t kTempOverhead = 1 + kTempMarker.size() + kMaxPidDigits + 1 + kSaltLength;
constexpr std::string_view kSaltAlphabet = "0123456789abcdefghijklmnopqrstuvwxyz";

// The NAME part of the temporary's name: the whole name unless the temporary would not fit into
// NAME_MAX. It is only a temporary, so a cut through a multi-byte character does no harm.
std::string temp_prefix(const std::string& base) {
  return base.size() + kTempOverhead <= kNameMax ? base : base.substr(0, kNameMax - kTempOverhead);
}

std::string random_salt() {
  // Uniqueness comes from O_EXCL; the salt only makes collisions (and retries) unlikely.
  static std::atomic<unsigned long long> counter{0};
  static const unsigned long long seed = [] {
    std::random_device rd;
    return (static_cast<unsigned long long>(rd()) << 32) ^
           static_cast<unsigned long long>(std::chrono::steady_clock::now().time_since_epoch().count());
  }();
  std::mt19937_64 rng(seed + 0x9E3779B97F4A7C15ULL * counter.fetch_add(1, std::memory_order_relaxed));
  std::string salt(kSaltLength, '0');
  for (char& c : salt) c = kSaltAlphabet[rng() % kSaltAlphabet.size()];
  return salt;
}

bool all_of_class(std::string_view s, std::string_view alphabet) {
  return std::all_of(s.begin(), s.end(), [&](char c) { return alphabet.find(c) != std::string_view::npos; });
}

constexpr std::string_view kDigits = "0123456789";

// The PID of `name` when it is a temporary of the target whose temporaries start with `head`
// (".PREFIX.hmtmp-"), or of the naming of earlier versions, "NAME.tmp.PID.N.SALT"; 0 otherwise.
long temp_owner(std::string_view name, std::string_view head, std::string_view old_head) {
  if (name.starts_with(head)) {
    std::string_view rest = name.substr(head.size());
    const std::size_t dash = rest.find('-');
    if (dash == 0 || dash == std::string_view::npos || dash > kMaxPidDigits) return 0;
    const std::string_view pid = rest.substr(0, dash);
    const std::string_view salt = rest.substr(dash + 1);
    if (!all_of_class(pid, kDigits) || salt.size() != kSaltLength || !all_of_class(salt, kSaltAlphabet)) return 0;
    return std::stol(std::string(pid));
  }
  if (name.starts_with(old_head)) {
    std::string_view rest = name.substr(old_head.size());
    std::string_view parts[3];
    for (std::string_view& part : parts) {
      const std::size_t dot = rest.find('.');
      part = rest.substr(0, dot);
      rest = dot == std::string_view::npos ? std::string_view() : rest.substr(dot + 1);
      if (part.empty() || part.size() > 20 || !all_of_class(part, kDigits)) return 0;
    }
    if (!rest.empty() || parts[0].size() > kMaxPidDigits) return 0;
    return std::stol(std::string(parts[0]));
  }
  return 0;
}

// ".PREFIX.hmtmp-", the start of every temporary name of `base`. Built with append: g++ 12 -O3
// reports a false -Wrestrict for a chain of operator+ here.
std::string temp_head(const std::string& base) {
  std::string head = ".";
  head.append(temp_prefix(base)).append(kTempMarker);
  return head;
}

// Removes the temporaries of `base` in `dir` left by processes that no longer exist. Errors are
// ignored: this is housekeeping, and the write itself must not fail because of it.
void remove_stale_temporaries(const fs::path& dir, const std::string& base) {
  const std::string head = temp_head(base);
  const std::string old_head = base + ".tmp.";
  const long self = static_cast<long>(::getpid());
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const long pid = temp_owner(name, head, old_head);
    if (pid <= 0 || pid == self || pid > 0x7FFFFFFFL) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // alive, or not ours to judge
    struct stat st {};
    if (::lstat(it->path().c_str(), &st) == 0 && S_ISREG(st.st_mode)) ::unlink(it->path().c_str());
  }
}

void fsync_directory(const fs::path& dir) {
  // Makes a rename durable. Failure cannot be undone (the new file is already visible), and some
  // file systems refuse fsync on directories, so it is not reported.
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

bool is_staged(OutputKind k) { return k == OutputKind::new_file || k == OutputKind::regular_file; }

}  // namespace

fs::path resolve_output_path(const fs::path& path) {
  fs::path p = path;
  for (int hops = 0; hops <= 40; ++hops) {
    struct stat st {};
    if (::lstat(p.c_str(), &st) != 0 || !S_ISLNK(st.st_mode)) return p;
    std::error_code ec;
    const fs::path link = fs::read_symlink(p, ec);
    if (ec) throw file_error(ec.value(), "cannot read the symbolic link", p);
    // A relative link is relative to the directory that holds the link, not to the process.
    p = link.is_absolute() ? link : p.parent_path() / link;
  }
  throw file_error(ELOOP, "too many levels of symbolic links at", path);
}

struct AtomicFile::State {
  fs::path target;
  fs::path resolved;
  fs::path dir;  // canonical directory of `resolved` (staged files)
  fs::path temp;
  OutputKind kind = OutputKind::new_file;
  int fd = -1;
  std::unique_ptr<FdBuf> buf;
  std::unique_ptr<std::ostream> out;
  bool finished = false;
  bool committed = false;

  void close_fd() noexcept {
    if (fd >= 0 && kind != OutputKind::standard_output) ::close(fd);
    fd = -1;
  }
  // Closes and removes the temporary; used on every failure path and by the destructor.
  void discard() noexcept {
    out.reset();
    buf.reset();
    close_fd();
    if (!temp.empty() && !committed) ::unlink(temp.c_str());
  }
  void attach(int descriptor) {
    fd = descriptor;
    buf = std::make_unique<FdBuf>(fd);
    out = std::make_unique<std::ostream>(buf.get());
  }
};

AtomicFile::AtomicFile() : state_(std::make_unique<State>()) {}

AtomicFile::AtomicFile(fs::path target) : state_(std::make_unique<State>()) {
  State& s = *state_;
  s.target = std::move(target);
  const fs::path resolved = resolve_output_path(s.target);
  const std::string base = resolved.filename().string();
  if (base.empty() || base == "." || base == "..") throw file_error(EINVAL, "not a file name:", s.target);

  struct stat st {};
  if (::stat(resolved.c_str(), &st) == 0) {
    if (S_ISREG(st.st_mode)) {
      s.kind = OutputKind::regular_file;
    } else if (S_ISCHR(st.st_mode)) {
      s.kind = OutputKind::character_device;
    } else if (S_ISFIFO(st.st_mode)) {
      s.kind = OutputKind::fifo;
    } else if (S_ISDIR(st.st_mode)) {
      throw file_error(EISDIR, "cannot write: is a directory:", s.target);
    } else {
      const char* what = S_ISBLK(st.st_mode)    ? "is a block device"
                         : S_ISSOCK(st.st_mode) ? "is a socket"
                                                : "is not a regular file";
      throw file_error(
          EINVAL,
          std::string("cannot write: ") + what + " (only regular files, character devices and FIFOs are written):",
          s.target);
    }
  } else if (errno != ENOENT) {
    throw file_error(errno, "cannot access", s.target);
  }

  if (!is_staged(s.kind)) {
    // Devices and FIFOs are not replaced (a rename would put a regular file in place of the node):
    // they are written as a shell redirection would write them. Opening a FIFO waits for a reader.
    s.resolved = fs::absolute(resolved);
    int fd = -1;
    do {
      fd = ::open(resolved.c_str(), O_WRONLY | O_CLOEXEC | O_NOCTTY);
    } while (fd < 0 && errno == EINTR);
    if (fd < 0) throw file_error(errno, "cannot open for writing", s.target);
    s.attach(fd);
    return;
  }

  const fs::path parent = resolved.parent_path().empty() ? fs::path(".") : resolved.parent_path();
  std::error_code ec;
  s.dir = fs::canonical(parent, ec);
  if (ec) throw file_error(ec.value(), "cannot create a temporary file for", s.target);
  s.resolved = s.dir / base;
  remove_stale_temporaries(s.dir, base);
  std::string head = temp_head(base);
  head.append(std::to_string(::getpid())).append("-");
  for (int attempt = 0; attempt < 100; ++attempt) {
    fs::path temp = s.dir / (head + random_salt());
    const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) {
      s.temp = std::move(temp);
      s.attach(fd);
      return;
    }
    if (errno != EEXIST) throw file_error(errno, "cannot create a temporary file for", s.target);
  }
  throw file_error(EEXIST, "cannot find a free temporary name for", s.target);
}

AtomicFile AtomicFile::standard_output() {
  // Output already printed through stdio must come first.
  std::fflush(stdout);
  AtomicFile f;
  f.state_->target = "-";
  f.state_->resolved = "/dev/stdout";
  f.state_->kind = OutputKind::standard_output;
  f.state_->attach(STDOUT_FILENO);
  return f;
}

AtomicFile::AtomicFile(AtomicFile&&) noexcept = default;
AtomicFile& AtomicFile::operator=(AtomicFile&& other) noexcept {
  if (this != &other) {
    if (state_ && !state_->committed) state_->discard();
    state_ = std::move(other.state_);
  }
  return *this;
}

AtomicFile::~AtomicFile() {
  if (state_ && !state_->committed) state_->discard();
}

std::ostream& AtomicFile::stream() {
  if (!state_ || !state_->out) throw std::logic_error("AtomicFile::stream after finish");
  return *state_->out;
}

void AtomicFile::finish() {
  if (!state_ || state_->finished || !state_->out) throw std::logic_error("AtomicFile::finish called twice");
  State& s = *state_;
  s.out->flush();
  if (!*s.out) {
    const int err = s.buf->error() != 0 ? s.buf->error() : EIO;
    s.discard();
    throw file_error(err, "cannot write", s.target);
  }
  if (is_staged(s.kind)) {
    // The mode (and owner) of the file as it is now, not as it was when the write began.
    struct stat st {};
    if (::stat(s.resolved.c_str(), &st) == 0 && S_ISREG(st.st_mode)) {
      // fchown first: it may clear the set-user-ID bits that fchmod then restores.
      if (::geteuid() == 0 && ::fchown(s.fd, st.st_uid, st.st_gid) != 0) {
        // Best effort: the content matters more than its owner (e.g. a file system without owners).
      }
      if (::fchmod(s.fd, st.st_mode & 07777) != 0 && errno != EPERM && errno != ENOTSUP && errno != EOPNOTSUPP) {
        const int err = errno;
        s.discard();
        throw file_error(err, "cannot set the mode of the temporary file for", s.target);
      }
    }
    if (::fsync(s.fd) != 0) {
      const int err = errno;
      s.discard();
      throw file_error(err, "cannot sync", s.target);
    }
  }
  s.out.reset();
  s.buf.reset();
  if (s.kind != OutputKind::standard_output && s.fd >= 0) {
    const int fd = s.fd;
    s.fd = -1;
    if (::close(fd) != 0 && errno != EINTR) {
      const int err = errno;
      s.discard();
      throw file_error(err, "cannot close", s.target);
    }
  }
  s.fd = -1;
  s.finished = true;
}

void AtomicFile::publish() {
  if (!state_ || !state_->finished || state_->committed)
    throw std::logic_error("AtomicFile::publish before finish or twice");
  State& s = *state_;
  if (is_staged(s.kind) && ::rename(s.temp.c_str(), s.resolved.c_str()) != 0) {
    const int err = errno;
    s.discard();
    throw file_error(err, "cannot rename the temporary file to", s.target);
  }
  s.committed = true;
}

void AtomicFile::commit() {
  finish();
  publish();
  if (is_staged(state_->kind)) fsync_directory(state_->dir);
}

bool AtomicFile::committed() const noexcept { return state_ && state_->committed; }
const fs::path& AtomicFile::target() const noexcept { return state_->target; }
const fs::path& AtomicFile::resolved_target() const noexcept { return state_->resolved; }
const fs::path& AtomicFile::temporary_path() const noexcept { return state_->temp; }
OutputKind AtomicFile::kind() const noexcept { return state_->kind; }

// =============================================================================================
// OutputSet
// =============================================================================================

AtomicFile& OutputSet::stage(const fs::path& target) { return add(AtomicFile(target)); }

AtomicFile& OutputSet::add(AtomicFile file) {
  if (committed_) throw std::logic_error("OutputSet::add after commit_all");
  // Two staged files for one target would publish one over the other: that is the caller's bug.
  // Devices are exempt (two outputs may both go to /dev/null), and so is stdout.
  for (const auto& f : files_) {
    if (is_staged(f->kind()) && f->resolved_target() == file.resolved_target()) {
      throw std::invalid_argument("OutputSet: '" + file.target().string() + "' and '" + f->target().string() +
                                  "' are the same file");
    }
  }
  files_.push_back(std::make_unique<AtomicFile>(std::move(file)));
  return *files_.back();
}

void OutputSet::commit_all() {
  if (committed_) throw std::logic_error("OutputSet::commit_all called twice");
  try {
    publish_in_order();
  } catch (...) {
    // Every temporary not yet renamed goes at once, not when the set is destroyed.
    files_.clear();
    throw;
  }
  committed_ = true;
}

void OutputSet::publish_in_order() {
  for (const auto& f : files_) f->finish();
  if (files_.empty()) return;
  AtomicFile& index = *files_.back();
  std::vector<fs::path> dirs;
  for (const auto& f : files_) {
    if (!is_staged(f->kind())) continue;
    const fs::path dir = f->resolved_target().parent_path();
    if (std::find(dirs.begin(), dirs.end(), dir) == dirs.end()) dirs.push_back(dir);
  }
  if (files_.size() > 1 && is_staged(index.kind())) {
    struct stat st {};
    if (::lstat(index.resolved_target().c_str(), &st) == 0 && S_ISREG(st.st_mode)) {
      if (::unlink(index.resolved_target().c_str()) != 0 && errno != ENOENT) {
        throw file_error(errno, "cannot remove the old", index.target());
      }
      fsync_directory(index.resolved_target().parent_path());
    }
  }
  for (std::size_t i = 0; i + 1 < files_.size(); ++i) files_[i]->publish();
  for (const fs::path& dir : dirs) fsync_directory(dir);
  index.publish();
  if (is_staged(index.kind())) fsync_directory(index.resolved_target().parent_path());
}

}  // namespace hamilton::io
