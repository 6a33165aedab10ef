// Geometric-engine settings shared by the tests that exercise one stage alone.
#pragma once

#include "i2p/engines/geometric_engine.hpp"

namespace i2p::test {

// The refinement from the request's initial guess (T_cam_cloud_init) and no stage that searches for another
// start: no global search, rescue, slide search, turn or slide check, corridor search or axis climb. A test
// of one of those switches it back on from here; the confidence flag and the axis check still run.
inline engines::GeometricSettings refinement_only(engines::GeometricSettings s = {}) {
  s.global_search = false;
  s.rescue_starts = 0;
  s.slide_search_m = 0;
  s.turn_check_vif = 1e9;
  s.slide_check_m = 0;
  s.corridor_starts = 0;
  s.axis_climb_m = 0;
  return s;
}

}  // namespace i2p::test
