#include "i2p/data/image.hpp"

#include <algorithm>
#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

namespace i2p::data {

namespace {

ImageRgb8 from_bgr(const cv::Mat& bgr) {
  ImageRgb8 out;
  out.width = bgr.cols;
  out.height = bgr.rows;
  out.rgb.resize(static_cast<size_t>(bgr.cols) * bgr.rows * 3);
  cv::Mat dst(bgr.rows, bgr.cols, CV_8UC3, out.rgb.data());
  cv::cvtColor(bgr, dst, cv::COLOR_BGR2RGB);
  return out;
}

cv::Mat view(const ImageRgb8& image) {
  return cv::Mat(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.rgb.data()));
}

Result<ImageRgb8> from_decoded(const cv::Mat& m, const std::string& what) {
  if (m.empty()) return invalid_argument(what + ": not a decodable PNG or JPEG image");
  if (m.depth() != CV_8U) return invalid_argument(what + ": only 8-bit images are supported");
  cv::Mat bgr;
  if (m.channels() == 1) {
    cv::cvtColor(m, bgr, cv::COLOR_GRAY2BGR);
  } else if (m.channels() == 4) {
    cv::cvtColor(m, bgr, cv::COLOR_BGRA2BGR);
  } else {
    bgr = m;
  }
  return from_bgr(bgr);
}

}  // namespace

Result<ImageRgb8> read_image(const std::filesystem::path& path) {
  if (!std::filesystem::exists(path)) return not_found("image file " + path.string() + " does not exist");
  return from_decoded(cv::imread(path.string(), cv::IMREAD_UNCHANGED), "image file " + path.string());
}

std::optional<std::pair<long, long>> peek_image_size(std::span<const std::uint8_t> b) {
  auto be16 = [&](size_t i) { return static_cast<long>(b[i]) << 8 | b[i + 1]; };
  auto be32 = [&](size_t i) { return be16(i) << 16 | be16(i + 2); };
  static const std::uint8_t png[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (b.size() >= 24 && std::equal(png, png + 8, b.begin()) &&
      std::equal(b.begin() + 12, b.begin() + 16, "IHDR"))
    return std::pair{be32(16), be32(20)};  // IHDR: width, height
  if (b.size() >= 4 && b[0] == 0xff && b[1] == 0xd8) {
    // JPEG: walk the marker segments to the first start-of-frame (SOF0..SOF15 except DHT, JPG, DAC).
    size_t i = 2;
    while (i + 9 < b.size()) {
      if (b[i] != 0xff) return std::nullopt;
      const std::uint8_t m = b[i + 1];
      if (m == 0xff) {
        ++i;
        continue;
      }
      if (m >= 0xc0 && m <= 0xcf && m != 0xc4 && m != 0xc8 && m != 0xcc)
        return std::pair{be16(i + 7), be16(i + 5)};
      if (m == 0xd8 || (m >= 0xd0 && m <= 0xd7) || m == 0x01) {
        i += 2;
        continue;
      }
      i += 2 + static_cast<size_t>(be16(i + 2));
    }
  }
  return std::nullopt;
}

Result<ImageRgb8> decode_image(std::span<const std::uint8_t> bytes, long max_pixels) {
  if (bytes.empty()) return invalid_argument("image bytes are empty");
  // Check the size the header claims before decoding, so a small file cannot make the decoder allocate
  // gigabytes.
  const auto size = peek_image_size(bytes);
  if (!size)
    return invalid_argument("image bytes are not a PNG or JPEG file (no PNG header or JPEG frame found)");
  // Each side is at most 2^32 (a PNG's 32-bit fields), so the product is checked in unsigned 64-bit
  // arithmetic (found by fuzz_image: a signed product of two such sides overflows).
  if (size->first <= 0 || size->second <= 0 ||
      static_cast<std::uint64_t>(size->first) * static_cast<std::uint64_t>(size->second) >
          static_cast<std::uint64_t>(std::max(0L, max_pixels)))
    return invalid_argument("image: the header claims " + std::to_string(size->first) + "x" +
                            std::to_string(size->second) + " pixels, more than the limit of " +
                            std::to_string(max_pixels));
  const cv::Mat buf(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<std::uint8_t*>(bytes.data()));
  return from_decoded(cv::imdecode(buf, cv::IMREAD_UNCHANGED), "image bytes");
}

Status write_png(const std::filesystem::path& path, const ImageRgb8& image) {
  cv::Mat bgr;
  cv::cvtColor(view(image), bgr, cv::COLOR_RGB2BGR);
  if (!cv::imwrite(path.string(), bgr)) return io_error("could not write " + path.string());
  return {};
}

Status write_jpeg(const std::filesystem::path& path, const ImageRgb8& image, int quality) {
  cv::Mat bgr;
  cv::cvtColor(view(image), bgr, cv::COLOR_RGB2BGR);
  if (!cv::imwrite(path.string(), bgr, {cv::IMWRITE_JPEG_QUALITY, std::clamp(quality, 1, 100)}))
    return io_error("could not write " + path.string());
  return {};
}

std::vector<std::uint8_t> encode_png(const ImageRgb8& image) {
  cv::Mat bgr;
  cv::cvtColor(view(image), bgr, cv::COLOR_RGB2BGR);
  std::vector<std::uint8_t> bytes;
  cv::imencode(".png", bgr, bytes);
  return bytes;
}

ImageRgb8 resize_image(const ImageRgb8& image, int width, int height) {
  ImageRgb8 out{width, height, std::vector<std::uint8_t>(static_cast<size_t>(width) * height * 3)};
  cv::Mat dst(height, width, CV_8UC3, out.rgb.data());
  cv::resize(view(image), dst, cv::Size(width, height), 0, 0, cv::INTER_LINEAR);
  return out;
}

ImageRgb8 crop_image(const ImageRgb8& image, int x0, int y0, int width, int height) {
  ImageRgb8 out{width, height, std::vector<std::uint8_t>(static_cast<size_t>(width) * height * 3)};
  for (int r = 0; r < height; ++r)
    std::memcpy(&out.rgb[static_cast<size_t>(r) * width * 3], image.pixel(x0, y0 + r),
                static_cast<size_t>(width) * 3);
  return out;
}

}  // namespace i2p::data
