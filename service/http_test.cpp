#include "service/http.h"

#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <stdexcept>

namespace svodag::service::http {
namespace {

std::vector<std::pair<uint64_t, uint64_t>> ranges(const std::string& header, uint64_t size) {
  std::string why;
  const auto r = parseRanges(header, size, why);
  EXPECT_TRUE(r.has_value()) << header << ": " << why;
  std::vector<std::pair<uint64_t, uint64_t>> out;
  if (r)
    for (const ByteRange& b : *r) out.emplace_back(b.first, b.last);
  return out;
}

bool malformed(const std::string& header) {
  std::string why;
  return !parseRanges(header, 1000, why).has_value() && !why.empty();
}

using Pairs = std::vector<std::pair<uint64_t, uint64_t>>;

TEST(HttpRanges, FormsOfRfc9110) {
  EXPECT_EQ(ranges("bytes=0-15", 1000), (Pairs{{0, 15}}));
  EXPECT_EQ(ranges("bytes=-10", 1000), (Pairs{{990, 999}}));
  EXPECT_EQ(ranges("bytes=995-", 1000), (Pairs{{995, 999}}));
  EXPECT_EQ(ranges("bytes=0-3, 100-103", 1000), (Pairs{{0, 3}, {100, 103}}));
  EXPECT_EQ(ranges("bytes=0-99, 50-149, 0-", 1000), (Pairs{{0, 999}}));  // merged
  EXPECT_EQ(ranges("bytes=990-2000", 1000), (Pairs{{990, 999}}));        // clamped
  EXPECT_EQ(ranges("bytes=-5000", 1000), (Pairs{{0, 999}}));
}

TEST(HttpRanges, PositionsPastTwoToTheSixtyFourAreUnsatisfiableNotMalformed) {
  EXPECT_EQ(ranges("bytes=99999999999999999999-", 1000), Pairs{});  // 20 digits: 416, not 400
  EXPECT_EQ(ranges("bytes=99999999999999999999-99999999999999999999", 1000), Pairs{});
  EXPECT_EQ(ranges("bytes=0-99999999999999999999", 1000), (Pairs{{0, 999}}));
  EXPECT_EQ(ranges("bytes=-99999999999999999999", 1000), (Pairs{{0, 999}}));
  EXPECT_EQ(ranges("bytes=000000000000000000000001-2", 1000), (Pairs{{1, 2}}));
  EXPECT_EQ(ranges("bytes=1000-", 1000), Pairs{});
}

TEST(HttpRanges, MalformedOnesSayWhy) {
  EXPECT_TRUE(malformed("bytes=abc"));
  EXPECT_TRUE(malformed("bytes=10-5"));
  EXPECT_TRUE(malformed("bytes="));
  EXPECT_TRUE(malformed("bytes=1-2-3"));
  EXPECT_TRUE(malformed("bytes=-"));
  EXPECT_TRUE(malformed("bytes=+1-2"));
  EXPECT_TRUE(malformed("items=0-3"));
  std::string many = "bytes=0-0";
  for (int i = 1; i < 65; ++i) many += "," + std::to_string(2 * i) + "-" + std::to_string(2 * i);
  EXPECT_TRUE(malformed(many));
}

TEST(HttpDates, TheThreeFormsOfRfc9110) {
  const int64_t t = 784111777;  // Sun, 06 Nov 1994 08:49:37 GMT
  EXPECT_EQ(formatHttpDate(t), "Sun, 06 Nov 1994 08:49:37 GMT");
  EXPECT_EQ(parseHttpDate("Sun, 06 Nov 1994 08:49:37 GMT"), t);
  EXPECT_EQ(parseHttpDate("Sunday, 06-Nov-94 08:49:37 GMT"), t);
  EXPECT_EQ(parseHttpDate("Sun Nov  6 08:49:37 1994"), t);
  EXPECT_EQ(parseHttpDate(formatHttpDate(1798761599)), 1798761599);
  EXPECT_FALSE(parseHttpDate("yesterday"));
  EXPECT_FALSE(parseHttpDate("Sun, 06 Nov 1994 08:49:37 GMT trailing"));
  EXPECT_FALSE(parseHttpDate("Sun, 06 Nov 1994 25:49:37 GMT"));
  EXPECT_FALSE(parseHttpDate(""));
}

TEST(HttpConditions, IfNoneMatchIsWeakComparison) {
  const std::string etag = "\"0123456789abcdef\"";
  EXPECT_TRUE(noneMatchHits("\"0123456789abcdef\"", etag));
  EXPECT_TRUE(noneMatchHits("W/\"0123456789abcdef\"", etag));
  EXPECT_TRUE(noneMatchHits("\"x\", \"0123456789abcdef\"", etag));
  EXPECT_TRUE(noneMatchHits("*", etag));
  EXPECT_FALSE(noneMatchHits("\"0123456789abcde\"", etag));
  EXPECT_FALSE(noneMatchHits("\"x0123456789abcdef\"", etag));  // a substring is not the tag
  EXPECT_FALSE(noneMatchHits("\"*\"", etag));
  EXPECT_FALSE(noneMatchHits("0123456789abcdef", etag));  // not quoted: malformed
}

TEST(HttpConditions, IfRangeTakesAStrongTagOrTheExactDate) {
  const std::string etag = "\"0123456789abcdef\"";
  const int64_t modified = 784111777;
  EXPECT_TRUE(ifRangeHolds("\"0123456789abcdef\"", etag, modified));
  EXPECT_FALSE(ifRangeHolds("W/\"0123456789abcdef\"", etag, modified));  // weak: the whole file
  EXPECT_FALSE(ifRangeHolds("\"1111111111111111\"", etag, modified));
  EXPECT_TRUE(ifRangeHolds("Sun, 06 Nov 1994 08:49:37 GMT", etag, modified));
  EXPECT_FALSE(ifRangeHolds("Sun, 06 Nov 1994 08:49:38 GMT", etag, modified));  // later: still not the date
  EXPECT_FALSE(ifRangeHolds("Sun, 06 Nov 1994 08:49:36 GMT", etag, modified));
  EXPECT_FALSE(ifRangeHolds("garbage", etag, modified));
}

TEST(HttpConditions, IfModifiedSince) {
  const int64_t modified = 784111777;
  EXPECT_TRUE(notModifiedSince("Sun, 06 Nov 1994 08:49:37 GMT", modified));
  EXPECT_TRUE(notModifiedSince("Mon, 07 Nov 1994 08:49:37 GMT", modified));
  EXPECT_FALSE(notModifiedSince("Sun, 06 Nov 1994 08:49:36 GMT", modified));
  EXPECT_FALSE(notModifiedSince("not a date", modified));
}

TEST(HttpRanges, HostileOnes) {
  EXPECT_EQ(ranges("bytes=0-0,0-0,0-0", 1000), (Pairs{{0, 0}}));            // the same byte thrice: once
  EXPECT_EQ(ranges("bytes=10-19,20-29", 1000), (Pairs{{10, 29}}));         // touching: one part
  EXPECT_EQ(ranges("bytes=500-599,-100,0-9", 1000), (Pairs{{500, 599}, {900, 999}, {0, 9}}));  // apart: as asked
  EXPECT_EQ(ranges("bytes=-0", 1000), Pairs{});                           // the last 0 bytes: unsatisfiable
  EXPECT_EQ(ranges("bytes=-10", 0), Pairs{});                             // nothing to take from
  EXPECT_EQ(ranges("bytes=0-", 0), Pairs{});
  EXPECT_EQ(ranges("bytes=18446744073709551615-18446744073709551615", 1000), Pairs{});
  EXPECT_EQ(ranges("bytes= 0-1 ,\t,2-3", 1000), (Pairs{{0, 3}}));          // white space, empty elements
  EXPECT_TRUE(malformed("bytes=0-1;2-3"));
  EXPECT_TRUE(malformed("bytes=0x10-20"));
  EXPECT_TRUE(malformed("bytes=1 - 2"));
  EXPECT_TRUE(malformed("bytes=,,,"));
  EXPECT_TRUE(malformed("Bytes=0-1"));
  EXPECT_TRUE(malformed(std::string("bytes=0-1\0", 10)));
}

TEST(HttpRanges, OtherUnitsAreIgnoredAndContentRangeIsExact) {
  EXPECT_TRUE(otherRangeUnit("items=0-3"));
  EXPECT_TRUE(otherRangeUnit("Bytes=0-3"));
  EXPECT_FALSE(otherRangeUnit("bytes=0-3"));
  EXPECT_FALSE(otherRangeUnit("0-3"));  // no unit at all: malformed, 400
  EXPECT_EQ(contentRange({0, 15}, 1000), "bytes 0-15/1000");
  EXPECT_EQ(contentRange({18446744073709551614u, 18446744073709551614u}, 18446744073709551615u),
            "bytes 18446744073709551614-18446744073709551614/18446744073709551615");
  EXPECT_EQ(unsatisfiedRange(0), "bytes */0");
}

// The body as a client reads it, `max` bytes at a time, file bytes from `file`.
std::string readWhole(const MultipartBody& body, const std::string& file, size_t max) {
  std::string out;
  for (BodySlice s; (s = sliceAt(body, out.size(), max)).bytes > 0;) {
    EXPECT_LE(s.bytes, max);
    out += s.text.empty() ? file.substr(size_t(s.fileOffset), s.bytes) : std::string(s.text);
  }
  return out;
}

TEST(HttpMultipart, TheBodyOfRfc9110) {
  const std::string file = "0123456789abcdefghij";
  const MultipartBody body = multipartByteranges({{0, 1}, {18, 19}}, file.size(), "b0");
  EXPECT_EQ(body.contentType, "multipart/byteranges; boundary=b0");
  const std::string expected =
      "\r\n--b0\r\nContent-Type: application/octet-stream\r\nContent-Range: bytes 0-1/20\r\n\r\n01"
      "\r\n--b0\r\nContent-Type: application/octet-stream\r\nContent-Range: bytes 18-19/20\r\n\r\nij"
      "\r\n--b0--\r\n";
  EXPECT_EQ(body.bytes, expected.size());
  for (size_t max : {size_t(1), size_t(7), size_t(64 * 1024)}) EXPECT_EQ(readWhole(body, file, max), expected) << max;
  EXPECT_EQ(sliceAt(body, body.bytes, 100).bytes, 0u);  // the end
  EXPECT_EQ(sliceAt(body, 18446744073709551615u, 100).bytes, 0u);
  EXPECT_EQ(sliceAt(body, 0, 0).bytes, 0u);
}

TEST(HttpMultipart, BadBoundariesAreRefused) {
  for (const std::string& bad : {std::string(""), std::string(71, 'a'), std::string("ends in space "), std::string("a\r\nb"),
                                std::string("quo\"te"), std::string("semi;colon"), std::string("nul\0", 4)})
    EXPECT_THROW(multipartByteranges({{0, 0}}, 1, bad), std::invalid_argument) << bad;
  EXPECT_NO_THROW(multipartByteranges({{0, 0}}, 1, std::string(70, 'a')));
  EXPECT_NO_THROW(multipartByteranges({{0, 0}}, 1, "svodag-'()+_,-./:=? x"));
}

TEST(HttpDates, OutOfRangeOnesAreRefusedOrClamped) {
  EXPECT_FALSE(parseHttpDate("Mon, 31 Feb 2020 00:00:00 GMT"));  // no such day
  EXPECT_FALSE(parseHttpDate("Sat, 29 Feb 2025 00:00:00 GMT"));  // not a leap year
  EXPECT_EQ(parseHttpDate("Sat, 29 Feb 2020 00:00:00 GMT"), 1582934400);
  EXPECT_FALSE(parseHttpDate("Sun, 06 Nov 1994 08:60:37 GMT"));
  EXPECT_FALSE(parseHttpDate("Sun, 06 Nov 1994 08:49:61 GMT"));
  EXPECT_FALSE(parseHttpDate("Sun, 00 Nov 1994 08:49:37 GMT"));
  EXPECT_FALSE(parseHttpDate("Sun, 06 Nov 99999999999999999999 08:49:37 GMT"));
  EXPECT_FALSE(parseHttpDate("Sun, 06 Nov 19945 08:49:37 GMT"));
  EXPECT_FALSE(parseHttpDate("Sun Nov 6 08:49:37 19945"));
  EXPECT_FALSE(parseHttpDate("Sunday, 06-Nov-1994 08:49:37 GMT"));
  EXPECT_FALSE(parseHttpDate("Sun, 06 Nov 1994 08:49:37 UTC"));
  EXPECT_EQ(parseHttpDate("Thu, 01 Jan 1970 00:00:00 GMT"), 0);
  EXPECT_EQ(parseHttpDate("Wed, 31 Dec 1969 23:59:59 GMT"), -1);  // a real instant, not timegm's error
  EXPECT_EQ(formatHttpDate(-1), "Wed, 31 Dec 1969 23:59:59 GMT");
  EXPECT_EQ(formatHttpDate(-62135596800), "Mon, 01 Jan 0001 00:00:00 GMT");  // four digits, as the format has
  EXPECT_EQ(formatHttpDate(std::numeric_limits<int64_t>::min()), "Mon, 01 Jan 0001 00:00:00 GMT");
  EXPECT_EQ(formatHttpDate(std::numeric_limits<int64_t>::max()), "Fri, 31 Dec 9999 23:59:59 GMT");
  EXPECT_EQ(parseHttpDate(formatHttpDate(std::numeric_limits<int64_t>::max())), 253402300799);
}

TEST(HttpEntityTags, StrongTagsQuoteTheirOpaquePart) {
  EXPECT_EQ(strongEntityTag("0123456789abcdef"), "\"0123456789abcdef\"");
  EXPECT_EQ(strongEntityTag("a-512x512-35-20.png"), "\"a-512x512-35-20.png\"");
  for (const std::string& bad : {std::string("a\"b"), std::string("a b"), std::string("a\nb"), std::string("\x7f")})
    EXPECT_THROW(strongEntityTag(bad), std::invalid_argument) << bad;
  EXPECT_TRUE(noneMatchHits("W/" + strongEntityTag("x"), strongEntityTag("x")));
}

TEST(HttpAuthorization, TheWholeBearerTokenOrNothing) {
  EXPECT_TRUE(bearerTokenMatches("Bearer s3cret", "s3cret"));
  EXPECT_FALSE(bearerTokenMatches("Bearer s3cre", "s3cret"));
  EXPECT_FALSE(bearerTokenMatches("Bearer s3cretX", "s3cret"));
  EXPECT_FALSE(bearerTokenMatches("Bearer S3cret", "s3cret"));
  EXPECT_FALSE(bearerTokenMatches("Basic s3cret", "s3cret"));
  EXPECT_FALSE(bearerTokenMatches("s3cret", "s3cret"));
  EXPECT_FALSE(bearerTokenMatches("", "s3cret"));
  EXPECT_FALSE(bearerTokenMatches(std::string("Bearer s3cret\0", 14), "s3cret"));
}

std::string decoded(std::string text) {
  const size_t n = percentDecode(text.data());
  EXPECT_EQ(n, std::strlen(text.c_str()));
  return text.substr(0, n);
}

TEST(HttpPercentDecoding, NeverANul) {
  EXPECT_EQ(decoded("a%20b%2Fc%2fd"), "a b/c/d");
  EXPECT_EQ(decoded("%00"), "%00");  // a NUL would cut the name short: kept, and then refused
  EXPECT_EQ(decoded("x%2500"), "x%00");  // decoded once, not twice
  EXPECT_EQ(decoded("%"), "%");
  EXPECT_EQ(decoded("%4"), "%4");
  EXPECT_EQ(decoded("%zz%4g"), "%zz%4g");
  EXPECT_EQ(decoded("%ff"), "\xff");
  EXPECT_EQ(decoded(""), "");
}

TEST(HttpMediaTypes, CaseAndParametersDoNotMatter) {
  EXPECT_TRUE(isMediaType("application/json", "application/json"));
  EXPECT_TRUE(isMediaType("Application/JSON", "application/json"));
  EXPECT_TRUE(isMediaType("application/json; charset=utf-8", "application/json"));
  EXPECT_TRUE(isMediaType(" application/json ;x=y", "application/json"));
  EXPECT_FALSE(isMediaType("application/jsonx", "application/json"));
  EXPECT_FALSE(isMediaType("application/json-seq", "application/json"));
  EXPECT_FALSE(isMediaType("application/octet-stream", "application/json"));
  EXPECT_FALSE(isMediaType("", "application/json"));
  EXPECT_FALSE(isMediaType("application", "application/json"));
}

TEST(HttpContentLength, DigitsOnly) {
  EXPECT_EQ(contentLength("0"), 0u);
  EXPECT_EQ(contentLength(" 1234 "), 1234u);
  EXPECT_EQ(contentLength("99999999999999999999"), std::numeric_limits<uint64_t>::max());  // saturates: over any limit
  EXPECT_FALSE(contentLength(""));
  EXPECT_FALSE(contentLength("-1"));
  EXPECT_FALSE(contentLength("+1"));
  EXPECT_FALSE(contentLength("0x10"));
  EXPECT_FALSE(contentLength("1 2"));
}

TEST(HttpConditions, TheOrderOfRfc9110) {
  const std::string etag = "\"0123456789abcdef\"";
  const int64_t modified = 784111777;
  const std::string at = "Sun, 06 Nov 1994 08:49:37 GMT", before = "Sun, 06 Nov 1994 08:49:36 GMT";
  const auto answer = [&](Preconditions p) { return evaluate(p, etag, modified); };
  EXPECT_EQ(answer({}), Answer::Whole);
  EXPECT_EQ(answer({.ifNoneMatch = etag}), Answer::NotModified);
  EXPECT_EQ(answer({.ifModifiedSince = at}), Answer::NotModified);
  EXPECT_EQ(answer({.ifModifiedSince = before}), Answer::Whole);
  // If-None-Match, when present, decides alone: If-Modified-Since is not read.
  EXPECT_EQ(answer({.ifNoneMatch = "\"other\"", .ifModifiedSince = at}), Answer::Whole);
  EXPECT_EQ(answer({.ifNoneMatch = "\"other\", " + etag, .ifModifiedSince = before}), Answer::NotModified);
  // A 304 wins over a Range.
  EXPECT_EQ(answer({.ifNoneMatch = etag, .range = "bytes=0-1"}), Answer::NotModified);
  EXPECT_EQ(answer({.range = "bytes=0-1"}), Answer::Ranges);
  EXPECT_EQ(answer({.range = "bytes=garbage"}), Answer::Ranges);  // parsed later: 400
  EXPECT_EQ(answer({.range = "items=0-1"}), Answer::Whole);
  EXPECT_EQ(answer({.range = "bytes=0-1", .ifRange = etag}), Answer::Ranges);
  EXPECT_EQ(answer({.range = "bytes=0-1", .ifRange = at}), Answer::Ranges);
  EXPECT_EQ(answer({.range = "bytes=0-1", .ifRange = "\"other\""}), Answer::Whole);
  EXPECT_EQ(answer({.range = "bytes=0-1", .ifRange = "W/" + etag}), Answer::Whole);
  EXPECT_EQ(answer({.range = "bytes=0-1", .ifRange = before}), Answer::Whole);
  EXPECT_EQ(answer({.ifRange = etag}), Answer::Whole);  // If-Range without a Range: nothing to do
}

std::optional<unsigned> refused(const HeaderList& headers, const char* version = "HTTP/1.1") {
  const auto r = checkFraming(headers, version);
  if (r) {
    EXPECT_FALSE(r->message.empty());
  }
  return r ? std::optional<unsigned>(r->status) : std::nullopt;
}

TEST(HttpFraming, OneValidContentLength) {
  EXPECT_EQ(refused({{"Host", "x"}, {"Content-Length", "12"}}), std::nullopt);
  EXPECT_EQ(refused({{"Host", "x"}, {"Content-Length", "5"}, {"Content-Length", "10"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"content-length", "5"}, {"Content-Length", "5"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Content-Length", "5, 10"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Content-Length", "abc"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Content-Length", "-1"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Content-Length", ""}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Content-Length", "99999999999999999999"}}), 400u);
  // A refusal quotes the value cut short: the header may be 16 KiB.
  const auto r = checkFraming({{"Host", "x"}, {"Content-Length", std::string(10000, '7') + "x"}}, "HTTP/1.1");
  ASSERT_TRUE(r);
  EXPECT_LT(r->message.size(), 100u) << r->message;
}

TEST(HttpFraming, TransferCodings) {
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding", "chunked"}}), std::nullopt);
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding", "Chunked"}}), std::nullopt);
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding", "gzip, chunked"}}), 501u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding", "gzip"}}), 501u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding", "identity"}}), 501u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding", "chunked"}, {"Transfer-Encoding", "chunked"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding", "chunked"}, {"Content-Length", "5"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding", ""}}), 400u);
  EXPECT_EQ(refused({{"Transfer-Encoding", "chunked"}}, "HTTP/1.0"), 400u);
}

TEST(HttpFraming, FieldNamesAreTokens) {
  // "Content-Length : 5" is not a Content-Length to libmicrohttpd: its body
  // would be read as the next request.
  EXPECT_EQ(refused({{"Host", "x"}, {"Content-Length ", "5"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"Transfer-Encoding\t", "chunked"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"X Y", "1"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"", "1"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"X-Custom_Header.1~!", "1"}}), std::nullopt);
}

TEST(HttpFraming, Host) {
  EXPECT_EQ(refused({}), 400u);
  EXPECT_EQ(refused({{"Host", "a"}, {"host", "b"}}), 400u);
  EXPECT_EQ(refused({{"Host", ""}}), std::nullopt);
  EXPECT_EQ(refused({}, "HTTP/1.0"), std::nullopt);
  EXPECT_EQ(refused({}, "HTTP/1.2"), 400u);
}

TEST(HttpFraming, FieldValuesHoldNoCrLfOrNul) {
  // "Host: x\rContent-Length: 5" is one field to libmicrohttpd and two to a
  // proxy that ends lines at a bare CR: the body of one is a request to the other.
  EXPECT_EQ(refused({{"Host", "x\rContent-Length: 5"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"X", "a\nb"}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"If-None-Match", std::string("\"a\"\0x", 6)}}), 400u);
  EXPECT_EQ(refused({{"Host", "x"}, {"X", "a\tb \x01 \xff"}}), std::nullopt);
}

TEST(HttpFraming, OneOfEachSingleFieldTheServerReads) {
  // The server reads the first; a cache in front may read the other.
  for (const char* field : {"Range", "If-Range", "If-Modified-Since", "Authorization", "Content-Type", "Origin"}) {
    EXPECT_EQ(refused({{"Host", "x"}, {field, "a"}, {field, "b"}}), 400u) << field;
    EXPECT_EQ(refused({{"Host", "x"}, {field, "a"}}), std::nullopt) << field;
  }
  // A list field may come in several lines (RFC 9110 §5.3).
  EXPECT_EQ(refused({{"Host", "x"}, {"If-None-Match", "\"a\""}, {"If-None-Match", "\"b\""}}), std::nullopt);
}

}  // namespace
}  // namespace svodag::service::http
