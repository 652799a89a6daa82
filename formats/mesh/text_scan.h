#pragma once
// Scanning the text mesh formats (OBJ, OFF, ASCII PLY and STL) straight from
// a mapped file: lines, words and numbers, locale-free via std::from_chars.
#include <cstdint>
#include <string>
#include <string_view>

namespace svodag::text {

// Word separators within a line (LineReader ends lines at '\n' and at '\r').
inline bool isBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
inline bool isSpace(char c) { return isBlank(c) || c == '\n'; }

inline const char* skipBlanks(const char* p, const char* end) {
  while (p < end && isBlank(*p)) ++p;
  return p;
}
inline const char* skipSpace(const char* p, const char* end) {
  while (p < end && isSpace(*p)) ++p;
  return p;
}
inline const char* wordEnd(const char* p, const char* end) {
  while (p < end && !isSpace(*p)) ++p;
  return p;
}
// The word at `p` after any blanks (a line's keyword, say), advancing `p`
// past it; empty, with `p` at the end, when only blanks are left.
inline std::string_view nextWord(const char*& p, const char* end) {
  const char* start = skipBlanks(p, end);
  p = wordEnd(start, end);
  return std::string_view(start, static_cast<size_t>(p - start));
}

// A number at `p` that runs up to a space or `end`; a leading '+' is accepted
// and "nan"/"inf" are read as such, so that callers report them as NaN rather
// than as not-a-number. Advances `p` past it; false (p unchanged) otherwise.
bool parseDouble(const char*& p, const char* end, double& value);
// An integer at `p` (a leading '+' accepted); it may be followed by anything,
// which the caller checks. Advances `p`; false (p unchanged) otherwise.
bool parseInt(const char*& p, const char* end, int64_t& value);

// The word at `p` for a message, shortened if it is long; bytes that are
// not printable ASCII are written \xNN, so binary junk cannot garble it.
std::string quoteWord(const char* p, const char* end);

// Where the text of a file (begin, end) starts: past a UTF-8 byte-order
// mark, which some Windows tools write. UTF-16 or UTF-32 text, told by its
// byte-order mark or by NUL bytes between ASCII characters, is an error
// saying so (the readers read ASCII), named by `path`.
const char* textStart(const std::string& path, const char* begin, const char* end);

// Lines of a text, numbered from 1, ended by "\n", "\r\n" or a lone "\r"
// (classic Mac OS and some exporters). Optionally a backslash at the end of
// a line joins it to the next one (OBJ), in which case the joined line is
// numbered by its first line. A NUL byte is an error naming `path` and its
// line: no text format has one, so it is binary data (a file of zeros, a
// binary file misnamed), refused before any long line is read in full.
class LineReader {
 public:
  LineReader(const std::string& path, const char* begin, const char* end,
             bool joinContinuations = false)
      : path_(path), p_(begin), end_(end), join_(joinContinuations) {}

  // The next line without its line end; false at the end of the text.
  bool next(std::string_view& line);
  uint64_t lineNumber() const { return lineNumber_; }
  // Where the text after the line next() returned begins.
  const char* position() const { return p_; }

 private:
  const char* findNewline() const;
  [[noreturn]] void throwNul(const char* nul) const;

  std::string path_;
  const char* p_;
  const char* end_;
  bool join_;
  uint64_t lineNumber_ = 0;
  uint64_t nextLineNumber_ = 1;
  const char* newline_ = nullptr;  // the next '\n' at or after p_ (end_ if none), so a text without
                                   // one is scanned once
  std::string joined_;
};

}  // namespace svodag::text
