// Camera buffer → gray conversion cost at 640x480, each against the obvious alternative run in
// the same process: MJPEG decoded straight to gray by TurboJPEG vs cv::imdecode to colour then
// cvtColor; YUYV luma extraction vs cv::cvtColor(COLOR_YUV2GRAY_YUYV).
#include <benchmark/benchmark.h>
#include <turbojpeg.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "capture/convert.hpp"

namespace {

constexpr int kW = 640;
constexpr int kH = 480;

cv::Mat scene() {
  cv::Mat bgr(kH, kW, CV_8UC3);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      const double v = 128 + 50 * std::sin(x * 0.07) * std::cos(y * 0.05) + ((x * 7 + y * 3) % 23);
      bgr.at<cv::Vec3b>(y, x) = {cv::saturate_cast<uint8_t>(v), cv::saturate_cast<uint8_t>(v * 0.8),
                                 cv::saturate_cast<uint8_t>(255 - v)};
    }
  }
  return bgr;
}

const std::vector<uint8_t>& jpeg422() {
  static const std::vector<uint8_t> data = [] {
    const cv::Mat img = scene();
    tjhandle h = tjInitCompress();
    unsigned char* buf = nullptr;
    unsigned long size = 0;
    tjCompress2(h, img.data, kW, static_cast<int>(img.step), kH, TJPF_BGR, &buf, &size, TJSAMP_422,
                85, 0);
    std::vector<uint8_t> out(buf, buf + size);
    tjFree(buf);
    tjDestroy(h);
    return out;
  }();
  return data;
}

const std::vector<uint8_t>& yuyv() {
  static const std::vector<uint8_t> data = [] {
    std::vector<uint8_t> out(static_cast<size_t>(kW) * kH * 2);
    for (size_t i = 0; i < out.size(); ++i) out[i] = static_cast<uint8_t>((i * 31) & 0xFF);
    return out;
  }();
  return data;
}

void BM_MjpegBaselineImdecodeColorThenGray(benchmark::State& state) {
  const cv::Mat raw(1, static_cast<int>(jpeg422().size()), CV_8UC1,
                    const_cast<uint8_t*>(jpeg422().data()));
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    cv::Mat bgr = cv::imdecode(raw, cv::IMREAD_COLOR);
    cv::Mat gray;
    cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
    benchmark::DoNotOptimize(gray.data);
  }
}
BENCHMARK(BM_MjpegBaselineImdecodeColorThenGray)->Unit(benchmark::kMillisecond);

void BM_MjpegTurboGray(benchmark::State& state) {
  vn::capture::JpegGrayDecoder dec;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    auto gray = dec.decode(jpeg422(), kW, kH);
    benchmark::DoNotOptimize(gray->data);
  }
}
BENCHMARK(BM_MjpegTurboGray)->Unit(benchmark::kMillisecond);

void BM_YuyvBaselineCvtColor(benchmark::State& state) {
  const cv::Mat packed(kH, kW, CV_8UC2, const_cast<uint8_t*>(yuyv().data()));
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    cv::Mat gray;
    cv::cvtColor(packed, gray, cv::COLOR_YUV2GRAY_YUYV);
    benchmark::DoNotOptimize(gray.data);
  }
}
BENCHMARK(BM_YuyvBaselineCvtColor)->Unit(benchmark::kMillisecond);

void BM_YuyvLumaPlane(benchmark::State& state) {
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop
    auto gray = vn::capture::yuyv_to_gray(yuyv(), kW, kH, 2 * kW);
    benchmark::DoNotOptimize(gray->data);
  }
}
BENCHMARK(BM_YuyvLumaPlane)->Unit(benchmark::kMillisecond);

class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.run_type == Run::RT_Iteration && r.iterations > 0) {
        const double unit = r.time_unit == benchmark::kMillisecond   ? 1.0
                            : r.time_unit == benchmark::kMicrosecond ? 1e-3
                            : r.time_unit == benchmark::kNanosecond  ? 1e-6
                                                                     : 1e3;
        ms_[r.benchmark_name()] = r.GetAdjustedRealTime() * unit;
      }
    }
  }
  std::map<std::string, double> ms_;
};

void ratio(const std::map<std::string, double>& t, const char* base, const char* ours) {
  const auto b = t.find(base);
  const auto o = t.find(ours);
  if (b == t.end() || o == t.end() || o->second <= 0.0) {
    std::printf("%s or %s did not run; no ratio\n", base, ours);
    return;
  }
  std::printf("%-22s %7.3f ms/frame vs baseline %-40s %7.3f ms: %5.2fx faster\n", ours, o->second,
              base, b->second, b->second / o->second);
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  std::printf("\n640x480 frames:\n");
  ratio(reporter.ms_, "BM_MjpegBaselineImdecodeColorThenGray", "BM_MjpegTurboGray");
  ratio(reporter.ms_, "BM_YuyvBaselineCvtColor", "BM_YuyvLumaPlane");
  benchmark::Shutdown();
  return 0;
}
