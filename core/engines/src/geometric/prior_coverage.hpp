// The prior's coverage (private to the geometric engine): the agreement read the other way. The agreement
// (verification.hpp) asks of the cloud's visible structure whether the prior has it at that depth; a pose
// that looks away from the scene's near structure (turned into a field, across the road) can see little of
// the cloud, and the little it sees can agree. The coverage asks of the prior's near structure whether the
// cloud has it there under the pose.
#pragma once

#include "i2p/data/protocol.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "scaled_icp.hpp"

namespace i2p::engines::geometric {

// Prior structure farther than this (m, true depth) is not tested: the cloud is too sparse there to hold it.
inline constexpr double kCoverageMaxDepthM = 30.0;

// The check decides only on at least this many cells tested (1,600 px, 2 % of a 512 x 160 image): fewer say
// little either way.
inline constexpr int kCoverageMinCells = 100;

struct PriorCoverage {
  double share = 0;  // covered share of the prior's structure cells tested, in [0, 1]
  int tested = 0;    // cells of the prior's near structure
  // The input said where the scanner sat and its top beam: without them the prior's surface above that beam
  // (tree crowns, upper floors), which no return could cover, is tested too.
  bool beam_known = false;
};

// Per kAgreementCellPx square cell, the prior's depth at its centre pixel divided by the fit's scale there
// (fit_scale_at), lifted through fit's pose into the cloud's frame: a cell is tested where that point is
// structure (verification.hpp's ground band), nearer than kCoverageMaxDepthM and, where the input says where
// the scanner sat and its top beam, below that beam; it is covered where the nearest visible cloud structure
// point of the cell or of one of its eight neighbours agrees with the prior's depth (depth_agrees).
PriorCoverage prior_coverage(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                             const GeometricSettings& s);

// The coverage check's verdict (GeometricSettings::coverage_check_min): the pose looks away from what the
// camera saw where the scanner's top beam is known, at least kCoverageMinCells were tested and the covered
// share is below min_share.
inline bool coverage_vetoes(const PriorCoverage& c, double min_share) {
  return c.beam_known && c.tested >= kCoverageMinCells && c.share < min_share;
}

inline constexpr const char* kDiagnosticCoverageVetoed = "coverage_vetoed";  // 1 where the check said no
inline constexpr const char* kDiagnosticCoverageShare = "coverage_share";    // with record_flag_features
inline constexpr const char* kDiagnosticCoverageTested = "coverage_tested";  // with record_flag_features

}  // namespace i2p::engines::geometric
