// the dashboard's model (state from a scripted sequence of messages, alive/dead after the
// timeout) and its drawing (plain lines, the screen grid at 80x24 and odd sizes).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "evaluator/dashboard_view.h"

namespace {

using mcil::eval::DashboardModel;
using mcil::eval::TextGrid;
using Clock = DashboardModel::Clock;
using std::chrono::milliseconds;

mcil::proto::Metrics metrics(int64_t step, std::initializer_list<std::pair<const char*, double>> values) {
  mcil::proto::Metrics m;
  m.set_step(step);
  for (const auto& [n, v] : values) {
    auto* mv = m.add_values();
    mv->set_name(n);
    mv->set_value(v);
  }
  return m;
}

mcil::proto::EvalResult result(int64_t step, const char* suite, const char* task, bool ok, int done = 0,
                               int total = 0) {
  mcil::proto::EvalResult r;
  r.set_param_step(step);
  r.set_suite(suite);
  r.set_task(task);
  r.set_success(ok);
  r.set_stages_done(done);
  r.set_stages_total(total);
  return r;
}

mcil::proto::Heartbeat beat(const char* role, uint32_t id, const char* status) {
  mcil::proto::Heartbeat hb;
  hb.set_role(role);
  hb.set_id(id);
  hb.set_status(status);
  return hb;
}

bool contains(const std::string& s, const std::string& what) { return s.find(what) != std::string::npos; }

// a learner's history of `name` as it sends it (net/history.h): one point every `every` steps up
// to `to`, value f(step), measured 100 ms per step after `ms0` (0: times not known).
template <class F>
mcil::proto::MetricHistory history_of(const std::string& name, int64_t every, int64_t to, F f, int64_t ms0 = 0) {
  mcil::net::History h;
  for (int64_t st = every; st <= to; st += every) h.add({st, ms0 ? ms0 + 100 * st : 0, f(st)});
  return mcil::net::metric_history_message(name, h);
}

// an evaluator's history of one version: `ok` of `n` Multi-18 episodes of `task`.
mcil::proto::ResultHistory result_history(int64_t step, const char* task, int ok, int n) {
  mcil::proto::ResultHistory h;
  h.set_param_step(step);
  auto* t = h.add_tallies();
  t->set_suite("multi18");
  t->set_task(task);
  t->set_ok(ok);
  t->set_n(n);
  t->set_stages(ok);
  return h;
}

bool is_mark(char c) { return c == '.' || c == '-' || c == '\''; }

// the rows of the loss plot in an 80-wide screen: from under the training rule to above the
// step axis (whose row starts "+0" in column 7), the Multi18 row left out; -1, -1 when not found.
std::pair<int, int> plot_rows(const TextGrid& g) {
  int top = -1, axis = -1;
  for (int y = 0; y < g.height(); ++y) {
    if (top < 0 && g.row(y).compare(0, 11, "-- training") == 0) top = y + 1;
    if (top >= 0 && axis < 0 && g.row(y).compare(7, 2, "+0") == 0) axis = y;
  }
  if (axis > 0 && g.row(axis - 1).compare(0, 7, "Multi18") == 0) return {top, axis - 1};
  return {top, axis};
}

// marks of the plot's rows [top, end) in columns [x0, x1).
int marks_in(const TextGrid& g, std::pair<int, int> rows, int x0, int x1) {
  int n = 0;
  for (int y = rows.first; y >= 0 && y < rows.second; ++y)
    for (int x = x0; x < x1; ++x) n += is_mark(g.at(x, y));
  return n;
}

// a model fed with a small training run and two parameter versions of results.
struct Scripted {
  Clock::time_point t0 = Clock::now();
  DashboardModel m{3000, 600000, t0};
  Scripted() {
    mcil::proto::Hello h;
    h.set_role("learner");
    h.set_id(0);
    m.on_hello("learner-0", h, t0);
    m.on_heartbeat("evaluator-1", beat("evaluator", 1, "multi18 3/18"), t0);
    for (int k = 1; k <= 5; ++k)
      m.on_metrics("learner-0",
                   metrics(k * 10, {{"loss", 3.5 - 0.25 * k},
                                    {"nll/play_goal", 1.0 + 0.04 * k},
                                    {"nll/play_lang", 1.3},
                                    {"frames_per_s", 850},
                                    {"data_wait_ms", 12.5},
                                    {"grad_norm", 4.0}}),
                   t0 + milliseconds(100 * k));
    // version 100: open_drawer 3/4, push_red 0/1, chain2 1/2 and 2/2
    for (bool ok : {true, true, false, true}) m.on_result("evaluator-1", result(100, "multi18", "open_drawer", ok), t0);
    m.on_result("evaluator-1", result(100, "multi18", "push_red", false), t0);
    m.on_result("evaluator-1", result(100, "chain2", "open_drawer>push_red", false, 1, 2), t0);
    m.on_result("evaluator-1", result(100, "chain2", "open_drawer>push_red", true, 2, 2), t0);
    // version 200 arrives later: one success
    m.on_result("evaluator-1", result(200, "multi18", "close_drawer", true), t0 + milliseconds(600));
    // refused: unknown task, unknown suite
    m.on_result("evaluator-1", result(200, "multi18", "fly_away", true), t0);
    m.on_result("evaluator-1", result(200, "chain9", "x", true), t0);
  }
};

TEST(DashboardModel, AccumulatesMetricsByRole) {
  Scripted s;
  const auto& m = s.m;
  EXPECT_EQ(m.step(), 50);
  EXPECT_EQ(m.metrics_messages(), 5u);
  ASSERT_NE(m.total_loss(), nullptr);
  EXPECT_EQ(m.total_loss()->size(), 5u);
  EXPECT_DOUBLE_EQ(m.total_loss()->last(), 2.25);
  EXPECT_EQ(m.total_loss()->last_step(), 50);
  const auto nll = m.dataset_nll();
  ASSERT_EQ(nll.size(), 2u);
  EXPECT_EQ(nll[0].first, "play_goal");
  EXPECT_NEAR(nll[0].second->last(), 1.2, 1e-12);
  EXPECT_EQ(nll[1].first, "play_lang");
  ASSERT_NE(m.throughput(), nullptr);
  EXPECT_DOUBLE_EQ(m.throughput()->last(), 850);
  std::string wait;
  ASSERT_NE(m.data_wait(&wait), nullptr);
  EXPECT_EQ(wait, "data_wait_ms");
}

TEST(DashboardModel, LossSlashDatasetWhenNoNll) {
  DashboardModel m(3000);
  m.on_metrics("learner-0", metrics(1, {{"loss/total", 2.0}, {"loss/play_goal", 1.5}, {"loss/play_lang", 2.5}}),
               Clock::now());
  ASSERT_NE(m.total_loss(), nullptr);
  EXPECT_DOUBLE_EQ(m.total_loss()->last(), 2.0);
  const auto nll = m.dataset_nll();
  ASSERT_EQ(nll.size(), 2u);  // loss/total is the total, not a dataset
  EXPECT_EQ(nll[0].first, "play_goal");
  EXPECT_EQ(nll[1].first, "play_lang");
}

TEST(DashboardModel, EvalResultsPerNewestVersion) {
  Scripted s;
  const auto* v = s.m.newest();
  ASSERT_NE(v, nullptr);
  EXPECT_EQ(v->param_step, 200);
  EXPECT_EQ(v->episodes, 1);
  EXPECT_DOUBLE_EQ(v->multi18(), 1.0);
  const auto* p = s.m.previous();
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->param_step, 100);
  const int od = static_cast<int>(mcil::sim::Task::kOpenDrawer), pr = static_cast<int>(mcil::sim::Task::kPushRed);
  EXPECT_EQ(p->ok[od], 3);
  EXPECT_EQ(p->n[od], 4);
  EXPECT_EQ(p->n[pr], 1);
  EXPECT_EQ(p->multi18_tasks(), 2);
  EXPECT_DOUBLE_EQ(p->multi18(), (0.75 + 0.0) / 2);
  EXPECT_EQ(p->chain_n[2], 2);
  EXPECT_DOUBLE_EQ(p->chain_score[2] / p->chain_n[2], 0.75);
  EXPECT_EQ(s.m.results(), 8u);
  EXPECT_EQ(s.m.results_refused(), 2u);
}

// every version is kept for the success curve, bounded: past kMaxVersions every other one goes,
// the first and the newest two stay.
TEST(DashboardModel, KeepsVersionsFromTheFirstBounded) {
  DashboardModel m(3000);
  for (int k = 0; k < 20; ++k) m.on_result("evaluator-0", result(k * 10, "multi18", "knock", k % 2), Clock::now());
  EXPECT_EQ(m.versions().size(), 20u);
  EXPECT_EQ(m.newest()->param_step, 190);
  const auto curve = m.success_curve();
  ASSERT_EQ(curve.size(), 20u);
  EXPECT_EQ(curve.front().first, 0);
  EXPECT_DOUBLE_EQ(curve.front().second, 0.0);
  EXPECT_DOUBLE_EQ(curve[1].second, 1.0);
  for (int k = 20; k < 3000; ++k) m.on_result("evaluator-0", result(k * 10, "multi18", "knock", true), Clock::now());
  EXPECT_LE(m.versions().size(), DashboardModel::kMaxVersions);
  EXPECT_GE(m.versions().size(), DashboardModel::kMaxVersions / 2);
  EXPECT_EQ(m.versions().begin()->first, 0) << "the first version stays";
  EXPECT_EQ(m.newest()->param_step, 29990);
  EXPECT_EQ(m.previous()->param_step, 29980);
}

TEST(DashboardModel, AliveUntilSilentForTheTimeout) {
  Scripted s;
  auto& m = s.m;
  const auto t0 = s.t0;
  // learner last heard at t0+500ms, evaluator at t0+600ms
  auto peers = m.peers(t0 + milliseconds(1000));
  ASSERT_EQ(peers.size(), 2u);
  EXPECT_EQ(peers[0].sender, "learner-0");  // learners sort first
  EXPECT_EQ(peers[0].role, "learner");
  EXPECT_TRUE(peers[0].alive);
  EXPECT_NEAR(peers[0].last_heard_s, 0.5, 1e-6);
  EXPECT_EQ(peers[1].sender, "evaluator-1");
  EXPECT_EQ(peers[1].status, "multi18 3/18");
  EXPECT_TRUE(peers[1].alive);
  m.on_heartbeat("learner-0", beat("learner", 0, "step 60"), t0 + milliseconds(3000));
  peers = m.peers(t0 + milliseconds(3700));  // evaluator silent 3.1 s > 3 s timeout
  EXPECT_TRUE(peers[0].alive);
  EXPECT_FALSE(peers[1].alive);
  EXPECT_NEAR(peers[1].last_heard_s, 3.1, 1e-6);
  // heard again: alive again
  m.on_heartbeat("evaluator-1", beat("evaluator", 1, ""), t0 + milliseconds(3800));
  EXPECT_TRUE(m.peers(t0 + milliseconds(3900))[1].alive);
  // forgotten after the forget period
  EXPECT_TRUE(m.peers(t0 + milliseconds(700000)).empty());
}

TEST(DashboardModel, LoadersReportedByTheLearner) {
  const auto t0 = Clock::now();
  DashboardModel m(3000, 600000, t0);
  mcil::proto::Metrics mm = metrics(1, {{"loss", 1}});
  for (int k = 0; k < 2; ++k) {
    auto* p = mm.add_peers();
    p->set_sender("loader-" + std::to_string(k));
    p->set_role("loader");
    p->set_id(k);
    p->set_alive(k == 0);
    p->set_last_heard_ms_ago(k == 0 ? 200 : 5000);
  }
  m.on_metrics("learner-0", mm, t0);
  auto peers = m.peers(t0 + milliseconds(500));
  ASSERT_EQ(peers.size(), 3u);
  EXPECT_EQ(peers[1].sender, "loader-0");
  EXPECT_EQ(peers[1].via, "learner-0");
  EXPECT_TRUE(peers[1].alive);
  EXPECT_NEAR(peers[1].last_heard_s, 0.7, 1e-6);
  EXPECT_FALSE(peers[2].alive);  // the learner says loader-1 is dead
  // the learner goes silent: what it said about its loaders is stale, so they count as dead too
  peers = m.peers(t0 + milliseconds(4000));
  EXPECT_FALSE(peers[0].alive);
  EXPECT_FALSE(peers[1].alive);
}

// the learner reports its loaders with its metrics, every ~4.5 s in a default run, and is heard
// far more often (parameters, heartbeats): a loader it just heard must not show as dead in the
// gap between two reports; when the reports stop for longer than their period, it must.
TEST(DashboardModel, ReportedLoadersStayAliveBetweenSlowReports) {
  const auto t0 = Clock::now();
  DashboardModel m(3000, 600000, t0);
  auto report = [&](int ms) {
    mcil::proto::Metrics mm = metrics(1, {{"loss", 1}});
    auto* p = mm.add_peers();
    p->set_sender("loader-0");
    p->set_role("loader");
    p->set_alive(true);
    p->set_last_heard_ms_ago(100);
    m.on_metrics("learner-0", mm, t0 + milliseconds(ms));
  };
  auto loader_alive = [&](int ms) {
    for (int t = 0; t <= ms; t += 500) m.on_heartbeat("learner-0", mcil::proto::Heartbeat(), t0 + milliseconds(t));
    for (const auto& p : m.peers(t0 + milliseconds(ms)))
      if (p.sender == "loader-0") return p.alive;
    return false;
  };
  report(0);
  report(4500);
  EXPECT_TRUE(loader_alive(8500)) << "4 s after the last report, within its 4.5 s period";
  EXPECT_FALSE(loader_alive(4500 + 3000 + 2 * 4500 + 500)) << "reports stopped for longer than 3 s + two periods";
}

TEST(Series, MergesPairsPastItsCapKeepingTheShape) {
  mcil::eval::Series s(16);
  for (int i = 0; i < 1000; ++i) s.add(i, i);
  EXPECT_LE(s.size(), 16u);
  EXPECT_GE(s.size(), 8u);
  EXPECT_EQ(s.last_step(), 999);
  for (size_t i = 1; i < s.size(); ++i) EXPECT_LT(s.values()[i - 1], s.values()[i]);
  EXPECT_LT(s.values().front(), 100);
  EXPECT_GT(s.values().back(), 900);
  const auto r = s.resample(4);
  ASSERT_EQ(r.size(), 4u);
  EXPECT_LT(r[0], r[3]);
}

// a history (points of a publisher's, steps increasing) replaces the range it covers and keeps
// what the series held before and after it.
TEST(Series, MergeReplacesTheRangeTheHistoryCovers) {
  mcil::eval::Series s(512);
  for (int64_t st : {5, 300, 310, 320, 900}) s.add(st, 7.0, 1000 + st);
  std::vector<mcil::net::HistoryPoint> h;
  for (int64_t st = 10; st <= 320; st += 10) h.push_back({st, 2000 + st, 1.0 + double(st) / 1000});
  h[3].value = std::numeric_limits<double>::infinity();
  s.merge(h);
  const auto& steps = s.steps();
  ASSERT_EQ(steps.size(), 1u + h.size() + 1u) << "the 5 before it, the history, the 900 after it";
  EXPECT_EQ(steps.front(), 5);
  EXPECT_EQ(steps[1], 10);
  EXPECT_EQ(steps.back(), 900);
  for (size_t i = 1; i < steps.size(); ++i) EXPECT_LT(steps[i - 1], steps[i]) << "no step twice";
  EXPECT_TRUE(std::isnan(s.values()[4])) << "a non-finite value is a gap";
  EXPECT_EQ(s.last_step(), 900) << "the newest live point stays the newest";
  EXPECT_DOUBLE_EQ(s.last(), 7.0);
  EXPECT_EQ(s.times()[1], 2010);
  EXPECT_EQ(s.max_step(), 900);
  // a series that held nothing takes the history's newest as its last
  mcil::eval::Series fresh;
  fresh.merge(h);
  EXPECT_FALSE(fresh.empty());
  EXPECT_EQ(fresh.last_step(), 320);
  EXPECT_NEAR(fresh.minutes(), 310.0 / 60000, 1e-12);
  // bounded: a history past the cap halves the series
  mcil::eval::Series small(16);
  small.merge(h);
  EXPECT_LE(small.size(), 16u);
  EXPECT_LE(small.steps().front(), 20) << "it still starts near the history's first step";
}

TEST(Series, ByStepSpansTheRangeWhateverTheDensity) {
  mcil::eval::Series s;
  s.add(0, 1.0);
  s.add(500, 2.0);
  for (int64_t st = 900; st <= 1000; st += 10) s.add(st, 3.0);
  const auto v = s.by_step(11, 0, 1000);
  ASSERT_EQ(v.size(), 11u);
  EXPECT_DOUBLE_EQ(v[0], 1.0);
  EXPECT_DOUBLE_EQ(v[5], 2.0);
  EXPECT_DOUBLE_EQ(v[10], 3.0);
  EXPECT_TRUE(std::isnan(v[2])) << "no point there";
  EXPECT_EQ(s.by_step(0, 0, 10).size(), 0u);
}

TEST(DashboardDraw, SparklineAndNumbers) {
  EXPECT_EQ(mcil::eval::sparkline({0, 1, 2, 3, 4, 5, 6, 7, 8}, 9), "_.,:-=+*#");
  EXPECT_EQ(mcil::eval::sparkline({0, 8}, 1), "#");  // the newest values
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(mcil::eval::sparkline({nan, 1, 1}, 3), " --");
  EXPECT_EQ(mcil::eval::fmt_num(3.14159), "3.142");
  EXPECT_EQ(mcil::eval::fmt_num(12345), "12.3k");
  EXPECT_EQ(mcil::eval::fmt_num(nan), "-");
  EXPECT_EQ(mcil::eval::fmt_steps(0), "0");
  EXPECT_EQ(mcil::eval::fmt_steps(950), "950");
  EXPECT_EQ(mcil::eval::fmt_steps(1500), "1.5k");
  EXPECT_EQ(mcil::eval::fmt_steps(18000), "18k");
  EXPECT_EQ(mcil::eval::fmt_steps(2500000), "2.5M");
}

TEST(DashboardDraw, PlainLines) {
  Scripted s;
  const auto lines = mcil::eval::plain_lines(s.m, s.t0 + milliseconds(1000), "12:00:00Z");
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(
      lines[0],
      "12:00:00Z train step 50 loss 2.250 nll play_goal 1.200 play_lang 1.300 frames/s 850 data_wait_ms 12.5 (5 msgs)");
  EXPECT_EQ(lines[1],
            "12:00:00Z eval params 200: multi18 100.0% (1 tasks) [1 results] | params 100: multi18 37.5% (refused 2)");
  EXPECT_EQ(lines[2], "12:00:00Z peers 2/2 alive: learner-0 ok 0.5s, evaluator-1 ok 0.4s");

  DashboardModel empty(3000);
  const auto e = mcil::eval::plain_lines(empty, Clock::now(), "");
  ASSERT_EQ(e.size(), 3u);
  EXPECT_EQ(e[0], "train: no metrics yet");
  EXPECT_EQ(e[1], "eval: no results yet");
  EXPECT_EQ(e[2], "peers 0/0 alive: nobody heard yet");
}

TEST(DashboardDraw, ScreenFits80x24) {
  Scripted s;
  // the chain results live in version 100; show them as the newest too
  s.m.on_result("evaluator-1", result(300, "chain2", "open_drawer>push_red", true, 2, 2), s.t0);
  s.m.on_result("evaluator-1", result(300, "multi18", "open_drawer", true), s.t0);
  TextGrid g(80, 24);
  mcil::eval::render_screen(s.m, s.t0 + milliseconds(1000), g);
  const std::string screen = g.str();
  for (int y = 0; y < 24; ++y) ASSERT_EQ(g.row(y).size(), 80u);
  EXPECT_TRUE(contains(g.row(0), "mcil dashboard | step 50")) << screen;
  EXPECT_TRUE(contains(g.row(0), "q quit")) << screen;
  EXPECT_TRUE(contains(screen, "-- training: loss 2.250 at step 50")) << screen;
  EXPECT_TRUE(contains(screen, "nll play_goal")) << screen;
  EXPECT_TRUE(contains(screen, "frames/s  850")) << screen;
  EXPECT_TRUE(contains(screen, "data_wait_ms")) << screen;
  EXPECT_TRUE(contains(screen, "grad_norm 4.000")) << screen;
  EXPECT_TRUE(contains(screen, "-- eval: params step 300")) << screen;
  EXPECT_TRUE(contains(screen, "open_drawer    100% 1/1")) << screen;
  EXPECT_TRUE(contains(screen, "Chain-2 100.0% (1)")) << screen;
  EXPECT_TRUE(contains(screen, "-- processes: 2/2 alive")) << screen;
  EXPECT_TRUE(contains(screen, "+ learner-0")) << screen;
  EXPECT_TRUE(contains(screen, "+ evaluator-1 0.4s multi18 3/18")) << screen;
  // every task is on the screen
  for (int t = 0; t < mcil::sim::kNumTasks; ++t)
    EXPECT_TRUE(contains(screen, std::string(mcil::sim::task_name(static_cast<mcil::sim::Task>(t))))) << t;
  // the loss plot drew points: the falling curve starts high on the left
  int marks = 0;
  for (int y = 2; y < 10; ++y)
    for (int x = 8; x < 80; ++x) marks += g.at(x, y) == '.' || g.at(x, y) == '-' || g.at(x, y) == '\'';
  EXPECT_GE(marks, 5) << screen;
  // dead after the timeout
  TextGrid later(80, 24);
  mcil::eval::render_screen(s.m, s.t0 + milliseconds(5000), later);
  EXPECT_TRUE(contains(later.str(), "x evaluator-1 DEAD")) << later.str();
  EXPECT_TRUE(contains(later.str(), "0/2 alive")) << later.str();
}

TEST(DashboardDraw, NeverLeavesTheGridWhateverItHolds) {
  const auto t0 = Clock::now();
  DashboardModel m(3000, 600000, t0);
  const double inf = std::numeric_limits<double>::infinity(), nan = std::numeric_limits<double>::quiet_NaN();
  const std::string long_name(300, 'n');
  for (int k = 0; k < 700; ++k) {
    mcil::proto::Metrics mm = metrics(k, {{"loss", k % 7 == 0 ? nan : (k % 11 == 0 ? inf : 1e12 * std::sin(k))},
                                          {"nll/a", -k},
                                          {"nll/b", 1},
                                          {"nll/c", 2},
                                          {"nll/d", 3},
                                          {"nll/e_is_a_very_long_dataset_name_indeed", 4},
                                          {"frames_per_s", 1e15},
                                          {"data_wait_s", -1}});
    auto* v = mm.add_values();
    v->set_name(long_name + std::to_string(k % 50));
    v->set_value(k);
    m.on_metrics("learner-0", mm, t0);
  }
  for (int k = 0; k < 40; ++k) {
    m.on_heartbeat("evaluator-" + std::to_string(k) + long_name, beat("evaluator", k, "status \x01\x7f\xe2\x9c\x93 ok"),
                   t0 + milliseconds(k * 100));
    m.on_result("evaluator-1", result(5, "multi18", "sweep_left", k % 2), t0);
  }
  for (auto [w, h] :
       std::vector<std::pair<int, int>>{{80, 24}, {79, 23}, {40, 12}, {20, 5}, {1, 1}, {0, 0}, {200, 60}}) {
    TextGrid g(w, h);
    mcil::eval::render_screen(m, t0 + milliseconds(2500), g);
    ASSERT_EQ(g.height(), h);
    for (int y = 0; y < h; ++y) {
      ASSERT_EQ(static_cast<int>(g.row(y).size()), w);
      for (char c : g.row(y)) ASSERT_TRUE(c >= 32 && c < 127) << "unprintable " << int(c) << " at " << w << "x" << h;
    }
  }
  TextGrid small(80, 24);
  mcil::eval::render_screen(m, t0 + milliseconds(2500), small);
  EXPECT_TRUE(contains(small.str(), "more (")) << small.str();  // 42 peers do not all fit in 80x24
  EXPECT_FALSE(mcil::eval::plain_lines(m, t0, "x").empty());
}

TEST(TextGrid, ClipsAndReplacesUnprintable) {
  TextGrid g(5, 2);
  g.put(3, 0, "abcdef");
  g.put(-2, 1, "xy\tz");
  g.put(0, 5, "nothing");
  EXPECT_EQ(g.row(0), "   ab");
  EXPECT_EQ(g.row(1), "?z   ");
  EXPECT_EQ(g.str(), "   ab\n?z   ");
}

// attached at step 18,100: a live point, then the learner's history from step 100. The loss
// spans the plot from its first column to its last, over a step axis with the minutes; without
// the history the same live points sit at the right edge only.
TEST(DashboardDraw, LateAttachShowsTheRunFromStepZero) {
  const auto t0 = Clock::now();
  DashboardModel m(3000, 600000, t0);
  m.on_metrics("learner-0", metrics(18100, {{"loss", 2.0}}), t0);
  m.on_metric_history("learner-0",
                      history_of(
                          "loss", 100, 18100, [](int64_t st) { return 5.0 - double(st) / 6000; }, 1700000000000),
                      t0);
  const mcil::eval::Series* loss = m.total_loss();
  ASSERT_NE(loss, nullptr);
  EXPECT_EQ(loss->steps().front(), 100);
  EXPECT_EQ(loss->size(), 181u) << "the live point at 18,100 is in the history: not twice";
  EXPECT_EQ(loss->last_step(), 18100);
  EXPECT_EQ(m.step(), 18100);
  EXPECT_EQ(m.history().metrics, 1u);
  EXPECT_EQ(m.history().points, 181u);
  EXPECT_EQ(m.history().first_step, 100);
  TextGrid g(80, 24);
  mcil::eval::render_screen(m, t0, g);
  const auto rows = plot_rows(g);
  ASSERT_GT(rows.first, 0) << g.str();
  ASSERT_GT(rows.second, rows.first + 2) << g.str();
  EXPECT_GT(marks_in(g, rows, 8, 10), 0) << "nothing at the left edge (step 0)\n" << g.str();
  EXPECT_GT(marks_in(g, rows, 78, 80), 0) << "nothing at the right edge\n" << g.str();
  for (int x = 8; x < 80; x += 8)
    EXPECT_GT(marks_in(g, rows, x, x + 8), 0) << "a gap at column " << x << "\n" << g.str();
  EXPECT_TRUE(contains(g.row(rows.second), "18.1k steps, 30 min")) << g.str();
  EXPECT_EQ(g.row(rows.second).compare(7, 2, "+0"), 0) << g.str();

  DashboardModel live_only(3000, 600000, t0);
  for (int64_t st : {18100, 18200, 18300}) live_only.on_metrics("learner-0", metrics(st, {{"loss", 2.0}}), t0);
  TextGrid h(80, 24);
  mcil::eval::render_screen(live_only, t0, h);
  const auto lrows = plot_rows(h);
  ASSERT_GT(lrows.first, 0) << h.str();
  EXPECT_EQ(marks_in(h, lrows, 8, 60), 0) << "without a history nothing is known before step 18,100\n" << h.str();
  EXPECT_GT(marks_in(h, lrows, 60, 80), 0) << h.str();
  EXPECT_EQ(mcil::eval::history_line(live_only, "x"), "");
}

// an evaluator's versions from its history count once per sender: a history again (after a
// reconnect) or of a version whose results came live is not counted twice; another evaluator's
// share of a version adds to it. The success curve then has every version from the first.
TEST(DashboardModel, ResultHistoryCountsEachSendersVersionOnce) {
  const auto t0 = Clock::now();
  DashboardModel m(3000, 600000, t0);
  m.on_result_history("evaluator-1", result_history(100, "knock", 1, 2), t0);
  mcil::proto::ResultHistory v200 = result_history(200, "knock", 2, 2);
  auto* chain = v200.add_tallies();
  chain->set_suite("chain2");
  chain->set_ok(0);
  chain->set_n(2);
  chain->set_stages(1.0);
  m.on_result_history("evaluator-1", v200, t0);
  m.on_result("evaluator-1", result(300, "multi18", "knock", true), t0);       // live, after attaching
  m.on_result_history("evaluator-1", result_history(100, "knock", 1, 2), t0);  // it attached again
  m.on_result_history("evaluator-1", result_history(300, "knock", 1, 1), t0);
  m.on_result_history("evaluator-2", result_history(100, "knock", 2, 2), t0);  // another's share
  const int knock = static_cast<int>(mcil::sim::Task::kKnock);
  const auto& v = m.versions();
  ASSERT_EQ(v.size(), 3u);
  EXPECT_EQ(v.at(100).n[knock], 4);
  EXPECT_EQ(v.at(100).ok[knock], 3);
  EXPECT_EQ(v.at(100).episodes, 4);
  EXPECT_EQ(v.at(200).ok[knock], 2);
  EXPECT_EQ(v.at(200).chain_n[2], 2);
  EXPECT_DOUBLE_EQ(v.at(200).chain_score[2], 1.0);
  EXPECT_EQ(v.at(300).n[knock], 1) << "the live result only";
  EXPECT_EQ(m.history().versions, 3u);
  EXPECT_EQ(m.history().skipped, 2u);
  EXPECT_EQ(m.history().first_version, 100);
  const auto curve = m.success_curve();
  ASSERT_EQ(curve.size(), 3u);
  EXPECT_EQ(curve[0].first, 100);
  EXPECT_DOUBLE_EQ(curve[0].second, 0.75);
  EXPECT_EQ(mcil::eval::history_line(m, "12:00:00Z"), "12:00:00Z history: results of 3 versions since step 100");
  // a tally out of range (the collector refuses those) is held in range rather than trusted
  mcil::proto::ResultHistory bad = result_history(400, "knock", 9, 3);
  bad.mutable_tallies(0)->set_stages(std::numeric_limits<double>::quiet_NaN());
  m.on_result_history("evaluator-3", bad, t0);
  EXPECT_EQ(m.versions().at(400).n[knock], 0) << "a NaN stage share: the tally is left out";
}

// the loss and the Multi-18 of every version on one step axis, and the plain mode's one line.
TEST(DashboardDraw, SuccessRowUnderTheLossAndTheHistoryLine) {
  const auto t0 = Clock::now();
  DashboardModel m(3000, 600000, t0);
  m.on_metric_history("learner-0", history_of("loss", 100, 18100, [](int64_t st) { return 4.0 - double(st) / 9000; }),
                      t0);
  m.on_result_history("evaluator-1", result_history(2000, "knock", 0, 2), t0);
  m.on_result_history("evaluator-1", result_history(18000, "knock", 2, 2), t0);
  TextGrid g(80, 24);
  mcil::eval::render_screen(m, t0, g);
  int row = -1;
  for (int y = 0; y < 24; ++y)
    if (g.row(y).compare(0, 8, "Multi18|") == 0) row = y;
  ASSERT_GE(row, 0) << g.str();
  EXPECT_EQ(g.row(row + 1).compare(7, 2, "+0"), 0) << "the step axis under it\n" << g.str();
  EXPECT_TRUE(contains(g.row(row + 1), "18.1k steps")) << g.str();
  EXPECT_FALSE(contains(g.row(row + 1), "min")) << "no times known: steps only\n" << g.str();
  // 0% at step 2000 ('_'), 100% at step 18000 ('#'), nothing elsewhere
  const std::string r = g.row(row).substr(8);
  EXPECT_EQ(r.find('_'), static_cast<size_t>(std::lround(2000.0 / 18100 * 71))) << r;
  EXPECT_EQ(r.find('#'), static_cast<size_t>(std::lround(18000.0 / 18100 * 71))) << r;
  int marks = 0;
  for (char c : r) marks += c != ' ';
  EXPECT_EQ(marks, 2) << r;
  EXPECT_EQ(mcil::eval::history_line(m, "12:00:00Z"),
            "12:00:00Z history: 181 points of 1 metrics since step 100, results of 2 versions since step 2000");
  const auto lines = mcil::eval::plain_lines(m, t0, "");
  EXPECT_EQ(lines[0], "train step 18100 loss 1.989 (0 msgs)") << "a history alone is enough to show";
}

// histories full of NaN and inf: no crash, nothing outside the grid, and the plot's range is
// that of the finite values.
TEST(DashboardDraw, NonFiniteHistoriesNeitherCrashNorPoisonTheView) {
  const auto t0 = Clock::now();
  DashboardModel m(3000, 600000, t0);
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  auto odd = [&](int64_t st) {
    const int64_t k = st / 10;
    // finite values 2 in the first half, 1 in the second: the plot's range is exactly [1, 2]
    return k % 3 == 0 ? nan : (k % 7 == 0 ? inf : (k % 11 == 0 ? -inf : (st < 2500 ? 2.0 : 1.0)));
  };
  m.on_metric_history("learner-0", history_of("loss", 10, 5000, odd), t0);
  m.on_metric_history("learner-0", history_of("nll/play_goal", 10, 5000, odd), t0);
  m.on_metric_history("learner-0", history_of("frames_per_s", 10, 5000, [&](int64_t) { return nan; }), t0);
  for (auto [w, h] : std::vector<std::pair<int, int>>{{80, 24}, {40, 12}, {20, 5}, {1, 1}, {200, 60}}) {
    TextGrid g(w, h);
    mcil::eval::render_screen(m, t0, g);
    for (int y = 0; y < h; ++y) {
      ASSERT_EQ(static_cast<int>(g.row(y).size()), w);
      for (char c : g.row(y)) ASSERT_TRUE(c >= 32 && c < 127) << int(c) << " at " << w << "x" << h;
    }
  }
  TextGrid g(80, 24);
  mcil::eval::render_screen(m, t0, g);
  const auto rows = plot_rows(g);
  ASSERT_GT(rows.first, 0) << g.str();
  EXPECT_EQ(g.row(rows.first).substr(0, 6), "2.000 ") << "the top label is the largest finite value\n" << g.str();
  EXPECT_EQ(g.row(rows.second - 1).substr(0, 6), "1.000 ") << g.str();
  EXPECT_GT(marks_in(g, rows, 8, 80), 30) << g.str();
  EXPECT_FALSE(mcil::eval::plain_lines(m, t0, "x").empty());
}

// made-up names do not grow the model (net/README.md "Limits"): metric names past kMaxMetrics and
// senders past kMaxPeers (while every one is alive) are refused and counted; once the senders are
// dead, a new one takes the place of the one silent longest.
TEST(DashboardModel, NameChurnLeavesItsTablesAtTheirCaps) {
  const auto t0 = Clock::now();
  DashboardModel m(3000, 600000, t0);
  mcil::proto::Metrics many;
  many.set_step(1);
  for (int i = 0; i < 10000; ++i) {
    auto* v = many.add_values();
    v->set_name("metric-" + std::to_string(i));
    v->set_value(i);
  }
  m.on_metrics("learner-0", many, t0);
  EXPECT_EQ(m.metrics().size(), DashboardModel::kMaxMetrics);
  EXPECT_EQ(m.metrics_refused(), 10000u - DashboardModel::kMaxMetrics);
  for (int i = 0; i < 10000; ++i) m.on_heartbeat("eval-" + std::to_string(i), beat("evaluator", 1, "x"), t0);
  EXPECT_EQ(m.peers(t0).size(), DashboardModel::kMaxPeers);
  EXPECT_EQ(m.peers_refused(), 10000u - (DashboardModel::kMaxPeers - 1));  // learner-0 holds one place
  const auto later = t0 + milliseconds(4000);
  m.on_heartbeat("evaluator-late", beat("evaluator", 2, "x"), later);
  const auto peers = m.peers(later);
  EXPECT_EQ(peers.size(), DashboardModel::kMaxPeers);
  bool late = false;
  for (const auto& p : peers) late = late || p.sender == "evaluator-late";
  EXPECT_TRUE(late);
}

}  // namespace
