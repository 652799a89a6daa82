#include "formats/mesh/text_scan.h"

#include <charconv>
#include <cstdlib>
#include <cstring>

namespace svodag::text {

namespace {

// from_chars does not take the '+' that many writers emit.
const char* skipPlus(const char* p, const char* end) {
  if (p + 1 < end && *p == '+' && p[1] != '+' && p[1] != '-') return p + 1;
  return p;
}

}  // namespace

bool parseDouble(const char*& p, const char* end, double& value) {
  const char* start = skipPlus(p, end);
  auto [stop, ec] = std::from_chars(start, end, value, std::chars_format::general);
  if (ec == std::errc::result_out_of_range) {
    // from_chars leaves the value alone on overflow and underflow; strtod
    // gives infinity or the nearest small value, as a writer would expect.
    const std::string word(start, stop);
    value = std::strtod(word.c_str(), nullptr);
  } else if (ec != std::errc()) {
    return false;
  }
  if (stop < end && !isSpace(*stop)) return false;
  p = stop;
  return true;
}

bool parseInt(const char*& p, const char* end, int64_t& value) {
  const char* start = skipPlus(p, end);
  auto [stop, ec] = std::from_chars(start, end, value);
  if (ec != std::errc()) return false;
  p = stop;
  return true;
}

std::string quoteWord(const char* p, const char* end) {
  const char* stop = wordEnd(p, end);
  constexpr size_t kLongest = 40;
  if (static_cast<size_t>(stop - p) > kLongest) return "'" + std::string(p, kLongest) + "...'";
  return "'" + std::string(p, stop) + "'";
}

bool LineReader::next(std::string_view& line) {
  if (p_ >= end_) return false;
  lineNumber_ = nextLineNumber_;
  joined_.clear();
  for (;;) {
    const char* newline = static_cast<const char*>(std::memchr(p_, '\n', static_cast<size_t>(end_ - p_)));
    const char* stop = newline ? newline : end_;
    const char* next = newline ? newline + 1 : end_;
    ++nextLineNumber_;
    if (stop > p_ && stop[-1] == '\r') --stop;
    const bool continues = join_ && stop > p_ && stop[-1] == '\\' && next < end_;
    if (!continues && joined_.empty()) {
      line = std::string_view(p_, static_cast<size_t>(stop - p_));
      p_ = next;
      return true;
    }
    joined_.append(p_, continues ? stop - 1 : stop);
    p_ = next;
    if (!continues) break;
    joined_.push_back(' ');
  }
  line = joined_;
  return true;
}

}  // namespace svodag::text
