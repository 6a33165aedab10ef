// The facing check's measure (private to the geometric engine; GeometricSettings::facing_check_min): the
// prior's agreement on the surfaces that face the camera. Along a straight road most of the structure
// (hedges, guard rails, tree lines, walls) runs parallel to the optical axis: the camera slid along the road
// still sees it where the prior expects it, so the plain agreement (verification.hpp) barely changes. A
// surface whose normal points along the axis (a post, a sign, a trunk, the back of a vehicle) moves by the
// whole slide in depth: its agreement is the evidence of where along the road the camera is.
#pragma once

#include "i2p/data/protocol.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "scaled_icp.hpp"

namespace i2p::engines::geometric {

// |n . z_cam| of a LiDAR normal at least this: the surface faces the camera within ~37 degrees.
inline constexpr double kFacingMinCos = 0.8;

struct FacingAgreement {
  double share = 0;  // agreeing share of the facing points tested, in [0, 1]
  int tested = 0;    // facing visible structure points with prior depth
};

// The cloud's structure points (as verification.hpp: not within kAgreementGroundBandM of the ground) visible
// under fit's pose (the same z-buffer), at most max_points of them spread evenly, those with a normal
// (NormalCache) that faces the camera; their depths, corrected by the fit's scale (fit_scale_at), against
// the prior's within the agreement's tolerance.
FacingAgreement facing_agreement(const data::RegistrationInput& in, double cloud_ground_y,
                                 const IcpResult& fit, NormalCache& normals, int max_points,
                                 const GeometricSettings& s);

// The check's figure: the share drawn towards kFacingPriorShare as if kFacingPriorCount more points had been
// tested, (share tested + count prior) / (tested + count): a pose with few facing points says little either
// way.
inline constexpr double kFacingPriorCount = 20, kFacingPriorShare = 0.5;
double facing_term(const FacingAgreement& f);

inline constexpr const char* kDiagnosticFacingVetoed = "facing_vetoed";  // 1 where the check said no
inline constexpr const char* kDiagnosticFacingShare = "facing_share";    // with record_flag_features
inline constexpr const char* kDiagnosticFacingTested = "facing_tested";  // with record_flag_features
inline constexpr const char* kDiagnosticFacingTerm = "facing_term";      // with record_flag_features

}  // namespace i2p::engines::geometric
