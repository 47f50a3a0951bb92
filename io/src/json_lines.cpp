#include <hamilton/internal/json_lines.hpp>
#include <hamilton/internal/text.hpp>

#include <hamilton/io/csv.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <iterator>
#include <optional>
#include <unordered_set>
#include <vector>

namespace hamilton::internal {

namespace {

using json = nlohmann::json;

// =============================================================================================
// dataset.json: parsing with line numbers.
//
// nlohmann's DOM keeps no positions, so the document is built through the SAX interface from an
// input iterator that counts lines. At each SAX callback the lexer has consumed the token (and,
// for a number, one character after it), so "the line of the last non-blank character consumed"
// is the line of the token. The line of every value is recorded under its JSON pointer.
// Members the caller does not want (unknown keys) are walked without building anything: a
// 16 MiB array under an unknown key would otherwise take over a gigabyte (about 90 bytes of DOM
// and line map per byte of "0,"), which no reader of a few dozen known keys needs.
// =============================================================================================

struct LineCounter {
  std::size_t line = 1;
  std::size_t token_line = 1;
};

class CountingIterator {
 public:
  using iterator_category = std::input_iterator_tag;
  using value_type = char;
  using difference_type = std::ptrdiff_t;
  using pointer = const char*;
  using reference = const char&;

  CountingIterator(const char* p, LineCounter* counter) : p_(p), counter_(counter) {}
  reference operator*() const { return *p_; }
  CountingIterator& operator++() {
    const char c = *p_;
    if (c == '\n') {
      ++counter_->line;
    } else if (c != ' ' && c != '\t' && c != '\r') {
      counter_->token_line = counter_->line;
    }
    ++p_;
    return *this;
  }
  CountingIterator operator++(int) {
    CountingIterator old = *this;
    ++*this;
    return old;
  }
  friend bool operator==(const CountingIterator& a, const CountingIterator& b) { return a.p_ == b.p_; }
  friend bool operator!=(const CountingIterator& a, const CountingIterator& b) { return a.p_ != b.p_; }

 private:
  const char* p_;
  LineCounter* counter_;
};

}  // namespace

std::string escape_pointer_token(const std::string& key) {
  std::string out;
  for (const char c : key) {
    if (c == '~') {
      out += "~0";
    } else if (c == '/') {
      out += "~1";
    } else {
      out += c;
    }
  }
  return out;
}

namespace {

struct JsonSyntaxError {
  std::size_t line = 0;
  std::string message;
};

class DomBuilder final : public nlohmann::json_sax<json> {
 public:
  DomBuilder(std::string_view text, const LineCounter* counter, const KeepMember& keep)
      : text_(text), counter_(counter), keep_(keep) {}

  bool null() override { return put(json(nullptr), false); }
  bool boolean(bool v) override { return put(json(v), false); }
  bool number_integer(number_integer_t v) override { return put(json(v), false); }
  bool number_unsigned(number_unsigned_t v) override { return put(json(v), false); }
  bool number_float(number_float_t v, const string_t&) override { return put(json(v), false); }
  bool string(string_t& v) override { return put(json(std::move(v)), false); }
  bool binary(binary_t&) override { return fail_here("binary values are not JSON"); }
  bool start_object(std::size_t) override { return open(true); }
  bool key(string_t& k) override {
    Open& o = open_.back();
    const bool kept_object = skip_depth_ == 0;
    if ((kept_object && stack_.back()->contains(k)) || o.keys.contains(k)) {
      return fail_here(fmt::format("duplicate key {}", internal::quote(k)));
    }
    // A kept object's kept members are in the document, where the check above finds them; only
    // the others need remembering.
    skip_value_ = !kept_object || (keep_ && !keep_(paths_.back(), k));
    if (skip_value_) {
      if (!count()) return false;
      o.keys.insert(k);
    }
    key_ = std::move(k);
    return true;
  }
  bool end_object() override { return close(); }
  bool start_array(std::size_t) override { return open(false); }
  bool end_array() override { return close(); }
  bool parse_error(std::size_t position, const std::string&, const nlohmann::detail::exception& ex) override {
    // position is 1-based: the byte at which the lexer stopped. Its line counts the line breaks
    // before that byte.
    const std::size_t end = std::min(position > 0 ? position - 1 : 0, text_.size());
    const std::size_t line =
        1 + static_cast<std::size_t>(std::count(text_.begin(), text_.begin() + static_cast<std::ptrdiff_t>(end), '\n'));
    // nlohmann's text is "[json.exception.parse_error.101] parse error at line L, column C: why";
    // keep only "why" and the column, since the line is in our own prefix.
    std::string what = ex.what();
    if (const auto b = what.find("] "); b != std::string::npos) what.erase(0, b + 2);
    std::string column;
    if (const auto at = what.find("parse error at line "); at == 0) {
      const auto colon = what.find(": ");
      const auto col = what.find("column ");
      if (col != std::string::npos && colon != std::string::npos && col < colon) {
        column = what.substr(col, colon - col);
      }
      if (colon != std::string::npos) what.erase(0, colon + 2);
    }
    error_ = JsonSyntaxError{line, "invalid JSON: " + what + (column.empty() ? "" : " (" + column + ")")};
    return false;
  }

  json& root() { return root_; }
  const std::map<std::string, std::size_t>& lines() const { return lines_; }
  const std::optional<JsonSyntaxError>& error() const { return error_; }

 private:
  // An open array or object, kept or skipped: the keys it must remember for the duplicate check.
  struct Open {
    std::unordered_set<std::string> keys;
  };

  bool skipping() const { return skip_depth_ > 0 || skip_value_; }

  bool open(bool object) {
    if (open_.size() >= io::kMaxJsonDepth) return fail_here(fmt::format("nested deeper than {} levels", io::kMaxJsonDepth));
    if (skipping()) {
      skip_value_ = false;
      ++skip_depth_;
    } else if (!put(object ? json::object() : json::array(), true)) {
      return false;
    }
    open_.emplace_back();
    return true;
  }
  bool close() {
    held_ -= open_.back().keys.size();
    open_.pop_back();
    if (skip_depth_ > 0) {
      --skip_depth_;
    } else {
      stack_.pop_back();
      paths_.pop_back();
    }
    return true;
  }
  bool count() {
    if (++held_ > io::kMaxJsonNodes) {
      return fail_here(fmt::format("more than {} values to hold (the known keys' values and the keys of open objects)",
                                   io::kMaxJsonNodes));
    }
    return true;
  }
  bool put(json&& value, bool container) {
    if (skipping()) {
      // A scalar inside a member that is not kept (containers are counted in open()).
      skip_value_ = false;
      return true;
    }
    if (!count()) return false;
    std::string path;
    json* slot = nullptr;
    if (stack_.empty()) {
      root_ = std::move(value);
      slot = &root_;
    } else {
      json& parent = *stack_.back();
      if (parent.is_array()) {
        path = paths_.back() + "/" + std::to_string(parent.size());
        parent.push_back(std::move(value));
        slot = &parent.back();
      } else {
        path = paths_.back() + "/" + escape_pointer_token(key_);
        slot = &parent[key_];
        *slot = std::move(value);
      }
    }
    lines_[path] = counter_->token_line;
    if (container) {
      stack_.push_back(slot);
      paths_.push_back(std::move(path));
    }
    return true;
  }
  bool fail_here(std::string message) {
    error_ = JsonSyntaxError{counter_->token_line, std::move(message)};
    return false;
  }

  std::string_view text_;
  const LineCounter* counter_;
  const KeepMember& keep_;
  json root_;
  std::vector<json*> stack_;        // the open kept containers
  std::vector<std::string> paths_;  // their JSON pointers
  std::vector<Open> open_;          // every open container, kept or skipped
  std::size_t skip_depth_ = 0;      // open containers inside a member that is not kept
  bool skip_value_ = false;         // the next value belongs to a member that is not kept
  std::size_t held_ = 0;            // values kept plus keys remembered
  std::string key_;
  std::map<std::string, std::size_t> lines_;
  std::optional<JsonSyntaxError> error_;
};

}  // namespace

LocatedJson parse_located_json(std::string_view text, const std::string& file_name, const KeepMember& keep) {
  if (text.empty()) throw InputError(file_name, 1, "empty file (expected a JSON object)");
  if (text.size() > io::kMaxJsonBytes) {
    throw InputError(file_name, 0, fmt::format("file larger than {} bytes", io::kMaxJsonBytes));
  }
  LineCounter counter;
  DomBuilder builder(text, &counter, keep);
  bool ok = false;
  try {
    ok = json::sax_parse(CountingIterator(text.data(), &counter), CountingIterator(text.data() + text.size(), &counter),
                         &builder, json::input_format_t::json, /*strict=*/true, /*ignore_comments=*/false);
  } catch (const json::exception& e) {
    throw InputError(file_name, counter.line, std::string("invalid JSON: ") + e.what());
  }
  if (!ok || builder.error()) {
    if (builder.error()) throw InputError(file_name, builder.error()->line, builder.error()->message);
    throw InputError(file_name, counter.line, "invalid JSON");
  }
  return LocatedJson{std::move(builder.root()), builder.lines()};
}

}  // namespace hamilton::internal
