// 8-bit RGB image, row-major, 3 bytes per pixel (R, G, B). Decoding and resampling use OpenCV internally;
// OpenCV types never appear in this interface.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include "i2p/common/result.hpp"

namespace i2p::data {

struct ImageRgb8 {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;  // width * height * 3

  bool empty() const { return rgb.empty(); }
  const std::uint8_t* pixel(int col, int row) const {
    return &rgb[(static_cast<size_t>(row) * width + col) * 3];
  }
};

Result<ImageRgb8> read_image(const std::filesystem::path& path);
// PNG or JPEG bytes, at most max_pixels (width * height, checked on the header before decoding).
Result<ImageRgb8> decode_image(std::span<const std::uint8_t> bytes, long max_pixels = 64L << 20);
// Width and height from a PNG's IHDR or a JPEG's start-of-frame, without decoding; nullopt for anything else.
std::optional<std::pair<long, long>> peek_image_size(std::span<const std::uint8_t> bytes);
Status write_png(const std::filesystem::path& path, const ImageRgb8& image);
Status write_jpeg(const std::filesystem::path& path, const ImageRgb8& image,
                  int quality = 95);                           // quality 1..100
std::vector<std::uint8_t> encode_png(const ImageRgb8& image);  // a PNG file's bytes

// Bilinear resampling to width x height (pixel-centre aligned, as cv::resize with INTER_LINEAR).
ImageRgb8 resize_image(const ImageRgb8& image, int width, int height);
// Precondition: the window lies inside the image.
ImageRgb8 crop_image(const ImageRgb8& image, int x0, int y0, int width, int height);

}  // namespace i2p::data
