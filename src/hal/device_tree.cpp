#include "hal/device_tree.hpp"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>
#include <system_error>

namespace vn::hal {

namespace fs = std::filesystem;

fs::path DeviceTree::resolve(std::string_view system_path) const {
  fs::path p(system_path);
  if (p.is_absolute()) p = p.relative_path();
  return root_ / p;
}

std::optional<std::string> DeviceTree::to_system(const fs::path& host) const {
  std::error_code ec;
  const fs::path root = fs::weakly_canonical(root_, ec);
  const fs::path h = fs::weakly_canonical(host, ec);
  const fs::path rel = h.lexically_relative(root);
  if (rel.empty() || *rel.begin() == "..") return std::nullopt;
  if (rel == ".") return std::string("/");
  // Appended rather than `"/" + s`: GCC 12 at -O3 reports a false -Wrestrict on the operator+.
  std::string out = rel.generic_string();
  out.insert(out.begin(), '/');
  return out;
}

fs::path DeviceTree::host_path(std::string_view system_path) const {
  return resolve(canonical(system_path));
}

bool DeviceTree::exists(std::string_view system_path) const {
  std::error_code ec;
  return fs::exists(host_path(system_path), ec);
}

Result<std::string> DeviceTree::read_text(std::string_view system_path) const {
  const fs::path p = host_path(system_path);
  std::ifstream in(p, std::ios::binary);
  if (!in) return fail(ErrorCode::kNotFound, "{}: cannot open", system_path);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Result<std::string> DeviceTree::read_line(std::string_view system_path) const {
  auto text = read_text(system_path);
  if (!text) return tl::unexpected(text.error());
  std::string line = text->substr(0, text->find('\n'));
  while (!line.empty() && std::isspace(static_cast<unsigned char>(line.back()))) line.pop_back();
  return line;
}

namespace {
// "video10" after "video2": compare the trailing number when the stems match.
bool natural_less(const std::string& a, const std::string& b) {
  auto split = [](const std::string& s) {
    size_t i = s.size();
    while (i > 0 && std::isdigit(static_cast<unsigned char>(s[i - 1]))) --i;
    const std::string digits = s.substr(i);
    return std::pair<std::string, long>(s.substr(0, i), digits.empty() ? -1 : std::stol(digits));
  };
  return split(a) < split(b);
}
}  // namespace

std::vector<std::string> DeviceTree::list(std::string_view system_dir,
                                          std::string_view prefix) const {
  std::vector<std::string> names;
  std::error_code ec;
  fs::directory_iterator it(resolve(system_dir), ec);
  if (ec) return {};
  for (const auto& entry : it) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(prefix, 0) == 0) names.push_back(name);
  }
  std::sort(names.begin(), names.end(), natural_less);
  std::string dir(system_dir);
  if (dir.empty() || dir.back() != '/') dir += '/';
  for (auto& n : names) n = dir + n;
  return names;
}

std::string DeviceTree::canonical(std::string_view system_path) const {
  // Resolve symlinks by hand so an absolute link target stays inside the root (a fake tree's
  // /dev/serial0 -> /dev/ttyAMA0 must not escape to the host's /dev).
  fs::path current = fs::path(system_path).lexically_normal();
  for (int hops = 0; hops < 16; ++hops) {
    std::error_code ec;
    const fs::path host = resolve(current.string());
    if (!fs::is_symlink(host, ec)) break;
    fs::path target = fs::read_symlink(host, ec);
    if (ec) break;
    if (target.is_relative()) target = current.parent_path() / target;
    current = target.lexically_normal();
  }
  return current.generic_string();
}

}  // namespace vn::hal
