#include "formats/mesh/surface_colour.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/units.h"

namespace svodag {

float srgbToLinear(float encoded) {
  const double c = std::clamp(double(encoded), 0.0, 1.0);
  return float(c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4));
}

float linearToSrgb(float linear) {
  const double c = std::clamp(double(linear), 0.0, 1.0);
  return float(c <= 0.0031308 ? c * 12.92 : 1.055 * std::pow(c, 1 / 2.4) - 0.055);
}

uint8_t linearToSrgb8(float linear) {
  return uint8_t(std::lround(double(linearToSrgb(linear)) * 255.0));
}

float srgb8ToLinear(uint8_t code) {
  static const auto table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[size_t(i)] = srgbToLinear(float(i) / 255.0f);
    return t;
  }();
  return table[code];
}

void throwTexturePastBudget(const std::string& what, const std::string& sizeWords, uint64_t used,
                            const TextureBudget& budget) {
  throw Error(ErrorKind::Usage,
              what + ": " + sizeWords +
                  (used ? ", after " + mibText(used) + " of textures before it" : "") +
                  ", more than " + (budget.words.empty() ? mibText(budget.bytes) : budget.words));
}

}  // namespace svodag
