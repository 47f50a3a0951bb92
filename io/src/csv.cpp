#include <hamilton/io/csv.hpp>
#include <hamilton/io/file_checks.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/internal/text.hpp>

#include <fast_float/fast_float.h>
#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <istream>
#include <iterator>
#include <system_error>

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

Reader::Reader(std::istream& in, std::string file_name) : in_(&in), file_name_(std::move(file_name)) {}

Reader Reader::open(const std::filesystem::path& file) {
  // stat before open: an ifstream opens a directory without complaint on Linux and then reads
  // nothing, and opening a FIFO blocks until a writer appears.
  check_regular_input(file);
  auto stream = std::make_unique<std::ifstream>(file, std::ios::binary);
  if (!stream->is_open()) {
    const int err = errno;
    std::string why = "cannot open file";
    if (err != 0) why += std::string(": ") + std::strerror(err);
    throw InputError(file.string(), 0, why);
  }
  Reader r(*stream, file.string());
  r.owned_ = std::move(stream);
  return r;
}

Reader::Reader(Reader&&) noexcept = default;
Reader& Reader::operator=(Reader&&) noexcept = default;
Reader::~Reader() = default;

bool Reader::read_line() {
  line_text_.clear();
  std::streambuf* sb = in_->rdbuf();
  if (sb == nullptr) return false;
  if (block_.size() != kReadBlock) block_.resize(kReadBlock);
  bool any = false;
  for (;;) {
    if (block_pos_ == block_end_) {
      block_pos_ = 0;
      block_end_ = static_cast<std::size_t>(std::max<std::streamsize>(sb->sgetn(block_.data(), kReadBlock), 0));
      if (block_end_ == 0) {
        if (!any) return false;
        ++line_;
        // A '\r' before the end: the file uses CR alone as its line break, and there is no '\n'.
        const std::size_t cr = line_text_.find('\r');
        if (cr != std::string::npos && cr + 1 < line_text_.size()) fail(kBareCrMessage);
        fail("truncated last line (no line break at the end of the file)");
      }
    }
    any = true;
    const char* begin = block_.data() + block_pos_;
    const std::size_t available = block_end_ - block_pos_;
    const void* nl = std::memchr(begin, '\n', available);
    const std::size_t take = nl ? static_cast<std::size_t>(static_cast<const char*>(nl) - begin) : available;
    if (line_text_.size() + take > kMaxLineLength) {
      ++line_;
      // Old Mac files end lines with CR alone: to a reader that splits at '\n' they are one long line.
      if (line_text_.find('\r') != std::string::npos || std::memchr(begin, '\r', take) != nullptr) fail(kBareCrMessage);
      fail(fmt::format("line longer than {} bytes", kMaxLineLength));
    }
    line_text_.append(begin, take);
    block_pos_ += take;
    if (nl) {
      ++block_pos_;  // the '\n'
      break;
    }
  }
  ++line_;
  // "\r\n" line ends are tolerated: files edited on Windows are common and unambiguous.
  if (!line_text_.empty() && line_text_.back() == '\r') line_text_.pop_back();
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
  if (line_text_.size() >= 3 && line_text_.compare(0, 3, "\xEF\xBB\xBF") == 0) {
    fail("the file starts with a UTF-8 byte-order mark; remove it (" + expected + ")");
  }
  if (line_text_.empty()) fail("empty header line (" + expected + ")");

  columns_.clear();
  std::size_t begin = 0;
  for (;;) {
    const std::size_t comma = line_text_.find(',', begin);
    const std::size_t end = comma == std::string::npos ? line_text_.size() : comma;
    columns_.emplace_back(line_text_, begin, end - begin);
    if (comma == std::string::npos) break;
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
  if (line_text_.empty()) fail(fmt::format("blank line (expected {} fields)", columns_.size()));

  field_begin_.clear();
  field_begin_.push_back(0);
  std::size_t pos = 0;
  while ((pos = line_text_.find(',', pos)) != std::string::npos) {
    ++pos;
    field_begin_.push_back(pos);
    // Stop counting early: a line can hold up to kMaxLineLength commas.
    if (field_begin_.size() > columns_.size()) break;
  }
  if (field_begin_.size() != columns_.size()) {
    const std::size_t found =
        field_begin_.size() > columns_.size()
            ? static_cast<std::size_t>(std::count(line_text_.begin(), line_text_.end(), ',')) + 1
            : field_begin_.size();
    fail(fmt::format("wrong column count: expected {} fields ({}), found {}", columns_.size(), join(columns_),
                     found));
  }
  field_begin_.push_back(line_text_.size() + 1);  // as if a ',' followed the last field
  for (std::size_t i = 0; i < columns_.size(); ++i) {
    if (!may_be_empty_[i] && field_begin_[i + 1] - field_begin_[i] == 1) fail(i, "empty field");
  }
  return true;
}

std::string_view Reader::field(std::size_t i) const {
  const std::size_t b = field_begin_[i];
  const std::size_t e = field_begin_[i + 1] - 1;
  return std::string_view(line_text_).substr(b, e - b);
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
