// The README's key tables, generated from the key registry (sim/keys.h) and the named spaces
// (tuning/tune.h): `quadtune keys --markdown` prints them, and a test checks that the README
// holds exactly this text, so the documentation cannot drift from the code.
#pragma once

#include <string>

namespace quadtune {

std::string keys_markdown();    // every experiment key: type, unit, default, allowed, search range, doc
std::string spaces_markdown();  // the named tuning spaces and their keys

}  // namespace quadtune
