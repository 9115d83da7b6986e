#include "net/history.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstring>
#include <iterator>

namespace mcil::net {

// ---- History

History::History(size_t cap) : cap_(std::clamp<size_t>(cap, 2, static_cast<size_t>(kMaxHistoryPoints) - 1)) {}

void History::add(const HistoryPoint& p) {
  if (offered_ > 0 && p.step <= newest_.step) return;
  const uint64_t i = offered_++;
  newest_ = p;
  // kept: the offered points whose index is a multiple of the stride
  if (i % static_cast<uint64_t>(stride_) != 0) return;
  points_.push_back(p);
  if (points_.size() <= cap_) return;
  size_t j = 0;
  for (size_t k = 0; k < points_.size(); k += 2) points_[j++] = points_[k];
  points_.resize(j);
  stride_ *= 2;
}

std::vector<HistoryPoint> History::snapshot() const {
  std::vector<HistoryPoint> out = points_;
  if (offered_ > 0 && (out.empty() || out.back().step != newest_.step)) out.push_back(newest_);
  return out;
}

// ---- MetricHistory

namespace {

template <class T>
std::string pack(const std::vector<HistoryPoint>& pts, T HistoryPoint::*field) {
  static_assert(sizeof(T) == 8);
  std::string out(pts.size() * 8, '\0');
  for (size_t i = 0; i < pts.size(); ++i) std::memcpy(out.data() + i * 8, &(pts[i].*field), 8);
  return out;
}

template <class T>
void unpack(const std::string& bytes, std::vector<HistoryPoint>& pts, T HistoryPoint::*field) {
  static_assert(sizeof(T) == 8);
  for (size_t i = 0; i < pts.size() && (i + 1) * 8 <= bytes.size(); ++i)
    std::memcpy(&(pts[i].*field), bytes.data() + i * 8, 8);
}

}  // namespace

proto::MetricHistory metric_history_message(std::string_view name, const History& h) {
  const std::vector<HistoryPoint> pts = h.snapshot();
  proto::MetricHistory m;
  m.set_name(cut_text(name, kMaxNameBytes));
  m.set_stride(h.stride());
  m.set_count(static_cast<int32_t>(pts.size()));
  m.set_steps(pack(pts, &HistoryPoint::step));
  m.set_unix_ms(pack(pts, &HistoryPoint::unix_ms));
  m.set_values(pack(pts, &HistoryPoint::value));
  return m;
}

std::string check_metric_history(const proto::MetricHistory& m) {
  if (m.name().empty()) return "a history without a metric name";
  if (m.count() < 0 || m.count() > kMaxHistoryPoints)
    return "count " + std::to_string(m.count()) + " outside 0.." + std::to_string(kMaxHistoryPoints);
  const size_t bytes = static_cast<size_t>(m.count()) * 8;
  if (m.steps().size() != bytes || m.values().size() != bytes || (!m.unix_ms().empty() && m.unix_ms().size() != bytes))
    return "steps, unix_ms and values have " + std::to_string(m.steps().size()) + ", " +
           std::to_string(m.unix_ms().size()) + " and " + std::to_string(m.values().size()) +
           " bytes, expected count x 8 = " + std::to_string(bytes) + " each (unix_ms may be empty)";
  const std::vector<HistoryPoint> pts = history_points(m);
  for (size_t i = 0; i < pts.size(); ++i) {
    if (pts[i].step < 0 || (i > 0 && pts[i].step <= pts[i - 1].step))
      return "step " + std::to_string(pts[i].step) + " of point " + std::to_string(i) +
             " is negative or not above the one before";
    if (pts[i].unix_ms < 0) return "time " + std::to_string(pts[i].unix_ms) + " of point " + std::to_string(i);
  }
  return "";
}

std::vector<HistoryPoint> history_points(const proto::MetricHistory& m) {
  const size_t n = std::min({static_cast<size_t>(std::max(0, m.count())), m.steps().size() / 8, m.values().size() / 8,
                             static_cast<size_t>(kMaxHistoryPoints)});
  std::vector<HistoryPoint> pts(n);
  unpack(m.steps(), pts, &HistoryPoint::step);
  unpack(m.values(), pts, &HistoryPoint::value);
  if (m.unix_ms().size() >= n * 8) unpack(m.unix_ms(), pts, &HistoryPoint::unix_ms);
  return pts;
}

// ---- ResultTallies

void ResultTallies::add(const proto::EvalResult& r) {
  if (r.param_step() < 0) return;
  const bool multi = r.suite() == "multi18" || r.suite() == "multi";
  Key key{cut_text(r.suite(), kMaxNameBytes), multi ? cut_text(r.task(), kMaxNameBytes) : std::string()};
  auto& version = by_step_[r.param_step()];
  auto it = version.find(key);
  if (it == version.end()) {
    if (version.size() >= kMaxKeys) return;
    it = version.emplace(std::move(key), Tally{}).first;
  }
  Tally& t = it->second;
  if (t.n < INT32_MAX) {
    ++t.n;
    t.ok += r.success() ? 1 : 0;
    t.stages += r.stages_total() > 0 ? std::clamp(double(r.stages_done()) / r.stages_total(), 0.0, 1.0)
                                     : (r.success() ? 1.0 : 0.0);
  }
  thin();
}

void ResultTallies::thin() {
  if (by_step_.size() <= kMaxVersions) return;
  // every other version goes, the first and the newest stay: the whole run stays covered
  const size_t last = by_step_.size() - 1;
  size_t i = 0;
  for (auto it = by_step_.begin(); it != by_step_.end(); ++i)
    it = (i % 2 == 1 && i != last) ? by_step_.erase(it) : std::next(it);
}

std::vector<proto::ResultHistory> ResultTallies::messages() const {
  std::vector<proto::ResultHistory> out;
  out.reserve(by_step_.size());
  for (const auto& [step, version] : by_step_) {
    proto::ResultHistory& h = out.emplace_back();
    h.set_param_step(step);
    for (const auto& [key, t] : version) {
      proto::ResultTally* r = h.add_tallies();
      r->set_suite(key.first);
      r->set_task(key.second);
      r->set_ok(t.ok);
      r->set_n(t.n);
      r->set_stages(t.stages);
    }
  }
  return out;
}

std::string check_result_history(const proto::ResultHistory& h) {
  if (h.param_step() < 0) return "param_step " + std::to_string(h.param_step()) + " is negative";
  if (h.tallies_size() > kMaxRepeated)
    return std::to_string(h.tallies_size()) + " tallies (at most " + std::to_string(kMaxRepeated) + ")";
  for (int i = 0; i < h.tallies_size(); ++i) {
    const proto::ResultTally& t = h.tallies(i);
    const bool ok = t.n() >= 0 && t.ok() >= 0 && t.ok() <= t.n() && std::isfinite(t.stages()) && t.stages() >= 0 &&
                    t.stages() <= t.n();
    if (!ok)
      return "tally " + std::to_string(i) + " (" + cut_text(t.suite(), kMaxNameBytes) + " " +
             cut_text(t.task(), kMaxNameBytes) + ") has ok " + std::to_string(t.ok()) + " of " + std::to_string(t.n()) +
             " episodes and stages " + std::to_string(t.stages());
  }
  return "";
}

}  // namespace mcil::net
