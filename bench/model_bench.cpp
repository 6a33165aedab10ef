// i2p-model-bench: size, latency and peak memory of the DPA-I2P network on random protocol-sized inputs
// (160x512 image and prior, 40,960 points), for `make bench`. Builds with LibTorch + Eigen alone, so the same
// source can be built against a CUDA LibTorch on a GPU machine (--device cuda).
//
// Peak memory is the process's resident high-water mark (getrusage), so run one (preset, batch) per process;
// on CUDA also the caching allocator's peak. With --streams S (CUDA builds, -DI2P_WITH_CUDA), S threads run
// batches concurrently, each on its own CUDA stream, and the figure is wall time / pairs.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "i2p/model/network.hpp"

#ifdef I2P_WITH_CUDA
#include <c10/cuda/CUDACachingAllocator.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>

#include <thread>
#endif

int main(int argc, char** argv) {
  std::string preset = "small", device_name = "cpu";
  int batch = 1, iterations = 3, threads = 2, streams = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--preset")
      preset = v;
    else if (k == "--batch")
      batch = std::atoi(v.c_str());
    else if (k == "--iterations")
      iterations = std::atoi(v.c_str());
    else if (k == "--threads")
      threads = std::atoi(v.c_str());
    else if (k == "--device")
      device_name = v;
    else if (k == "--streams")
      streams = std::atoi(v.c_str());
    else {
      std::fprintf(stderr,
                   "usage: i2p-model-bench [--preset small|paper] [--batch N] [--iterations N] [--threads N] "
                   "[--device cpu|cuda] [--streams N]\n");
      return 2;
    }
  }
  auto cfg = i2p::model::ModelConfig::preset(preset);
  if (!cfg || batch < 1 || iterations < 1 || streams < 1) {
    std::fprintf(stderr, "i2p-model-bench: bad arguments\n");
    return 2;
  }
  const auto& c = *cfg;
  torch::set_num_threads(threads);
  torch::manual_seed(0);
  const torch::Device device(device_name);

  const int W = c.image_width, H = c.image_height;
  const size_t N = 40960;
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> uni(0.0f, 1.0f);
  std::vector<std::uint8_t> rgb(static_cast<size_t>(W * H * 3));
  for (auto& v : rgb) v = static_cast<std::uint8_t>(uni(rng) * 255);
  std::vector<float> depth(static_cast<size_t>(W * H)), conf(static_cast<size_t>(W * H)), xyz(N * 3);
  for (size_t i = 0; i < depth.size(); ++i) {
    depth[i] = 5.0f + 45.0f * uni(rng);
    conf[i] = uni(rng);
  }
  for (size_t i = 0; i < N; ++i) {  // a street-sized cloud: 100 m disc, ground and walls
    const float r = 2.0f + 60.0f * uni(rng), a = 6.2832f * uni(rng);
    xyz[3 * i] = r * std::cos(a);
    xyz[3 * i + 1] = 1.7f - 4.0f * uni(rng) * (uni(rng) < 0.3f);
    xyz[3 * i + 2] = r * std::sin(a);
  }
  i2p::model::SampleView view;
  view.rgb = rgb.data();
  view.depth_m = depth.data();
  view.confidence = conf.data();
  view.camera = {359.0, 359.0, 256.0, 80.0, W, H};
  view.xyz = xyz.data();
  view.num_points = N;
  std::vector<i2p::model::SampleView> views(static_cast<size_t>(batch), view);

  i2p::model::DpaNet net(c);
  net->eval();
  net->to(device);
  c10::InferenceMode guard;
  using Clock = std::chrono::steady_clock;
  std::vector<double> prepare_ms, forward_ms;
  for (int it = 0; it < iterations + 1; ++it) {  // the first run warms up
    const auto t0 = Clock::now();
    auto in = i2p::model::make_inputs(views, c, static_cast<std::uint64_t>(it)).value().to(device);
    const auto t1 = Clock::now();
    auto out = net->forward(in);
    auto T = out.T_final().to(torch::kCPU);  // waits for the device
    const auto t2 = Clock::now();
    if (it == 0) continue;
    prepare_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    forward_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  std::sort(prepare_ms.begin(), prepare_ms.end());
  std::sort(forward_ms.begin(), forward_ms.end());
  double streams_ms_per_pair = 0, gpu_peak_mb = 0;
#ifdef I2P_WITH_CUDA
  if (device.is_cuda()) {
    // Concurrent batches: inputs prepared once per stream, then `iterations` forward passes per stream.
    std::vector<i2p::model::NetworkInputs> per_stream;
    for (int s = 0; s < streams; ++s)
      per_stream.push_back(
          i2p::model::make_inputs(views, c, static_cast<std::uint64_t>(100 + s)).value().to(device));
    torch::cuda::synchronize();
    const auto t0 = Clock::now();
    std::vector<std::thread> workers;
    for (int s = 0; s < streams; ++s) {
      workers.emplace_back([&, s] {
        c10::InferenceMode g;
        c10::cuda::CUDAStreamGuard sg(
            c10::cuda::getStreamFromPool(false, device.index() < 0 ? 0 : device.index()));
        for (int it = 0; it < iterations; ++it) net->forward(per_stream[static_cast<size_t>(s)]);
        c10::cuda::getCurrentCUDAStream().synchronize();
      });
    }
    for (auto& w : workers) w.join();
    streams_ms_per_pair =
        std::chrono::duration<double, std::milli>(Clock::now() - t0).count() / (streams * iterations * batch);
    const auto stats =
        c10::cuda::CUDACachingAllocator::getDeviceStats(device.index() < 0 ? 0 : device.index());
    gpu_peak_mb = static_cast<double>(stats.reserved_bytes[0].peak) / (1024.0 * 1024.0);
  }
#endif
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  const double params = static_cast<double>(net->parameter_count());
  const double prep = prepare_ms[prepare_ms.size() / 2], fwd = forward_ms[forward_ms.size() / 2];
  std::printf(
      "{\"preset\": \"%s\", \"device\": \"%s\", \"threads\": %d, \"batch\": %d, \"parameters\": %.0f, "
      "\"weights_mb\": %.2f, "
      "\"prepare_ms_per_pair\": %.1f, \"forward_ms_per_pair\": %.1f, \"total_ms_per_pair\": %.1f, "
      "\"peak_rss_mb\": %.0f, "
      "\"streams\": %d, \"streams_ms_per_pair\": %.2f, \"gpu_reserved_peak_mb\": %.0f}\n",
      preset.c_str(), device_name.c_str(), threads, batch, params, params * 4.0 / 1e6, prep / batch,
      fwd / batch, (prep + fwd) / batch, static_cast<double>(ru.ru_maxrss) / 1024.0, streams,
      streams_ms_per_pair, gpu_peak_mb);
  return 0;
}
