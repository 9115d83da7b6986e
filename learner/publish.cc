#include "learner/publish.h"

#include <chrono>
#include <cstdlib>
#include <fstream>

#include "common/checksum.h"
#include "common/log.h"

namespace mcil::learner {

namespace {

// the published name of a metrics-file column; "" for the columns published otherwise or not
// at all (seconds, data_ms, lr).
std::string published_name(const std::string& column) {
  if (column == "loss" || column == "grad_norm" || column == "frames_per_s") return column;
  if (column.rfind("nll_", 0) == 0) return "nll/" + column.substr(4);
  if (column.rfind("kl_", 0) == 0) return "kl/" + column.substr(3);
  return "";
}

std::vector<std::string> split_tabs(const std::string& line) {
  std::vector<std::string> out(1);
  for (char c : line) {
    if (c == '\t')
      out.emplace_back();
    else if (c != '\r')
      out.back() += c;
  }
  return out;
}

struct MetricsRow {
  int64_t step = 0;
  std::vector<std::string> fields;  // the columns after step
};

// the rows at steps <= up_to_step, each later row at or below an earlier one's step replacing
// the rows from its step on (the run logged those steps again after a resume).
std::vector<MetricsRow> read_rows(std::istream& in, size_t columns, int64_t up_to_step) {
  std::vector<MetricsRow> rows;
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> f = split_tabs(line);
    if (f.size() != columns) continue;
    char* end = nullptr;
    const int64_t step = static_cast<int64_t>(std::strtoll(f[0].c_str(), &end, 10));
    if (end == f[0].c_str() || step < 0 || step > up_to_step) continue;
    while (!rows.empty() && rows.back().step >= step) rows.pop_back();
    rows.push_back({step, std::vector<std::string>(f.begin() + 1, f.end())});
  }
  return rows;
}

}  // namespace

std::vector<std::pair<std::string, std::vector<net::HistoryPoint>>> read_metrics_history(const std::string& path,
                                                                                         int64_t up_to_step) {
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) return {};
  const std::vector<std::string> header = split_tabs(line);
  if (header.size() < 2 || header[0] != "step") return {};
  const std::vector<MetricsRow> rows = read_rows(in, header.size(), up_to_step);
  std::vector<std::pair<std::string, std::vector<net::HistoryPoint>>> out;
  for (size_t k = 1; k < header.size(); ++k) {
    std::string name = published_name(header[k]);
    if (name.empty()) continue;
    std::vector<net::HistoryPoint> points;
    points.reserve(rows.size());
    for (const MetricsRow& r : rows) points.push_back({r.step, 0, std::strtod(r.fields[k - 1].c_str(), nullptr)});
    out.emplace_back(std::move(name), std::move(points));
  }
  return out;
}

uint64_t param_layout_hash(const nn::Params& p) {
  std::string s = std::to_string(p.size());
  for (const auto& t : p.tensors()) {
    s += ";" + t.name + ":" + std::to_string(t.offset);
    for (int64_t d : t.shape) s += "x" + std::to_string(d);
  }
  return crc32(s.data(), s.size()) | (uint64_t(p.size()) << 32);
}

proto::Metrics make_metrics(const LogPeriod& l, uint64_t params_published) {
  proto::Metrics m;
  m.set_step(l.step);
  m.set_unix_ms(
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
          .count());
  auto add = [&](const std::string& name, double v) {
    auto* mv = m.add_values();
    mv->set_name(name);
    mv->set_value(v);
  };
  add("loss", l.loss);
  for (size_t k = 0; k < l.datasets.size(); ++k) {
    if (k < l.nll.size()) add("nll/" + l.datasets[k], l.nll[k]);
    if (k < l.kl.size()) add("kl/" + l.datasets[k], l.kl[k]);
  }
  add("grad_norm", l.grad_norm);
  add("frames_per_s", l.frames_per_s);
  add("elapsed_s", l.elapsed_s);
  if (l.data_wait_s >= 0) add("data_wait_s", l.data_wait_s);
  add("params_published", double(params_published));
  for (const auto& p : l.peers) *m.add_peers() = p;
  return m;
}

Publisher::Publisher(const proto::Config& cfg, const nn::Params& p)
    : publish_every_(cfg.train().publish_every()),
      layout_(param_layout_hash(p)),
      params_(cfg, "learner-0"),
      telemetry_(cfg, net::Stream::kMetrics, "learner", 0) {}

void Publisher::after_step(int64_t step, const nn::Params& p, bool force) {
  if (step == last_step_) return;
  if (!force && (publish_every_ <= 0 || step % publish_every_ != 0)) return;
  params_.publish(step, layout_, {p.value(), p.size()});
  last_step_ = step;
  ++published_;
  telemetry_.set_status("step " + std::to_string(step) + ", params v" + std::to_string(step));
}

void Publisher::metrics(const LogPeriod& l) { telemetry_.send(make_metrics(l, published_)); }

void Publisher::seed_history(const std::string& metrics_path, int64_t up_to_step) {
  size_t n = 0;
  for (const auto& [name, points] : read_metrics_history(metrics_path, up_to_step)) {
    for (const net::HistoryPoint& p : points) telemetry_.seed(name, p);
    n += points.size();
  }
  if (n) MCIL_LOG(info) << "dashboard history: " << n << " points of " << metrics_path << " up to step " << up_to_step;
}

std::unique_ptr<Publisher> make_publisher(const proto::Config& cfg, const nn::Params& p, int rank) {
  if (rank != 0 || cfg.train().publish_every() <= 0) return nullptr;
  try {
    auto pub = std::make_unique<Publisher>(cfg, p);
    MCIL_LOG(info) << "publishing parameters every " << cfg.train().publish_every() << " steps on "
                   << pub->params_endpoint() << ", metrics to " << cfg.net().metrics_endpoint();
    return pub;
  } catch (const net::KeyError&) {
    throw;  // a key set up wrong stops the learner, naming the file
  } catch (const std::exception& e) {
    MCIL_LOG(warn) << "not publishing parameters or metrics: " << e.what()
                   << " (another learner on that endpoint? set net.params_endpoint, or train.publish_every=0)";
    return nullptr;
  }
}

}  // namespace mcil::learner
