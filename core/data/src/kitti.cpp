#include "i2p/data/kitti.hpp"

#include <algorithm>
#include <map>
#include <sstream>

#include "i2p/common/file.hpp"

namespace i2p::data {

namespace fs = std::filesystem;

namespace {

// "KEY: v1 v2 ..." (object) or "KEY v1 v2 ..." (odometry) lines.
std::map<std::string, std::vector<double>> parse_calib_lines(const std::string& text) {
  std::map<std::string, std::vector<double>> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string key;
    if (!(ls >> key)) continue;
    if (key.back() == ':') key.pop_back();
    std::vector<double> v;
    double x;
    while (ls >> x) v.push_back(x);
    out[key] = std::move(v);
  }
  return out;
}

Result<Eigen::Matrix<double, 3, 4>> mat34(const std::map<std::string, std::vector<double>>& m,
                                          const std::string& key, const std::string& what) {
  auto it = m.find(key);
  if (it == m.end()) return invalid_argument(what + ": calibration has no '" + key + "' entry");
  if (it->second.size() != 12)
    return invalid_argument(what + ": '" + key + "' has " + std::to_string(it->second.size()) +
                            " values, 12 expected");
  Eigen::Matrix<double, 3, 4> M;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = it->second[static_cast<size_t>(r * 4 + c)];
  return M;
}

Eigen::Matrix4d pad(const Eigen::Matrix<double, 3, 4>& M) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topRows<3>() = M;
  return T;
}

Result<KittiCalibration> finish(const Eigen::Matrix<double, 3, 4>& P2, const Eigen::Matrix4d& T_cam0_velo,
                                const std::string& what) {
  KittiCalibration c;
  c.P2 = P2;
  c.K = P2.leftCols<3>();
  if (!(c.K(0, 0) > 0 && c.K(1, 1) > 0))
    return invalid_argument(what + ": P2 has non-positive focal lengths");
  c.t_cam2_cam0_m = c.K.inverse() * P2.col(3);
  Eigen::Matrix4d T_cam2_cam0 = Eigen::Matrix4d::Identity();
  T_cam2_cam0.topRightCorner<3, 1>() = c.t_cam2_cam0_m;
  const Eigen::Matrix3d R = T_cam0_velo.topLeftCorner<3, 3>();
  if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-3)
    return invalid_argument(what + ": the LiDAR-to-camera rotation is not orthonormal");
  c.T_cam2_velo = geometry::Pose::from_matrix(T_cam2_cam0 * T_cam0_velo);
  return c;
}

bool is_frame_file(const fs::directory_entry& e, const std::string& ext) {
  return e.is_regular_file() && e.path().extension() == ext;
}

}  // namespace

Result<KittiCalibration> parse_object_calibration(const std::string& text, const std::string& what) {
  const auto m = parse_calib_lines(text);
  auto P2 = mat34(m, "P2", what);
  if (!P2) return P2.error();
  auto Tr = mat34(m, "Tr_velo_to_cam", what);
  if (!Tr) return Tr.error();
  auto it = m.find("R0_rect");
  if (it == m.end()) return invalid_argument(what + ": calibration has no 'R0_rect' entry");
  if (it->second.size() != 9)
    return invalid_argument(what + ": 'R0_rect' has " + std::to_string(it->second.size()) +
                            " values, 9 expected");
  Eigen::Matrix4d R0 = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R0(r, c) = it->second[static_cast<size_t>(r * 3 + c)];
  return finish(*P2, R0 * pad(*Tr), what);
}

Result<KittiCalibration> parse_odometry_calibration(const std::string& text, const std::string& what) {
  const auto m = parse_calib_lines(text);
  auto P2 = mat34(m, "P2", what);
  if (!P2) return P2.error();
  auto Tr = mat34(m, "Tr", what);
  if (!Tr) return Tr.error();
  return finish(*P2, pad(*Tr), what);
}

Result<KittiDataset> KittiDataset::open(const fs::path& root) {
  KittiDataset ds;
  ds.root_ = root;
  std::error_code ec;
  if (fs::is_directory(root / "training" / "image_2", ec)) {
    ds.layout_ = KittiLayout::kObject;
    const fs::path t = root / "training";
    for (const auto& e : fs::directory_iterator(t / "image_2")) {
      if (!is_frame_file(e, ".png")) continue;
      const std::string id = e.path().stem().string();
      if (!fs::exists(t / "velodyne" / (id + ".bin")) || !fs::exists(t / "calib" / (id + ".txt"))) continue;
      ds.frames_.push_back({id, KittiLayout::kObject, e.path(), t / "velodyne" / (id + ".bin"),
                            t / "calib" / (id + ".txt"), t / "depth" / (id + ".npy"),
                            t / "confidence" / (id + ".npy")});
    }
  } else if (fs::is_directory(root / "sequences", ec)) {
    ds.layout_ = KittiLayout::kOdometry;
    for (const auto& seq : fs::directory_iterator(root / "sequences")) {
      if (!seq.is_directory() || !fs::exists(seq.path() / "calib.txt") ||
          !fs::is_directory(seq.path() / "image_2"))
        continue;
      const std::string s = seq.path().filename().string();
      for (const auto& e : fs::directory_iterator(seq.path() / "image_2")) {
        if (!is_frame_file(e, ".png")) continue;
        const std::string id = e.path().stem().string();
        const fs::path bin = seq.path() / "velodyne" / (id + ".bin");
        if (!fs::exists(bin)) continue;
        ds.frames_.push_back({s + "/" + id, KittiLayout::kOdometry, e.path(), bin, seq.path() / "calib.txt",
                              seq.path() / "depth" / (id + ".npy"),
                              seq.path() / "confidence" / (id + ".npy")});
      }
    }
  } else {
    return not_found("--root " + root.string() +
                     ": neither training/image_2 (object layout) nor sequences/ (odometry layout) found");
  }
  std::sort(ds.frames_.begin(), ds.frames_.end(), [](const auto& a, const auto& b) { return a.id < b.id; });
  if (ds.frames_.empty())
    return not_found("--root " + root.string() + ": no frame with image, scan and calibration");
  return ds;
}

Status KittiDataset::select(const std::vector<std::string>& ids) {
  std::vector<KittiFrameRef> kept;
  for (const auto& id : ids) {
    auto it = std::find_if(frames_.begin(), frames_.end(), [&](const auto& f) { return f.id == id; });
    if (it == frames_.end()) return not_found("--frames: frame '" + id + "' is not in " + root_.string());
    kept.push_back(*it);
  }
  frames_ = std::move(kept);
  return {};
}

Status KittiDataset::select_sequences(const std::vector<std::string>& sequences) {
  if (layout_ != KittiLayout::kOdometry)
    return invalid_argument("--sequences: only the odometry layout has sequences");
  std::vector<KittiFrameRef> kept;
  for (const auto& f : frames_)
    if (std::find(sequences.begin(), sequences.end(), f.id.substr(0, f.id.find('/'))) != sequences.end())
      kept.push_back(f);
  if (kept.empty()) return not_found("--sequences: no frames in the requested sequences");
  frames_ = std::move(kept);
  return {};
}

Result<KittiFrame> KittiDataset::load(const KittiFrameRef& ref) {
  auto text = read_file(ref.calib, "");
  if (!text) return text.error();
  auto calib = ref.layout == KittiLayout::kObject ? parse_object_calibration(*text, ref.calib.string())
                                                  : parse_odometry_calibration(*text, ref.calib.string());
  if (!calib) return calib.error();
  auto image = read_image(ref.image);
  if (!image) return image.error();
  auto cloud = read_kitti_bin(ref.velodyne);
  if (!cloud) return cloud.error();
  KittiFrame f;
  f.id = ref.id;
  f.camera = geometry::PinholeCamera::from_K(calib->K, image->width, image->height);
  f.image = std::move(*image);
  f.cloud_velo = std::move(*cloud);
  f.T_cam_velo = calib->T_cam2_velo;
  return f;
}

}  // namespace i2p::data
