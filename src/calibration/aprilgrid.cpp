#include "calibration/aprilgrid.hpp"

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "calibration/json_integer.hpp"
#include "core/fs.hpp"

namespace vn::calibration {
namespace {

/// An axis-aligned black rectangle on the board [m], board frame (y up).
struct BlackRect {
  double x0, y0, x1, y1;
};

struct FamilyDeleter {
  void operator()(apriltag_family_t* f) const { tag36h11_destroy(f); }
};

/// Cell (col, row-from-top) → black? for a 36h11 tag with the given border, side 6 + 2·border.
std::vector<bool> tag_cells(const apriltag_family_t& fam, int id, int border_bits) {
  const int side = 6 + 2 * border_bits;
  std::vector<bool> black(static_cast<size_t>(side * side), true);
  const uint64_t code = fam.codes[id];
  // libapriltag's bit_x/bit_y are inside its 1-bit border; shift them for thicker borders.
  const int offset = border_bits - 1;
  for (uint32_t i = 0; i < fam.nbits; ++i) {
    const bool white = ((code >> (fam.nbits - i - 1U)) & 1U) != 0U;
    const int x = static_cast<int>(fam.bit_x[i]) + offset;
    const int y = static_cast<int>(fam.bit_y[i]) + offset;
    black[(static_cast<size_t>(y) * static_cast<size_t>(side)) + static_cast<size_t>(x)] = !white;
  }
  return black;
}

/// All black rectangles of the board: horizontal runs of black bits per tag row, plus Kalibr's
/// corner squares between tags when the border is 2 bits.
std::vector<BlackRect> black_rects(const AprilGrid& g) {
  std::unique_ptr<apriltag_family_t, FamilyDeleter> fam(tag36h11_create());
  std::vector<BlackRect> rects;
  const int side = 6 + 2 * g.border_bits;
  const double bit = g.bit_size_m();
  for (int id = 0; id < g.tag_count(); ++id) {
    const auto cells = tag_cells(*fam, id, g.border_bits);
    const double tx = (id % g.cols) * g.pitch_m();
    const int tag_row = id / g.cols;
    const double ty = tag_row * g.pitch_m();
    for (int r = 0; r < side; ++r) {
      // Row r counts from the top of the tag; the board y axis points up.
      const double y1 = ty + g.tag_size_m - r * bit;
      const auto row = static_cast<size_t>(r) * static_cast<size_t>(side);
      int c = 0;
      while (c < side) {
        if (!cells[row + static_cast<size_t>(c)]) {
          ++c;
          continue;
        }
        const int start = c;
        while (c < side && cells[row + static_cast<size_t>(c)]) ++c;
        rects.push_back({tx + start * bit, y1 - bit, tx + c * bit, y1});
      }
    }
  }
  if (g.border_bits == 2 && g.tag_spacing > 0.0) {
    const double s = g.tag_spacing * g.tag_size_m;
    for (int j = 0; j <= g.rows; ++j) {
      for (int i = 0; i <= g.cols; ++i) {
        const double x = i * g.pitch_m() - s;
        const double y = j * g.pitch_m() - s;
        rects.push_back({x, y, x + s, y + s});
      }
    }
  }
  return rects;
}

/// Adds the pixel coverage of a rectangle given in pixel-edge coordinates (pixel i spans
/// [i, i+1)) to a float image, so edges at fractional positions are area-antialiased.
void cover_rect(cv::Mat& acc, double u0, double v0, double u1, double v1) {
  const int c0 = std::max(0, static_cast<int>(std::floor(u0)));
  const int c1 = std::min(acc.cols - 1, static_cast<int>(std::ceil(u1)) - 1);
  const int r0 = std::max(0, static_cast<int>(std::floor(v0)));
  const int r1 = std::min(acc.rows - 1, static_cast<int>(std::ceil(v1)) - 1);
  for (int r = r0; r <= r1; ++r) {
    const double cy = std::min(v1, r + 1.0) - std::max(v0, static_cast<double>(r));
    if (cy <= 0.0) continue;
    auto* row = acc.ptr<float>(r);
    for (int c = c0; c <= c1; ++c) {
      const double cx = std::min(u1, c + 1.0) - std::max(u0, static_cast<double>(c));
      if (cx > 0.0) row[c] += static_cast<float>(cx * cy);
    }
  }
}

std::string fmt_num(double v) {
  return fmt::format("{:.6f}", v);
}

}  // namespace

std::array<Vec3, 4> AprilGrid::tag_corners(int id) const {
  const double x = (id % cols) * pitch_m();
  const int tag_row = id / cols;
  const double y = tag_row * pitch_m();
  const double s = tag_size_m;
  return {Vec3(x, y, 0.0), Vec3(x + s, y, 0.0), Vec3(x + s, y + s, 0.0), Vec3(x, y + s, 0.0)};
}

Status validate(const AprilGrid& g, std::string_view where) {
  if (g.rows < 1 || g.rows > 50) {
    return fail(ErrorCode::kOutOfRange, "{}.tagRows: must be in [1, 50], got {}", where, g.rows);
  }
  if (g.cols < 1 || g.cols > 50) {
    return fail(ErrorCode::kOutOfRange, "{}.tagCols: must be in [1, 50], got {}", where, g.cols);
  }
  // 36h11 has 587 codes; ids are row-major from 0.
  if (g.tag_count() > 587) {
    return fail(ErrorCode::kOutOfRange, "{}: {}x{} = {} tags exceeds the 587 codes of 36h11", where,
                g.rows, g.cols, g.tag_count());
  }
  if (!(g.tag_size_m > 0.001 && g.tag_size_m < 2.0)) {
    return fail(ErrorCode::kOutOfRange, "{}.tagSize: must be in (0.001, 2) m, got {}", where,
                g.tag_size_m);
  }
  if (!(g.tag_spacing >= 0.0 && g.tag_spacing <= 2.0)) {
    return fail(ErrorCode::kOutOfRange,
                "{}.tagSpacing: must be in [0, 2] (ratio of tagSize), got {}", where,
                g.tag_spacing);
  }
  if (g.border_bits != 1 && g.border_bits != 2) {
    return fail(ErrorCode::kOutOfRange, "{}.tagBorderBits: must be 1 or 2, got {}", where,
                g.border_bits);
  }
  return ok();
}

Result<AprilGrid> aprilgrid_from_json(const nlohmann::json& target, std::string_view where) {
  if (!target.is_object()) return fail(ErrorCode::kInvalidArgument, "{}: must be an object", where);
  const auto integer = [&](const char* key, int& out) -> Status {
    auto v = json_integer_field<int>(target, key, fmt::format("{}.{}", where, key));
    if (!v) return tl::unexpected(v.error());
    out = *v;
    return ok();
  };
  const auto number = [&](const char* key, double& out) -> Status {
    const auto it = target.find(key);
    if (it == target.end() || !it->is_number()) {
      return fail(ErrorCode::kInvalidArgument, "{}.{}: missing or not a number", where, key);
    }
    out = it->get<double>();
    return ok();
  };
  AprilGrid g;
  if (auto st = integer("tagCols", g.cols); !st) return tl::unexpected(st.error());
  if (auto st = integer("tagRows", g.rows); !st) return tl::unexpected(st.error());
  if (auto st = number("tagSize", g.tag_size_m); !st) return tl::unexpected(st.error());
  if (auto st = number("tagSpacing", g.tag_spacing); !st) return tl::unexpected(st.error());
  if (target.contains("tagBorderBits")) {
    if (auto st = integer("tagBorderBits", g.border_bits); !st) return tl::unexpected(st.error());
  }
  if (auto st = validate(g, where); !st) return tl::unexpected(st.error());
  return g;
}

Result<AprilGrid> parse_target_yaml(std::string_view yaml) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml));
  } catch (const YAML::Exception& e) {
    return fail(ErrorCode::kParse, "target yaml: {}", e.what());
  }
  if (!root.IsMap()) return fail(ErrorCode::kParse, "target yaml: expected a mapping");
  AprilGrid g;
  try {
    const auto type = root["target_type"];
    if (!type) return fail(ErrorCode::kInvalidArgument, "target.target_type: missing");
    if (type.as<std::string>() != "aprilgrid") {
      return fail(ErrorCode::kInvalidArgument,
                  "target.target_type: only 'aprilgrid' is supported, got '{}'",
                  type.as<std::string>());
    }
    for (const char* key : {"tagCols", "tagRows", "tagSize", "tagSpacing"}) {
      if (!root[key]) return fail(ErrorCode::kInvalidArgument, "target.{}: missing", key);
    }
    g.cols = root["tagCols"].as<int>();
    g.rows = root["tagRows"].as<int>();
    g.tag_size_m = root["tagSize"].as<double>();
    g.tag_spacing = root["tagSpacing"].as<double>();
    g.border_bits = root["tagBorderBits"] ? root["tagBorderBits"].as<int>() : 2;
  } catch (const YAML::Exception& e) {
    return fail(ErrorCode::kParse, "target yaml: {}", e.what());
  }
  if (auto st = validate(g); !st) return tl::unexpected(st.error());
  return g;
}

std::string to_target_yaml(const AprilGrid& g) {
  return fmt::format(
      "target_type: 'aprilgrid'  # AprilTag 36h11 grid, ids row-major from 0 (tag 0 bottom left)\n"
      "tagCols: {}\n"
      "tagRows: {}\n"
      "tagSize: {}  # black square edge to edge [m]\n"
      "tagSpacing: {}  # gap between tags / tagSize\n"
      "tagBorderBits: {}  # 1 = standard libapriltag tags, 2 = Kalibr-printed\n",
      g.cols, g.rows, fmt_num(g.tag_size_m), fmt_num(g.tag_spacing), g.border_bits);
}

Result<BoardRaster> rasterize_board(const AprilGrid& g, int px_per_bit, int margin_bits) {
  if (auto st = validate(g); !st) return tl::unexpected(st.error());
  if (px_per_bit < 1 || px_per_bit > 200) {
    return fail(ErrorCode::kOutOfRange, "px_per_bit: must be in [1, 200], got {}", px_per_bit);
  }
  if (margin_bits < 0) {
    return fail(ErrorCode::kOutOfRange, "margin_bits: must be >= 0, got {}", margin_bits);
  }
  BoardRaster out;
  out.px_per_m = px_per_bit / g.bit_size_m();
  const double margin_px = margin_bits * px_per_bit;
  const int w = static_cast<int>(std::ceil(g.width_m() * out.px_per_m + 2 * margin_px - 1e-6));
  const int h = static_cast<int>(std::ceil(g.height_m() * out.px_per_m + 2 * margin_px - 1e-6));
  // Pixel-centre convention: edge coordinate e maps to centre coordinate e − 0.5.
  out.origin_u_px = margin_px - 0.5;
  out.origin_v_px = h - margin_px - 0.5;
  cv::Mat acc(h, w, CV_32F, cv::Scalar(0.0));
  for (const auto& r : black_rects(g)) {
    cover_rect(acc, margin_px + r.x0 * out.px_per_m, h - margin_px - r.y1 * out.px_per_m,
               margin_px + r.x1 * out.px_per_m, h - margin_px - r.y0 * out.px_per_m);
  }
  acc.convertTo(out.image, CV_8U, -255.0, 255.0);
  return out;
}

Result<std::array<double, 2>> paper_size_mm(std::string_view paper) {
  if (paper == "a4") return std::array<double, 2>{210.0, 297.0};
  if (paper == "a3") return std::array<double, 2>{297.0, 420.0};
  if (paper == "letter") return std::array<double, 2>{215.9, 279.4};
  return fail(ErrorCode::kInvalidArgument, "board.paper: must be a4, a3, letter or fit, got '{}'",
              paper);
}

Status make_board(const BoardOptions& o, const std::filesystem::path& out_dir) {
  if (auto st = validate(o.grid); !st) return st;
  if (!(o.dpi >= 50.0 && o.dpi <= 2400.0)) {
    return fail(ErrorCode::kOutOfRange, "board.dpi: must be in [50, 2400], got {}", o.dpi);
  }
  if (o.basename.empty() || o.basename.find('/') != std::string::npos) {
    return fail(ErrorCode::kInvalidArgument, "board.basename: must be a plain file stem, got '{}'",
                o.basename);
  }
  const AprilGrid& g = o.grid;
  // The quiet zone around the grid: at least two bits or the gap, whichever is larger.
  const double margin_m = std::max(2.0 * g.bit_size_m(), g.tag_spacing * g.tag_size_m) + 0.002;
  double page_w_mm = 0.0;
  double page_h_mm = 0.0;
  if (o.paper == "fit") {
    page_w_mm = (g.width_m() + 2 * margin_m) * 1000.0;
    page_h_mm = (g.height_m() + 2 * margin_m) * 1000.0;
  } else {
    auto size = paper_size_mm(o.paper);
    if (!size) return tl::unexpected(size.error());
    page_w_mm = (*size)[0];
    page_h_mm = (*size)[1];
    const double need_w = (g.width_m() + 2 * margin_m) * 1000.0;
    const double need_h = (g.height_m() + 2 * margin_m) * 1000.0;
    if (need_w > page_w_mm || need_h > page_h_mm) {
      return fail(
          ErrorCode::kOutOfRange,
          "board.paper: a {:.1f} x {:.1f} mm board (with margin) does not fit {} ({} x {} mm); "
          "use a smaller tagSize or paper 'fit'",
          need_w, need_h, o.paper, page_w_mm, page_h_mm);
    }
  }
  // Board centred on the page; offsets of the board origin from the page's bottom-left [m].
  const double off_x = (page_w_mm / 1000.0 - g.width_m()) / 2.0;
  const double off_y = (page_h_mm / 1000.0 - g.height_m()) / 2.0;
  const auto rects = black_rects(g);

  // PNG: the page at the DPI, area-antialiased where an edge falls inside a pixel.
  const double px_per_m = o.dpi / 0.0254;
  const int w = static_cast<int>(std::lround(page_w_mm / 25.4 * o.dpi));
  const int h = static_cast<int>(std::lround(page_h_mm / 25.4 * o.dpi));
  cv::Mat acc(h, w, CV_32F, cv::Scalar(0.0));
  for (const auto& r : rects) {
    cover_rect(acc, (off_x + r.x0) * px_per_m, h - (off_y + r.y1) * px_per_m,
               (off_x + r.x1) * px_per_m, h - (off_y + r.y0) * px_per_m);
  }
  cv::Mat img;
  acc.convertTo(img, CV_8U, -255.0, 255.0);
  std::vector<uchar> png;
  if (!cv::imencode(".png", img, png)) return fail(ErrorCode::kInternal, "PNG encoding failed");

  // PDF: one page in points (1/72 in), black squares as filled rectangles at exact size.
  const double pt_per_m = 72.0 / 0.0254;
  std::string content = "0 g\n";
  for (const auto& r : rects) {
    content +=
        fmt::format("{:.4f} {:.4f} {:.4f} {:.4f} re\n", (off_x + r.x0) * pt_per_m,
                    (off_y + r.y0) * pt_per_m, (r.x1 - r.x0) * pt_per_m, (r.y1 - r.y0) * pt_per_m);
  }
  content += "f\n";
  // A caption under the board so a printout is identifiable; 8 pt Helvetica.
  content += fmt::format(
      "BT /F1 8 Tf {:.2f} {:.2f} Td (vision-nav aprilgrid 36h11 {}x{} tagSize {} m tagSpacing {} "
      "border {} - print at 100%) Tj ET\n",
      off_x * pt_per_m, std::max(10.0, (off_y - margin_m) * pt_per_m - 10.0), g.cols, g.rows,
      g.tag_size_m, g.tag_spacing, g.border_bits);
  std::vector<std::string> objs;
  objs.push_back("<< /Type /Catalog /Pages 2 0 R >>");
  objs.push_back("<< /Type /Pages /Kids [3 0 R] /Count 1 >>");
  objs.push_back(
      fmt::format("<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {:.3f} {:.3f}] /Contents 4 0 R "
                  "/Resources << /Font << /F1 5 0 R >> >> >>",
                  page_w_mm / 25.4 * 72.0, page_h_mm / 25.4 * 72.0));
  objs.push_back(fmt::format("<< /Length {} >>\nstream\n{}endstream", content.size(), content));
  objs.push_back("<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica >>");
  std::string pdf = "%PDF-1.4\n%\xE2\xE3\xCF\xD3\n";
  std::vector<size_t> offsets;
  for (size_t i = 0; i < objs.size(); ++i) {
    offsets.push_back(pdf.size());
    pdf += fmt::format("{} 0 obj\n{}\nendobj\n", i + 1, objs[i]);
  }
  const size_t xref = pdf.size();
  pdf += fmt::format("xref\n0 {}\n0000000000 65535 f \n", objs.size() + 1);
  for (size_t off : offsets) pdf += fmt::format("{:010d} 00000 n \n", off);
  pdf += fmt::format("trailer\n<< /Size {} /Root 1 0 R >>\nstartxref\n{}\n%%EOF\n", objs.size() + 1,
                     xref);

  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return fail(ErrorCode::kIo, "cannot create '{}': {}", out_dir.string(), ec.message());
  const std::string stem = o.basename;
  if (auto st = write_file_atomic(
          out_dir / (stem + ".png"),
          std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
      !st) {
    return st;
  }
  if (auto st = write_file_atomic(out_dir / (stem + ".pdf"), pdf); !st) return st;
  return write_file_atomic(out_dir / (stem + ".yaml"), to_target_yaml(g));
}

}  // namespace vn::calibration
