// Named enumerations (i2p/common/named_enum.hpp): every value's name parses back to it, unknown text is
// refused naming what was expected, and client text is never echoed whole.
#include "i2p/common/named_enum.hpp"

#include <gtest/gtest.h>

#include "i2p/data/depth_prior.hpp"
#include "i2p/data/prior_models.hpp"
#include "i2p/data/simulated_prior.hpp"
#include "i2p/synth/generator.hpp"

using namespace i2p;

namespace {
enum class Colour { kRed, kGreen, kBlue };
constexpr std::array<EnumName<Colour>, 4> kColours = {
    {{Colour::kRed, "red"}, {Colour::kGreen, "green"}, {Colour::kBlue, "blue"}, {Colour::kRed, "crimson"}}};
}  // namespace

TEST(NamedEnum, NamesAndParsingAreOneTable) {
  for (Colour c : {Colour::kRed, Colour::kGreen, Colour::kBlue}) {
    auto back = parse_enum(enum_name(c, kColours), kColours, "colour");
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(*back, c);
  }
  EXPECT_STREQ(enum_name(Colour::kRed, kColours), "red") << "the first entry is the name, later ones aliases";
  EXPECT_EQ(*parse_enum("crimson", kColours, "colour"), Colour::kRed);
  EXPECT_EQ(enum_names(kColours), "red, green, blue or crimson");
}

TEST(NamedEnum, UnknownTextIsRefusedWithWhatWasExpectedAndCut) {
  auto r = parse_enum("Red", kColours, "colour");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(r.error().message, "colour 'Red' is unknown (expected red, green, blue or crimson)");
  const std::string huge(100000, 'x');
  auto h = parse_enum(huge, kColours, "colour");
  ASSERT_FALSE(h.ok());
  EXPECT_LT(h.error().message.size(), 200u);
  EXPECT_NE(h.error().message.find("(100000 characters)"), std::string::npos);
}

TEST(NamedEnum, TheProjectsEnumerationsRoundTrip) {
  for (auto f : synth::all_scene_families())
    EXPECT_EQ(*synth::parse_scene_family(synth::scene_family_name(f)), f);
  EXPECT_EQ(*synth::parse_scene_family("mixed"), synth::SceneFamily::kMixed);
  for (auto m : data::all_prior_models()) EXPECT_EQ(*data::parse_prior_model(data::prior_model_name(m)), m);
  EXPECT_EQ(*data::parse_prior_level("poor"), data::PriorLevel::kPoor);
  EXPECT_EQ(*data::parse_confidence_kind("unidepth"), data::ConfidenceKind::kUniDepthUncertainty);
  for (const char* bad : {"", "URBAN", "urban "}) EXPECT_FALSE(synth::parse_scene_family(bad).ok()) << bad;
  EXPECT_NE(data::parse_prior_model("foo").error().message.find("layered, tilt-haze, lowres or dilated"),
            std::string::npos);
}
