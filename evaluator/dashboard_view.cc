#include "evaluator/dashboard_view.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>

namespace mcil::eval {

// ---- Series ----

void Series::add(int64_t step, double v) {
  last_ = v;
  last_step_ = step;
  ++added_;
  if (std::isfinite(v)) pend_sum_ += v, ++pend_finite_;
  if (++pend_n_ < stride_) return;
  // a full bucket of `stride_` points becomes one stored point (the mean of its finite values)
  steps_.push_back(step);
  values_.push_back(pend_finite_ ? pend_sum_ / pend_finite_ : std::numeric_limits<double>::quiet_NaN());
  pend_sum_ = 0;
  pend_n_ = pend_finite_ = 0;
  if (steps_.size() <= cap_) return;
  // halve the resolution: each pair of buckets becomes one, stamped with the later step; an odd
  // last bucket goes back to the pending one (its points count towards the next, wider bucket).
  size_t j = 0;
  for (size_t i = 0; i + 1 < steps_.size(); i += 2, ++j) {
    const double a = values_[i], b = values_[i + 1];
    values_[j] = std::isfinite(a) && std::isfinite(b) ? 0.5 * (a + b) : (std::isfinite(b) ? b : a);
    steps_[j] = steps_[i + 1];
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
  values_.resize(j);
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

void DashboardModel::on_metrics(std::string_view sender, const proto::Metrics& m, Clock::time_point now) {
  if (!heard(sender, now)) return;
  ++metrics_messages_;
  const int64_t step = m.step();
  step_ = std::max(step_, step);
  for (const auto& v : m.values()) {
    if (v.name().empty()) continue;
    auto it = metrics_.find(v.name());
    if (it == metrics_.end()) {
      if (metrics_.size() >= kMaxMetrics) {
        ++metrics_refused_;
        continue;
      }
      it = metrics_.emplace(v.name(), Series()).first;
    }
    it->second.add(step, v.value());
  }
  auto [it, fresh] = reported_.try_emplace(std::string(sender));
  Reported& r = it->second;
  if (!fresh) r.interval = now - r.at;
  r.peers.assign(m.peers().begin(), m.peers().begin() + std::min(m.peers_size(), static_cast<int>(kMaxPeers)));
  r.at = now;
}

void DashboardModel::on_result(std::string_view sender, const proto::EvalResult& r, Clock::time_point now) {
  if (!heard(sender, now)) return;
  const std::string& suite = r.suite();
  int chain = 0;
  std::optional<sim::Task> task;
  if (suite == "multi18" || suite == "multi") {
    task = sim::task_from_name(r.task());
    if (!task) {
      ++refused_;
      return;
    }
  } else if (suite.size() == 6 && suite.compare(0, 5, "chain") == 0 && suite[5] >= '2' && suite[5] <= '4') {
    chain = suite[5] - '0';
  } else {
    ++refused_;
    return;
  }
  ++results_;
  VersionResults& v = versions_[r.param_step()];
  v.param_step = r.param_step();
  ++v.episodes;
  if (task) {
    const int t = static_cast<int>(*task);
    ++v.n[t];
    v.ok[t] += r.success();
  } else {
    const double score = r.stages_total() > 0 ? std::clamp(double(r.stages_done()) / r.stages_total(), 0.0, 1.0)
                                              : (r.success() ? 1.0 : 0.0);
    v.chain_score[chain] += score;
    ++v.chain_n[chain];
  }
  while (versions_.size() > static_cast<size_t>(kKeptVersions)) versions_.erase(versions_.begin());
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

// a multi-row plot of `v` in the box (x, y, w, h) with min/max labels in the first 8 columns.
void plot(TextGrid& g, int x, int y, int w, int h, const Series& s) {
  constexpr int kLabel = 8;
  if (w <= kLabel + 2 || h <= 0) return;
  const int pw = w - kLabel;
  const std::vector<double> v = s.resample(pw);
  double lo, hi;
  if (!min_max(v, &lo, &hi)) return;
  g.put(x, y, fmt_num(hi), kLabel - 1);
  if (h > 1) g.put(x, y + h - 1, fmt_num(lo), kLabel - 1);
  for (int r = 0; r < h; ++r) g.set(x + kLabel - 1, y + r, '|');
  // three sub-levels per row: '.' low in the cell, '-' middle, '\'' high.
  static const char kSub[3] = {'.', '-', '\''};
  const int levels = 3 * h;
  const int off = pw - static_cast<int>(v.size());  // short histories sit at the right edge
  for (size_t c = 0; c < v.size(); ++c) {
    if (!std::isfinite(v[c])) continue;
    int L = hi > lo ? static_cast<int>((v[c] - lo) / (hi - lo) * (levels - 1) + 0.5) : levels / 2;
    L = std::clamp(L, 0, levels - 1);
    const int row = h - 1 - L / 3;
    g.set(x + kLabel + off + static_cast<int>(c), y + row, kSub[L % 3]);
  }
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
        plot(g, 0, y, W, plot_rows, *loss);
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
    if (m.metrics_messages() == 0) {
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

}  // namespace mcil::eval
