#pragma once
// JSON text of values that may hold a user's bytes (file names are bytes, not
// UTF-8): invalid UTF-8 becomes U+FFFD instead of an exception from dump().
// Include only from .cpp files that already use nlohmann-json.
#include <nlohmann/json.hpp>
#include <string>

namespace svodag {

inline std::string jsonText(const nlohmann::json& value, int indent = -1) {
  return value.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace svodag
