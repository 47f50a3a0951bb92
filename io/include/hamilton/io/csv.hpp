// hamilton — the strict CSV dialect shared by every CSV file the project reads or writes
// (gyro.csv, stars.csv, truth.csv, estimate output, and any other tabular input).
//
// The dialect (docs/dataset-format.md states it for users):
//   * Line 1 is a header of column names; every later line is one record. Lines are numbered
//     from 1, the header included, and every error names FILE:LINE.
//   * Fields are separated by ',' and are never quoted: a field cannot contain ',' or a line
//     break, and a field that starts with '"' is rejected. There are no comments and no blank
//     lines; a blank line is an error, not a separator.
//   * Every line, the last one included, ends with '\n'. A last line without it is reported as
//     truncated (a writer that stopped midway). "\r\n" is tolerated (the '\r' is dropped); a '\r'
//     anywhere else is an invalid character, and a file whose lines end with '\r' alone (old Mac
//     line ends) is reported as such ("line ends with a bare CR ...") at its first such line.
//   * A UTF-8 byte-order mark is rejected (it would silently corrupt the first column name).
//   * Every record has exactly as many fields as the header. Fields are empty only in the
//     columns a reader declares as "may be empty".
//   * Numbers are decimal or scientific ("1", "-0.25", "1.5e-7", "1E+3"), parsed with
//     fast_float; the whole field must be a number: no surrounding spaces, no leading '+',
//     no hexadecimal, no "nan"/"inf" and no values that overflow a double.
//   * A line is at most kMaxLineLength bytes, so a reader's memory is bounded whatever the input.
//
// Readers stream: a Reader holds one read block (kReadBlock) and the part of one line that began in
// the previous block, so memory does not grow with the file length. Records are parsed in place in
// that block (no copy of a line or a field), and a file the Reader opened itself is read with
// plain read() calls.
// Speed: next_parsed() reads a record of a fixed shape (a number or a text per column) in one pass
// over its bytes, for the sensor readers; the general next() is the reference of what is accepted,
// and next_parsed() gives up (consuming nothing) on anything it does not handle, so every error
// message comes from one place.
// Writers format numbers with the shortest decimal form that reads back to the same double
// (bit for bit, -0.0 included).
#pragma once

#include <cstddef>
#include <filesystem>
#include <iosfwd>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::io::csv {

/// Longest line a reader accepts, in bytes, without its line break.
inline constexpr std::size_t kMaxLineLength = 64 * 1024;
/// Bytes a reader takes from its stream at a time: it never holds more than this much input
/// ahead of the record it returns (plus that record's line).
inline constexpr std::size_t kReadBlock = 256 * 1024;

/// What the header of a file must look like.
struct HeaderSpec {
  /// Columns that must come first, exactly in this order.
  std::vector<std::string> required = {};
  /// Columns that may follow the required ones, in any order, each at most once.
  std::vector<std::string> optional = {};
  /// When true, any other (non-empty, unique) name is accepted after the required columns;
  /// when false, such a name is reported as an unknown column.
  bool allow_extra = false;
  /// Columns whose fields may be empty; an empty field anywhere else is an error.
  std::vector<std::string> may_be_empty = {};
};

/// Why a text is not a number (see parse_number).
enum class NumberError { none, empty, syntax, non_finite, out_of_range };

/// Parses the whole of `text` as a finite double (the dialect's number syntax, above).
/// Returns NumberError::none and sets `value` on success; on failure `value` is unspecified.
NumberError parse_number(std::string_view text, double& value);

/// Why a text cannot be written as a text field; nullopt when it can. A text field is
/// non-empty (unless `allow_empty`), has no ',', '"', control character (below 0x20, 0x7F) and no
/// leading or trailing space.
std::optional<std::string> text_field_problem(std::string_view text, bool allow_empty = false);

/// Appends the shortest decimal form of `value` that parses back to the same double
/// (fmt's "{}": e.g. "0.1", "1e-07", "-0"). Precondition: `value` is finite (the caller checks;
/// a writer never emits NaN or Inf).
void append_number(std::string& out, double value);

/// A streaming reader of one CSV file in the dialect above.
///
/// Typical use:
///   csv::Reader r = csv::Reader::open(path);
///   r.read_header({.required = {"t", "x"}});
///   while (r.next()) { double t = r.number(0); ... }
///
/// Every problem is thrown as hamilton::InputError with file name, 1-based line and, for a
/// field, the column name.
class Reader {
 public:
  /// Reads from `in`, which must outlive the reader. `file_name` is used in error messages.
  Reader(std::istream& in, std::string file_name);
  /// Opens `file` for reading. Throws InputError(file, 0, ...) when it cannot be opened or is not a
  /// regular file (check_regular_input, before anything is opened: a FIFO never blocks).
  static Reader open(const std::filesystem::path& file);

  Reader(Reader&&) noexcept;
  Reader& operator=(Reader&&) noexcept;
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;
  ~Reader();

  /// Reads and checks line 1 against `spec`. Must be called once, before next().
  /// Errors: empty file, byte-order mark, missing header (line 1 starts with a number), missing
  /// or misplaced required column, unknown or duplicate column, empty column name.
  void read_header(const HeaderSpec& spec);

  /// The column names of the header, in file order.
  const std::vector<std::string>& columns() const { return columns_; }
  /// Index of column `name`, or nullopt when the header does not have it.
  std::optional<std::size_t> column(std::string_view name) const;

  /// Reads the next record. Returns false at the end of the input (after a final '\n').
  /// Errors: truncated last line, blank line, line too long, wrong number of fields, empty field.
  bool next();

  /// What next_parsed() expects in one column.
  enum class FieldKind : unsigned char { number, text };

  /// The fast path of next() for a reader that knows the kind of every column
  /// (kinds.size() == columns().size()). When the next record is complete in the read block and in
  /// the common form — every number field one that number() accepts, every text field one that
  /// text() accepts, ended by "\n" or "\r\n", at most kMaxLineLength bytes — it consumes the record
  /// (line() advances), stores field i in numbers[i] (a number column) or texts[i] (a text column;
  /// a view into the read block, valid until the next read) and returns true: exactly the values
  /// next() with number(i) / text(i) would give, bit for bit. Otherwise it consumes nothing and
  /// returns false, and the caller calls next(), which reads the record the general way or reports
  /// what is wrong with it (at the end of a block, at the end of the input and for every bad record).
  /// field(), number() and text() refer to the previous record until split() is called.
  bool next_parsed(std::span<const FieldKind> kinds, double* numbers, std::string_view* texts);

  /// After next_parsed() returned true: splits that record into fields as next() does, so that
  /// field(), number(), text() and fail(column, ...) refer to it (a reader that finds a value out
  /// of its range reports it through the same code as for a record read by next()).
  void split();

  /// Line number of the current record (after next()), or of the header (after read_header()).
  std::size_t line() const { return line_; }
  /// Raw text of field `i` of the current record (0 ≤ i < columns().size()).
  std::string_view field(std::size_t i) const;
  /// Field `i` as a finite double; errors name the column: not a number, NaN/Inf, out of range.
  double number(std::size_t i) const;
  /// Field `i` as a text value (see text_field_problem); errors name the column.
  std::string_view text(std::size_t i) const;

  /// Throws InputError(file, line(), message).
  [[noreturn]] void fail(std::string_view message) const;
  /// Throws InputError(file, line(), "column 'NAME': " + message).
  [[noreturn]] void fail(std::size_t column, std::string_view message) const;

  const std::string& file_name() const { return file_name_; }

 private:
  // A file descriptor that the reader opened and closes.
  class OwnedFile {
   public:
    OwnedFile() = default;
    explicit OwnedFile(int fd) : fd_(fd) {}
    OwnedFile(OwnedFile&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
    OwnedFile& operator=(OwnedFile&& o) noexcept;
    OwnedFile(const OwnedFile&) = delete;
    OwnedFile& operator=(const OwnedFile&) = delete;
    ~OwnedFile();
    int get() const { return fd_; }

   private:
    int fd_ = -1;
  };

  Reader(OwnedFile file, std::string file_name);

  // Finds the next physical line in the buffer (reading blocks as needed) and sets line_begin_ /
  // line_end_ to its text; false at a clean end of input.
  bool read_line();
  // Reads up to kReadBlock bytes to buf_ + at; the count (0 at the end of the input).
  std::size_t read_block(std::size_t at);
  std::string_view line_text() const { return {buf_.get() + line_begin_, line_end_ - line_begin_}; }

  OwnedFile file_;                 // set when the reader opened the file itself (then in_ is null)
  std::istream* in_ = nullptr;     // otherwise the stream it reads
  std::string file_name_;
  std::size_t line_ = 0;
  bool header_read_ = false;
  std::vector<std::string> columns_;
  std::vector<bool> may_be_empty_;
  // The read buffer: the start of a line that began in the previous block (at most
  // kMaxLineLength bytes, moved to the front) followed by one block. Bytes [pos_, end_) are unread;
  // the current line's text is [line_begin_, line_end_) (without its line break).
  std::unique_ptr<char[]> buf_;
  std::size_t pos_ = 0;
  std::size_t end_ = 0;
  std::size_t line_begin_ = 0;
  std::size_t line_end_ = 0;
  std::vector<std::size_t> field_begin_;  // offsets from line_begin_; one past the end at back()
};

}  // namespace hamilton::io::csv
