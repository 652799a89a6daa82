// Stand-in: every SpaceLand header SymVox includes is the one sl.hpp.
#pragma once
#include "sl.hpp"
