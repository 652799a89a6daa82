#include "core/little_endian.h"

#include <gtest/gtest.h>

namespace svodag {
namespace {

TEST(LittleEndian, ReadsEveryWidthAtAnyAlignmentLeastSignificantFirst) {
  const unsigned char bytes[] = {0xff, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0xee};
  EXPECT_EQ(loadLittle(bytes + 1, 1), 0x01u);
  EXPECT_EQ(loadLittle(bytes + 1, 2), 0x0201u);
  EXPECT_EQ(loadLittle(bytes + 1, 4), 0x04030201u);
  EXPECT_EQ(loadLittle(bytes + 1, 8), 0x0807060504030201u);
  EXPECT_EQ(loadLittle(bytes + 2, 3), 0x040302u);  // odd width, odd address
  EXPECT_EQ(loadLittle(bytes, 8), 0x07060504030201ffu);
}

TEST(LittleEndian, AppendsWhatItReadsBack) {
  std::vector<uint8_t> out = {0xaa};
  appendLittle(out, 0x1122334455667788u, 8);
  appendLittle(out, 0xabcdef, 3);  // only the low bytes
  appendLittle(out, 0x1ff, 1);
  ASSERT_EQ(out.size(), 13u);
  EXPECT_EQ(out[1], 0x88);
  EXPECT_EQ(loadLittle(out.data() + 1, 8), 0x1122334455667788u);
  EXPECT_EQ(loadLittle(out.data() + 9, 3), 0xabcdefu);
  EXPECT_EQ(out[12], 0xff);
}

}  // namespace
}  // namespace svodag
