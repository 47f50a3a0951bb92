// Strict JSON with the source line of every value, shared by the readers of dataset.json and of
// simulator scenarios (private: implemented in hamilton::io, used by io and sim).
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <map>
#include <string>
#include <string_view>

namespace hamilton::internal {

/// A parsed document and the 1-based line of every value, keyed by its JSON pointer (RFC 6901:
/// "" for the root, "/key/0/…" with '~' and '/' in keys escaped as "~0" and "~1").
struct LocatedJson {
  nlohmann::json root;
  std::map<std::string, std::size_t> lines;
};

/// Parses strict JSON: no comments, no duplicate keys, at most kMaxJsonDepth levels and
/// kMaxJsonBytes bytes (dataset.hpp). Throws InputError(file_name, line, reason) otherwise.
LocatedJson parse_located_json(std::string_view text, const std::string& file_name);

/// A key as one JSON-pointer reference token ('~' → "~0", '/' → "~1").
std::string escape_pointer_token(const std::string& key);

}  // namespace hamilton::internal
