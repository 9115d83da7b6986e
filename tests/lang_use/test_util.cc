#include "tests/lang_use/test_util.h"

#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "common/atomic_file.h"

namespace mcil::use::testing {
namespace fs = std::filesystem;

std::string source_path(const std::string& rel) { return std::string(MCIL_SOURCE_DIR) + "/" + rel; }

std::string model_dir_or_empty() {
  const std::string d = source_path("data/encoders/use-lite");
  return fs::exists(d + "/model.json") && fs::exists(d + "/vocab.json") ? d : "";
}

static std::vector<unsigned char> base64_decode(const std::string& s) {
  auto val = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  std::vector<unsigned char> out;
  int acc = 0, bits = 0;
  for (char c : s) {
    if (c == '=') break;
    const int v = val(c);
    if (v < 0) throw std::runtime_error("golden: bad base64");
    acc = (acc << 6) | v;
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back((unsigned char)((acc >> bits) & 0xFF));
    }
  }
  return out;
}

std::vector<GoldenItem> load_golden(const std::string& path) {
  const auto j = nlohmann::json::parse(read_file(path));
  if (j.at("format") != "mcil-use-golden" || j.at("version") != 1) throw std::runtime_error(path + ": not golden v1");
  const int dim = j.at("dim").get<int>();
  std::vector<GoldenItem> items;
  for (const auto& it : j.at("items")) {
    GoldenItem g;
    g.text = it.at("text").get<std::string>();
    g.ids = it.at("ids").get<std::vector<int>>();
    const float scale = it.at("scale").get<float>();
    const auto q = base64_decode(it.at("q").get<std::string>());
    if (int(q.size()) != dim) throw std::runtime_error(path + ": vector of " + std::to_string(q.size()) + " bytes");
    for (unsigned char b : q) g.vec.push_back(scale * float(static_cast<signed char>(b)));
    items.push_back(std::move(g));
  }
  return items;
}

TempDir::TempDir() {
  std::string tmpl = (fs::temp_directory_path() / "mcil_use_test_XXXXXX").string();
  if (!mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
  path = tmpl;
}
TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path, ec);
}

}  // namespace mcil::use::testing
