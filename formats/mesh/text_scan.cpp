#include "formats/mesh/text_scan.h"

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <cstring>

#include "core/error.h"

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
  const bool shortened = static_cast<size_t>(stop - p) > kLongest;
  if (shortened) stop = p + kLongest;
  std::string quoted = "'";
  for (; p < stop; ++p) {
    const auto u = static_cast<unsigned char>(*p);
    if (u >= 0x20 && u < 0x7f) {
      quoted += *p;
    } else {
      static const char kHex[] = "0123456789abcdef";
      quoted += {'\\', 'x', kHex[u >> 4], kHex[u & 15]};
    }
  }
  return quoted + (shortened ? "...'" : "'");
}

const char* textStart(const std::string& path, const char* begin, const char* end) {
  const auto size = static_cast<size_t>(end - begin);
  const auto* u = reinterpret_cast<const unsigned char*>(begin);
  if (size >= 3 && u[0] == 0xEF && u[1] == 0xBB && u[2] == 0xBF) return begin + 3;
  const bool utf32 = size >= 4 && ((u[0] == 0xFF && u[1] == 0xFE && u[2] == 0 && u[3] == 0) ||
                                   (u[0] == 0 && u[1] == 0 && u[2] == 0xFE && u[3] == 0xFF));
  if (utf32)
    throw Error(ErrorKind::Input,
                path + ": UTF-32 text (byte-order mark); save it as UTF-8 or ASCII");
  if (size >= 2 && ((u[0] == 0xFF && u[1] == 0xFE) || (u[0] == 0xFE && u[1] == 0xFF)))
    throw Error(ErrorKind::Input,
                path + ": UTF-16 text (byte-order mark); save it as UTF-8 or ASCII");
  auto ascii = [](unsigned char c) { return c >= 0x20 ? c < 0x7f : isSpace(char(c)); };
  if (size >= 4 && ((u[1] == 0 && u[3] == 0 && ascii(u[0]) && ascii(u[2]) && u[0] && u[2]) ||
                    (u[0] == 0 && u[2] == 0 && ascii(u[1]) && ascii(u[3]) && u[1] && u[3])))
    throw Error(
        ErrorKind::Input,
        path + ": UTF-16 text (NUL bytes between the characters); save it as UTF-8 or ASCII");
  return begin;
}

const char* LineReader::findNewline() const {
  // Chunk by chunk, so that a NUL byte is found before a huge line is scanned to its end.
  constexpr size_t kChunk = size_t{1} << 16;
  for (const char* chunk = p_; chunk < end_; chunk += kChunk) {
    const size_t n = std::min(kChunk, static_cast<size_t>(end_ - chunk));
    const auto* newline = static_cast<const char*>(std::memchr(chunk, '\n', n));
    const size_t upTo = newline ? static_cast<size_t>(newline - chunk) : n;
    const auto* nul = static_cast<const char*>(std::memchr(chunk, '\0', upTo));
    // A NUL after a lone CR lies past the current line (a PLY header of lone-CR lines is followed
    // by a binary body): next() checks each line it gives.
    if (nul && !std::memchr(p_, '\r', static_cast<size_t>(nul - p_))) throwNul(nul);
    if (newline) return newline;
  }
  return end_;
}

void LineReader::throwNul(const char* nul) const {
  uint64_t line = nextLineNumber_;  // counted on only now, for the message
  for (const char* c = p_; c < nul; ++c)
    line += *c == '\n' || (*c == '\r' && c + 1 < end_ && c[1] != '\n');
  throw Error(ErrorKind::Input,
              path_ + ":" + std::to_string(line) + ": a NUL byte: binary data, not text");
}

bool LineReader::next(std::string_view& line) {
  if (p_ >= end_) return false;
  lineNumber_ = nextLineNumber_;
  joined_.clear();
  for (;;) {
    if (!newline_ || newline_ < p_) newline_ = findNewline();
    const char* stop = newline_;
    const char* next = newline_ < end_ ? newline_ + 1 : end_;
    if (const auto* cr =
            static_cast<const char*>(std::memchr(p_, '\r', static_cast<size_t>(stop - p_)))) {
      if (cr + 1 != newline_) next = cr + 1;  // a lone CR ends the line; "\r\n" ends at the '\n'
      stop = cr;
    }
    // Past a lone CR, findNewline left the line's NULs to here.
    if (const auto* nul =
            static_cast<const char*>(std::memchr(p_, '\0', static_cast<size_t>(stop - p_))))
      throwNul(nul);
    ++nextLineNumber_;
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
