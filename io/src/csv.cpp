#include <hamilton/io/csv.hpp>
#include <hamilton/io/file_checks.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/internal/text.hpp>

#include <fast_float/fast_float.h>
#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <fcntl.h>
#include <unistd.h>
#include <cmath>
#include <cstring>
#include <istream>
#include <iterator>
#include <system_error>
#include <utility>

namespace hamilton::io::csv {

NumberError parse_number(std::string_view text, double& value) {
  if (text.empty()) return NumberError::empty;
  const char* first = text.data();
  const char* last = first + text.size();
  const auto [ptr, ec] = fast_float::from_chars(first, last, value, fast_float::chars_format::general);
  if (ec == std::errc::result_out_of_range) return NumberError::out_of_range;
  if (ec != std::errc() || ptr != last) return NumberError::syntax;
  // fast_float accepts "nan", "inf" and "infinity"; and, depending on its version, returns an
  // infinity without an error code for decimal overflow such as "1e400". Tell the two apart so
  // the message says what the user wrote.
  if (std::isnan(value)) return NumberError::non_finite;
  if (std::isinf(value)) {
    const char c = text.front() == '-' ? (text.size() > 1 ? text[1] : '\0') : text.front();
    return (c == 'i' || c == 'I') ? NumberError::non_finite : NumberError::out_of_range;
  }
  return NumberError::none;
}

std::optional<std::string> text_field_problem(std::string_view text, bool allow_empty) {
  if (text.empty()) {
    if (allow_empty) return std::nullopt;
    return std::string("empty");
  }
  if (text.front() == '"') return std::string("quoted fields are not supported");
  for (const char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == ',') return std::string("contains ','");
    if (c == '"') return std::string("contains '\"'");
    if (c < 0x20 || c == 0x7F) return fmt::format("contains the control character \\x{:02X}", c);
  }
  if (text.front() == ' ' || text.back() == ' ') return std::string("has leading or trailing spaces");
  return std::nullopt;
}

void append_number(std::string& out, double value) { fmt::format_to(std::back_inserter(out), "{}", value); }

namespace {

std::string join(const std::vector<std::string>& names) {
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += ',';
    out += names[i];
  }
  return out;
}

constexpr std::string_view kBareCrMessage = "line ends with a bare CR (old Mac line ends); use LF or CRLF line ends";

bool contains(const std::vector<std::string>& names, std::string_view name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

}  // namespace

Reader::OwnedFile& Reader::OwnedFile::operator=(OwnedFile&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(o.fd_, -1);
  }
  return *this;
}

Reader::OwnedFile::~OwnedFile() {
  if (fd_ >= 0) ::close(fd_);
}

Reader::Reader(std::istream& in, std::string file_name) : in_(&in), file_name_(std::move(file_name)) {}

Reader Reader::open(const std::filesystem::path& file) {
  // stat before open: opening a FIFO blocks until a writer appears, and a directory would open and
  // then fail on the first read.
  check_regular_input(file);
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    std::string why = "cannot open file";
    if (err != 0) why.append(": ").append(std::strerror(err));
    throw InputError(file.string(), 0, why);
  }
  OwnedFile owned(fd);
  // A hint only: the kernel may read further ahead of a file read from start to end.
  (void)::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
  return Reader(std::move(owned), file.string());
}

Reader::Reader(OwnedFile file, std::string file_name) : file_(std::move(file)), file_name_(std::move(file_name)) {}

Reader::Reader(Reader&&) noexcept = default;
Reader& Reader::operator=(Reader&&) noexcept = default;
Reader::~Reader() = default;

std::size_t Reader::read_block(std::size_t at) {
  char* const dst = buf_.get() + at;
  if (in_ != nullptr) {
    std::streambuf* sb = in_->rdbuf();
    if (sb == nullptr) return 0;
    return static_cast<std::size_t>(std::max<std::streamsize>(sb->sgetn(dst, kReadBlock), 0));
  }
  // As a filebuf's sgetn: whole blocks until the end of the file, so the blocks (and with them
  // which bytes the long-line check below looks at) are the same as for a stream. A read error
  // ends the input, as it does for a stream.
  std::size_t got = 0;
  while (got < kReadBlock) {
    const ssize_t n = ::read(file_.get(), dst + got, kReadBlock - got);
    if (n > 0) {
      got += static_cast<std::size_t>(n);
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else {
      break;
    }
  }
  return got;
}

bool Reader::read_line() {
  if (!buf_) buf_ = std::make_unique<char[]>(kMaxLineLength + kReadBlock);
  char* const buf = buf_.get();
  std::size_t start = pos_;  // the line's first byte
  for (;;) {
    if (pos_ == end_) {
      // The line so far (at most kMaxLineLength bytes, checked below) moves to the front, and the
      // next block follows it, so that a line is always contiguous.
      const std::size_t carry = end_ - start;
      if (carry > 0 && start > 0) std::memmove(buf, buf + start, carry);
      start = 0;
      pos_ = end_ = carry;
      end_ += read_block(carry);
      if (end_ == carry) {
        if (carry == 0) return false;
        ++line_;
        // A '\r' before the end: the file uses CR alone as its line break, and there is no '\n'.
        const void* cr = std::memchr(buf, '\r', carry);
        if (cr != nullptr && static_cast<const char*>(cr) + 1 < buf + carry) fail(kBareCrMessage);
        fail("truncated last line (no line break at the end of the file)");
      }
    }
    const char* begin = buf + pos_;
    const std::size_t available = end_ - pos_;
    const void* nl = std::memchr(begin, '\n', available);
    const std::size_t take = nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - begin) : available;
    if (pos_ - start + take > kMaxLineLength) {
      ++line_;
      // Old Mac files end lines with CR alone: to a reader that splits at '\n' they are one long line.
      if (std::memchr(buf + start, '\r', pos_ - start + take) != nullptr) fail(kBareCrMessage);
      fail(fmt::format("line longer than {} bytes", kMaxLineLength));
    }
    pos_ += take;
    if (nl) break;
  }
  line_begin_ = start;
  line_end_ = pos_;
  ++pos_;  // the '\n'
  ++line_;
  // "\r\n" line ends are tolerated: files edited on Windows are common and unambiguous.
  if (line_end_ > line_begin_ && buf[line_end_ - 1] == '\r') --line_end_;
  return true;
}

void Reader::read_header(const HeaderSpec& spec) {
  if (header_read_) throw std::logic_error("csv::Reader::read_header called twice");
  header_read_ = true;
  const std::string expected = "expected header '" + join(spec.required) + "'";
  if (!read_line()) {
    line_ = 1;
    fail("empty file (" + expected + ")");
  }
  const std::string_view header = line_text();
  if (header.size() >= 3 && header.compare(0, 3, "\xEF\xBB\xBF") == 0) {
    fail("the file starts with a UTF-8 byte-order mark; remove it (" + expected + ")");
  }
  if (header.empty()) fail("empty header line (" + expected + ")");

  columns_.clear();
  std::size_t begin = 0;
  for (;;) {
    const std::size_t comma = header.find(',', begin);
    const std::size_t end = comma == std::string_view::npos ? header.size() : comma;
    columns_.emplace_back(header.substr(begin, end - begin));
    if (comma == std::string_view::npos) break;
    begin = comma + 1;
  }

  double probe = 0.0;
  if (parse_number(columns_.front(), probe) == NumberError::none) {
    fail("missing header: line 1 starts with a number (" + expected + ")");
  }
  for (std::size_t i = 0; i < columns_.size(); ++i) {
    const std::string& name = columns_[i];
    if (name.empty()) fail(fmt::format("empty column name (column {}) in the header", i + 1));
    if (const auto problem = text_field_problem(name)) {
      fail(fmt::format("invalid column name {}: {}", internal::quote(name), *problem));
    }
    if (std::find(columns_.begin(), columns_.begin() + static_cast<std::ptrdiff_t>(i), name) !=
        columns_.begin() + static_cast<std::ptrdiff_t>(i)) {
      fail(fmt::format("duplicate column '{}' in the header", name));
    }
  }
  for (std::size_t i = 0; i < spec.required.size(); ++i) {
    if (i >= columns_.size()) fail(fmt::format("missing column '{}' ({})", spec.required[i], expected));
    if (columns_[i] != spec.required[i]) {
      if (contains(columns_, spec.required[i])) {
        fail(fmt::format("column {} is '{}', expected '{}' (the first columns must be in the order '{}')",
                         i + 1, columns_[i], spec.required[i], join(spec.required)));
      }
      fail(fmt::format("missing column '{}': column {} is '{}' ({})", spec.required[i], i + 1, columns_[i],
                       expected));
    }
  }
  for (std::size_t i = spec.required.size(); i < columns_.size(); ++i) {
    const std::string& name = columns_[i];
    if (contains(spec.optional, name) || spec.allow_extra) continue;
    if (spec.optional.empty()) {
      fail(fmt::format("unknown column '{}' ({}, with no further columns)", name, expected));
    }
    fail(fmt::format("unknown column '{}' (after '{}' only these may follow, in any order: {})", name,
                     join(spec.required), join(spec.optional)));
  }
  may_be_empty_.assign(columns_.size(), false);
  for (std::size_t i = 0; i < columns_.size(); ++i) may_be_empty_[i] = contains(spec.may_be_empty, columns_[i]);
  field_begin_.reserve(columns_.size() + 1);
}

std::optional<std::size_t> Reader::column(std::string_view name) const {
  const auto it = std::find(columns_.begin(), columns_.end(), name);
  if (it == columns_.end()) return std::nullopt;
  return static_cast<std::size_t>(it - columns_.begin());
}

bool Reader::next() {
  if (!header_read_) throw std::logic_error("csv::Reader::next called before read_header");
  if (!read_line()) return false;
  split();
  return true;
}

void Reader::split() {
  const std::string_view text = line_text();
  if (text.empty()) fail(fmt::format("blank line (expected {} fields)", columns_.size()));

  field_begin_.clear();
  field_begin_.push_back(0);
  std::size_t pos = 0;
  while ((pos = text.find(',', pos)) != std::string_view::npos) {
    ++pos;
    field_begin_.push_back(pos);
    // Stop counting early: a line can hold up to kMaxLineLength commas.
    if (field_begin_.size() > columns_.size()) break;
  }
  if (field_begin_.size() != columns_.size()) {
    const std::size_t found = field_begin_.size() > columns_.size()
                                  ? static_cast<std::size_t>(std::count(text.begin(), text.end(), ',')) + 1
                                  : field_begin_.size();
    fail(fmt::format("wrong column count: expected {} fields ({}), found {}", columns_.size(), join(columns_),
                     found));
  }
  field_begin_.push_back(text.size() + 1);  // as if a ',' followed the last field
  for (std::size_t i = 0; i < columns_.size(); ++i) {
    if (!may_be_empty_[i] && field_begin_[i + 1] - field_begin_[i] == 1) fail(i, "empty field");
  }
}

bool Reader::next_parsed(std::span<const FieldKind> kinds, double* numbers, std::string_view* texts) {
  // Nothing is consumed until the whole record has been accepted: on any doubt the caller's next()
  // reads the same bytes again the general way. What is accepted here is a subset of what next()
  // with number() / text() accepts, field for field:
  //  * a number: fast_float's longest number at the field's start, finite, followed by ',' (or the
  //    line end for the last field). Fields cannot contain ',', so that number is the whole field,
  //    and fast_float reads a number the same whatever follows it: parse_number gives this value.
  //  * a text: bytes up to ',' or the line end without '"', ',' or a control character, not
  //    starting or ending with a space, non-empty unless the column may be empty.
  //  * the line: "\n" or "\r\n" inside the read block, at most kMaxLineLength bytes before the
  //    "\n", so read_line would find the same line without an error.
  if (pos_ == end_ || kinds.size() != columns_.size() || kinds.empty()) return false;
  const char* const buf = buf_.get();
  const char* const first = buf + pos_;
  const char* const last = buf + end_;
  const char* p = first;
  const std::size_t n = kinds.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (kinds[i] == FieldKind::number) {
      double v;
      const auto r = fast_float::from_chars(p, last, v, fast_float::chars_format::general);
      if (r.ec != std::errc() || r.ptr == last || !std::isfinite(v)) return false;
      numbers[i] = v;
      p = r.ptr;
    } else {
      const char* q = p;
      while (q != last) {
        const auto c = static_cast<unsigned char>(*q);
        if (c == ',' || c == '\n') break;
        if (c == '\r' && q + 1 != last && q[1] == '\n' && i + 1 == n) break;
        if (c < 0x20 || c == '"' || c == 0x7F) return false;
        ++q;
      }
      if (q == last) return false;
      if (q == p) {
        if (!may_be_empty_[i]) return false;
      } else if (*p == ' ' || q[-1] == ' ') {
        return false;
      }
      texts[i] = std::string_view(p, static_cast<std::size_t>(q - p));
      p = q;
    }
    // p is at the field's end, before the end of the block.
    if (i + 1 < n) {
      if (*p != ',') return false;
      ++p;
    }
  }
  const char* text_end = p;
  if (*p == '\r') {
    ++p;
    if (p == last) return false;
  }
  if (*p != '\n' || static_cast<std::size_t>(p - first) > kMaxLineLength) return false;
  line_begin_ = pos_;
  line_end_ = static_cast<std::size_t>(text_end - buf);
  pos_ = static_cast<std::size_t>(p - buf) + 1;
  ++line_;
  return true;
}

std::string_view Reader::field(std::size_t i) const {
  const std::size_t b = field_begin_[i];
  const std::size_t e = field_begin_[i + 1] - 1;
  return line_text().substr(b, e - b);
}

double Reader::number(std::size_t i) const {
  const std::string_view text = field(i);
  double value = 0.0;
  switch (parse_number(text, value)) {
    case NumberError::none:
      return value;
    case NumberError::empty:
      fail(i, "empty field");
    case NumberError::non_finite:
      fail(i, "NaN/Inf is not allowed: " + internal::quote(text));
    case NumberError::out_of_range:
      fail(i, "number out of the range of a double: " + internal::quote(text));
    case NumberError::syntax:
      break;
  }
  if (text.front() == ' ' || text.back() == ' ' || text.front() == '\t' || text.back() == '\t') {
    fail(i, "not a number (no spaces are allowed around a field): " + internal::quote(text));
  }
  fail(i, "not a number: " + internal::quote(text));
}

std::string_view Reader::text(std::size_t i) const {
  const std::string_view value = field(i);
  if (const auto problem = text_field_problem(value, may_be_empty_[i])) fail(i, *problem + ": " + internal::quote(value));
  return value;
}

void Reader::fail(std::string_view message) const { throw InputError(file_name_, line_, std::string(message)); }

void Reader::fail(std::size_t column, std::string_view message) const {
  throw InputError(file_name_, line_, fmt::format("column '{}': {}", columns_[column], message));
}

}  // namespace hamilton::io::csv
