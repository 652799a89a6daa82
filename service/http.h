#pragma once
// The HTTP rules svodag-serve applies itself, apart from libmicrohttpd:
// byte ranges and the multipart/byteranges body, HTTP dates, entity tags
// and their comparison (RFC 9110), percent-decoding (RFC 3986), the bearer
// token (RFC 6750) and the message framing checks of RFC 9112 that the
// library leaves out. Nothing here knows svodag or libmicrohttpd.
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
// A Range in a unit other than bytes ("items=0-3"): ignored, the whole
// representation is sent (RFC 9110 §14.2). One without '=' is malformed.
bool otherRangeUnit(std::string_view header);
// Content-Range of a part ("bytes 0-15/1000") and of a 416 ("bytes */1000").
std::string contentRange(const ByteRange& range, uint64_t size);
std::string unsatisfiedRange(uint64_t size);

// A multipart/byteranges body (RFC 9110 §14.6): literal parts (delimiters
// and part headers) between the ranges of the file, in order.
struct BodyPart {
  std::string text;                 // literal bytes; empty: a range of the file
  uint64_t offset = 0, length = 0;  // the file's bytes, when text is empty
};
struct MultipartBody {
  std::string contentType;  // "multipart/byteranges; boundary=..."
  std::vector<BodyPart> parts;
  uint64_t bytes = 0;  // the whole body
};
// `boundary` must be 1..70 of RFC 2046's bchars, not ending in a space;
// throws std::invalid_argument otherwise (it is the server's own choice).
MultipartBody multipartByteranges(const std::vector<ByteRange>& ranges, uint64_t size, std::string_view boundary);
// What lies at byte `pos` of the body: up to `max` bytes of literal text,
// or `bytes` of the file from `fileOffset`. bytes == 0: the body has ended.
struct BodySlice {
  std::string_view text;  // empty: the file
  uint64_t fileOffset = 0;
  size_t bytes = 0;
};
BodySlice sliceAt(const MultipartBody& body, uint64_t pos, size_t max);

// IMF-fixdate ("Sun, 06 Nov 1994 08:49:37 GMT"); parseHttpDate also takes
// the obsolete RFC 850 and asctime forms, as RFC 9110 §5.6.7 requires.
// Times outside the years 1..9999 (which the format cannot carry) are
// written as the nearest it can; a date naming no real day (31 Feb) or a
// field out of range does not parse.
std::string formatHttpDate(int64_t unixSeconds);
std::optional<int64_t> parseHttpDate(std::string_view text);

// A strong entity-tag: `opaque` quoted. Throws std::invalid_argument when it
// holds a byte an etagc may not (a quote, a control or a space).
std::string strongEntityTag(std::string_view opaque);

// If-None-Match: a list of entity-tags, or "*"; weak comparison.
bool noneMatchHits(std::string_view field, std::string_view etag);
// If-Range: an entity-tag (strong comparison: a weak one never matches) or
// an HTTP date (matches only the exact Last-Modified second).
bool ifRangeHolds(std::string_view field, std::string_view etag, int64_t lastModified);
// If-Modified-Since: true when the representation is not newer than the
// date; an unparsable date is ignored (false).
bool notModifiedSince(std::string_view field, int64_t lastModified);

// The conditional and range fields of a GET or HEAD, as they came.
struct Preconditions {
  std::optional<std::string> ifNoneMatch = {};  // all its lines, joined by ", "
  std::optional<std::string> ifModifiedSince = {}, range = {}, ifRange = {};
};
enum class Answer { NotModified, Whole, Ranges };
// RFC 9110 §13.2.2's order for a representation with `etag` and
// `lastModified`: If-None-Match, else If-Modified-Since (304); then the
// Range, unless If-Range no longer holds or the unit is not bytes (200).
Answer evaluate(const Preconditions& request, std::string_view etag, int64_t lastModified);

// Authorization holds exactly "Bearer TOKEN"; compared in time independent
// of where the first difference lies.
bool bearerTokenMatches(std::string_view authorization, std::string_view token);

// Decodes %XX in place (a NUL-terminated string); returns the new length.
// %00 is left as it is, so a NUL can never cut the text short; a '%' not
// followed by two hex digits is kept.
size_t percentDecode(char* text);

// Whether a Content-Type names `type` ("application/json"): compared
// without regard to case, parameters (";charset=...") ignored (RFC 9110
// §8.3.1). "application/jsonx" is another type.
bool isMediaType(std::string_view contentType, std::string_view type);

// A Content-Length that checkFraming let through: its byte count
// (saturating at 2^64-1); nullopt when it is not 1*DIGIT.
std::optional<uint64_t> contentLength(std::string_view value);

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
