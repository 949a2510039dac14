#include "capture/dataset_recorder.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <system_error>
#include <vector>

#include "core/fs.hpp"

namespace vn::capture {

namespace fs = std::filesystem;

// One append-only CSV; opened on first use so a recording has only the streams it saw.
struct CsvFile {
  fs::path path;
  const char* header{nullptr};
  std::FILE* file{nullptr};
  bool failed{false};

  bool line(const std::string& text) {
    if (failed) return false;
    if (file == nullptr) {
      std::error_code ec;
      fs::create_directories(path.parent_path(), ec);
      file = std::fopen(path.c_str(), "wb");
      if (file == nullptr) {
        failed = true;
        return false;
      }
      std::fputs(header, file);
      std::fputc('\n', file);
    }
    return std::fputs(text.c_str(), file) >= 0;
  }
  bool flush() { return file == nullptr || std::fflush(file) == 0; }
  bool close() {
    if (file == nullptr) return !failed;
    const bool good = std::fclose(file) == 0;
    file = nullptr;
    return good && !failed;
  }
};

struct DatasetRecorder::Files {
  CsvFile cam, imu, range, telemetry, truth;
  fs::path image_dir;
};

DatasetRecorder::DatasetRecorder(RecorderOptions options)
    : options_(std::move(options)), layout_{options_.dir}, files_(std::make_unique<Files>()) {}

Result<std::unique_ptr<DatasetRecorder>> DatasetRecorder::start(RecorderOptions options) {
  if (options.frame_queue == 0 || options.sample_queue == 0) {
    return fail(ErrorCode::kInvalidArgument, "recorder: queue sizes must be > 0");
  }
  if (options.png_compression < 0 || options.png_compression > 9) {
    return fail(ErrorCode::kInvalidArgument, "recorder: png_compression must be in [0, 9], got {}",
                options.png_compression);
  }
  std::unique_ptr<DatasetRecorder> r(new DatasetRecorder(std::move(options)));
  Files& f = *r->files_;
  f.image_dir = r->layout_.cam_dir(0) / "data";
  std::error_code ec;
  fs::create_directories(f.image_dir, ec);
  if (ec) {
    return fail(ErrorCode::kIo, "recorder: cannot create '{}': {}", f.image_dir.string(),
                ec.message());
  }
  f.cam = CsvFile{r->layout_.cam_dir(0) / "data.csv", kCamCsvHeader};
  f.imu = CsvFile{r->layout_.imu_csv(), kImuCsvHeader};
  f.range = CsvFile{r->layout_.range_csv(), kRangeCsvHeader};
  f.telemetry = CsvFile{r->layout_.telemetry_csv(), kTelemetryCsvHeader};
  f.truth = CsvFile{r->layout_.groundtruth_csv(), kGroundTruthCsvHeader};
  // The frame list exists from the start, so an interrupted recording is still a dataset.
  if (!f.cam.line("")) {
    return fail(ErrorCode::kIo, "recorder: cannot create '{}'", f.cam.path.string());
  }
  if (r->options_.camera) {
    if (auto s =
            write_file_atomic(r->layout_.cam_dir(0) / "sensor.yaml",
                              euroc_camera_yaml(*r->options_.camera, r->options_.camera_rate_hz));
        !s) {
      return tl::unexpected(s.error());
    }
  }
  r->thread_ = std::thread([p = r.get()] { p->run(); });
  return r;
}

DatasetRecorder::~DatasetRecorder() {
  (void)stop();
}

bool DatasetRecorder::add_frame(const Frame& frame) {
  std::lock_guard lock(mutex_);
  if (stopping_ || frames_.size() >= options_.frame_queue) {
    ++stats_.frames_dropped;
    return false;
  }
  // The writer gets pixels of its own: a camera may hand out a buffer it reuses (V4L2 mmap), and a
  // cv::Mat shared across threads is released through OpenCV's own atomics, which ThreadSanitizer
  // cannot see (CI reported that as a race).
  Frame owned = frame;
  owned.gray = frame.gray.clone();
  frames_.push_back(std::move(owned));
  wake_.notify_one();
  return true;
}

bool DatasetRecorder::add_sample(Sample s) {
  std::lock_guard lock(mutex_);
  if (stopping_ || samples_.size() >= options_.sample_queue) {
    ++stats_.samples_dropped;
    return false;
  }
  samples_.push_back(std::move(s));
  wake_.notify_one();
  return true;
}

bool DatasetRecorder::add_imu(const ImuSample& sample) {
  return add_sample(sample);
}
bool DatasetRecorder::add_range(const RangeReading& reading) {
  return add_sample(reading);
}
bool DatasetRecorder::add_telemetry(const TelemetrySample& sample) {
  return add_sample(sample);
}
bool DatasetRecorder::add_groundtruth(const GroundTruthSample& sample) {
  return add_sample(sample);
}

RecorderStats DatasetRecorder::stats() const {
  std::lock_guard lock(mutex_);
  RecorderStats s = stats_;
  s.frames_queued = frames_.size();
  s.samples_queued = samples_.size();
  return s;
}

void DatasetRecorder::note_error(std::string message) {
  std::lock_guard lock(mutex_);
  ++stats_.write_errors;
  if (!first_error_) first_error_ = Error{ErrorCode::kIo, std::move(message)};
}

void DatasetRecorder::write_frame(const Frame& f) {
  const bool png = options_.image_format == RecordImageFormat::kPng;
  const std::string name = fmt::format("{}.{}", f.t_exposure_ns, png ? "png" : "pgm");
  const fs::path final_path = files_->image_dir / name;
  const fs::path tmp_path =
      files_->image_dir / fmt::format(".{}.tmp.{}", f.t_exposure_ns, png ? "png" : "pgm");
  if (png) {
    bool written = false;
    try {
      written =
          !f.gray.empty() && cv::imwrite(tmp_path.string(), f.gray,
                                         {cv::IMWRITE_PNG_COMPRESSION, options_.png_compression});
    } catch (const cv::Exception& e) {
      note_error(fmt::format("recorder: cannot write '{}': {}", tmp_path.string(), e.what()));
      return;
    }
    if (!written) {
      note_error(fmt::format("recorder: cannot write '{}'", tmp_path.string()));
      return;
    }
  } else if (auto s = write_pgm(tmp_path, f.gray); !s) {
    note_error("recorder: " + s.error().message);
    return;
  }
  std::error_code ec;
  fs::rename(tmp_path, final_path, ec);
  if (ec) {
    note_error(fmt::format("recorder: cannot rename '{}': {}", tmp_path.string(), ec.message()));
    return;
  }
  // Listed only once the image is complete on disk.
  if (!files_->cam.line(fmt::format("{},{}\n", f.t_exposure_ns, name))) {
    note_error(fmt::format("recorder: cannot append to '{}'", files_->cam.path.string()));
    return;
  }
  std::lock_guard lock(mutex_);
  ++stats_.frames_written;
}

void DatasetRecorder::write_sample(const Sample& s) {
  bool good = false;
  const CsvFile* file = nullptr;
  if (const auto* m = std::get_if<ImuSample>(&s)) {
    file = &files_->imu;
    good = files_->imu.line(fmt::format("{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}\n",
                                        m->t_sample_ns, m->gyro_rad_s.x(), m->gyro_rad_s.y(),
                                        m->gyro_rad_s.z(), m->accel_m_s2.x(), m->accel_m_s2.y(),
                                        m->accel_m_s2.z()));
  } else if (const auto* r = std::get_if<RangeReading>(&s)) {
    file = &files_->range;
    good = files_->range.line(
        fmt::format("{},{:.17g},{}\n", r->t_sample_ns, r->range_m, r->valid ? 1 : 0));
  } else if (const auto* t = std::get_if<TelemetrySample>(&s)) {
    file = &files_->telemetry;
    // Field names go into a CSV cell: commas and newlines would break the row.
    std::string field = t->field;
    for (char& c : field) {
      if (c == ',' || c == '\n' || c == '\r') c = '_';
    }
    good = files_->telemetry.line(fmt::format("{},{},{:.17g}\n", t->t_ns, field, t->value));
  } else if (const auto* g = std::get_if<GroundTruthSample>(&s)) {
    file = &files_->truth;
    const Vec3 p = g->T_world_body.translation();
    Quat q(g->T_world_body.linear());
    q.normalize();
    if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // EuRoC files keep w >= 0
    const Vec3 v =
        g->v_world_m_s.value_or(Vec3::Constant(std::numeric_limits<double>::quiet_NaN()));
    good = files_->truth.line(fmt::format(
        "{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}\n",
        g->t_ns, p.x(), p.y(), p.z(), q.w(), q.x(), q.y(), q.z(), v.x(), v.y(), v.z()));
  }
  if (!good) {
    note_error(fmt::format("recorder: cannot append to '{}'", file ? file->path.string() : "?"));
    return;
  }
  std::lock_guard lock(mutex_);
  ++stats_.samples_written;
}

void DatasetRecorder::run() {
  std::vector<Sample> batch;
  for (;;) {
    std::optional<Frame> frame;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stopping_ || !frames_.empty() || !samples_.empty(); });
      if (frames_.empty() && samples_.empty()) break;  // stopping and drained
      batch.assign(std::make_move_iterator(samples_.begin()),
                   std::make_move_iterator(samples_.end()));
      samples_.clear();
      if (!frames_.empty()) {
        frame = std::move(frames_.front());
        frames_.pop_front();
      }
    }
    for (const Sample& s : batch) write_sample(s);
    batch.clear();
    if (frame) {
      if (options_.before_frame_write) options_.before_frame_write();
      write_frame(*frame);
    }
    // A crash loses at most what is in stdio's buffers since the last frame.
    files_->cam.flush();
    files_->imu.flush();
    files_->range.flush();
    files_->telemetry.flush();
    files_->truth.flush();
  }
}

Status DatasetRecorder::stop() {
  {
    std::lock_guard lock(mutex_);
    if (stopped_) return first_error_ ? Status(tl::unexpected(*first_error_)) : ok();
    stopping_ = true;
    wake_.notify_all();
  }
  if (thread_.joinable()) thread_.join();
  for (CsvFile* f :
       {&files_->cam, &files_->imu, &files_->range, &files_->telemetry, &files_->truth}) {
    if (!f->close()) note_error(fmt::format("recorder: cannot close '{}'", f->path.string()));
  }
  std::lock_guard lock(mutex_);
  stopped_ = true;
  if (first_error_) return tl::unexpected(*first_error_);
  return ok();
}

}  // namespace vn::capture
