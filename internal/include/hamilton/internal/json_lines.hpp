// Strict JSON with the source line of every value, shared by the readers of dataset.json and of
// simulator scenarios (private: implemented in hamilton::io, used by io and sim).
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <functional>
#include <map>
#include <string>
#include <string_view>

namespace hamilton::internal {

/// A parsed document and the 1-based line of every value kept, keyed by its JSON pointer (RFC 6901:
/// "" for the root, "/key/0/…" with '~' and '/' in keys escaped as "~0" and "~1").
struct LocatedJson {
  nlohmann::json root;
  std::map<std::string, std::size_t> lines;
};

/// Which object members to build: called with the JSON pointer of the enclosing object (as in
/// LocatedJson::lines) and the member's key (unescaped). A member for which it returns false is
/// parsed and checked (syntax, depth, duplicate keys) but not built: it is absent from `root` and
/// from `lines`, and its values cost no memory beyond the current nesting (the keys of each open
/// object are remembered for the duplicate check; they count towards the value limit).
/// Elements of a kept array are always kept. An empty function keeps everything.
using KeepMember = std::function<bool(std::string_view object_pointer, const std::string& key)>;

/// Parses strict JSON: no comments, no duplicate keys (also inside members that are not kept), at
/// most kMaxJsonDepth levels (also inside members that are not kept), kMaxJsonBytes bytes and
/// kMaxJsonNodes values kept plus object keys remembered (dataset.hpp). Throws
/// InputError(file_name, line, reason) otherwise, at the line of the offending token.
LocatedJson parse_located_json(std::string_view text, const std::string& file_name, const KeepMember& keep = {});

/// A key as one JSON-pointer reference token ('~' → "~0", '/' → "~1").
std::string escape_pointer_token(const std::string& key);

}  // namespace hamilton::internal
