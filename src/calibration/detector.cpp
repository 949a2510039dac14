#include "calibration/detector.hpp"

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

#include <algorithm>
#include <map>
#include <opencv2/aruco.hpp>

namespace vn::calibration {

struct BoardDetector::Impl {
  AprilGrid grid;
  DetectorOptions options;
  apriltag_family_t* family{nullptr};
  apriltag_detector_t* detector{nullptr};
  cv::Ptr<cv::aruco::Dictionary> dictionary;
  cv::Ptr<cv::aruco::DetectorParameters> aruco_params;

  ~Impl() {
    if (detector != nullptr) apriltag_detector_destroy(detector);
    if (family != nullptr) tag36h11_destroy(family);
  }

  /// libapriltag pass at one decimation; corners as libapriltag orders them, minus 0.5 px.
  std::vector<TagObservation> detect_apriltag(const cv::Mat& gray, float decimate) const {
    detector->quad_decimate = decimate;
    // image_u8_t only views the buffer; libapriltag does not write to it.
    image_u8_t im{gray.cols, gray.rows, static_cast<int32_t>(gray.step[0]),
                  const_cast<uint8_t*>(gray.ptr<uint8_t>(0))};
    zarray_t* found = apriltag_detector_detect(detector, &im);
    std::vector<TagObservation> tags;
    for (int i = 0; i < zarray_size(found); ++i) {
      apriltag_detection_t* det = nullptr;
      zarray_get(found, i, &det);
      if (det->hamming > options.max_hamming) continue;
      if (static_cast<double>(det->decision_margin) < options.min_decision_margin) continue;
      TagObservation t;
      t.id = det->id;
      // libapriltag p[0..3] are tag coordinates (-1,1) (1,1) (1,-1) (-1,-1) with tag y down:
      // bottom-left, bottom-right, top-right, top-left of the upright tag = Kalibr's order.
      for (size_t k = 0; k < 4; ++k) {
        t.corners[k] = cv::Point2f(static_cast<float>(det->p[k][0] - 0.5),
                                   static_cast<float>(det->p[k][1] - 0.5));
      }
      tags.push_back(t);
    }
    apriltag_detections_destroy(found);
    return tags;
  }

  std::vector<TagObservation> detect_aruco(const cv::Mat& gray) const {
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    cv::aruco::detectMarkers(gray, dictionary, corners, ids, aruco_params);
    std::vector<TagObservation> tags;
    for (size_t i = 0; i < ids.size(); ++i) {
      TagObservation t;
      t.id = ids[i];
      // aruco orders corners clockwise from its marker's top-left, but OpenCV's APRILTAG_36h11
      // codes are libapriltag's rotated by 180°: its corner 0 is the printed tag's bottom-right.
      // Measured on rendered boards (test KalibrBoardWithTwoBitBorderReadByAruco): Kalibr's BL,
      // BR, TR, TL are aruco's 1, 0, 3, 2.
      static constexpr std::array<size_t, 4> kFromAruco{1, 0, 3, 2};
      for (size_t k = 0; k < 4; ++k) t.corners[k] = corners[i][kFromAruco[k]];
      tags.push_back(t);
    }
    return tags;
  }
};

BoardDetector::BoardDetector(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
BoardDetector::~BoardDetector() = default;

Result<std::unique_ptr<BoardDetector>> BoardDetector::create(const AprilGrid& grid,
                                                             const DetectorOptions& options) {
  if (auto st = validate(grid); !st) return tl::unexpected(st.error());
  if (!(options.quad_decimate >= 1.0f && options.quad_decimate <= 4.0f)) {
    return fail(ErrorCode::kOutOfRange, "detector.quad_decimate: must be in [1, 4], got {}",
                static_cast<double>(options.quad_decimate));
  }
  if (options.min_tags < 1) {
    return fail(ErrorCode::kOutOfRange, "detector.min_tags: must be >= 1, got {}",
                options.min_tags);
  }
  auto impl = std::make_unique<Impl>();
  impl->grid = grid;
  impl->options = options;
  if (grid.border_bits == 1) {
    impl->family = tag36h11_create();
    impl->detector = apriltag_detector_create();
    apriltag_detector_add_family_bits(impl->detector, impl->family, options.max_hamming);
    impl->detector->quad_decimate = options.quad_decimate;
    impl->detector->refine_edges = true;
    impl->detector->quad_sigma = 0.0f;
    impl->detector->decode_sharpening = 0.25;
    impl->detector->nthreads = options.threads;
  } else {
    impl->dictionary = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
    impl->aruco_params = cv::aruco::DetectorParameters::create();
    impl->aruco_params->markerBorderBits = 2;
    impl->aruco_params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  }
  return std::unique_ptr<BoardDetector>(new BoardDetector(std::move(impl)));
}

Result<FrameDetection> BoardDetector::detect(const cv::Mat& gray) {
  if (gray.empty()) return fail(ErrorCode::kInvalidArgument, "image: empty");
  if (gray.type() != CV_8UC1) {
    return fail(ErrorCode::kInvalidArgument, "image: must be 8-bit single channel, got type {}",
                gray.type());
  }
  const AprilGrid& g = impl_->grid;
  std::vector<TagObservation> tags;
  if (g.border_bits == 1) {
    tags = impl_->detect_apriltag(gray, impl_->options.quad_decimate);
    if (static_cast<int>(tags.size()) < impl_->options.min_tags &&
        impl_->options.retry_full_resolution && impl_->options.quad_decimate > 1.0f) {
      auto full = impl_->detect_apriltag(gray, 1.0f);
      if (full.size() > tags.size()) tags = std::move(full);
    }
  } else {
    tags = impl_->detect_aruco(gray);
  }
  // Keep ids that belong to the board and appear once (a duplicate is a stray tag in view).
  std::map<int, int> count;
  for (const auto& t : tags) ++count[t.id];
  FrameDetection out;
  for (const auto& t : tags) {
    if (t.id < 0 || t.id >= g.tag_count() || count[t.id] != 1) continue;
    out.tags.push_back(t);
  }
  std::sort(out.tags.begin(), out.tags.end(),
            [](const TagObservation& a, const TagObservation& b) { return a.id < b.id; });
  for (const auto& t : out.tags) {
    const auto corners3 = g.tag_corners(t.id);
    for (size_t k = 0; k < 4; ++k) {
      out.image_points.push_back(t.corners[k]);
      out.object_points.emplace_back(static_cast<float>(corners3[k].x()),
                                     static_cast<float>(corners3[k].y()), 0.0f);
    }
  }
  const int n = static_cast<int>(out.tags.size());
  out.accepted = n >= impl_->options.min_tags;
  if (!out.accepted) {
    out.reject_reason =
        fmt::format("only {} board tags found, need {}", n, impl_->options.min_tags);
  }
  return out;
}

}  // namespace vn::calibration
