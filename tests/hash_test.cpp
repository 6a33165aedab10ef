// The text hash (i2p/common/hash.hpp): FNV-1a as published, and a basis that changes every value.
#include "i2p/common/hash.hpp"

#include <gtest/gtest.h>

using namespace i2p;

TEST(Hash, Fnv1aMatchesThePublishedTestVectors) {
  EXPECT_EQ(fnv1a_64(""), 0xcbf29ce484222325ull);
  EXPECT_EQ(fnv1a_64("a"), 0xaf63dc4c8601ec8cull);
  EXPECT_EQ(fnv1a_64("foobar"), 0x85944171f73967e8ull);
}

TEST(Hash, AnotherBasisGivesAnotherHashOfTheSameText) {
  for (const char* text : {"", "a", "000032", "scene-0061"}) {
    EXPECT_NE(fnv1a_64(text, kFnv1a64Basis ^ 1), fnv1a_64(text)) << text;
  }
}
