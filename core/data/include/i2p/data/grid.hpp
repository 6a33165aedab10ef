// A dense row-major 2D array of values (a depth map, a confidence map, a mask). Index = row * width + col.
#pragma once

#include <cstddef>
#include <vector>

namespace i2p::data {

template <typename T>
struct Grid {
  int width = 0;
  int height = 0;
  std::vector<T> values;

  Grid() = default;
  Grid(int w, int h, T fill = T{}) : width(w), height(h), values(static_cast<size_t>(w) * h, fill) {}

  bool empty() const { return values.empty(); }
  size_t size() const { return values.size(); }
  T& at(int col, int row) { return values[static_cast<size_t>(row) * width + col]; }
  const T& at(int col, int row) const { return values[static_cast<size_t>(row) * width + col]; }
  bool same_size(int w, int h) const { return width == w && height == h; }
  template <typename U>
  bool same_size(const Grid<U>& other) const {
    return width == other.width && height == other.height;
  }
};

using GridF = Grid<float>;

}  // namespace i2p::data
