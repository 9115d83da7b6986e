#include "evaluator/dashboard_view.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>

namespace mcil::eval {

// ---- Series ----

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// the column of `step` among n columns spanning [x0, x1] (x0 in the first, x1 in the last); -1
// outside the span.
int step_column(int64_t step, int64_t x0, int64_t x1, int n) {
  if (n <= 0 || step < x0 || step > x1) return -1;
  if (x1 <= x0) return 0;
  const double f = (double(step) - double(x0)) / (double(x1) - double(x0));
  return std::clamp(static_cast<int>(f * (n - 1) + 0.5), 0, n - 1);
}

}  // namespace

void Series::push(int64_t step, int64_t unix_ms, double v) {
  steps_.push_back(step);
  times_.push_back(unix_ms);
  values_.push_back(v);
}

void Series::add(int64_t step, double v, int64_t unix_ms) {
  last_ = v;
  last_step_ = step;
  ++added_;
  if (std::isfinite(v)) pend_sum_ += v, ++pend_finite_;
  if (++pend_n_ < stride_) return;
  // a full bucket of `stride_` points becomes one stored point (the mean of its finite values)
  push(step, unix_ms, pend_finite_ ? pend_sum_ / pend_finite_ : kNaN);
  pend_sum_ = 0;
  pend_n_ = pend_finite_ = 0;
  if (steps_.size() > cap_) halve();
}

void Series::halve() {
  // each pair of buckets becomes one, stamped with the later step and time; an odd last bucket
  // goes back to the pending one (its points count towards the next, wider bucket).
  size_t j = 0;
  for (size_t i = 0; i + 1 < steps_.size(); i += 2, ++j) {
    const double a = values_[i], b = values_[i + 1];
    values_[j] = std::isfinite(a) && std::isfinite(b) ? 0.5 * (a + b) : (std::isfinite(b) ? b : a);
    steps_[j] = steps_[i + 1];
    times_[j] = times_[i + 1];
  }
  if (steps_.size() % 2 && std::isfinite(values_.back())) {
    pend_sum_ = values_.back() * double(stride_);
    pend_finite_ = stride_;
    pend_n_ = stride_;
  } else if (steps_.size() % 2) {
    pend_n_ = stride_;
  }
  stride_ *= 2;
  steps_.resize(j);
  times_.resize(j);
  values_.resize(j);
}

void Series::merge(const std::vector<net::HistoryPoint>& points) {
  if (points.empty()) return;
  const int64_t first = points.front().step, last = points.back().step;
  std::vector<int64_t> steps, times;
  std::vector<double> values;
  auto keep = [&](bool before) {
    for (size_t i = 0; i < steps_.size(); ++i)
      if (before ? steps_[i] < first : steps_[i] > last) {
        steps.push_back(steps_[i]);
        times.push_back(times_[i]);
        values.push_back(values_[i]);
      }
  };
  keep(true);
  for (const net::HistoryPoint& p : points) {
    steps.push_back(p.step);
    times.push_back(p.unix_ms);
    values.push_back(std::isfinite(p.value) ? p.value : kNaN);
  }
  keep(false);
  steps_.swap(steps);
  times_.swap(times);
  values_.swap(values);
  pend_sum_ = 0;  // the few live points of a bucket not stored yet are dropped
  pend_n_ = pend_finite_ = 0;
  if (added_ == 0 || last >= last_step_) {
    last_ = points.back().value;
    last_step_ = last;
  }
  added_ += points.size();
  while (steps_.size() > cap_) halve();
}

int64_t Series::max_step() const {
  int64_t m = last_step_;
  for (int64_t s : steps_) m = std::max(m, s);
  return m;
}

std::vector<double> Series::by_step(int n, int64_t x0, int64_t x1) const {
  if (n <= 0) return {};
  std::vector<double> sum(static_cast<size_t>(n), 0.0), out(static_cast<size_t>(n), kNaN);
  std::vector<int> k(static_cast<size_t>(n), 0);
  for (size_t i = 0; i < steps_.size(); ++i) {
    const int c = step_column(steps_[i], x0, x1, n);
    if (c < 0 || !std::isfinite(values_[i])) continue;
    sum[static_cast<size_t>(c)] += values_[i];
    ++k[static_cast<size_t>(c)];
  }
  for (size_t c = 0; c < out.size(); ++c)
    if (k[c]) out[c] = sum[c] / k[c];
  return out;
}

double Series::minutes() const {
  if (times_.empty() || times_.front() <= 0 || times_.back() < times_.front()) return -1;
  return double(times_.back() - times_.front()) / 60000.0;
}

std::vector<double> Series::resample(int n) const {
  if (n <= 0) return {};
  const size_t N = values_.size();
  if (N <= static_cast<size_t>(n)) return values_;
  std::vector<double> out(static_cast<size_t>(n));
  for (int c = 0; c < n; ++c) {
    const size_t a = N * static_cast<size_t>(c) / static_cast<size_t>(n);
    const size_t b = std::max(a + 1, N * static_cast<size_t>(c + 1) / static_cast<size_t>(n));
    double s = 0;
    int k = 0;
    for (size_t i = a; i < b; ++i)
      if (std::isfinite(values_[i])) s += values_[i], ++k;
    out[static_cast<size_t>(c)] = k ? s / k : std::numeric_limits<double>::quiet_NaN();
  }
  return out;
}

// ---- VersionResults ----

double VersionResults::multi18() const {
  double s = 0;
  int k = 0;
  for (int t = 0; t < sim::kNumTasks; ++t)
    if (n[t] > 0) s += double(ok[t]) / n[t], ++k;
  return k ? s / k : -1;
}

int VersionResults::multi18_tasks() const {
  int k = 0;
  for (int t = 0; t < sim::kNumTasks; ++t) k += n[t] > 0;
  return k;
}

// ---- DashboardModel ----

DashboardModel::DashboardModel(int peer_timeout_ms, int64_t forget_ms, Clock::time_point start)
    : timeout_(std::chrono::milliseconds(std::max(1, peer_timeout_ms))),
      forget_(std::chrono::milliseconds(std::max<int64_t>(forget_ms, peer_timeout_ms))),
      start_(start) {}

DashboardModel::Peer* DashboardModel::heard(std::string_view sender, Clock::time_point now) {
  auto it = peers_.find(sender);
  if (it == peers_.end()) {
    if (peers_.size() >= kMaxPeers) {
      // full: the peer silent longest makes room if it is dead, else the new one is refused
      auto oldest = peers_.begin();
      for (auto p = peers_.begin(); p != peers_.end(); ++p)
        if (p->second.last < oldest->second.last) oldest = p;
      if (now - oldest->second.last < timeout_) {
        ++peers_refused_;
        return nullptr;
      }
      reported_.erase(oldest->first);
      seen_.erase(oldest->first);
      peers_.erase(oldest);
    }
    it = peers_.emplace(std::string(sender), Peer{}).first;
    // "role-id" senders say who they are before their first heartbeat does.
    const size_t dash = sender.rfind('-');
    it->second.role = std::string(sender.substr(0, dash == std::string_view::npos ? sender.size() : dash));
    if (dash != std::string_view::npos) {
      uint32_t id = 0;
      bool digits = dash + 1 < sender.size();
      for (size_t i = dash + 1; i < sender.size() && digits; ++i) {
        if (sender[i] < '0' || sender[i] > '9' || id > 100000000u)
          digits = false;
        else
          id = id * 10 + static_cast<uint32_t>(sender[i] - '0');
      }
      if (digits) it->second.id = id;
    }
  }
  if (it->second.messages == 0 || now > it->second.last) it->second.last = now;
  ++it->second.messages;
  return &it->second;
}

Series* DashboardModel::series(const std::string& name) {
  auto it = metrics_.find(name);
  if (it != metrics_.end()) return &it->second;
  if (metrics_.size() >= kMaxMetrics) {
    ++metrics_refused_;
    return nullptr;
  }
  return &metrics_.emplace(name, Series()).first->second;
}

void DashboardModel::on_metrics(std::string_view sender, const proto::Metrics& m, Clock::time_point now) {
  if (!heard(sender, now)) return;
  ++metrics_messages_;
  const int64_t step = m.step();
  step_ = std::max(step_, step);
  for (const auto& v : m.values()) {
    if (v.name().empty()) continue;
    if (Series* s = series(v.name())) s->add(step, v.value(), m.unix_ms());
  }
  auto [it, fresh] = reported_.try_emplace(std::string(sender));
  Reported& r = it->second;
  if (!fresh) r.interval = now - r.at;
  r.peers.assign(m.peers().begin(), m.peers().begin() + std::min(m.peers_size(), static_cast<int>(kMaxPeers)));
  r.at = now;
}

void DashboardModel::on_metric_history(std::string_view sender, const proto::MetricHistory& h, Clock::time_point now) {
  if (!heard(sender, now) || h.name().empty()) return;
  Series* s = series(h.name());
  if (!s) return;
  const std::vector<net::HistoryPoint> points = net::history_points(h);
  s->merge(points);
  ++history_.metrics;
  history_.points += points.size();
  if (points.empty()) return;
  if (history_.first_step < 0 || points.front().step < history_.first_step) history_.first_step = points.front().step;
  step_ = std::max(step_, points.back().step);
}

namespace {

// where a result of `suite` and `task` counts: a Multi-18 task, or Chain-N (N = 2..4).
struct Slot {
  int task = -1, chain = 0;
  bool ok() const { return task >= 0 || chain > 0; }
};

Slot slot_of(const std::string& suite, const std::string& task) {
  Slot s;
  if (suite == "multi18" || suite == "multi") {
    if (const std::optional<sim::Task> t = sim::task_from_name(task)) s.task = static_cast<int>(*t);
  } else if (suite.size() == 6 && suite.compare(0, 5, "chain") == 0 && suite[5] >= '2' && suite[5] <= '4') {
    s.chain = suite[5] - '0';
  }
  return s;
}

// a += b, held well below INT_MAX (histories of many senders add up)
void add_count(int& a, int64_t b) { a = static_cast<int>(std::clamp<int64_t>(int64_t{a} + b, 0, INT_MAX / 2)); }

// `n` episodes of `s`, `ok` of them successes, `stages` the chains' stage shares summed.
void tally(VersionResults& v, const Slot& s, int64_t ok, int64_t n, double stages) {
  if (s.task >= 0) {
    add_count(v.ok[s.task], ok);
    add_count(v.n[s.task], n);
  } else {
    v.chain_score[s.chain] += stages;
    add_count(v.chain_n[s.chain], n);
  }
}

}  // namespace

VersionResults& DashboardModel::version(int64_t param_step) {
  VersionResults& v = versions_[param_step];
  v.param_step = param_step;
  return v;
}

void DashboardModel::thin_versions() {
  if (versions_.size() <= kMaxVersions) return;
  // every other version goes, the first and the newest two stay: the success curve keeps
  // covering the whole run
  const size_t keep_from = versions_.size() - 2;
  size_t i = 0;
  for (auto it = versions_.begin(); it != versions_.end(); ++i) {
    if (i % 2 == 0 || i >= keep_from) {
      ++it;
      continue;
    }
    for (auto& [name, steps] : seen_) steps.erase(it->first);
    it = versions_.erase(it);
  }
}

void DashboardModel::on_result(std::string_view sender, const proto::EvalResult& r, Clock::time_point now) {
  if (!heard(sender, now)) return;
  const Slot slot = slot_of(r.suite(), r.task());
  if (!slot.ok()) {
    ++refused_;
    return;
  }
  ++results_;
  const double score = r.stages_total() > 0 ? std::clamp(double(r.stages_done()) / r.stages_total(), 0.0, 1.0)
                                            : (r.success() ? 1.0 : 0.0);
  VersionResults& v = version(r.param_step());
  ++v.episodes;
  tally(v, slot, r.success() ? 1 : 0, 1, score);
  seen_[std::string(sender)].insert(r.param_step());
  thin_versions();
}

void DashboardModel::on_result_history(std::string_view sender, const proto::ResultHistory& h, Clock::time_point now) {
  if (!heard(sender, now)) return;
  if (!seen_[std::string(sender)].insert(h.param_step()).second) {
    ++history_.skipped;  // this sender's results of that version are counted already
    return;
  }
  VersionResults& v = version(h.param_step());
  int64_t episodes = 0;
  for (const proto::ResultTally& t : h.tallies()) {
    const Slot slot = slot_of(t.suite(), t.task());
    // (the collector refuses tallies out of range; held here too, so nothing can poison the view)
    if (!slot.ok() || t.n() < 0 || !std::isfinite(t.stages())) continue;
    tally(v, slot, std::clamp(t.ok(), 0, t.n()), t.n(), std::clamp(t.stages(), 0.0, double(t.n())));
    episodes += t.n();
  }
  add_count(v.episodes, episodes);
  ++history_.versions;
  if (history_.first_version < 0 || h.param_step() < history_.first_version) history_.first_version = h.param_step();
  thin_versions();
}

void DashboardModel::on_hello(std::string_view sender, const proto::Hello& h, Clock::time_point now) {
  Peer* p = heard(sender, now);
  if (!p) return;
  if (!h.role().empty()) p->role = h.role();
  p->id = h.id();
}

void DashboardModel::on_heartbeat(std::string_view sender, const proto::Heartbeat& hb, Clock::time_point now) {
  Peer* p = heard(sender, now);
  if (!p) return;
  if (!hb.role().empty()) p->role = hb.role();
  p->id = hb.id();
  p->status = hb.status();
}

const Series* DashboardModel::metric(std::string_view name) const {
  auto it = metrics_.find(name);
  return it == metrics_.end() || it->second.empty() ? nullptr : &it->second;
}

const Series* DashboardModel::total_loss() const {
  for (const char* n : {"loss", "loss/total", "total_loss"})
    if (const Series* s = metric(n)) return s;
  return nullptr;
}

std::vector<std::pair<std::string, const Series*>> DashboardModel::dataset_nll() const {
  std::vector<std::pair<std::string, const Series*>> out;
  for (const char* prefix : {"nll/", "loss/"}) {
    const std::string_view p(prefix);
    for (const auto& [name, s] : metrics_)
      if (name.size() > p.size() && name.compare(0, p.size(), p) == 0 && name != "loss/total" && !s.empty())
        out.emplace_back(name.substr(p.size()), &s);
    if (!out.empty()) break;  // nll/<d> when published, else loss/<d>
  }
  return out;
}

const Series* DashboardModel::throughput() const {
  for (const char* n : {"frames_per_s", "fps"})
    if (const Series* s = metric(n)) return s;
  return nullptr;
}

const Series* DashboardModel::data_wait(std::string* name) const {
  for (const auto& [n, s] : metrics_)
    if (n.compare(0, 9, "data_wait") == 0 && !s.empty()) {
      if (name) *name = n;
      return &s;
    }
  return nullptr;
}

const VersionResults* DashboardModel::newest() const {
  return versions_.empty() ? nullptr : &versions_.rbegin()->second;
}

const VersionResults* DashboardModel::previous() const {
  return versions_.size() < 2 ? nullptr : &std::next(versions_.rbegin())->second;
}

std::vector<std::pair<int64_t, double>> DashboardModel::success_curve() const {
  std::vector<std::pair<int64_t, double>> out;
  for (const auto& [step, v] : versions_)
    if (v.multi18_tasks() > 0) out.emplace_back(step, v.multi18());
  return out;
}

double DashboardModel::uptime_s(Clock::time_point now) const {
  return std::chrono::duration<double>(now - start_).count();
}

namespace {
int role_rank(const std::string& role) {
  if (role == "learner") return 0;
  if (role == "loader") return 1;
  if (role == "evaluator" || role == "eval") return 2;
  return 3;
}
}  // namespace

std::vector<PeerView> DashboardModel::peers(Clock::time_point now) const {
  std::vector<PeerView> out;
  for (const auto& [name, p] : peers_) {
    if (now - p.last > forget_) continue;
    PeerView v;
    v.sender = name;
    v.role = p.role;
    v.id = p.id;
    v.status = p.status;
    v.alive = now - p.last < timeout_;
    v.last_heard_s = std::max(0.0, std::chrono::duration<double>(now - p.last).count());
    v.messages = p.messages;
    out.push_back(std::move(v));
  }
  const double timeout_s = std::chrono::duration<double>(timeout_).count();
  for (const auto& [reporter, r] : reported_) {
    // what a reporter (the learner) says about its loaders holds while the reporter itself is
    // heard and its reports keep coming at their usual period (it reports with its metrics,
    // every few seconds, so a report may be older than the timeout without being stale).
    const auto self = peers_.find(reporter);
    const bool reporter_heard = self == peers_.end() || now - self->second.last < timeout_;
    const bool reporter_alive = reporter_heard && now - r.at < timeout_ + 2 * r.interval;
    const double age = std::max(0.0, std::chrono::duration<double>(now - r.at).count());
    for (const auto& ps : r.peers) {
      if (ps.sender().empty() || peers_.count(ps.sender())) continue;
      PeerView v;
      v.sender = ps.sender();
      v.role = ps.role().empty() ? "loader" : ps.role();
      v.id = ps.id();
      v.via = reporter;
      v.last_heard_s = std::max<double>(0, ps.last_heard_ms_ago()) / 1000.0 + age;
      if (v.last_heard_s > std::chrono::duration<double>(forget_).count()) continue;
      v.alive = ps.alive() && reporter_alive && ps.last_heard_ms_ago() / 1000.0 < timeout_s;
      v.messages = ps.messages();
      out.push_back(std::move(v));
    }
  }
  std::sort(out.begin(), out.end(), [](const PeerView& a, const PeerView& b) {
    const int ra = role_rank(a.role), rb = role_rank(b.role);
    if (ra != rb) return ra < rb;
    if (a.role != b.role) return a.role < b.role;
    if (a.id != b.id) return a.id < b.id;
    return a.sender < b.sender;
  });
  return out;
}

// ---- TextGrid ----

TextGrid::TextGrid(int w, int h) : w_(std::max(0, w)), h_(std::max(0, h)) {
  rows_.assign(static_cast<size_t>(h_), std::string(static_cast<size_t>(w_), ' '));
}

void TextGrid::set(int x, int y, char c) {
  if (x < 0 || y < 0 || x >= w_ || y >= h_) return;
  rows_[static_cast<size_t>(y)][static_cast<size_t>(x)] = (c >= 32 && c < 127) ? c : '?';
}

char TextGrid::at(int x, int y) const {
  if (x < 0 || y < 0 || x >= w_ || y >= h_) return '\0';
  return rows_[static_cast<size_t>(y)][static_cast<size_t>(x)];
}

void TextGrid::put(int x, int y, std::string_view s, int max_len) {
  if (y < 0 || y >= h_) return;
  const int n = max_len < 0 ? static_cast<int>(s.size()) : std::min<int>(max_len, static_cast<int>(s.size()));
  for (int i = 0; i < n; ++i) set(x + i, y, s[static_cast<size_t>(i)]);
}

std::string TextGrid::str() const {
  std::string out;
  for (int y = 0; y < h_; ++y) {
    out += rows_[static_cast<size_t>(y)];
    if (y + 1 < h_) out += '\n';
  }
  return out;
}

// ---- drawing ----

std::string fmt_steps(int64_t steps) {
  char b[32];
  if (steps > -1000 && steps < 1000)
    std::snprintf(b, sizeof b, "%lld", static_cast<long long>(steps));
  else if (steps > -1000000 && steps < 1000000)
    std::snprintf(b, sizeof b, "%.1fk", double(steps) / 1e3);
  else
    std::snprintf(b, sizeof b, "%.1fM", double(steps) / 1e6);
  std::string out = b;
  // "18.0k" -> "18k"
  if (out.size() >= 3 && out.compare(out.size() - 3, 2, ".0") == 0) out.erase(out.size() - 3, 2);
  return out;
}

std::string fmt_num(double v) {
  if (!std::isfinite(v)) return std::isnan(v) ? "-" : (v > 0 ? "inf" : "-inf");
  char b[32];
  const double a = std::fabs(v);
  if (a >= 1e9)
    std::snprintf(b, sizeof b, "%.1fG", v / 1e9);
  else if (a >= 1e6)
    std::snprintf(b, sizeof b, "%.1fM", v / 1e6);
  else if (a >= 1e4)
    std::snprintf(b, sizeof b, "%.1fk", v / 1e3);
  else if (a >= 100)
    std::snprintf(b, sizeof b, "%.0f", v);
  else if (a >= 10)
    std::snprintf(b, sizeof b, "%.1f", v);
  else if (a >= 0.001 || a == 0)
    std::snprintf(b, sizeof b, "%.3f", v);
  else
    std::snprintf(b, sizeof b, "%.1e", v);
  return b;
}

namespace {

bool min_max(const std::vector<double>& v, double* lo, double* hi) {
  *lo = std::numeric_limits<double>::infinity();
  *hi = -*lo;
  for (double x : v)
    if (std::isfinite(x)) *lo = std::min(*lo, x), *hi = std::max(*hi, x);
  return *lo <= *hi;
}

std::string pct(double share) {
  if (share < 0) return "-";
  char b[16];
  std::snprintf(b, sizeof b, "%.0f%%", 100 * share);
  return b;
}

std::string pct1(double share) {
  if (share < 0) return "-";
  char b[16];
  std::snprintf(b, sizeof b, "%.1f%%", 100 * share);
  return b;
}

std::string duration(double s) {
  char b[32];
  if (s < 0) s = 0;
  if (s < 60)
    std::snprintf(b, sizeof b, "%.1fs", s);
  else if (s < 3600)
    std::snprintf(b, sizeof b, "%dm%02ds", int(s / 60), int(s) % 60);
  else
    std::snprintf(b, sizeof b, "%dh%02dm", int(s / 3600), int(s / 60) % 60);
  return b;
}

// "-- title ------" across the width.
void rule(TextGrid& g, int y, const std::string& title) {
  std::string s = "-- " + title + " ";
  if (static_cast<int>(s.size()) < g.width()) s.append(static_cast<size_t>(g.width()) - s.size(), '-');
  g.put(0, y, s);
}

constexpr int kLabel = 8;  // the plot's first columns: value labels and the '|' of the axis

// the level (0..levels-1) of v between lo and hi; the middle one when hi == lo.
int level(double v, double lo, double hi, int levels) {
  double t = hi > lo ? (v - lo) / (hi - lo) : 0.5;
  if (!std::isfinite(t)) t = 0.5;  // lo and hi so far apart that the difference overflows
  return std::clamp(static_cast<int>(std::clamp(t, 0.0, 1.0) * (levels - 1) + 0.5), 0, levels - 1);
}

// a multi-row plot of `s` by step over steps [0, x1] in the box (x, y, w, h), with min/max
// labels in the first kLabel columns.
void plot(TextGrid& g, int x, int y, int w, int h, const Series& s, int64_t x1) {
  if (w <= kLabel + 2 || h <= 0) return;
  const int pw = w - kLabel;
  const std::vector<double> v = s.by_step(pw, 0, x1);
  double lo, hi;
  if (!min_max(v, &lo, &hi)) return;
  g.put(x, y, fmt_num(hi), kLabel - 1);
  if (h > 1) g.put(x, y + h - 1, fmt_num(lo), kLabel - 1);
  for (int r = 0; r < h; ++r) g.set(x + kLabel - 1, y + r, '|');
  // three sub-levels per row: '.' low in the cell, '-' middle, '\'' high.
  static const char kSub[3] = {'.', '-', '\''};
  for (int c = 0; c < pw; ++c) {
    if (!std::isfinite(v[static_cast<size_t>(c)])) continue;
    const int L = level(v[static_cast<size_t>(c)], lo, hi, 3 * h);
    g.set(x + kLabel + c, y + h - 1 - L / 3, kSub[L % 3]);
  }
}

// the Multi-18 success of each version in one row under the plot, in its columns (by step over
// [0, x1]), on the sparkline ramp from 0% '_' to 100% '#'.
void success_row(TextGrid& g, int x, int y, int w, const std::vector<std::pair<int64_t, double>>& curve, int64_t x1) {
  static const char kRamp[] = "_.,:-=+*#";
  constexpr int kLevels = sizeof kRamp - 1;
  const int pw = w - kLabel;
  if (pw <= 2) return;
  g.put(x, y, "Multi18", kLabel - 1);
  g.set(x + kLabel - 1, y, '|');
  for (const auto& [step, share] : curve) {
    const int c = step_column(step, 0, x1, pw);
    if (c >= 0 && std::isfinite(share)) g.set(x + kLabel + c, y, kRamp[level(share, 0, 1, kLevels)]);
  }
}

std::string fmt_minutes(double m) {
  char b[32];
  if (m < 10)
    std::snprintf(b, sizeof b, "%.1f min", m);
  else
    std::snprintf(b, sizeof b, "%.0f min", m);
  return b;
}

// the step axis under the plot: "0" in its first column, the middle step in the middle, and
// "<last> steps" (with the minutes the curve spans, when known) ending in its last column.
void step_axis(TextGrid& g, int x, int y, int w, int64_t x1, double minutes) {
  const int pw = w - kLabel;
  std::string right = fmt_steps(x1) + " steps";
  if (minutes >= 0) right += ", " + fmt_minutes(minutes);
  if (pw < static_cast<int>(right.size()) + 3) return;
  g.put(x + kLabel - 1, y, "+0");
  const int right_at = x + w - static_cast<int>(right.size());
  g.put(right_at, y, right);
  const std::string mid = fmt_steps(x1 / 2);
  const int mid_at = x + kLabel + (pw - 1) / 2 - static_cast<int>(mid.size()) / 2;
  if (mid_at > x + kLabel + 1 && mid_at + static_cast<int>(mid.size()) + 1 < right_at) g.put(mid_at, y, mid);
}

// the loss curve by step from step 0 to the newest (so the whole run spans the width, whenever
// the dashboard attached), then, rows allowing, the Multi-18 row and the step axis under it.
void plot_history(TextGrid& g, int y, int w, int h, const Series& loss,
                  const std::vector<std::pair<int64_t, double>>& success) {
  const bool axis = h >= 3, with_success = h >= 4 && !success.empty();
  const int curve_h = h - (axis ? 1 : 0) - (with_success ? 1 : 0);
  int64_t x1 = std::max<int64_t>(1, loss.max_step());
  for (const auto& [step, share] : success) x1 = std::max(x1, step);
  plot(g, 0, y, w, curve_h, loss, x1);
  if (with_success) success_row(g, 0, y + curve_h, w, success, x1);
  if (axis) step_axis(g, 0, y + h - 1, w, x1, loss.minutes());
}

// "name value sparkline" in (x, y, w).
void spark_row(TextGrid& g, int x, int y, int w, const std::string& name, int name_w, const Series* s) {
  if (w <= 0) return;
  std::string label = name;
  if (static_cast<int>(label.size()) > name_w) label.resize(static_cast<size_t>(name_w));
  label.append(static_cast<size_t>(name_w - static_cast<int>(label.size())), ' ');
  const std::string val = s ? fmt_num(s->last()) : "-";
  std::string head = label + " " + val;
  if (head.size() < static_cast<size_t>(name_w + 9)) head.append(static_cast<size_t>(name_w + 9) - head.size(), ' ');
  g.put(x, y, head, w);
  const int sw = w - static_cast<int>(head.size()) - 1;
  if (s && sw > 2) g.put(x + static_cast<int>(head.size()), y, sparkline(s->resample(sw), sw), sw);
}

std::string peer_line(const PeerView& p, bool with_status) {
  std::string s = p.alive ? "+ " : "x ";
  s += p.sender;
  s += p.alive ? " " : " DEAD ";
  s += duration(p.last_heard_s);
  if (!p.via.empty()) s += " via " + p.via;
  if (with_status && !p.status.empty()) s += " " + p.status;
  return s;
}

}  // namespace

std::string sparkline(const std::vector<double>& v, int width) {
  static const char kRamp[] = "_.,:-=+*#";
  constexpr int kLevels = sizeof kRamp - 1;
  if (width <= 0) return "";
  std::string out;
  double lo, hi;
  const bool any = min_max(v, &lo, &hi);
  const size_t n = std::min(v.size(), static_cast<size_t>(width));
  const size_t first = v.size() - n;  // the newest `width` values
  for (size_t i = first; i < v.size(); ++i) {
    if (!any || !std::isfinite(v[i])) {
      out += ' ';
      continue;
    }
    int L = hi > lo ? static_cast<int>((v[i] - lo) / (hi - lo) * (kLevels - 1) + 0.5) : kLevels / 2;
    out += kRamp[std::clamp(L, 0, kLevels - 1)];
  }
  return out;
}

void render_screen(const DashboardModel& m, DashboardModel::Clock::time_point now, TextGrid& g,
                   const std::string& title) {
  const int W = g.width(), H = g.height();
  if (W <= 0 || H <= 0) return;
  const std::vector<PeerView> peers = m.peers(now);
  int alive = 0;
  for (const auto& p : peers) alive += p.alive;

  // header
  {
    std::string h = title + " | step " + (m.step() >= 0 ? std::to_string(m.step()) : std::string("-")) + " | up " +
                    duration(m.uptime_s(now)) + " | " + std::to_string(alive) + "/" + std::to_string(peers.size()) +
                    " alive";
    if (m.drops()) h += " | drops " + std::to_string(m.drops());
    g.put(0, 0, h);
    const std::string q = "q quit";
    if (W >= static_cast<int>(h.size() + q.size()) + 2) g.put(W - static_cast<int>(q.size()), 0, q);
  }

  // row budget (the grid clips whatever does not fit in a small terminal).
  const auto nll = m.dataset_nll();
  const int K = std::min<int>(static_cast<int>(nll.size()), 4);
  const int cols = std::max(1, W / 26);
  const int task_rows = (sim::kNumTasks + cols - 1) / cols;
  const int fixed = 1 + 1 + K + 1 + 1 + 1 + task_rows + 1 + 1;
  const int rest = std::max(0, H - fixed);
  const int peer_cols = W >= 60 ? 2 : 1;
  const int peer_want = std::max<int>(1, (static_cast<int>(peers.size()) + peer_cols - 1) / peer_cols);
  const int peer_rows = std::min(peer_want, std::max(1, rest - 3));
  const int plot_rows = std::max(0, rest - peer_rows);

  int y = 1;
  // training
  {
    const Series* loss = m.total_loss();
    std::string t = "training";
    if (loss) t += ": loss " + fmt_num(loss->last()) + " at step " + std::to_string(loss->last_step());
    t += " (" + std::to_string(m.metrics_messages()) + " metrics)";
    rule(g, y++, t);
    if (plot_rows > 0) {
      if (loss)
        plot_history(g, y, W, plot_rows, *loss, m.success_curve());
      else if (m.metrics_messages() == 0)
        g.put(2, y, "no metrics yet (the learner publishes them to this dashboard)");
      else
        g.put(2, y, "no 'loss' metric in the learner's messages");
      y += plot_rows;
    }
    for (int k = 0; k < K; ++k)
      spark_row(g, 0, y++, W, "nll " + nll[static_cast<size_t>(k)].first, 16, nll[static_cast<size_t>(k)].second);
    std::string wait_name = "data_wait";
    const Series* wait = m.data_wait(&wait_name);
    const int half = W / 2;
    spark_row(g, 0, y, half - 1, "frames/s", 9, m.throughput());
    spark_row(g, half, y, W - half, wait_name, 14, wait);
    ++y;
    // the remaining metrics, name=value
    // (kl and grad_norm first: they matter most when the rest does not fit)
    std::string other;
    for (int pass = 0; pass < 2; ++pass)
      for (const auto& [name, s] : m.metrics()) {
        if (s.empty() || &s == loss || &s == m.throughput() || &s == wait) continue;
        bool is_nll = false;
        for (const auto& [d, ps] : nll) is_nll |= ps == &s;
        if (is_nll) continue;
        const bool first = name.compare(0, 2, "kl") == 0 || name == "grad_norm";
        if (first != (pass == 0)) continue;
        other += (other.empty() ? "" : "  ") + name + " " + fmt_num(s.last());
      }
    g.put(0, y++, other.empty() ? std::string("") : other);
  }

  // eval
  {
    const VersionResults* v = m.newest();
    std::string t = "eval";
    if (v) {
      t += ": params step " + std::to_string(v->param_step) + ", " + std::to_string(v->episodes) +
           " results, Multi-18 " + pct1(v->multi18()) + " (" + std::to_string(v->multi18_tasks()) + " tasks)";
      if (const VersionResults* p = m.previous())
        t += ", step " + std::to_string(p->param_step) + " " + pct1(p->multi18());
    } else {
      t += ": no results yet";
    }
    rule(g, y++, t);
    const int cw = W / cols;
    for (int i = 0; i < sim::kNumTasks; ++i) {
      const int c = i / task_rows, r = i % task_rows;
      char b[64];
      const int ok = v ? v->ok[i] : 0, n = v ? v->n[i] : 0;
      const std::string share = n ? pct(double(ok) / n) : std::string("-");
      const std::string counts = n ? std::to_string(ok) + "/" + std::to_string(n) : std::string("");
      std::snprintf(b, sizeof b, "%-14.14s %4s %-6s", std::string(sim::task_name(static_cast<sim::Task>(i))).c_str(),
                    share.c_str(), counts.c_str());
      g.put(c * cw, y + r, b, cw - 1);
    }
    y += task_rows;
    std::string ch;
    for (int n = 2; n <= 4; ++n) {
      ch += "Chain-" + std::to_string(n) + " ";
      if (v && v->chain_n[n])
        ch += pct1(v->chain_score[n] / v->chain_n[n]) + " (" + std::to_string(v->chain_n[n]) + ")";
      else
        ch += "-";
      ch += n < 4 ? "   " : "";
    }
    if (m.results_refused()) ch += "   refused " + std::to_string(m.results_refused());
    g.put(0, y++, ch);
  }

  // processes
  {
    rule(g, y++, "processes: " + std::to_string(alive) + "/" + std::to_string(peers.size()) + " alive");
    if (peers.empty()) {
      g.put(2, y, "nobody heard yet");
      return;
    }
    const int pw = W / peer_cols;
    const int slots = peer_rows * peer_cols;
    const bool more = static_cast<int>(peers.size()) > slots;
    const int shown = more ? slots - 1 : static_cast<int>(peers.size());
    for (int i = 0; i < shown; ++i) {
      const int c = i / peer_rows, r = i % peer_rows;
      g.put(c * pw, y + r, peer_line(peers[static_cast<size_t>(i)], true), pw - 1);
    }
    if (more) {
      const int i = slots - 1;
      int dead = 0;
      for (size_t k = static_cast<size_t>(shown); k < peers.size(); ++k) dead += !peers[k].alive;
      g.put(
          (i / peer_rows) * pw, y + i % peer_rows,
          "+" + std::to_string(peers.size() - static_cast<size_t>(shown)) + " more (" + std::to_string(dead) + " dead)",
          pw - 1);
    }
  }
}

std::vector<std::string> plain_lines(const DashboardModel& m, DashboardModel::Clock::time_point now,
                                     const std::string& stamp) {
  std::vector<std::string> out;
  const std::string pre = stamp.empty() ? "" : stamp + " ";
  {
    std::string s = pre + "train";
    if (m.metrics_messages() == 0 && m.metrics().empty()) {
      s += ": no metrics yet";
    } else {
      s += " step " + std::to_string(m.step());
      if (const Series* l = m.total_loss()) s += " loss " + fmt_num(l->last());
      const auto nll = m.dataset_nll();
      if (!nll.empty()) {
        s += " nll";
        for (const auto& [d, ser] : nll) s += " " + d + " " + fmt_num(ser->last());
      }
      if (const Series* f = m.throughput()) s += " frames/s " + fmt_num(f->last());
      std::string wn;
      if (const Series* w = m.data_wait(&wn)) s += " " + wn + " " + fmt_num(w->last());
      s += " (" + std::to_string(m.metrics_messages()) + " msgs)";
    }
    out.push_back(std::move(s));
  }
  {
    std::string s = pre + "eval";
    if (const VersionResults* v = m.newest()) {
      s += " params " + std::to_string(v->param_step) + ": multi18 " + pct1(v->multi18()) + " (" +
           std::to_string(v->multi18_tasks()) + " tasks)";
      for (int n = 2; n <= 4; ++n)
        if (v->chain_n[n])
          s += " chain" + std::to_string(n) + " " + pct1(v->chain_score[n] / v->chain_n[n]) + " (" +
               std::to_string(v->chain_n[n]) + ")";
      s += " [" + std::to_string(v->episodes) + " results]";
      if (const VersionResults* p = m.previous())
        s += " | params " + std::to_string(p->param_step) + ": multi18 " + pct1(p->multi18());
    } else {
      s += ": no results yet";
    }
    if (m.results_refused()) s += " (refused " + std::to_string(m.results_refused()) + ")";
    out.push_back(std::move(s));
  }
  {
    const auto peers = m.peers(now);
    int alive = 0;
    for (const auto& p : peers) alive += p.alive;
    std::string s = pre + "peers " + std::to_string(alive) + "/" + std::to_string(peers.size()) + " alive";
    if (peers.empty()) s += ": nobody heard yet";
    for (size_t i = 0; i < peers.size(); ++i) {
      s += i ? ", " : ": ";
      s += peers[i].sender + (peers[i].alive ? " ok " : " DEAD ") + duration(peers[i].last_heard_s);
      if (!peers[i].via.empty()) s += " via " + peers[i].via;
    }
    if (m.drops()) s += " | drops " + std::to_string(m.drops());
    out.push_back(std::move(s));
  }
  return out;
}

std::string history_line(const DashboardModel& m, const std::string& stamp) {
  const DashboardModel::HistoryStats& h = m.history();
  if (h.metrics == 0 && h.versions == 0) return "";
  std::string s = (stamp.empty() ? "" : stamp + " ") + "history:";
  if (h.metrics) {
    s += " " + std::to_string(h.points) + " points of " + std::to_string(h.metrics) + " metrics";
    if (h.first_step >= 0) s += " since step " + std::to_string(h.first_step);
  }
  if (h.versions) {
    s += std::string(h.metrics ? "," : "") + " results of " + std::to_string(h.versions) + " versions since step " +
         std::to_string(h.first_version);
  }
  return s;
}

}  // namespace mcil::eval
