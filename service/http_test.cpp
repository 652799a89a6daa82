#include "service/http.h"

#include <gtest/gtest.h>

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
