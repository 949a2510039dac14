#include <CLI/CLI.hpp>

int main(int argc, char** argv) {
  CLI::App app{"vision-nav"};
  CLI11_PARSE(app, argc, argv);
  return 0;
}
