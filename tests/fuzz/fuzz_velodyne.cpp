// libFuzzer: packed float32 point clouds, as velodyne/*.bin files (xyzi) and the API's cloud.data (xyz,
// xyzi).
#include "fuzz_common.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/data/point_cloud.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace i2p;
  auto cloud = data::parse_packed_float32(data, size, 4);
  if (cloud && cloud->size() > 0) (void)data::voxel_downsample(*cloud, 0.1);
  v1::PointCloud pc;
  pc.set_data(data, size);
  for (auto layout : {v1::POINT_LAYOUT_XYZ, v1::POINT_LAYOUT_XYZI}) {
    pc.set_layout(layout);
    (void)api::decode_cloud(pc, i2p_fuzz::limits());
  }
  return 0;
}
