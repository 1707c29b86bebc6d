// The algorithm names a search accepts and how they are classified: shared by the search
// (tuning/search.cpp) and the validation of its options (tuning/search_options.cpp). Not part of
// the library's interface.
#pragma once

#include <string_view>

namespace quadtune::search_detail {

inline constexpr const char* kCeres = "ceres";

bool is_global_nlopt(std::string_view name);  // GN_*, G_MLSL* (the accepted ones)
bool is_local_nlopt(std::string_view name);   // LN_* (the accepted ones)
bool is_mlsl(std::string_view name);          // MLSL runs a local algorithm from its points
// MLSL (from its promising points) or AUGLAG (on each augmented-Lagrangian subproblem) runs a
// subsidiary local algorithm.
bool runs_subsidiary(std::string_view name);
bool is_local(std::string_view name);         // LN_* or ceres: runs alone from the start point
bool no_polish(std::string_view name);        // "" or "none": no local stage after the global one

}  // namespace quadtune::search_detail
