// vision-nav calibrate: intrinsics + camera-IMU time offset from a bundle (JSON) or an EuRoC
// dataset folder, written as a Kalibr camchain; --make-board prints a board to calibrate with.

#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include "calibration/aprilgrid.hpp"
#include "calibration/runner.hpp"
#include "commands.hpp"
#include "core/fs.hpp"

namespace vn::cli {
namespace {

struct CalibrateCli {
  std::string input;
  std::string out_dir{"."};
  std::string target_yaml;
  bool make_board{false};
  int rows{6};
  int cols{6};
  double tag_size_m{0.088};
  double tag_spacing{0.3};
  double dpi{300.0};
  std::string paper{"a4"};
  bool intrinsics_only{false};
  int max_frames{30};
  std::string json_path;
};

int run(const CalibrateCli& cli) {
  calibration::AprilGrid grid;
  if (!cli.target_yaml.empty()) {
    auto text = read_file(cli.target_yaml);
    if (!text) {
      std::cerr << "vision-nav calibrate: --target: " << text.error().message << "\n";
      return 1;
    }
    auto parsed = calibration::parse_target_yaml(*text);
    if (!parsed) {
      std::cerr << "vision-nav calibrate: " << cli.target_yaml << ": " << parsed.error().message
                << "\n";
      return 1;
    }
    grid = *parsed;
  } else {
    grid.rows = cli.rows;
    grid.cols = cli.cols;
    grid.tag_size_m = cli.tag_size_m;
    grid.tag_spacing = cli.tag_spacing;
  }
  if (auto st = calibration::validate(grid); !st) {
    std::cerr << "vision-nav calibrate: board: " << st.error().message << "\n";
    return 1;
  }

  if (cli.make_board) {
    calibration::BoardOptions bo;
    bo.grid = grid;
    bo.dpi = cli.dpi;
    bo.paper = cli.paper;
    std::error_code ec;
    std::filesystem::create_directories(cli.out_dir, ec);
    if (auto st = calibration::make_board(bo, cli.out_dir); !st) {
      std::cerr << "vision-nav calibrate --make-board: " << st.error().message << "\n";
      return 1;
    }
    std::cout << fmt::format(
        "wrote {0}/{1}.png, {0}/{1}.pdf and {0}/{1}.yaml ({2}×{3} tags of {4} m, {5} dpi, {6})\n",
        cli.out_dir, bo.basename, grid.cols, grid.rows, grid.tag_size_m, cli.dpi, cli.paper);
    std::cout << "print the PDF at 100 % scale and measure one tag: its black square must be "
              << grid.tag_size_m * 1000 << " mm\n";
    return 0;
  }

  if (cli.input.empty()) {
    std::cerr
        << "vision-nav calibrate: give a bundle (.json) or a dataset folder, or --make-board\n";
    return 1;
  }
  Result<calibration::CalibrationInput> input = [&]() -> Result<calibration::CalibrationInput> {
    if (std::filesystem::is_directory(cli.input)) {
      return calibration::load_euroc_bundle(cli.input, static_cast<size_t>(cli.max_frames));
    }
    auto text = read_file(cli.input);
    if (!text) return tl::unexpected(text.error());
    return calibration::parse_bundle_json(*text);
  }();
  if (!input) {
    std::cerr << "vision-nav calibrate: " << cli.input << ": " << input.error().message << "\n";
    return 1;
  }
  calibration::RunnerOptions ro;
  ro.grid = grid;
  ro.estimate_timeshift = !cli.intrinsics_only;
  ro.data_dir = cli.out_dir;
  auto result = calibration::run_calibration(
      *input, ro, [](std::string_view stage, double percent, std::string_view detail) {
        std::cout << fmt::format("  [{:>3.0f}%] {:<10} {}\n", percent, stage, detail);
      });
  if (!result) {
    std::cerr << "vision-nav calibrate: " << result.error().message << "\n";
    return 1;
  }
  const std::string json = calibration::result_to_json(*result);
  std::cout << json << "\n";
  for (const auto& w : result->warnings) std::cout << "warning: " << w << "\n";
  if (!cli.json_path.empty()) {
    if (auto st = write_file_atomic(cli.json_path, json + "\n"); !st) {
      std::cerr << "vision-nav calibrate: --json: " << st.error().message << "\n";
      return 1;
    }
  }
  return 0;
}

}  // namespace

Command add_calibrate(CLI::App& root) {
  auto cli = std::make_shared<CalibrateCli>();
  auto* cmd = root.add_subcommand(
      "calibrate", "Calibrate the camera (intrinsics, time offset) or print a board");
  cmd->add_option("input", cli->input, "Bundle JSON file or EuRoC/ASL dataset folder");
  cmd->add_option("--out", cli->out_dir, "Where camchain.yaml (or the board files) go")
      ->capture_default_str();
  cmd->add_option("--target", cli->target_yaml,
                  "Kalibr aprilgrid target YAML (else --rows/--cols/...)");
  cmd->add_flag("--make-board", cli->make_board,
                "Write a printable board (PNG, PDF) and its target YAML");
  cmd->add_option("--rows", cli->rows, "Tag rows")->capture_default_str();
  cmd->add_option("--cols", cli->cols, "Tag columns")->capture_default_str();
  cmd->add_option("--tag-size", cli->tag_size_m, "Tag size [m]")->capture_default_str();
  cmd->add_option("--tag-spacing", cli->tag_spacing, "Gap between tags as a ratio of tag size")
      ->capture_default_str();
  cmd->add_option("--dpi", cli->dpi, "Board PNG resolution")->capture_default_str();
  cmd->add_option("--paper", cli->paper, "a4 | a3 | letter | fit")->capture_default_str();
  cmd->add_flag("--intrinsics-only", cli->intrinsics_only, "Skip the camera-IMU time offset");
  cmd->add_option("--max-frames", cli->max_frames, "Dataset input: frames to use")
      ->capture_default_str();
  cmd->add_option("--json", cli->json_path, "Also write the result as JSON to FILE");
  return {cmd, [cli] { return run(*cli); }};
}

}  // namespace vn::cli
