#include "service/http.h"

#include <algorithm>
#include <cctype>
#include <ctime>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace svodag::service::http {

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

bool equalsIgnoringCase(std::string_view a, std::string_view b) {
  return a.size() == b.size() &&
         std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) { return std::tolower((unsigned char)x) == std::tolower((unsigned char)y); });
}

// The comma-separated elements of a list field, trimmed; empty ones dropped
// (RFC 9110 §5.6.1).
std::vector<std::string_view> listElements(std::string_view field) {
  std::vector<std::string_view> out;
  while (true) {
    const size_t comma = field.find(',');
    const std::string_view element = trim(field.substr(0, comma));
    if (!element.empty()) out.push_back(element);
    if (comma == std::string_view::npos) return out;
    field.remove_prefix(comma + 1);
  }
}

// 1*DIGIT, saturating at 2^64-1 (a position that far lies past any file).
std::optional<uint64_t> digits(std::string_view s) {
  if (s.empty()) return std::nullopt;
  uint64_t v = 0;
  for (const char c : s) {
    if (c < '0' || c > '9') return std::nullopt;
    const uint64_t d = uint64_t(c - '0');
    v = v > (std::numeric_limits<uint64_t>::max() - d) / 10 ? std::numeric_limits<uint64_t>::max() : v * 10 + d;
  }
  return v;
}

struct EntityTag {
  bool weak = false;
  std::string_view quoted;  // with its quotes
};

// 1#entity-tag; nullopt when malformed.
std::optional<std::vector<EntityTag>> entityTags(std::string_view field) {
  std::vector<EntityTag> out;
  field = trim(field);
  while (!field.empty()) {
    EntityTag tag;
    if (field.substr(0, 2) == "W/") tag.weak = true, field.remove_prefix(2);
    if (field.empty() || field.front() != '"') return std::nullopt;
    const size_t close = field.find('"', 1);
    if (close == std::string_view::npos) return std::nullopt;
    tag.quoted = field.substr(0, close + 1);
    out.push_back(tag);
    field = trim(field.substr(close + 1));
    if (field.empty()) break;
    if (field.front() != ',') return std::nullopt;
    field = trim(field.substr(1));
  }
  return out;
}

// A field name is a token (RFC 9110 §5.1): no white space before the colon,
// where libmicrohttpd would keep "Content-Length " as some other field.
bool isToken(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum((unsigned char)c) || std::string_view("!#$%&'*+-.^_`|~").find(c) != std::string_view::npos;
  });
}

// A header's value in a message: quoted, and cut short (it may be 16 KiB).
std::string shown(std::string_view value) {
  return "\"" + std::string(value.substr(0, 40)) + (value.size() > 40 ? "...\"" : "\"");
}

}  // namespace

std::optional<std::vector<ByteRange>> parseRanges(std::string_view header, uint64_t size, std::string& why) {
  if (header.substr(0, 6) != "bytes=") return why = "Range must be bytes=...", std::nullopt;
  const std::vector<std::string_view> parts = listElements(header.substr(6));
  if (parts.empty()) return why = "Range names no range", std::nullopt;
  if (parts.size() > 64) return why = "more than 64 ranges", std::nullopt;
  std::vector<ByteRange> out;
  for (const std::string_view part : parts) {
    const size_t dash = part.find('-');
    const auto malformed = [&] { return why = "malformed range " + shown(part), std::nullopt; };
    if (dash == std::string_view::npos) return malformed();
    const std::string_view a = part.substr(0, dash), b = part.substr(dash + 1);
    if (a.empty()) {  // suffix: the last b bytes
      const auto suffix = digits(b);
      if (!suffix) return malformed();
      if (*suffix > 0 && size > 0) out.push_back({size - std::min(*suffix, size), size - 1});
      continue;
    }
    const auto first = digits(a);
    const auto last = b.empty() ? std::optional<uint64_t>(std::numeric_limits<uint64_t>::max()) : digits(b);
    if (!first || !last) return malformed();
    if (*last < *first) return why = "range " + shown(part) + " ends before it starts", std::nullopt;
    if (*first < size) out.push_back({*first, std::min(*last, size - 1)});
  }
  // Overlapping or touching ranges are sent once (RFC 9110 allows it): a
  // request cannot ask for more bytes than the file has.
  std::vector<ByteRange> sorted = out;
  std::sort(sorted.begin(), sorted.end(), [](const ByteRange& x, const ByteRange& y) { return x.first < y.first; });
  bool overlap = false;
  for (size_t i = 1; i < sorted.size(); ++i) overlap = overlap || sorted[i].first <= sorted[i - 1].last + 1;
  if (!overlap) return out;
  std::vector<ByteRange> merged;
  for (const ByteRange& r : sorted) {
    if (!merged.empty() && r.first <= merged.back().last + 1) merged.back().last = std::max(merged.back().last, r.last);
    else merged.push_back(r);
  }
  return merged;
}

bool otherRangeUnit(std::string_view header) {
  return header.find('=') != std::string_view::npos && header.substr(0, 6) != "bytes=";
}

std::string contentRange(const ByteRange& range, uint64_t size) {
  return "bytes " + std::to_string(range.first) + "-" + std::to_string(range.last) + "/" + std::to_string(size);
}

std::string unsatisfiedRange(uint64_t size) { return "bytes */" + std::to_string(size); }

MultipartBody multipartByteranges(const std::vector<ByteRange>& ranges, uint64_t size, std::string_view boundary) {
  // RFC 2046 §5.1.1: bchars, 1..70 of them, the last not a space.
  const bool valid = !boundary.empty() && boundary.size() <= 70 && boundary.back() != ' ' &&
                     std::all_of(boundary.begin(), boundary.end(), [](char c) {
                       return std::isalnum((unsigned char)c) || std::string_view("'()+_,-./:=? ").find(c) != std::string_view::npos;
                     });
  if (!valid) throw std::invalid_argument("not a multipart boundary: " + shown(boundary));
  MultipartBody body;
  body.contentType = "multipart/byteranges; boundary=" + std::string(boundary);
  const std::string delimiter = "\r\n--" + std::string(boundary);
  for (const ByteRange& r : ranges) {
    body.parts.push_back({delimiter + "\r\nContent-Type: application/octet-stream\r\nContent-Range: " + contentRange(r, size) + "\r\n\r\n"});
    body.parts.push_back({"", r.first, r.last - r.first + 1});
  }
  body.parts.push_back({delimiter + "--\r\n"});
  for (const BodyPart& p : body.parts) body.bytes += p.text.empty() ? p.length : p.text.size();
  return body;
}

BodySlice sliceAt(const MultipartBody& body, uint64_t pos, size_t max) {
  uint64_t at = 0;
  for (const BodyPart& p : body.parts) {
    const uint64_t size = p.text.empty() ? p.length : p.text.size();
    if (pos < at + size) {
      const uint64_t within = pos - at;
      const size_t n = size_t(std::min<uint64_t>(max, size - within));
      if (!p.text.empty()) return {std::string_view(p.text).substr(size_t(within), n), 0, n};
      return {{}, p.offset + within, n};
    }
    at += size;
  }
  return {};
}

namespace {

// The instants IMF-fixdate can carry: 0001-01-01 to 9999-12-31 (4DIGIT years).
constexpr int64_t kFirstDate = -62135596800, kLastDate = 253402300799;

}  // namespace

std::string formatHttpDate(int64_t unixSeconds) {
  static constexpr const char* kDays[] = {"Sun", "Mon", "Tue", "Wed", "Thu", "Fri", "Sat"};
  static constexpr const char* kMonths[] = {"Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec"};
  const time_t t = time_t(std::clamp(unixSeconds, kFirstDate, kLastDate));
  struct tm tm;
  gmtime_r(&t, &tm);
  // Not strftime: its %Y drops the leading zeros of years before 1000.
  char text[64];
  std::snprintf(text, sizeof text, "%s, %02d %s %04d %02d:%02d:%02d GMT", kDays[tm.tm_wday], tm.tm_mday, kMonths[tm.tm_mon],
                tm.tm_year + 1900, tm.tm_hour, tm.tm_min, tm.tm_sec);
  return text;
}

std::optional<int64_t> parseHttpDate(std::string_view text) {
  const std::string s(trim(text));
  // IMF-fixdate, RFC 850, asctime (strptime in the C locale: English names),
  // each of its fixed length: a year of more digits is not a date.
  const size_t comma = s.find(',');
  const struct {
    const char* format;
    bool length;
  } forms[] = {{"%a, %d %b %Y %H:%M:%S GMT", s.size() == 29},
               {"%A, %d-%b-%y %H:%M:%S GMT", comma != std::string::npos && s.size() - comma == 24},
               {"%a %b %e %H:%M:%S %Y", s.size() == 24}};
  for (const auto& form : forms) {
    struct tm tm = {};
    const char* end = form.length ? strptime(s.c_str(), form.format, &tm) : nullptr;
    if (!end || *end != 0) continue;
    // timegm normalises 31 Feb to 3 Mar: a date that does not come back
    // the same names no real instant.
    struct tm normal = tm;
    const time_t t = timegm(&normal);
    struct tm back;
    if (!gmtime_r(&t, &back) || back.tm_year != tm.tm_year || back.tm_mon != tm.tm_mon || back.tm_mday != tm.tm_mday ||
        back.tm_hour != tm.tm_hour || back.tm_min != tm.tm_min || back.tm_sec != tm.tm_sec)
      return std::nullopt;
    return int64_t(t);
  }
  return std::nullopt;
}

std::string strongEntityTag(std::string_view opaque) {
  // etagc: %x21 / %x23-7E / obs-text (RFC 9110 §8.8.3).
  for (const char c : opaque)
    if ((unsigned char)c <= 0x20 || c == '"' || c == 0x7f) throw std::invalid_argument("not an entity-tag: " + shown(opaque));
  return "\"" + std::string(opaque) + "\"";
}

bool noneMatchHits(std::string_view field, std::string_view etag) {
  if (trim(field) == "*") return true;
  const auto tags = entityTags(field);
  if (!tags) return false;
  const std::string_view opaque = etag.substr(0, 2) == "W/" ? etag.substr(2) : etag;
  return std::any_of(tags->begin(), tags->end(), [&](const EntityTag& t) { return t.quoted == opaque; });
}

bool ifRangeHolds(std::string_view field, std::string_view etag, int64_t lastModified) {
  field = trim(field);
  if (field.substr(0, 1) == "\"" || field.substr(0, 2) == "W/") {
    const auto tags = entityTags(field);
    return tags && tags->size() == 1 && !tags->front().weak && etag.substr(0, 2) != "W/" && tags->front().quoted == etag;
  }
  const auto date = parseHttpDate(field);
  return date && *date == lastModified;
}

bool notModifiedSince(std::string_view field, int64_t lastModified) {
  const auto date = parseHttpDate(field);
  return date && lastModified <= *date;
}

bool bearerTokenMatches(std::string_view authorization, std::string_view token) {
  const std::string expected = "Bearer " + std::string(token);
  if (authorization.size() != expected.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < expected.size(); ++i) diff |= (unsigned char)(authorization[i] ^ expected[i]);
  return diff == 0;
}

size_t percentDecode(char* text) {
  const auto hex = [](char c) { return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1; };
  char* out = text;
  for (char* in = text; *in;) {
    if (in[0] == '%' && in[1] && in[2] && hex(in[1]) >= 0 && hex(in[2]) >= 0 && !(in[1] == '0' && in[2] == '0')) {
      *out++ = char(hex(in[1]) * 16 + hex(in[2]));
      in += 3;
    } else {
      *out++ = *in++;
    }
  }
  *out = 0;
  return size_t(out - text);
}

bool isMediaType(std::string_view contentType, std::string_view type) {
  return equalsIgnoringCase(trim(contentType.substr(0, contentType.find(';'))), type);
}

std::optional<uint64_t> contentLength(std::string_view value) { return digits(trim(value)); }

Answer evaluate(const Preconditions& request, std::string_view etag, int64_t lastModified) {
  if (request.ifNoneMatch ? noneMatchHits(*request.ifNoneMatch, etag)
                          : request.ifModifiedSince && notModifiedSince(*request.ifModifiedSince, lastModified))
    return Answer::NotModified;
  if (!request.range || otherRangeUnit(*request.range)) return Answer::Whole;
  if (request.ifRange && !ifRangeHolds(*request.ifRange, etag, lastModified)) return Answer::Whole;  // changed since
  return Answer::Ranges;
}

std::optional<Refusal> checkFraming(const HeaderList& headers, std::string_view version) {
  int hosts = 0;
  std::vector<std::string_view> lengths, codings;
  bool transferEncoding = false;
  // Fields the server reads once (the first): a second one is ambiguous.
  static constexpr std::string_view kSingle[] = {"Range", "If-Range", "If-Modified-Since", "Authorization", "Content-Type", "Origin"};
  int singles[std::size(kSingle)] = {};
  for (const auto& [name, value] : headers) {
    if (!isToken(name)) return Refusal{400, "the header name " + shown(name) + " is not a token"};
    // RFC 9110 §5.5: a proxy may end the line at a bare CR where
    // libmicrohttpd does not, or cut the value at a NUL.
    if (value.find_first_of(std::string_view("\r\n\0", 3)) != std::string::npos)
      return Refusal{400, "the header " + shown(name) + " holds a CR, LF or NUL byte"};
    for (size_t i = 0; i < std::size(kSingle); ++i)
      if (equalsIgnoringCase(name, kSingle[i]) && ++singles[i] > 1)
        return Refusal{400, "more than one " + std::string(kSingle[i]) + " header"};
    if (equalsIgnoringCase(name, "Host")) ++hosts;
    if (equalsIgnoringCase(name, "Content-Length")) {
      const auto values = listElements(value);
      if (values.empty()) lengths.push_back("");
      lengths.insert(lengths.end(), values.begin(), values.end());
    }
    if (equalsIgnoringCase(name, "Transfer-Encoding")) {
      transferEncoding = true;
      const auto values = listElements(value);
      codings.insert(codings.end(), values.begin(), values.end());
    }
  }
  const bool http11 = version != "HTTP/1.0";  // libmicrohttpd answers 505 to other majors
  if (http11 && hosts == 0) return Refusal{400, "an HTTP/1.1 request needs a Host header"};
  if (hosts > 1) return Refusal{400, "more than one Host header"};
  if (transferEncoding) {
    if (!lengths.empty()) return Refusal{400, "Content-Length together with Transfer-Encoding"};
    if (!http11) return Refusal{400, "Transfer-Encoding in an HTTP/1.0 request"};
    for (const std::string_view c : codings) {
      // A coding may carry parameters (";q=..."): its name is before them.
      const std::string_view name = trim(c.substr(0, c.find(';')));
      if (!equalsIgnoringCase(name, "chunked")) return Refusal{501, "transfer coding " + shown(name) + " is not supported (only chunked)"};
    }
    if (codings.size() != 1) return Refusal{400, codings.empty() ? "an empty Transfer-Encoding" : "chunked applied more than once"};
    return std::nullopt;
  }
  if (lengths.size() > 1) return Refusal{400, "more than one Content-Length"};
  if (lengths.size() == 1) {
    const auto n = digits(lengths.front());
    if (!n || lengths.front().size() > 19) return Refusal{400, "Content-Length " + shown(lengths.front()) + " is not a byte count"};
  }
  return std::nullopt;
}

}  // namespace svodag::service::http
