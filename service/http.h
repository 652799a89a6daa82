#pragma once
// The HTTP rules svodag-serve applies itself, apart from libmicrohttpd:
// byte ranges, HTTP dates, entity-tag comparison (RFC 9110) and the
// message framing checks of RFC 9112 that the library leaves out.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace svodag::service::http {

struct ByteRange {
  uint64_t first = 0, last = 0;  // inclusive
};

// The ranges of a Range header ("bytes=..."; at most 64) over a `size`-byte
// representation: nullopt when malformed (`why` says how); empty when none
// is satisfiable. Positions past 2^64-1 are valid and lie past the end.
// Overlapping or touching ranges come back merged, sorted.
std::optional<std::vector<ByteRange>> parseRanges(std::string_view header, uint64_t size, std::string& why);

// IMF-fixdate ("Sun, 06 Nov 1994 08:49:37 GMT"); parseHttpDate also takes
// the obsolete RFC 850 and asctime forms, as RFC 9110 §5.6.7 requires.
std::string formatHttpDate(int64_t unixSeconds);
std::optional<int64_t> parseHttpDate(std::string_view text);

// If-None-Match: a list of entity-tags, or "*"; weak comparison.
bool noneMatchHits(std::string_view field, std::string_view etag);
// If-Range: an entity-tag (strong comparison: a weak one never matches) or
// an HTTP date (matches only the exact Last-Modified second).
bool ifRangeHolds(std::string_view field, std::string_view etag, int64_t lastModified);
// If-Modified-Since: true when the representation is not newer than the
// date; an unparsable date is ignored (false).
bool notModifiedSince(std::string_view field, int64_t lastModified);

using HeaderList = std::vector<std::pair<std::string, std::string>>;

struct Refusal {
  unsigned status;  // 400 or 501
  std::string message;
};
// Message framing and Host (RFC 9112 §3.2, §5.1, §6): field names are
// tokens, one valid Content-Length, not both it and Transfer-Encoding, no
// transfer coding but chunked (501), exactly one Host in HTTP/1.1 (and
// later minors), no CR, LF or NUL in a field value, at most one of each
// single field the server reads (Range, If-Range, If-Modified-Since,
// Authorization, Content-Type, Origin). nullopt: the request may be read.
std::optional<Refusal> checkFraming(const HeaderList& headers, std::string_view version);

}  // namespace svodag::service::http
