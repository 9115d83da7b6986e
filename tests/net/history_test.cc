// what a dashboard that attaches late gets (net/history.h, net/README.md "History"): the bounded,
// downsampled history of each metric, its message round trip and the checks that refuse crafted
// ones, the per-version result tallies, and the publishers answering an attaching dashboard
// (and a returning one) with their history before anything else.
#include "net/history.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "net/telemetry.h"
#include "net/wire.h"
#include "tests/net/test_util.h"

namespace mcil::net {
namespace {

using namespace std::chrono_literals;
using testing::test_config;

HistoryPoint point(int64_t step, double v, int64_t ms = 0) { return HistoryPoint{step, ms, v}; }

// ---- History

TEST(History, BoundedAndCoversTheRunFromItsFirstPointAfterManyInserts) {
  History h(16);
  for (int64_t i = 0; i < 10000; ++i) h.add(point(10 * i, double(i), 1000 + i));
  const auto& p = h.points();
  EXPECT_LE(p.size(), 16u);
  EXPECT_GE(p.size(), 8u);
  EXPECT_EQ(h.offered(), 10000u);
  ASSERT_FALSE(p.empty());
  EXPECT_EQ(p.front().step, 0) << "the first point is always kept";
  EXPECT_EQ(p.front().unix_ms, 1000);
  // kept: every stride-th point, evenly spaced over the whole run
  EXPECT_EQ(h.stride() & (h.stride() - 1), 0) << "the stride doubles: " << h.stride();
  for (size_t k = 0; k < p.size(); ++k) EXPECT_EQ(p[k].step, int64_t(k) * h.stride() * 10) << k;
  EXPECT_GT(p.back().step, 10 * 10000 / 2) << "the kept points reach past the middle of the run";
  // the snapshot ends with the newest point offered
  const auto snap = h.snapshot();
  EXPECT_LE(snap.size(), 17u);
  EXPECT_EQ(snap.back().step, 10 * 9999);
  EXPECT_DOUBLE_EQ(snap.back().value, 9999);
}

TEST(History, DownsamplingDropsEveryOtherPointAndKeepsTheFirst) {
  History h(4);
  for (int64_t s : {0, 1, 2, 3}) h.add(point(s, double(s)));
  EXPECT_EQ(h.points().size(), 4u);
  EXPECT_EQ(h.stride(), 1);
  h.add(point(4, 4));  // a fifth: full, so 0, 2, 4 stay
  ASSERT_EQ(h.points().size(), 3u);
  EXPECT_EQ(h.points()[0].step, 0);
  EXPECT_EQ(h.points()[1].step, 2);
  EXPECT_EQ(h.points()[2].step, 4);
  EXPECT_EQ(h.stride(), 2);
  h.add(point(5, 5));  // not kept (odd), but the snapshot has it as the newest
  EXPECT_EQ(h.points().size(), 3u);
  ASSERT_EQ(h.snapshot().size(), 4u);
  EXPECT_EQ(h.snapshot().back().step, 5);
  h.add(point(6, 6));
  EXPECT_EQ(h.points().back().step, 6);
  EXPECT_EQ(h.snapshot().size(), 4u) << "the newest is kept: not twice";
}

TEST(History, StepsNotAboveTheLastAreIgnored) {
  History h(8);
  h.add(point(100, 1));
  h.add(point(100, 2));
  h.add(point(50, 3));
  h.add(point(200, 4));
  ASSERT_EQ(h.points().size(), 2u);
  EXPECT_DOUBLE_EQ(h.points()[0].value, 1);
  EXPECT_EQ(h.points()[1].step, 200);
  EXPECT_EQ(h.offered(), 2u);
}

// the default history of a long run, with a name as long as a name from the wire may be, is one
// control message within its limits.
TEST(History, AFullHistoryFitsOneControlMessage) {
  History h;
  for (int64_t i = 0; i < 100000; ++i) h.add(point(i, 1.0 / (1 + i), 1700000000000 + i));
  const proto::MetricHistory m = metric_history_message(std::string(500, 'n'), h);
  EXPECT_LE(m.count(), kMaxHistoryPoints);
  EXPECT_EQ(m.name().size(), kMaxNameBytes) << "the name is cut to what a receiver keeps";
  EnvelopeHeader hdr;
  hdr.sender = std::string(kMaxNameBytes, 's');
  const std::string env = encode_envelope(hdr, proto::METRICS_HISTORY, m);
  EXPECT_LE(env.size(), kMaxControlBytes);
  EXPECT_EQ(check_metric_history(m), "");
}

// ---- MetricHistory messages

TEST(MetricHistory, RoundTripKeepsEveryPointNonFiniteValuesIncluded) {
  History h(64);
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (int64_t i = 0; i < 40; ++i)
    h.add(point(100 * (i + 1), i == 7 ? nan : (i == 9 ? inf : 3.0 - 0.01 * i), 5000 + i));
  proto::MetricHistory sent = metric_history_message("loss", h);
  proto::MetricHistory got;
  ASSERT_TRUE(got.ParseFromString(sent.SerializeAsString()));
  EXPECT_EQ(check_metric_history(got), "");
  EXPECT_EQ(got.name(), "loss");
  EXPECT_EQ(got.stride(), 1);
  const auto pts = history_points(got);
  const auto want = h.snapshot();
  ASSERT_EQ(pts.size(), want.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    EXPECT_EQ(pts[i].step, want[i].step) << i;
    EXPECT_EQ(pts[i].unix_ms, want[i].unix_ms) << i;
    EXPECT_EQ(std::memcmp(&pts[i].value, &want[i].value, 8), 0) << i;  // bitwise: NaN and inf too
  }
  EXPECT_TRUE(std::isnan(pts[7].value));
  EXPECT_TRUE(std::isinf(pts[9].value));
}

// every way a crafted history can be wrong is refused, by name, and decoding one anyway reads
// nothing outside its bytes.
TEST(MetricHistory, CraftedHistoriesAreRefused) {
  History h(16);
  for (int64_t i = 0; i < 10; ++i) h.add(point(i + 1, 1.0 * i, 7));
  const proto::MetricHistory good = metric_history_message("loss", h);
  ASSERT_EQ(check_metric_history(good), "");
  auto with = [&](auto change) {
    proto::MetricHistory m = good;
    change(m);
    return check_metric_history(m);
  };
  auto put64 = [](std::string* bytes, size_t i, int64_t v) { std::memcpy(bytes->data() + 8 * i, &v, 8); };
  EXPECT_NE(with([](auto& m) { m.clear_name(); }), "");
  EXPECT_NE(with([](auto& m) { m.set_count(-1); }), "");
  EXPECT_NE(with([](auto& m) { m.set_count(m.count() + 1); }), "") << "count past the bytes";
  EXPECT_NE(with([](auto& m) { m.mutable_values()->resize(m.values().size() - 8); }), "");
  EXPECT_NE(with([](auto& m) { m.mutable_steps()->append(8, '\0'); }), "");
  EXPECT_NE(with([](auto& m) { m.mutable_unix_ms()->resize(8); }), "");
  EXPECT_EQ(with([](auto& m) { m.clear_unix_ms(); }), "") << "times are optional";
  EXPECT_NE(with([&](auto& m) { put64(m.mutable_steps(), 3, 1); }), "") << "steps going back";
  EXPECT_NE(with([&](auto& m) { put64(m.mutable_steps(), 4, m.count() > 4 ? 4 : 0); }), "") << "a repeated step";
  EXPECT_NE(with([&](auto& m) { put64(m.mutable_steps(), 0, -5); }), "") << "a negative step";
  EXPECT_NE(with([&](auto& m) { put64(m.mutable_unix_ms(), 2, -1); }), "") << "a negative time";
  // more points than a history may have, with bytes to match
  proto::MetricHistory big = good;
  big.set_count(kMaxHistoryPoints + 1);
  std::string steps;
  for (int64_t i = 0; i <= kMaxHistoryPoints; ++i) steps.append(reinterpret_cast<const char*>(&i), 8);
  big.set_steps(steps);
  big.set_values(std::string(steps.size(), '\0'));
  big.set_unix_ms(std::string(steps.size(), '\0'));
  EXPECT_NE(check_metric_history(big), "");
  EXPECT_LE(history_points(big).size(), static_cast<size_t>(kMaxHistoryPoints));
  // a count far past the bytes: decoding takes what the bytes hold
  proto::MetricHistory lying = good;
  lying.set_count(1 << 30);
  EXPECT_EQ(history_points(lying).size(), static_cast<size_t>(good.count()));
}

// ---- ResultTallies

proto::EvalResult result(int64_t step, const std::string& suite, const std::string& task, bool ok, int done = 0,
                         int total = 0) {
  proto::EvalResult r;
  r.set_param_step(step);
  r.set_suite(suite);
  r.set_task(task);
  r.set_success(ok);
  r.set_stages_done(done);
  r.set_stages_total(total);
  return r;
}

TEST(ResultTallies, TalliesPerVersionTaskAndChainLength) {
  ResultTallies t;
  t.add(result(200, "multi18", "open_drawer", true));
  t.add(result(100, "multi18", "open_drawer", true));
  t.add(result(100, "multi18", "open_drawer", false));
  t.add(result(100, "multi18", "push_red", true));
  t.add(result(100, "chain3", "open_drawer>push_red>knock", false, 2, 3));
  t.add(result(100, "chain3", "knock>sweep>grasp_flat", true, 3, 3));
  t.add(result(-1, "multi18", "open_drawer", true));  // no version: not tallied
  const auto msgs = t.messages();
  ASSERT_EQ(msgs.size(), 2u);
  EXPECT_EQ(msgs[0].param_step(), 100) << "oldest first";
  EXPECT_EQ(msgs[1].param_step(), 200);
  std::map<std::string, const proto::ResultTally*> by;
  for (const auto& r : msgs[0].tallies()) by[r.suite() + "/" + r.task()] = &r;
  ASSERT_EQ(by.size(), 3u) << "chains are tallied per suite, not per sequence";
  EXPECT_EQ(by["multi18/open_drawer"]->ok(), 1);
  EXPECT_EQ(by["multi18/open_drawer"]->n(), 2);
  EXPECT_EQ(by["multi18/push_red"]->n(), 1);
  EXPECT_EQ(by["chain3/"]->n(), 2);
  EXPECT_EQ(by["chain3/"]->ok(), 1);
  EXPECT_NEAR(by["chain3/"]->stages(), 2.0 / 3 + 1.0, 1e-12);
  for (const auto& m : msgs) EXPECT_EQ(check_result_history(m), "");
}

TEST(ResultTallies, BoundedVersionsKeepTheFirstAndTheNewest) {
  ResultTallies t;
  for (int64_t v = 0; v < 5000; ++v) t.add(result(10 * v, "multi18", "knock", v % 2 == 0));
  EXPECT_LE(t.versions(), ResultTallies::kMaxVersions);
  EXPECT_GE(t.versions(), ResultTallies::kMaxVersions / 2);
  const auto msgs = t.messages();
  EXPECT_EQ(msgs.front().param_step(), 0);
  EXPECT_EQ(msgs.back().param_step(), 10 * 4999);
  // many made-up task names in one version stay at kMaxKeys
  ResultTallies keys;
  for (int i = 0; i < 1000; ++i) keys.add(result(1, "multi18", "task-" + std::to_string(i), true));
  ASSERT_EQ(keys.messages().size(), 1u);
  EXPECT_EQ(static_cast<size_t>(keys.messages()[0].tallies_size()), ResultTallies::kMaxKeys);
}

TEST(ResultHistory, CraftedHistoriesAreRefused) {
  proto::ResultHistory good;
  good.set_param_step(100);
  auto* t = good.add_tallies();
  t->set_suite("multi18");
  t->set_task("knock");
  t->set_ok(2);
  t->set_n(3);
  t->set_stages(2);
  ASSERT_EQ(check_result_history(good), "");
  auto with = [&](auto change) {
    proto::ResultHistory h = good;
    change(*h.mutable_tallies(0));
    return check_result_history(h);
  };
  EXPECT_NE(with([](auto& r) { r.set_ok(4); }), "") << "more successes than episodes";
  EXPECT_NE(with([](auto& r) { r.set_ok(-1); }), "");
  EXPECT_NE(with([](auto& r) { r.set_n(-3); }), "");
  EXPECT_NE(with([](auto& r) { r.set_stages(std::numeric_limits<double>::quiet_NaN()); }), "");
  EXPECT_NE(with([](auto& r) { r.set_stages(std::numeric_limits<double>::infinity()); }), "");
  EXPECT_NE(with([](auto& r) { r.set_stages(3.5); }), "") << "more stage shares than episodes";
  EXPECT_NE(with([](auto& r) { r.set_stages(-0.5); }), "");
  proto::ResultHistory neg = good;
  neg.set_param_step(-1);
  EXPECT_NE(check_result_history(neg), "");
  proto::ResultHistory many = good;
  for (int i = 0; i < kMaxRepeated; ++i) *many.add_tallies() = good.tallies(0);
  EXPECT_NE(check_result_history(many), "") << many.tallies_size() << " tallies";
}

// ---- the publishers and an attaching dashboard

struct Heard {
  std::vector<proto::MetricHistory> metric_histories;
  std::vector<proto::ResultHistory> result_histories;
  std::vector<int64_t> live_steps;           // METRICS steps, in order of arrival
  std::vector<int64_t> live_before_history;  // those that came before the first METRICS_HISTORY
};

// reads `dash` until `done(heard)` (at most 10 s), sending one live metric every 20 ms from `learner`.
template <class Done>
Heard listen(TelemetryCollector& dash, TelemetryPublisher& learner, int64_t first_live_step, Done done) {
  Heard h;
  const auto until = std::chrono::steady_clock::now() + 10s;
  for (int64_t step = first_live_step; !done(h) && std::chrono::steady_clock::now() < until; step += 10) {
    proto::Metrics m;
    m.set_step(step);
    auto* v = m.add_values();
    v->set_name("loss");
    v->set_value(0.5);
    learner.send(m);
    while (const Telemetry* t = dash.next(20)) {
      if (t->kind == proto::METRICS_HISTORY) h.metric_histories.push_back(t->metric_history);
      if (t->kind == proto::RESULTS_HISTORY) h.result_histories.push_back(t->result_history);
      if (t->kind == proto::METRICS) {
        h.live_steps.push_back(t->metrics.step());
        if (h.metric_histories.empty()) h.live_before_history.push_back(t->metrics.step());
      }
    }
  }
  return h;
}

// a learner that logged 1000 periods and an evaluator that ran two versions before any dashboard
// existed: the dashboard that then attaches gets the loss from step 10 and both versions before
// the live messages (its subscription is applied by the publisher itself, which sends the
// history right after: no live message reaches it first); one that comes back later gets them again.
TEST(Telemetry, LateDashboardGetsTheHistoryFromStepZeroBeforeAnythingLive) {
  const auto cfg = test_config("history");
  TelemetryPublisher learner(cfg, Stream::kMetrics, "learner", 0);
  TelemetryPublisher eval(cfg, Stream::kResults, "evaluator", 1);
  for (int64_t k = 1; k <= 1000; ++k) {
    proto::Metrics m;
    m.set_step(10 * k);
    m.set_unix_ms(1700000000000 + 1000 * k);
    for (const char* name : {"loss", "frames_per_s"}) {
      auto* v = m.add_values();
      v->set_name(name);
      v->set_value(name[0] == 'l' ? 5.0 - 0.001 * k : 800);
    }
    learner.send(m);
  }
  for (bool ok : {true, false, true}) eval.send(result(100, "multi18", "open_drawer", ok));
  eval.send(result(200, "chain2", "open_drawer>push_red", false, 1, 2));
  EXPECT_EQ(learner.attaches(), 0u);

  for (int round = 1; round <= 2; ++round) {  // the dashboard attaches, goes, and comes back
    TelemetryCollector dash(cfg);
    const Heard h = listen(dash, learner, 20000 * round, [](const Heard& so_far) {
      return so_far.metric_histories.size() >= 2 && so_far.result_histories.size() >= 2 && !so_far.live_steps.empty();
    });
    ASSERT_EQ(h.metric_histories.size(), 2u) << "round " << round;
    EXPECT_EQ(learner.attaches(), static_cast<uint64_t>(round));
    EXPECT_EQ(eval.attaches(), static_cast<uint64_t>(round));
    EXPECT_EQ(h.live_before_history.size(), 0u) << "the history comes before the live metrics";
    for (const auto& mh : h.metric_histories) {
      EXPECT_EQ(check_metric_history(mh), "");
      const auto pts = history_points(mh);
      ASSERT_FALSE(pts.empty());
      EXPECT_EQ(pts.front().step, 10) << mh.name() << ": from the first period";
      EXPECT_EQ(pts.front().unix_ms, 1700000000000 + 1000);
      EXPECT_LE(pts.size(), static_cast<size_t>(kMaxHistoryPoints));
      EXPECT_GE(pts.back().step, 10000) << mh.name() << ": up to the newest";
    }
    ASSERT_EQ(h.result_histories.size(), 2u);
    EXPECT_EQ(h.result_histories[0].param_step(), 100);
    ASSERT_EQ(h.result_histories[0].tallies_size(), 1);
    EXPECT_EQ(h.result_histories[0].tallies(0).ok(), 2);
    EXPECT_EQ(h.result_histories[0].tallies(0).n(), 3);
    EXPECT_EQ(h.result_histories[1].param_step(), 200);
    EXPECT_EQ(dash.drops().total(), 0u);
  }
}

}  // namespace
}  // namespace mcil::net
