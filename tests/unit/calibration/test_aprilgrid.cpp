#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calibration/aprilgrid.hpp"
#include "core/fs.hpp"

namespace vn::calibration {
namespace {

TEST(AprilGrid, CornersFollowKalibrOrderAndSpacing) {
  const AprilGrid g{3, 4, 0.1, 0.3, 1};
  EXPECT_EQ(g.tag_count(), 12);
  EXPECT_DOUBLE_EQ(g.pitch_m(), 0.13);
  // Tag 0: origin, counter-clockwise from bottom-left (board y up).
  const auto c0 = g.tag_corners(0);
  EXPECT_TRUE(c0[0].isApprox(Vec3(0, 0, 0)));
  EXPECT_TRUE(c0[1].isApprox(Vec3(0.1, 0, 0)));
  EXPECT_TRUE(c0[2].isApprox(Vec3(0.1, 0.1, 0)));
  EXPECT_TRUE(c0[3].isApprox(Vec3(0, 0.1, 0)));
  // Ids are row-major: tag 5 is row 1, column 1.
  const auto c5 = g.tag_corners(5);
  EXPECT_NEAR(c5[0].x(), 0.13, 1e-12);
  EXPECT_NEAR(c5[0].y(), 0.13, 1e-12);
  // Last tag's top-right corner is the far corner of the tag area.
  const auto c11 = g.tag_corners(11);
  EXPECT_NEAR(c11[2].x(), g.width_m(), 1e-12);
  EXPECT_NEAR(c11[2].y(), g.height_m(), 1e-12);
  EXPECT_NEAR(g.width_m(), 4 * 0.1 + 3 * 0.03, 1e-12);
}

TEST(AprilGrid, ValidationNamesTheField) {
  AprilGrid g;
  g.tag_size_m = 0.0;
  auto st = validate(g);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("tagSize"), std::string::npos);
  g = AprilGrid{};
  g.rows = 30;
  g.cols = 30;  // 900 > 587 codes
  EXPECT_FALSE(validate(g));
  g = AprilGrid{};
  g.tag_spacing = -0.1;
  st = validate(g);
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("tagSpacing"), std::string::npos);
  g = AprilGrid{};
  g.border_bits = 3;
  EXPECT_FALSE(validate(g));
}

TEST(AprilGrid, ValidationNamesTheFieldUnderTheCallersPath) {
  AprilGrid g;
  g.tag_size_m = 0.0;
  auto st = validate(g);
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().message.rfind("target.tagSize: must be in", 0), 0U) << st.error().message;
  st = validate(g, "bundle.target");
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().message.rfind("bundle.target.tagSize: must be in", 0), 0U)
      << st.error().message;
  g = AprilGrid{};
  g.rows = 30;
  g.cols = 30;
  st = validate(g, "bundle.target");
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().message.rfind("bundle.target: 30x30 = 900 tags", 0), 0U)
      << st.error().message;
  // The JSON reader passes its own path through (it used to rewrite the prefix by string).
  const auto json = nlohmann::json::parse(
      R"({"tagCols": 6, "tagRows": 6, "tagSize": 0.05, "tagSpacing": 0.3, "tagBorderBits": 3})");
  const auto parsed = aprilgrid_from_json(json, "session.target");
  ASSERT_FALSE(parsed);
  EXPECT_EQ(parsed.error().message.rfind("session.target.tagBorderBits: must be 1 or 2", 0), 0U)
      << parsed.error().message;
}

TEST(AprilGrid, TargetYamlRoundTripAndKalibrDefaultBorder) {
  const AprilGrid g{5, 7, 0.041, 0.25, 1};
  auto back = parse_target_yaml(to_target_yaml(g));
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->rows, 5);
  EXPECT_EQ(back->cols, 7);
  EXPECT_DOUBLE_EQ(back->tag_size_m, 0.041);
  EXPECT_DOUBLE_EQ(back->tag_spacing, 0.25);
  EXPECT_EQ(back->border_bits, 1);
  // A Kalibr-written target has no border key: Kalibr prints 2-bit borders.
  auto kalibr = parse_target_yaml(
      "target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n");
  ASSERT_TRUE(kalibr);
  EXPECT_EQ(kalibr->border_bits, 2);
  auto bad = parse_target_yaml("target_type: checkerboard\n");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("target_type"), std::string::npos);
  auto missing = parse_target_yaml("target_type: aprilgrid\ntagCols: 6\n");
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().message.find("tagRows"), std::string::npos);
}

TEST(AprilGrid, RasterPutsTagCornersWhereTheMappingSays) {
  const AprilGrid g{2, 3, 0.08, 0.25, 1};  // 1-bit border: 8 bits per tag, 10 mm per bit
  auto r = rasterize_board(g, 10, 3);
  ASSERT_TRUE(r) << r.error().message;
  const cv::Mat& im = r->image;
  // Tag area + 3-bit margins: width 3·8 + 2·2 = 28 bits + 6 = 34 bits.
  EXPECT_EQ(im.cols, 340);
  EXPECT_EQ(im.rows, (2 * 8 + 2 + 6) * 10);
  // Just inside the bottom-left corner of every tag is black border; just outside is white.
  for (int id = 0; id < g.tag_count(); ++id) {
    const auto c = g.tag_corners(id);
    const Vec2 in = r->to_pixel(Vec2(c[0].x() + 0.002, c[0].y() + 0.002));
    const Vec2 out = r->to_pixel(Vec2(c[0].x() - 0.002, c[0].y() - 0.002));
    EXPECT_EQ(im.at<uint8_t>(static_cast<int>(std::lround(in.y())),
                             static_cast<int>(std::lround(in.x()))),
              0)
        << id;
    EXPECT_EQ(im.at<uint8_t>(static_cast<int>(std::lround(out.y())),
                             static_cast<int>(std::lround(out.x()))),
              255)
        << id;
    const Vec2 tr_in = r->to_pixel(Vec2(c[2].x() - 0.002, c[2].y() - 0.002));
    EXPECT_EQ(im.at<uint8_t>(static_cast<int>(std::lround(tr_in.y())),
                             static_cast<int>(std::lround(tr_in.x()))),
              0)
        << id;
  }
  // Tag 0 sits at the bottom-left of the image (board y up, image v down).
  const Vec2 o = r->to_pixel(Vec2(0, 0));
  EXPECT_NEAR(o.x(), 29.5, 1e-9);
  EXPECT_NEAR(o.y(), im.rows - 30 - 0.5, 1e-9);
}

TEST(AprilGrid, MakeBoardWritesPngPdfAndTarget) {
  const auto dir = std::filesystem::temp_directory_path() / "vn_calib_board_test";
  std::filesystem::remove_all(dir);
  BoardOptions o;
  o.grid = AprilGrid{6, 6, 0.024, 0.3, 1};
  o.dpi = 150;
  o.paper = "a4";
  ASSERT_TRUE(make_board(o, dir));
  const cv::Mat png = cv::imread((dir / "aprilgrid.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(png.empty());
  // A4 at 150 dpi.
  EXPECT_EQ(png.cols, 1240);
  EXPECT_EQ(png.rows, 1754);
  // The board's ink area matches its physical size: count black-ish columns in the middle row
  // band. Board width 6·24 + 5·7.2 = 180 mm = 1063 px.
  cv::Mat dark;
  cv::threshold(png, dark, 128, 255, cv::THRESH_BINARY_INV);
  cv::Rect bbox = cv::boundingRect(dark);
  EXPECT_NEAR(bbox.width, 0.18 / 0.0254 * 150, 1.5);
  EXPECT_NEAR(bbox.height, 0.18 / 0.0254 * 150, 1.5);
  auto pdf = read_file(dir / "aprilgrid.pdf");
  ASSERT_TRUE(pdf);
  EXPECT_EQ(pdf->rfind("%PDF-1.4", 0), 0U);
  EXPECT_NE(pdf->find("/MediaBox [0 0 595.276 841.890]"), std::string::npos);
  EXPECT_NE(pdf->find("%%EOF"), std::string::npos);
  // Every xref offset points at its object, and startxref at the xref table.
  const auto xref = pdf->find("xref\n");
  ASSERT_NE(xref, std::string::npos);
  const auto first = pdf->find("0000000000 65535 f \n", xref) + 20;
  for (size_t obj = 1; obj <= 5; ++obj) {
    const size_t off = std::stoul(pdf->substr(first + (obj - 1) * 20, 10));
    EXPECT_EQ(pdf->substr(off, 7), std::to_string(obj) + " 0 obj") << obj;
  }
  const auto sx = pdf->find("startxref\n");
  ASSERT_NE(sx, std::string::npos);
  EXPECT_EQ(std::stoul(pdf->substr(sx + 10)), xref);
  // The content stream's /Length is its byte count.
  const auto len_at = pdf->find("/Length ");
  const size_t len = std::stoul(pdf->substr(len_at + 8));
  const auto stream_at = pdf->find("stream\n", len_at) + 7;
  EXPECT_EQ(pdf->substr(stream_at + len, 9), "endstream");
  auto target = read_file(dir / "aprilgrid.yaml");
  ASSERT_TRUE(target);
  auto g = parse_target_yaml(*target);
  ASSERT_TRUE(g);
  EXPECT_EQ(g->cols, 6);
  EXPECT_DOUBLE_EQ(g->tag_size_m, 0.024);
  // Too big for the paper is an error naming the field.
  o.grid.tag_size_m = 0.1;
  auto big = make_board(o, dir);
  ASSERT_FALSE(big);
  EXPECT_NE(big.error().message.find("board.paper"), std::string::npos);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vn::calibration
