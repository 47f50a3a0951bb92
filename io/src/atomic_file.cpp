#include <hamilton/io/atomic_file.hpp>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <random>
#include <streambuf>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

namespace hamilton::io {
namespace {

// A minimal output buffer over a POSIX descriptor. std::ofstream gives no access to the
// descriptor, and commit() must fsync before the rename or a crash could publish an empty file.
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

std::system_error file_error(int err, const std::string& what, const std::filesystem::path& file) {
  return std::system_error(err, std::generic_category(), what + " '" + file.string() + "'");
}

std::string unique_suffix() {
  static std::atomic<unsigned long> counter{0};
  static const unsigned long salt = [] {
    std::random_device rd;
    return (static_cast<unsigned long>(rd()) << 16) ^
           static_cast<unsigned long>(std::chrono::steady_clock::now().time_since_epoch().count());
  }();
  const unsigned long n = counter.fetch_add(1, std::memory_order_relaxed);
  return std::to_string(::getpid()) + "." + std::to_string(n) + "." + std::to_string(salt % 1000000007UL);
}

}  // namespace

struct AtomicFile::State {
  std::filesystem::path target;
  std::filesystem::path temp;
  int fd = -1;
  std::unique_ptr<FdBuf> buf;
  std::unique_ptr<std::ostream> out;
  bool committed = false;

  // Closes and removes the temporary; used on every failure path and by the destructor.
  void discard() noexcept {
    out.reset();
    buf.reset();
    if (fd >= 0) {
      ::close(fd);
      fd = -1;
    }
    if (!temp.empty()) {
      ::unlink(temp.c_str());
    }
  }
};

AtomicFile::AtomicFile(std::filesystem::path target) : state_(std::make_unique<State>()) {
  state_->target = std::move(target);
  const std::filesystem::path dir = state_->target.parent_path();
  const std::string base = state_->target.filename().string();
  if (base.empty() || base == "." || base == "..") {
    throw file_error(EINVAL, "not a file name:", state_->target);
  }
  for (int attempt = 0; attempt < 100; ++attempt) {
    std::filesystem::path temp = dir / (base + ".tmp." + unique_suffix());
    const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) {
      state_->temp = std::move(temp);
      state_->fd = fd;
      state_->buf = std::make_unique<FdBuf>(fd);
      state_->out = std::make_unique<std::ostream>(state_->buf.get());
      return;
    }
    if (errno != EEXIST) throw file_error(errno, "cannot create a temporary file for", state_->target);
  }
  throw file_error(EEXIST, "cannot find a free temporary name for", state_->target);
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
  if (!state_ || !state_->out) throw std::logic_error("AtomicFile::stream after commit");
  return *state_->out;
}

void AtomicFile::commit() {
  if (!state_ || state_->committed || !state_->out) throw std::logic_error("AtomicFile::commit called twice");
  State& s = *state_;
  s.out->flush();
  if (!*s.out) {
    const int err = s.buf->error() != 0 ? s.buf->error() : EIO;
    s.discard();
    throw file_error(err, "cannot write", s.target);
  }
  if (::fsync(s.fd) != 0) {
    const int err = errno;
    s.discard();
    throw file_error(err, "cannot sync", s.target);
  }
  const int fd = s.fd;
  s.fd = -1;
  if (::close(fd) != 0) {
    const int err = errno;
    s.discard();
    throw file_error(err, "cannot close", s.target);
  }
  if (::rename(s.temp.c_str(), s.target.c_str()) != 0) {
    const int err = errno;
    s.discard();
    throw file_error(err, "cannot rename the temporary file to", s.target);
  }
  s.committed = true;
  s.out.reset();
  s.buf.reset();
  // Make the rename itself durable. Failure here cannot be undone (the new file is already
  // visible), and some file systems refuse fsync on directories, so it is not reported.
  const std::filesystem::path dir = s.target.parent_path().empty() ? "." : s.target.parent_path();
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

bool AtomicFile::committed() const noexcept { return state_ && state_->committed; }
const std::filesystem::path& AtomicFile::target() const noexcept { return state_->target; }
const std::filesystem::path& AtomicFile::temporary_path() const noexcept { return state_->temp; }

}  // namespace hamilton::io
